"""Lane-change games (Section 4.3, Eqs 19-23, Table 1) on hand-built payoffs and in the vectorized solver."""

from __future__ import annotations

import numpy as np
import pytest

from trustmarl_cli.game import (
    ACCELERATE,
    CHANGE_LANE,
    DECELERATE,
    EGO_CHANGE,
    EGO_KEEP,
    KEEP,
    GameParams,
    LaneChangeSituation,
    cooperative_payoffs,
    ego_utilities,
    follower_best_response,
    follower_type_probabilities,
    game_is_cooperative,
    noncooperative_payoffs,
    predict_outcomes,
    solve_cooperative,
    solve_lane_change_games,
    solve_noncooperative,
    solve_without_trust,
    style_probabilities,
)

INF = np.inf


def matrix(rows):
    """Table 1 layout, rows accelerate/keep/decelerate/change lane, columns (change, keep) -> (1, 4, 2)."""
    return np.array(rows, dtype=float)[None]


def situation(n=1, **overrides) -> LaneChangeSituation:
    """A ramp vehicle at 20 m/s, 250 m before the lane end, with a 28 m/s follower 30 m behind in the target lane."""
    base = dict(ego_speed_mps=20.0, follower_speed_mps=28.0, rear_gap_m=30.0, target_front_gap_m=INF,
                target_leader_speed_mps=30.0, current_front_gap_m=INF, current_leader_speed_mps=0.0,
                mandatory=True, distance_to_lane_end_m=250.0, follower_can_change=False)
    base.update(overrides)
    return LaneChangeSituation(**{k: np.broadcast_to(np.asarray(v), (n,)).copy() for k, v in base.items()})


def uniform(n=1):
    return np.full((n, 4), 0.25)


# --- parameters --------------------------------------------------------------

def test_table2_weights_and_validation():
    g = GameParams()
    assert (g.gamma_eff, g.gamma_comf, g.gamma_lc, g.gamma_mlc) == (0.3, 0.3, 0.2, 0.2)
    with pytest.raises(ValueError, match="cav_p"):
        GameParams(cav_p=(0.5, 0.5, 0.0, 0.0))
    with pytest.raises(ValueError, match="noncoop_payoff"):
        GameParams(noncoop_payoff="mean")


# --- cooperative game (Eqs 20-21) ---------------------------------------------

def test_cooperative_picks_joint_maximum():
    r = matrix([[0.1, 0.0], [0.3, 0.2], [0.9, 0.1], [0.4, 0.5]])
    ego, follower = solve_cooperative(r)
    assert (ego[0], follower[0]) == (EGO_CHANGE, DECELERATE)


def test_cooperative_skips_unsafe_cells_and_breaks_ties_conservatively():
    r = matrix([[-INF, 0.2], [-INF, 0.2], [-INF, 0.1], [-INF, 0.2]])
    ego, follower = solve_cooperative(r)
    assert (ego[0], follower[0]) == (EGO_KEEP, KEEP)


def test_cooperative_is_a_nash_equilibrium_of_the_joint_payoff():
    rng = np.random.default_rng(3)
    r = rng.normal(size=(200, 4, 2))
    ego, follower = solve_cooperative(r)
    best = r[np.arange(200), follower, ego]
    assert np.all(best >= r[np.arange(200), :, ego].max(axis=1))  # follower cannot gain alone
    assert np.all(best >= r[np.arange(200), follower, :].max(axis=1))  # ego cannot gain alone (Eq 21)


# --- non-cooperative game (Eqs 22-23) -----------------------------------------

# Changing pays 4 unless the follower accelerates (then -10); keeping pays 0.
P_FLIP = matrix([[-10.0, 0.0], [4.0, 0.0], [4.0, 0.0], [4.0, 0.0]])
Q_ZERO = np.zeros((1, 4, 2))


@pytest.mark.parametrize("reading", ["as_printed", "expected"])
def test_ego_answer_flips_with_p(reading):
    aggressive = np.array([[0.7, 0.1, 0.1, 0.1]])
    yielding = np.array([[0.1, 0.3, 0.5, 0.1]])
    q_gap_penalty = np.zeros((1, 4, 2))
    q_gap_penalty[0, ACCELERATE, EGO_CHANGE] = -15.0  # the follower's own cost of not yielding
    Q = Q_ZERO if reading == "expected" else q_gap_penalty
    ego_low, _ = solve_noncooperative(P_FLIP, Q, aggressive, uniform(), reading)
    ego_high, _ = solve_noncooperative(P_FLIP, Q, yielding, uniform(), reading)
    assert (ego_low[0], ego_high[0]) == (EGO_KEEP, EGO_CHANGE)


def test_ego_answer_flips_with_q():
    # Changing pays 1 whatever the follower does; keeping pays 6 if it keeps, -6 if it changes lane.
    P = matrix([[1.0, 0.0], [1.0, 6.0], [1.0, 0.0], [1.0, -6.0]])
    calm = np.array([[0.1, 0.7, 0.1, 0.1]])
    erratic = np.array([[0.1, 0.1, 0.1, 0.7]])
    assert solve_noncooperative(P, Q_ZERO, uniform(), calm, "expected")[0][0] == EGO_KEEP  # 3.6 > 1
    assert solve_noncooperative(P, Q_ZERO, uniform(), erratic, "expected")[0][0] == EGO_CHANGE  # -3.6 < 1


def test_eq23_readings_differ_on_a_constructed_case():
    P = matrix([[-8.0, 0.5], [3.0, 0.5], [3.0, 0.5], [3.0, 0.5]])
    Q = np.zeros((1, 4, 2))
    p = np.array([[0.4, 0.2, 0.2, 0.2]])
    # as printed: Σ P_n1 = 1 < Σ P_n2 = 2; expected: 0.4 (-8) + 0.6 (3) = -1.4 < 0.5
    np.testing.assert_allclose(ego_utilities(P, Q, p, uniform(), "as_printed"), [[1.0, 2.0]])
    np.testing.assert_allclose(ego_utilities(P, Q, p, uniform(), "expected"), [[-1.4, 0.5]])
    # Now weight the follower's payoff: only the printed form adds p_n Q_n1 to the ego's utility.
    Q[0, :, EGO_CHANGE] = [0.0, 5.0, 5.0, 5.0]
    printed, _ = solve_noncooperative(P, Q, p, uniform(), "as_printed")
    expected, _ = solve_noncooperative(P, Q, p, uniform(), "expected")
    assert (printed[0], expected[0]) == (EGO_CHANGE, EGO_KEEP)  # 1 + 3 = 4 > 2, but -1.4 < 0.5


def test_follower_best_response_to_each_ego_choice():
    Q = matrix([[-5.0, 2.0], [0.0, 0.0], [1.0, -1.0], [0.5, -3.0]])
    np.testing.assert_array_equal(follower_best_response(np.repeat(Q, 2, 0), np.array([EGO_CHANGE, EGO_KEEP])),
                                  [DECELERATE, ACCELERATE])


# --- game type (Eq 19 + Section 4.3.1) and type probabilities ----------------

def test_game_type_rule():
    trust_ij = np.array([0.9, 0.9, 0.3, 0.4, 0.9, 0.9])
    is_cav = np.array([True, False, True, True, True, True])
    trust_ji = np.array([np.nan, 0.9, 0.9, 0.5, 0.2, 0.4])
    np.testing.assert_array_equal(game_is_cooperative(trust_ij, is_cav, trust_ji, tau=0.4),
                                  [True, False, False, True, False, True])
    np.testing.assert_array_equal(game_is_cooperative(trust_ij, is_cav, tau=0.4),
                                  [True, False, False, True, True, True])


def test_style_probabilities_are_distributions_moving_to_yielding_with_trust():
    trust = np.linspace(0.0, 1.0, 11)
    p, q = style_probabilities(trust, GameParams())
    for probs in (p, q):
        assert np.all(probs > 0.0)
        np.testing.assert_allclose(probs.sum(axis=1), 1.0)
    assert np.all(np.diff(p[:, DECELERATE]) > 0) and np.all(np.diff(p[:, ACCELERATE]) < 0)
    g = GameParams()
    np.testing.assert_allclose(p[0], g.aggressive_p)
    np.testing.assert_allclose(p[-1], g.yielding_p)


def test_cavs_use_design_probabilities_whatever_the_trust():
    p, q = follower_type_probabilities(np.array([0.0, 0.0]), np.array([True, False]), GameParams())
    np.testing.assert_allclose(p[0], GameParams().cav_p)
    np.testing.assert_allclose(q[0], GameParams().cav_q)
    np.testing.assert_allclose(p[1], GameParams().aggressive_p)


# --- physics of the strategies -------------------------------------------------

def test_outcomes_flag_unsafe_merges_only():
    # 45 m behind at 8 m/s closing: safe (time gap >= 1 s, TTC >= 1.5 s over the horizon) unless it accelerates
    out = predict_outcomes(situation(3, rear_gap_m=np.array([5.0, 45.0, INF])), GameParams())
    assert out.conflict[:, :, EGO_KEEP].sum() == 0
    np.testing.assert_array_equal(out.conflict[0, :, EGO_CHANGE], [True, True, True, True])
    np.testing.assert_array_equal(out.conflict[1, :, EGO_CHANGE], [True, False, False, False])  # accelerating closes it
    assert not out.conflict[2].any()
    assert out.follower_accel_mps2[1, ACCELERATE, EGO_CHANGE] == -GameParams().emergency_decel_mps2


def test_cooperative_payoffs_exclude_infeasible_lane_change_of_follower():
    r = cooperative_payoffs(situation(2, follower_can_change=np.array([False, True])), GameParams())
    assert np.all(np.isneginf(r[0, CHANGE_LANE])) and np.all(np.isfinite(r[1, CHANGE_LANE]))


def test_trust_in_a_human_follower_flips_the_merge():
    # 150 m before the lane end, where keeping the lane already means braking for it (IDM towards the end;
    # at 250 m the keep plan no longer brakes, so the as-printed reading keeps there whatever the trust)
    sit = situation(2, rear_gap_m=45.0, distance_to_lane_end_m=150.0)
    for reading in ("as_printed", "expected"):
        d = solve_lane_change_games(sit, np.array([0.0, 1.0]), np.array([False, False]),
                                    params=GameParams(noncoop_payoff=reading), tau=0.4)
        np.testing.assert_array_equal(d.ego_changes, [False, True])
        assert not d.cooperative.any()
        assert d.follower_response[1] == KEEP  # accelerating into the merging ego would force hard braking


def test_trusted_cav_follower_makes_room_cooperatively():
    sit = situation(1, rear_gap_m=10.0, follower_can_change=True)
    d = solve_lane_change_games(sit, np.array([0.9]), np.array([True]), params=GameParams(), tau=0.4)
    assert d.cooperative[0] and d.ego_changes[0] and d.follower_response[0] == CHANGE_LANE


def test_game_theory_ablation_type_follows_partner_type():
    d = solve_without_trust(situation(2), np.array([True, False]), GameParams(), tau=0.4, neutral_trust=0.5)
    np.testing.assert_array_equal(d.cooperative, [True, False])


def test_game_theory_ablation_types_humans_at_the_neutral_trust_it_is_given():
    """The ablation's human follower is typed as a driver at `neutral_trust` (the scenario's T(0)), not at 0.5."""
    sit = situation(1, rear_gap_m=45.0, distance_to_lane_end_m=150.0)  # where trust flips the merge (above)
    human = np.array([False])
    changes = [bool(solve_without_trust(sit, human, GameParams(), tau=0.4, neutral_trust=t).ego_changes[0])
               for t in (0.0, 1.0)]
    assert changes == [False, True]


# --- vectorized solver = per-pair reference loop --------------------------------

def random_situations(rng, n):
    return LaneChangeSituation(
        ego_speed_mps=rng.uniform(0.0, 33.0, n),
        follower_speed_mps=rng.uniform(0.0, 33.0, n),
        rear_gap_m=np.where(rng.random(n) < 0.1, INF, rng.uniform(0.0, 80.0, n)),
        target_front_gap_m=np.where(rng.random(n) < 0.3, INF, rng.uniform(0.0, 150.0, n)),
        target_leader_speed_mps=rng.uniform(0.0, 33.0, n),
        current_front_gap_m=np.where(rng.random(n) < 0.3, INF, rng.uniform(0.0, 150.0, n)),
        current_leader_speed_mps=rng.uniform(0.0, 33.0, n),
        mandatory=rng.random(n) < 0.5,
        distance_to_lane_end_m=rng.uniform(1.0, 400.0, n),
        follower_can_change=rng.random(n) < 0.5,
    )


def reference_decision(sit, k, trust_ij, is_cav, trust_ji, params, tau):
    """One pair at a time, plain Python over the 8 cells, with the documented tie order."""
    row = LaneChangeSituation(**{name: getattr(sit, name)[k:k + 1] for name in sit.__dataclass_fields__})
    R = cooperative_payoffs(row, params)[0]
    P, Q = (m[0] for m in noncooperative_payoffs(row, params))
    follower_order, ego_order = [KEEP, DECELERATE, ACCELERATE, CHANGE_LANE], [EGO_KEEP, EGO_CHANGE]
    accepts = np.isnan(trust_ji[k]) or trust_ji[k] >= tau
    if is_cav[k] and trust_ij[k] >= tau and accepts:
        best = None
        for m in ego_order:
            for n in follower_order:
                if best is None or R[n, m] > R[best[1], best[0]]:
                    best = (m, n)
        return best[0] == EGO_CHANGE, best[1], True
    if is_cav[k]:
        p, q = np.array(params.cav_p), np.array(params.cav_q)
    else:
        w = min(max(trust_ij[k], 0.0), 1.0)
        p = (1 - w) * np.array(params.aggressive_p) + w * np.array(params.yielding_p)
        q = (1 - w) * np.array(params.aggressive_q) + w * np.array(params.yielding_q)
    if params.noncoop_payoff == "as_printed":
        u_change = sum(P[n, 0] + p[n] * Q[n, 0] for n in range(4))
        u_keep = sum(P[n, 1] + q[n] * Q[n, 1] for n in range(4))
    else:
        u_change = sum(p[n] * P[n, 0] for n in range(4))
        u_keep = sum(q[n] * P[n, 1] for n in range(4))
    m = EGO_CHANGE if u_change > u_keep else EGO_KEEP
    n_best = follower_order[0]
    for n in follower_order[1:]:
        if Q[n, m] > Q[n_best, m]:
            n_best = n
    return m == EGO_CHANGE, n_best, False


@pytest.mark.parametrize("reading", ["as_printed", "expected"])
def test_vectorized_solver_matches_reference_loop(reading):
    rng = np.random.default_rng(17)
    n = 300
    sit = random_situations(rng, n)
    trust_ij = rng.uniform(0.0, 1.0, n)
    is_cav = rng.random(n) < 0.6
    trust_ji = np.where(rng.random(n) < 0.3, np.nan, rng.uniform(0.0, 1.0, n))
    params = GameParams(noncoop_payoff=reading)
    d = solve_lane_change_games(sit, trust_ij, is_cav, trust_ji, params=params, tau=0.4)
    want = [reference_decision(sit, k, trust_ij, is_cav, trust_ji, params, 0.4) for k in range(n)]
    np.testing.assert_array_equal(d.ego_changes, [w[0] for w in want])
    np.testing.assert_array_equal(d.follower_response, [w[1] for w in want])
    np.testing.assert_array_equal(d.cooperative, [w[2] for w in want])
    assert d.ego_changes.any() and (~d.ego_changes).any() and d.cooperative.any() and (~d.cooperative).any()
