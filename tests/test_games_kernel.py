"""The batched games equal their per-step references, bit for bit: the solver of Eqs 19-23 on random situations,
`play_games` (find, solve, apply, count; what `game-theory`, `trust-sensitive-hv` and `LateralGate` run) on random
traffic states, and every table of two short SUMO episodes."""

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from same_tables import assert_same_tables
from test_episode import _job
from test_human_kernel import road_states

from trustmarl_cli.control import game_theory, trust_sensitive
from trustmarl_cli.control.base import TrafficState
from trustmarl_cli.control.games_kernel import play_games_fused
from trustmarl_cli.control.lane_change_games import at_lane_end, find_lane_change_games, play_games, solve_games
from trustmarl_cli.control.params import EpisodeParams
from trustmarl_cli.episode.loop import run_episode
from trustmarl_cli.game import GameParams, LaneChangeSituation, solve_lane_change_games, solve_without_trust
from trustmarl_cli.game.kernel import solve_lane_change_games_fused
from trustmarl_cli.spec import ScenarioSpec
from trustmarl_cli.spec.models import TrustSpec
from trustmarl_cli.traffic.human_driver import human_decisions
from trustmarl_cli.trust.update import PairMemory, TrustView, UniformTrust

GAME_PARAMS = (
    GameParams(),
    GameParams(noncoop_payoff="expected", lane_change_cost=0.0, gamma_lc=0.0, accepted_time_gap_s=0.0,
               alpha0=(0.2, -0.1)),
    GameParams(scan_range_m=30.0, horizon_s=1.0, accel_mps2=2.0, decel_mps2=3.0, min_ttc_s=0.5, gamma_mlc=1.0,
               urgency_range_m=30.0, beta1_s2pm=0.0),
)


def _assert_identical(got, want) -> None:
    """Field by field, dtypes included; NaN where the reference has NaN."""
    for f in dataclasses.fields(want) if dataclasses.is_dataclass(want) else ():
        _assert_identical(getattr(got, f.name), getattr(want, f.name))
    if isinstance(want, np.ndarray):
        assert got.dtype == want.dtype and got.shape == want.shape
        # bit for bit: the same float operations on the same operands
        assert np.array_equal(got, want, equal_nan=want.dtype.kind == "f")


def _assert_same_decision(got, want) -> None:
    for name in ("ego_changes", "follower_response", "cooperative"):
        _assert_identical(getattr(got, name), getattr(want, name))
    _assert_identical(got.outcomes, want.outcomes)


@st.composite
def situations(draw):
    """0-8 pairs: speeds (some standing, some equal), gaps at and around s0, d_s and +inf, lanes that end or not,
    trust at and around τ, partners of both kinds, T_ji unknown (NaN) or known."""
    params = draw(st.sampled_from(GAME_PARAMS))
    n = draw(st.integers(0, 8))
    tau = draw(st.sampled_from([0.4, 0.0, 0.5]))

    def column(*elements):
        return np.array(draw(st.lists(st.one_of(*elements), min_size=n, max_size=n)), dtype=float)

    speed = (st.just(0.0), st.just(params.v_desired_mps), st.floats(0.0, 40.0))  # [m/s]
    gap = (st.just(np.inf), st.sampled_from([params.min_gap_m, params.scan_range_m, 0.0, 5.0]),
           st.floats(0.0, 200.0))  # [m]
    trust = (st.sampled_from([tau, 0.0, 1.0, 0.5]), st.floats(0.0, 1.0))
    ego_speed = column(*speed)
    sit = LaneChangeSituation(
        ego_speed_mps=ego_speed,
        follower_speed_mps=np.where(column(st.just(0.0), st.just(1.0)) > 0, ego_speed, column(*speed)),
        rear_gap_m=column(*gap), target_front_gap_m=column(*gap), target_leader_speed_mps=column(*speed),
        current_front_gap_m=column(*gap), current_leader_speed_mps=column(*speed),
        mandatory=np.array(draw(st.lists(st.booleans(), min_size=n, max_size=n)), dtype=bool),
        distance_to_lane_end_m=column(st.just(np.inf), st.sampled_from([0.0, 2.0, 250.0]), st.floats(0.0, 300.0)),
        follower_can_change=np.array(draw(st.lists(st.booleans(), min_size=n, max_size=n)), dtype=bool),
    )
    partner_is_cav = np.array(draw(st.lists(st.booleans(), min_size=n, max_size=n)), dtype=bool)
    trust_ji = column(st.just(np.nan), *trust) if draw(st.booleans()) else None
    return sit, column(*trust), partner_is_cav, trust_ji, params, tau, draw(st.sampled_from([0.5, 0.3, 0.0]))


# speeds a few 1e-300 m/s apart make a margin's vertex -c1 / (2 c2) overflow to inf (clipped to H), in the
# reference's `min_quadratic_on_horizon` as in the kernel, which calls it
@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
@settings(max_examples=500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(situations())
def test_fused_solver_equals_the_reference(case):
    sit, trust_ij, partner_is_cav, trust_ji, params, tau, neutral = case
    reference = solve_lane_change_games(sit, trust_ij, partner_is_cav, trust_ji, params=params, tau=tau)
    _assert_same_decision(solve_lane_change_games_fused(sit, trust_ij, partner_is_cav, trust_ji, params=params,
                                                        tau=tau), reference)
    # the 'Game Theory' ablation: T_ij = 1, the humans typed at T(0)
    ablation = solve_without_trust(sit, partner_is_cav, params, tau=tau, neutral_trust=neutral)
    _assert_same_decision(solve_lane_change_games_fused(sit, np.ones(sit.n_pairs), partner_is_cav, params=params,
                                                        tau=tau, type_trust=np.full(sit.n_pairs, neutral)), ablation)
    # what the examples exercise (pytest --hypothesis-show-statistics)
    event(f"cooperative and not: {bool(reference.cooperative.any())}, {bool((~reference.cooperative).any())}")
    event(f"a conflict: {bool(reference.outcomes.conflict.any())}")
    event(f"ego changes: {bool(reference.ego_changes.any())}")


@st.composite
def game_steps(draw):
    """A road with its human decisions, CAVs, their trust (a view, none, or uniform), the commands the games start
    from and the episode parameters; sometimes the CAVs' lateral codes are arbitrary proposals (`LateralGate`)."""
    road, params = draw(road_states())
    human = human_decisions(road, params)
    n = road.x.size
    is_cav = np.array(draw(st.lists(st.booleans(), min_size=n, max_size=n)), dtype=bool)
    if draw(st.booleans()):  # LateralGate: the policy proposes any code, even into a lane that is not there
        proposed = np.array(draw(st.lists(st.sampled_from([-1, 0, 1]), min_size=n, max_size=n)), dtype=np.int8)
        human = dataclasses.replace(human, lateral=np.where(is_cav, proposed, human.lateral).astype(np.int8))
    cav_index = np.flatnonzero(is_cav)
    slots = np.array(draw(st.permutations(range(n + 3)))[:n], dtype=np.int64)
    scenario = ScenarioSpec(lane_end_gap_acceptance=draw(st.booleans()),
                            cav_scan_range_m=draw(st.sampled_from([100.0, 30.0])),
                            pet_conflict_s=draw(st.sampled_from([1.0, 0.5])),
                            trust=TrustSpec(initial_trust=draw(st.sampled_from([0.5, 0.3])),
                                            tau=draw(st.sampled_from([0.4, 0.5]))))
    episode = EpisodeParams.for_scenario(scenario)
    kind = draw(st.sampled_from(["view", "none", "uniform"]))
    trust = None
    if kind == "uniform":
        trust = UniformTrust(episode.trust.tau, episode.trust.initial_trust)
    elif kind == "view":
        memory = PairMemory(8, initial_trust=episode.trust.initial_trust)
        for _ in range(draw(st.integers(0, 3 * n))):
            memory.write([draw(st.sampled_from(slots))], [draw(st.sampled_from(slots))],
                         [draw(st.one_of(st.sampled_from([episode.trust.tau, 0.0, 1.0]), st.floats(0.0, 1.0)))])
        trust = TrustView(memory, slots, episode.trust.tau, episode.trust.initial_trust)
    accel = np.array(draw(st.lists(st.one_of(st.just(np.nan), st.floats(-3.0, 2.0)), min_size=n, max_size=n)))
    state = TrafficState(time_s=0.0, road=road, params=params, human=human, is_cav=is_cav,
                         is_ramp=np.zeros(n, dtype=bool), has_merged=np.zeros(n, dtype=bool), slot=slots, trust=trust)
    return state, cav_index, episode, accel, trust, draw(st.booleans())


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")  # as in the solver's test
@settings(max_examples=600, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(game_steps())
def test_fused_play_games_equals_the_reference(step):
    state, cav_index, episode, accel, trust, followers_respond = step
    n = state.road.x.size
    got_accel, want_accel = accel.copy(), accel.copy()
    got_lateral, want_lateral = np.zeros(n, dtype=np.int8), np.zeros(n, dtype=np.int8)
    got_plan, want_plan = np.full(n, np.nan), np.full(n, np.nan)
    want = play_games(state, cav_index, episode, want_accel, want_lateral, trust, followers_respond=followers_respond,
                      follower_plan=want_plan)
    got = play_games_fused(state, cav_index, episode, got_accel, got_lateral, trust,
                           followers_respond=followers_respond, follower_plan=got_plan)
    assert got == want
    _assert_identical(got_accel, want_accel)
    _assert_identical(got_lateral, want_lateral)
    _assert_identical(got_plan, want_plan)
    assert not (~np.isnan(want_plan) & ~state.is_cav).any()  # games ask only CAV followers
    # what the examples exercise (pytest --hypothesis-show-statistics)
    games = find_lane_change_games(state, cav_index, episode.game)
    egos = 0 if games is None else games.ego.size
    event(f"egos: {min(egos, 3)}{'+' if egos > 3 else ''}; games played: {min(want.n_games, 2)}")
    if games is not None:
        partners = games.follower[games.follower >= 0]
        event(f"a partner in two games: {partners.size > np.unique(partners).size}")
        event(f"an ego that is a partner: {bool(np.isin(games.ego, partners).any())}")
        decision = solve_games(state, games, episode, trust)
        cav_partner = games.has_partner & state.is_cav[np.maximum(games.follower, 0)]
        for response in np.unique(decision.follower_response[cav_partner]):
            event(f"a CAV partner plays Table 1 row {response}")
        event(f"lane-end fallback on, a merger at the lane end: "
              f"{episode.game.lane_end_gap_acceptance and bool(at_lane_end(games).any())}")


@pytest.mark.parametrize("method, penetration", [("game-theory", 100.0), ("trust-sensitive-hv", 70.0)])
def test_episode_tables_are_the_same_with_the_reference_games(monkeypatch, method, penetration):
    """The controllers run the batched games; with the reference `play_games` in their place every table is the
    same."""
    job = _job(method=method, penetration=penetration, density=1200)
    fused = run_episode(job)
    assert fused["trust"].to_pandas().n_games.sum() > 0  # the episode plays games
    monkeypatch.setattr(game_theory, "play_games_fused", play_games)
    monkeypatch.setattr(trust_sensitive, "play_games_fused", play_games)
    reference = run_episode(job)
    assert_same_tables(fused, reference)
