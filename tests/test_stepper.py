"""The episode stepper seam (episode/stepper.py) on a short real SUMO episode."""

from __future__ import annotations

import numpy as np
import pytest
from test_episode import _job

import trustmarl_cli.episode.loop as episode_module
from trustmarl_cli.control.base import Actions
from trustmarl_cli.control.params import EpisodeParams
from trustmarl_cli.errors import SpecError
from trustmarl_cli.episode.stepper import EpisodeClock, EpisodeStepper


class TenHertz:
    """A controller that asks for every 0.1 s step and records what it was shown."""

    decision_interval_s = 0.1

    def __init__(self):
        self.full, self.light, self.rewards_seen = 0, 0, []

    def reset(self, seed, params):
        pass

    def act(self, state, cav_index):
        if state.human is None:
            self.light += 1
            accel, lateral = np.full(cav_index.size, np.nan), np.zeros(cav_index.size, dtype=np.int8)
        else:
            self.full += 1
            accel, lateral = state.human.accel_override[cav_index], state.human.lateral[cav_index]
        if state.human is None:  # evaluation runs reward at the human-model steps only (training: every step)
            assert state.rewards is None
        else:
            assert state.rewards is not None and state.rewards.total.shape == state.road.x.shape
            self.rewards_seen.append(state.rewards.total[cav_index])
        return Actions(accel=accel, lateral=lateral)


def test_a_controller_may_decide_every_step_between_human_model_steps(monkeypatch):
    controller = TenHertz()
    monkeypatch.setattr(episode_module, "build_controller", lambda method, policy=None: controller)
    tables = episode_module.run_episode(_job(method="human", penetration=50, density=900, duration_s=120))
    assert controller.full > 50
    assert controller.light == pytest.approx(9 * controller.full, rel=0.05)  # nine 0.1 s steps per 1 s step
    rewards = np.concatenate(controller.rewards_seen)
    assert rewards.size and np.isfinite(rewards).all() and (rewards <= 0).all()  # Eqs 8-11 are penalties
    assert tables["episodes"].to_pylist()[0]["n_collisions"] == 0


def test_a_controller_interval_must_divide_the_human_models():
    job = _job()
    clock = EpisodeClock.for_scenario(job.scenario, None)
    with pytest.raises(SpecError, match="decision_interval_s"):
        EpisodeStepper(None, type("F", (), {"size": 1})(), None, None, EpisodeParams.for_scenario(job.scenario),
                       clock, 0.3)
