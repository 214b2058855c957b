"""A scenario's trust model reaches the lane-change game solver of every method that plays games (issue 15).

`EpisodeParams.for_scenario` is built once per episode and shared by the controller and the stepper;
these tests follow τ (Eq 19) and T_ij(0) (Table 2) to where the solver uses them, in short real
SUMO episodes: τ where the game is typed (`game_is_cooperative`, or the batched solver the methods run,
`solve_lane_change_games_fused`), the trust a human follower's type probabilities are inferred from where
they are blended (`style_probabilities`, or inline in the batched solver; Section 4.3.3).
"""

from __future__ import annotations

import numpy as np
import pytest
from test_episode import _job

import trustmarl_cli.episode.loop as loop
import trustmarl_cli.control.games_kernel as games_kernel
import trustmarl_cli.game.solve as solve_module
from trustmarl_cli.control.params import EpisodeParams
from trustmarl_cli.spec import ScenarioSpec
from trustmarl_cli.train.env import ArrayEnv

CUSTOM = {"initial_trust": 0.7, "tau": 0.6}
DEFAULTS = {"initial_trust": 0.5, "tau": 0.4}  # Table 2
GAME_METHODS = ("game-theory", "trust-sensitive-hv", "trust-marl", "marl-gt")
WITHOUT_TRUST = ("game-theory", "marl-gt")  # the games are typed by the partner; humans at the neutral trust


def _short_job(method: str, trust: dict | None):
    extra = {} if trust is None else {"trust": trust}
    return _job(method=method, penetration=70, density=900, warmup_s=30, duration_s=150, max_drain_s=0,
                policy_decision_interval_s=0.5, **extra)


@pytest.fixture
def seen(monkeypatch):
    """Records what the solver is called with, and whether controller and stepper share one EpisodeParams."""
    calls = {"tau": [], "style_trust": [], "shared": [], "observer_t0": []}
    real_cooperative, real_style = solve_module.game_is_cooperative, solve_module.style_probabilities
    real_drive = loop.drive
    real_fused = games_kernel.solve_lane_change_games_fused

    def game_is_cooperative(*args, tau, **kwargs):
        calls["tau"].append(tau)
        return real_cooperative(*args, tau=tau, **kwargs)

    def style_probabilities(trust, params):
        calls["style_trust"].append(np.array(trust, dtype=float))
        return real_style(trust, params)

    def solve_fused(sit, trust_ij, partner_is_cav, trust_ji=None, *, params, tau, type_trust=None):
        # the batched solver every game method runs (docs/decisions/speed.md 'The batched games'): it types the
        # game with τ and infers the human followers' (p, q) from `type_trust` (T_ij when None), inline
        calls["tau"].append(tau)
        human = ~np.asarray(partner_is_cav, dtype=bool)
        typed_by = np.broadcast_to(np.asarray(trust_ij if type_trust is None else type_trust, dtype=float), human.shape)
        calls["style_trust"].append(typed_by[human])
        return real_fused(sit, trust_ij, partner_is_cav, trust_ji, params=params, tau=tau, type_trust=type_trust)

    def drive(stepper, controller):
        calls["shared"].append(stepper.params is controller.params)
        calls["observer_t0"].append(stepper.observer.memory.initial_trust)
        return real_drive(stepper, controller)

    monkeypatch.setattr(solve_module, "game_is_cooperative", game_is_cooperative)
    monkeypatch.setattr(solve_module, "style_probabilities", style_probabilities)
    monkeypatch.setattr(games_kernel, "solve_lane_change_games_fused", solve_fused)
    monkeypatch.setattr(loop, "drive", drive)
    return calls


def test_episode_params_carry_the_scenario_trust_model_and_one_scan_range():
    scenario = ScenarioSpec(trust=CUSTOM, cav_scan_range_m=80.0, pet_conflict_s=1.2, ttc_conflict_s=2.0)
    params = EpisodeParams.for_scenario(scenario)
    assert (params.trust.initial_trust, params.trust.tau) == (0.7, 0.6)
    assert params.scan_range_m == params.trust.scan_range_m == params.game.params.scan_range_m == 80.0
    assert (params.game.params.accepted_time_gap_s, params.game.params.min_ttc_s) == (1.2, 2.0)
    assert params.scenario is scenario
    defaults = EpisodeParams.for_scenario(ScenarioSpec())
    assert (defaults.trust.initial_trust, defaults.trust.tau, defaults.scan_range_m) == (0.5, 0.4, 100.0)


@pytest.mark.parametrize("trust", [CUSTOM, None], ids=["custom", "defaults"])
@pytest.mark.parametrize("method", GAME_METHODS)
def test_the_scenario_trust_model_reaches_the_game_solver(method, trust, seen):
    want = CUSTOM if trust is not None else DEFAULTS
    other = DEFAULTS if trust is not None else CUSTOM
    loop.run_episode(_short_job(method, trust))
    assert seen["shared"] == [True]  # run_episode hands one object to the controller and the stepper
    assert seen["observer_t0"] == [want["initial_trust"]]
    assert seen["tau"], f"{method}: no game was played"
    assert set(seen["tau"]) == {want["tau"]}  # Eq 19's τ where the game is typed
    style = np.concatenate(seen["style_trust"])
    assert style.size, f"{method}: no human follower's type was inferred"
    if method in WITHOUT_TRUST:  # every human follower at the scenario's T(0), never a frozen 0.5
        np.testing.assert_array_equal(style, want["initial_trust"])
    else:  # T_ij from the episode's trust memory; T(0) for pairs never met and egos without a partner
        assert np.isclose(style, want["initial_trust"]).any()
        assert not np.isclose(style, other["initial_trust"]).any()


def test_the_training_env_shares_one_episode_params_with_its_stepper():
    env = ArrayEnv(_short_job("marl-gt", CUSTOM))
    try:
        env.reset()
        params = env.episode.stepper.params
        assert env.params is params and env.gate.params is params
        assert (params.trust.initial_trust, params.trust.tau) == (0.7, 0.6)
    finally:
        env.close()
