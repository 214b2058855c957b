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


def test_a_ramped_acceleration_runs_from_the_realised_one_to_the_command_and_a_binding_cap_holds(monkeypatch):
    """`Actions.ramp` (the learned methods): from a decision on, step j of the interval's n sends
    a0 + (a1 - a0) j / n for one step, a0 the CAV's realised acceleration at the decision; a command that is
    not the controller's own proposal (a game's binding cap) is held for the interval instead. What ran,
    read back at the next decision, is the command again (the ramp's mean inverted)."""
    from trustmarl_cli.episode.loop import OpenEpisode
    from trustmarl_cli.sim.session import SumoSession

    sent = []  # (step_count when sent, vehicle, value, duration)
    holder = {}
    original = SumoSession.set_accelerations

    def spy(self, ids, accel, duration_s):
        step = holder["stepper"].step_count
        sent.extend((step, v, float(a), duration_s) for v, a in zip(ids, np.asarray(accel).tolist()))
        return original(self, ids, accel, duration_s)

    monkeypatch.setattr(SumoSession, "set_accelerations", spy)
    command, cap = -0.3, -0.5  # decelerating: neither SUMO's safe speed nor its vType limit cuts them short
    job = _job(penetration=100, density=900, warmup_s=20, duration_s=40, max_drain_s=0)
    decisions, executed = [], []
    with OpenEpisode(job, controller_interval_s=1.0) as episode:
        stepper = holder["stepper"] = episode.stepper
        while stepper.advance():
            state = stepper.observe()
            ran = stepper.take_executed()
            if ran is not None:
                executed.append(ran)
            if state is None:
                continue
            cav = np.flatnonzero(state.is_cav)
            accel, proposed = np.full(cav.size, command), np.full(cav.size, command)
            if cav.size:
                accel[0], proposed[0] = cap, 0.8  # the first CAV's command is a cap below its proposal
            ids = [episode.plan.vehicle_id[s] for s in state.slot[cav]]
            decisions.append((stepper.step_count, ids, state.accel[cav]))
            stepper.apply(Actions(accel=accel, lateral=np.zeros(cav.size, dtype=np.int8), proposed_accel=proposed,
                                  ramp=True))
    checked = 0
    for step, ids, start in decisions[5:-1]:
        if len(ids) < 2:
            continue
        capped = [(s, a, d) for s, v, a, d in sent if v == ids[0] and step <= s < step + 10]
        assert capped == [(step, cap, 1.0)]  # held: one command for the whole interval
        for vehicle, a0 in zip(ids[1:], start[1:]):
            ramp = [(s, a, d) for s, v, a, d in sent if v == vehicle and step <= s < step + 10]
            expected = [(step + j - 1, a0 + (command - a0) * j / 10, 0.1) for j in range(1, 11)]
            assert [s for s, _, _ in ramp] == [s for s, _, _ in expected]
            np.testing.assert_allclose([a for _, a, _ in ramp], [a for _, a, _ in expected], atol=1e-12)
            assert {d for _, _, d in ramp} == {0.1}
            checked += 1
    assert checked > 20
    realised = np.concatenate([ran.realised[1:] for ran in executed if ran.slots.size > 1])
    realised = realised[np.isfinite(realised)]
    assert realised.size > 20 and np.median(np.abs(realised - command)) < 1e-6


def test_the_ramp_target_a_realised_mean_corresponds_to():
    from trustmarl_cli.episode.stepper import _Ramp

    ramp = _Ramp(["a", "b"], np.array([7, 3]), np.array([0.0, 1.0]), np.array([1.0, -1.0]), steps=10)
    # The commands 0.1, 0.2, ..., 1.0 average 0.55; a vehicle that was not ramped keeps its reading.
    out = ramp.command_for(np.array([3, 7, 5]), np.array([1.0 + (-2.0) * 0.55, 0.55, 0.3]))
    np.testing.assert_allclose(out, [-1.0, 1.0, 0.3])
