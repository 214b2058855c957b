"""Trust update (Eqs 17-18), pair memory, and trust-shaped rewards (Eqs 7-13)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from trustmarl_cli.spec.models import SafeBoundSpec, TrustEvidenceSpec
from trustmarl_cli.traffic import idm
from trustmarl_cli.traffic.safe_following import safe_following_accel
from trustmarl_cli.trust import (
    PairMemory,
    TrustParams,
    comfort_reward,
    cooperation_factor,
    cooperative_reward,
    delta_close_follower,
    delta_cut_in,
    delta_leader_brake,
    delta_target_follower,
    free_road_speed_mps,
    kept_plan,
    efficiency_reward,
    mean_neighbour_trust,
    observe_interactions,
    pairs_in_scan_range,
    safety_reward,
    self_reward,
    total_reward,
    trust_for_cooperation_factor,
    next_trust,
    update_trust,
    update_trust_asymmetric,
)


def closed_form(t0: float, deltas: np.ndarray, a: float) -> float:
    """T_n = (1-a)^n T_0 + Σ_k a (1-a)^(n-1-k) δ_k."""
    n = len(deltas)
    k = np.arange(n)
    return (1 - a) ** n * t0 + float(np.sum(a * (1 - a) ** (n - 1 - k) * deltas))


# --- Eq 17 -------------------------------------------------------------------

def test_table2_defaults():
    p = TrustParams()
    assert (p.initial_trust, p.alpha_hat, p.tau, p.scan_range_m, p.d_safe_m, p.v_desired_mps) == (
        0.5, 0.6, 0.4, 100.0, 4.0, 30.0)
    assert p.w_safety == p.w_comfort == p.w_efficiency == 1.0


@pytest.mark.parametrize("field, value", [("alpha_hat", 1.0), ("alpha_hat", 0.0), ("tau", 1.0), ("initial_trust", 1.5),
                                          ("update", "median"), ("alpha_up", 1.0), ("alpha_down", 0.0)])
def test_params_reject_out_of_range(field, value):
    with pytest.raises(ValueError, match=field):
        TrustParams(**{field: value})


def test_one_step_by_hand():
    np.testing.assert_allclose(update_trust(np.array([0.5, 0.5]), np.array([1.0, 0.0]), 0.6), [0.8, 0.2])


@settings(max_examples=60, deadline=None)
@given(
    t0=st.floats(0.0, 1.0),
    a=st.floats(0.01, 0.99),
    deltas=st.lists(st.lists(st.integers(0, 1), min_size=12, max_size=12), min_size=1, max_size=5),
)
def test_ewma_equals_closed_form(t0, a, deltas):
    d = np.array(deltas, dtype=float)  # (pairs, steps): several sequences updated side by side
    trust = np.full(d.shape[0], t0)
    for step in range(d.shape[1]):
        trust = update_trust(trust, d[:, step], a)
        assert np.all((trust >= 0.0) & (trust <= 1.0))
    np.testing.assert_allclose(trust, [closed_form(t0, row, a) for row in d], atol=1e-12)


# --- the asymmetric update beside Eq 17 (docs/decisions/robust_trust.md) ----------

def test_asymmetric_one_step_by_hand():
    # α_up 0.3 towards a cooperation, α_down 0.9 towards a defection; δ = T moves nothing at either rate
    got = update_trust_asymmetric(np.array([0.5, 0.5, 0.9, 0.1, 1.0, 0.0]), np.array([1.0, 0.0, 0.0, 1.0, 1.0, 0.0]),
                                  alpha_up=0.3, alpha_down=0.9)
    np.testing.assert_allclose(got, [0.65, 0.05, 0.09, 0.37, 1.0, 0.0], atol=1e-15)


def test_asymmetric_sequence_by_hand():
    # from T(0) = 0.5: 1, 1, 0, 1, 1 -> 0.65, 0.755, 0.0755, 0.35285, 0.546995 (Eq 17 at 0.6: 0.8, 0.92, 0.368, ...)
    trust, seen = np.array([0.5]), []
    for d in (1.0, 1.0, 0.0, 1.0, 1.0):
        trust = update_trust_asymmetric(trust, np.array([d]), 0.3, 0.9)
        seen.append(float(trust[0]))
    np.testing.assert_allclose(seen, [0.65, 0.755, 0.0755, 0.35285, 0.546995], atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(
    t0=st.floats(0.0, 1.0),
    up=st.floats(0.01, 0.99),
    down=st.floats(0.01, 0.99),
    deltas=st.lists(st.lists(st.integers(0, 1), min_size=12, max_size=12), min_size=1, max_size=5),
)
def test_asymmetric_stays_in_the_unit_interval_and_equal_rates_are_eq17(t0, up, down, deltas):
    d = np.array(deltas, dtype=float)
    trust, ewma, same = (np.full(d.shape[0], t0) for _ in range(3))
    for step in range(d.shape[1]):
        trust = update_trust_asymmetric(trust, d[:, step], up, down)
        assert np.all((trust >= 0.0) & (trust <= 1.0))
        ewma, same = update_trust(ewma, d[:, step], up), update_trust_asymmetric(same, d[:, step], up, up)
        assert np.array_equal(same, ewma)  # bit for bit: the same operations on the same operands


def test_next_trust_applies_the_selected_update():
    trust, delta = np.array([0.5, 0.8, 0.2]), np.array([1.0, 0.0, 1.0])
    assert np.array_equal(next_trust(trust, delta, TrustParams()), update_trust(trust, delta, 0.6))  # Eq 17 default
    robust = TrustParams(update="asymmetric", alpha_up=0.2, alpha_down=0.7)
    assert np.array_equal(next_trust(trust, delta, robust), update_trust_asymmetric(trust, delta, 0.2, 0.7))


def test_spec_and_params_carry_the_same_default_rates():
    from trustmarl_cli.spec.models import AsymmetricTrustSpec

    spec, params = AsymmetricTrustSpec(), TrustParams()
    assert (spec.alpha_up, spec.alpha_down) == (params.alpha_up, params.alpha_down) == (0.3, 0.9)
    assert params.update == "ewma"


PRIOR = np.linspace(0.0, 1.0, 101)  # every history: the trust a driver had before its defection [-]


def test_the_default_rates_meet_the_counts_they_are_argued_from():
    """docs/decisions/robust_trust.md, 'The rates': one defection takes any driver below τ; after it, one
    cooperation does not bring it back to τ and two in a row do. Eq 17 (Table 2) forgives on one cooperation."""
    p = TrustParams(update="asymmetric")
    defected = next_trust(PRIOR, np.zeros_like(PRIOR), p)
    once = next_trust(defected, np.ones_like(PRIOR), p)
    twice = next_trust(once, np.ones_like(PRIOR), p)
    assert defected.max() < p.tau and once.max() < p.tau <= twice.min()
    eq17 = TrustParams()
    forgiven = next_trust(next_trust(PRIOR, np.zeros_like(PRIOR), eq17), np.ones_like(PRIOR), eq17)
    assert forgiven.min() >= eq17.tau  # Eq 19's type under Eq 17 at α̂ 0.6 is the last δ, whatever came before


def test_a_driver_that_switches_to_defecting_falls_below_tau_at_once_and_further_under_the_robust_update():
    deltas = np.r_[np.ones(10), np.zeros(4)]  # ten cooperations, then it defects
    paths = {}
    for name, p in {"ewma": TrustParams(), "asymmetric": TrustParams(update="asymmetric")}.items():
        trust, path = np.array([p.initial_trust]), []
        for d in deltas:
            trust = next_trust(trust, np.array([d]), p)
            path.append(float(trust[0]))
        paths[name] = np.array(path)
    for path in paths.values():
        assert np.all(np.diff(path[:10]) > 0) and np.all(np.diff(path[9:]) < 0)  # rises, then falls
        assert path[10] < 0.4 <= path[9]  # the first defection turns the game type (Eq 19, τ 0.4)
    assert np.all(paths["asymmetric"][10:] < paths["ewma"][10:])


def stationary_trust(p: float, up: float, down: float) -> float:
    """E[T] once settled, for δ = 1 with probability p independently of T: the fixed point of
    E[T'] = p ((1 - up) E[T] + up) + (1 - p) (1 - down) E[T]; p itself under Eq 17 (up = down) [-]."""
    return p * up / (p * up + (1 - p) * down)


@pytest.mark.parametrize("share", [0.55, 2 / 3, 0.8])
def test_stationary_trust_matches_its_closed_form_and_needs_two_cooperations_in_three(share):
    """docs/decisions/robust_trust.md, 'What it does to honest and aggressive drivers': the default rates put the
    break-even share of cooperations (E[T] = τ) at 2/3, where Eq 17 puts it at τ = 0.4."""
    p = TrustParams(update="asymmetric")
    rng = np.random.default_rng(29)
    delta = (rng.random((200, 4000)) < share).astype(float)  # (steps, pairs), independent of trust
    trust, seen = np.full(4000, p.initial_trust), []
    for step in range(delta.shape[0]):
        trust = next_trust(trust, delta[step], p)
        seen.append(trust.mean())
    settled = float(np.mean(seen[50:]))
    want = stationary_trust(share, p.alpha_up, p.alpha_down)
    assert settled == pytest.approx(want, abs=0.005)
    assert stationary_trust(2 / 3, p.alpha_up, p.alpha_down) == pytest.approx(p.tau)
    assert stationary_trust(0.4, 0.6, 0.6) == pytest.approx(0.4)  # Eq 17: the share itself


# --- Eq 18 -------------------------------------------------------------------

EVIDENCE = TrustEvidenceSpec()


def test_delta_leader_brake_only_punishes_unprovoked_hard_braking():
    decel = np.array([0.5, 1.2, 1.2, 1.0, -1.0])
    reason = np.array([False, False, True, False, False])
    # gentle braking, unprovoked hard braking, provoked hard braking, at threshold, accelerating
    delta = delta_leader_brake(decel, reason, EVIDENCE)
    np.testing.assert_array_equal(np.isnan(delta), [True, False, True, True, True])
    assert delta[1] == 0.0


def test_delta_target_follower_yield_or_steady_long_gap_is_cooperative():
    nominal = np.zeros(6)
    accel = np.array([-0.5, 0.0, 0.0, 0.0, 0.0, 0.0])  # only the first slows below nominal IDM
    gap_now = np.array([10.0, 40.0, 40.0, 10.0, 200.0, -3.0])
    gap_before = np.array([12.0, 40.0, 45.0, 10.0, 210.0, 2.0])
    speed = np.full(6, 25.0)  # 40 m is a 1.6 s gap, 10 m a 0.4 s one, 200 m beyond the relevant 3 s
    delta = delta_target_follower(accel, nominal, gap_now, gap_before, speed, EVIDENCE)
    # yields; keeps a long gap; long but shrinking; holds a short one; not interacting; drove past i
    np.testing.assert_array_equal(delta[[0, 1, 2, 3, 5]], [1, 1, 0, 0, 0])
    assert np.isnan(delta[4])


def test_a_follower_with_a_game_plan_is_judged_by_whether_it_kept_it():
    # a CAV follower at 29.8 m/s passes a slow merger 20 m ahead whose game asked it to keep its speed
    # (plan 0): kept (0.0, 0.05 within the 0.1 margin) is δ = 1 even though the gap shrinks; accelerating
    # past the plan is δ = 0; a gap creation (-1.5) not followed is δ = 0; accelerate (+inf) always kept;
    # no plan (NaN): the gap rule, under which driving past the merger is δ = 0
    n = 6
    accel = np.array([0.0, 0.05, 0.5, -0.5, 0.8, 0.0])
    plan = np.array([0.0, 0.0, 0.0, -1.5, np.inf, np.nan])
    gap_now, gap_before, speed = np.full(n, 20.0), np.full(n, 30.0), np.full(n, 29.8)
    delta = delta_target_follower(accel, np.zeros(n), gap_now, gap_before, speed, EVIDENCE, plan)
    np.testing.assert_array_equal(delta, [1, 1, 0, 0, 1, 0])
    np.testing.assert_array_equal(kept_plan(accel[:5], plan[:5], EVIDENCE), [True, True, False, False, True])
    # the 0.4.3 reading ignores the plan; a follower beyond the relevant time gap gives no evidence either way
    by_gap = EVIDENCE.model_copy(update={"planned_followers": "by-gap"})
    np.testing.assert_array_equal(delta_target_follower(accel, np.zeros(n), gap_now, gap_before, speed, by_gap, plan),
                                  [0, 0, 0, 1, 0, 0])  # only the one slowing 0.5 below nominal yields
    far = delta_target_follower(np.zeros(1), np.zeros(1), np.array([150.0]), np.array([150.0]), np.array([29.8]),
                                EVIDENCE, np.array([0.0]))
    assert np.isnan(far[0])


def test_delta_cut_in_judges_the_gap_left_not_the_closing_speed():
    # a fast cut-in 15 m ahead of a slower CAV: no closing, but a 0.75 s time gap -> discourteous;
    # a lane change 40 m ahead of a faster CAV: 1.6 s and TTC 8 s -> courteous
    gap = np.array([15.0, 40.0, 40.0])
    cav_speed = np.array([20.0, 25.0, 25.0])
    cutter_speed = np.array([28.0, 20.0, 15.0])  # the last one leaves a TTC of 4 s... and 40/10 = 4 >= 3
    np.testing.assert_array_equal(delta_cut_in(gap, cav_speed, cutter_speed, EVIDENCE), [0, 1, 1])
    assert delta_cut_in(np.array([30.0]), np.array([25.0]), np.array([10.0]), EVIDENCE)[0] == 0  # TTC 2 s


def test_delta_close_follower_against_a_nominal_driver():
    speed = np.full(5, 28.0)
    # 1.3 s (a nominal IDM driver would brake): 0; 2.5 s: 1; 0.8 s but dropping back: none;
    # 2.5 s but still closing in: none; 5 s: not following
    gap_now = np.array([36.4, 70.0, 22.4, 70.0, 140.0])
    gap_before = np.array([36.4, 70.0, 20.0, 73.0, 140.0])
    delta = delta_close_follower(gap_now, gap_before, speed, speed, EVIDENCE)
    np.testing.assert_array_equal(delta[:2], [0, 1])
    assert np.isnan(delta[2:]).all()
    slow = delta_close_follower(np.array([5.0]), np.array([5.0]), np.array([2.0]), np.array([2.0]), EVIDENCE)
    assert np.isnan(slow[0])  # queues give no evidence


def test_a_cav_close_follower_is_judged_by_its_own_bound():
    """A CAV following at the safe bound's steady gap (v ρ + s0, collision-free at b_safe) keeps its own law:
    δ = 1, where the nominal IDM driver (T = 1.2 s) would brake and the 1.0 s headway norm reads tailgating.
    Closer than its bound allows braking gently, it is too close under either law."""
    bound = SafeBoundSpec()
    speed = np.full(3, 28.0)
    at_bound = speed * bound.reaction_time_s + bound.min_gap_m  # [m]: holding speed is exactly allowed
    gap = np.array([at_bound[0] + 1.0, at_bound[1] - 8.0, at_bound[2] + 1.0])
    own_law = safe_following_accel(gap, speed, speed, reaction_time_s=bound.reaction_time_s,
                                   max_decel=bound.max_decel_mps2, min_gap=bound.min_gap_m)
    assert own_law[0] >= 0.0 > -EVIDENCE.nominal_brake_margin_mps2 > own_law[1]
    own_law[2] = np.nan  # a human follower at the same gap
    delta = delta_close_follower(gap, gap, speed, speed, EVIDENCE, own_law)
    np.testing.assert_array_equal(delta, [1.0, 0.0, 0.0])
    by_idm = delta_close_follower(gap, gap, speed, speed, EVIDENCE)
    np.testing.assert_array_equal(by_idm, [0.0, 0.0, 0.0])


def test_the_free_road_speed_is_where_nominal_idms_wish_to_speed_up_equals_the_margin():
    """a (1 - (v/v_d)^4) = Δa_th at the free-road speed (Eq 1, Table 2): 30 (0.7)^(1/4) = 27.4 m/s."""
    v = free_road_speed_mps(EVIDENCE)
    assert v == pytest.approx(30.0 * 0.7 ** 0.25)
    wish = idm.idm_acceleration(np.array([v]), np.array([1e9]), np.array([v]))[0]  # no leader in sight
    assert wish == pytest.approx(EVIDENCE.nominal_brake_margin_mps2, abs=1e-6)
    assert free_road_speed_mps(EVIDENCE.model_copy(update={"nominal_brake_margin_mps2": 1.0})) == 0.0


def test_the_readings_of_a_human_close_follower():
    """At 30 m/s nominal IDM brakes harder than Δa_th behind any gap under about 2.3 s, so by-idm reads a settled
    1.5 s follower as too close and a 2.6 s one as courteous; headway-at-free-road takes no evidence from either and
    still reads a 0.8 s tailgater as δ = 0; below the free-road speed it agrees with by-idm. tailgating-only keeps
    every δ = 0 and takes no evidence from a gap by-idm calls courteous."""
    speed = np.array([30.0, 30.0, 30.0, 25.0, 25.0])
    gap = speed * np.array([1.5, 2.6, 0.8, 1.2, 2.5])  # [m]
    readings = {r: EVIDENCE.model_copy(update={"human_close_followers": r})
                for r in ("headway-at-free-road", "tailgating-only")}
    by_idm = delta_close_follower(gap, gap, speed, speed, EVIDENCE)
    np.testing.assert_array_equal(by_idm, [0.0, 1.0, 0.0, 0.0, 1.0])
    np.testing.assert_array_equal(delta_close_follower(gap, gap, speed, speed, readings["headway-at-free-road"]),
                                  [np.nan, np.nan, 0.0, 0.0, 1.0])
    np.testing.assert_array_equal(delta_close_follower(gap, gap, speed, speed, readings["tailgating-only"]),
                                  [0.0, np.nan, 0.0, 0.0, np.nan])
    # a CAV follower keeps its own law under every reading
    own_law = np.array([0.5, 0.5, -1.0, np.nan, np.nan])
    for evidence in readings.values():
        assert delta_close_follower(gap, gap, speed, speed, evidence, own_law)[:3].tolist() == [1.0, 1.0, 0.0]


def test_yielding_follower_gains_and_closing_follower_loses_trust():
    memory = PairMemory(capacity=4, initial_trust=0.5)
    for _ in range(5):
        delta = delta_target_follower(np.array([-0.5, 0.3]), np.zeros(2), np.array([20.0, 10.0]),
                                      np.array([20.0, 12.0]), np.full(2, 25.0), EVIDENCE)
        trust = observe_interactions(memory, [0, 0], [1, 2], delta, 0.6)
    assert trust[0] > 0.9 > 0.4 > 0.1 > trust[1]


# --- pair memory -------------------------------------------------------------

def test_memory_defaults_to_initial_trust():
    memory = PairMemory(capacity=3, initial_trust=0.5)
    np.testing.assert_array_equal(memory.lookup([0, 2, 50], [1, 0, 60]), [0.5, 0.5, 0.5])
    assert not memory.known([0], [1])[0] and memory.n_known == 0


def test_memory_remembers_and_forgets_departed_vehicles():
    memory = PairMemory(capacity=4, initial_trust=0.5)
    memory.write([0, 0, 1, 3], [1, 2, 2, 1], [0.9, 0.1, 0.7, 0.3])
    np.testing.assert_allclose(memory.lookup([0, 0, 1, 3, 2], [1, 2, 2, 1, 0]), [0.9, 0.1, 0.7, 0.3, 0.5])
    memory.forget([1])  # vehicle in slot 1 leaves: as truster (1, 2) and as trusted (0, 1), (3, 1)
    np.testing.assert_array_equal(memory.known([0, 0, 1, 3], [1, 2, 2, 1]), [False, True, False, False])
    np.testing.assert_allclose(memory.lookup([0, 0], [1, 2]), [0.5, 0.1])
    assert memory.n_known == 1


def test_memory_grows_for_large_slots_and_keeps_old_values():
    memory = PairMemory(capacity=2, initial_trust=0.5)
    memory.write([0], [1], [0.8])
    memory.write([5], [0], [0.2])
    assert memory.capacity >= 6
    np.testing.assert_allclose(memory.lookup([0, 5, 5], [1, 0, 1]), [0.8, 0.2, 0.5])


def test_repeated_interactions_match_closed_form():
    memory = PairMemory(capacity=4, initial_trust=0.5)
    deltas = np.array([1, 0, 0, 1, 1, 0, 1], dtype=float)
    for d in deltas:
        observe_interactions(memory, [2], [3], [d], TrustParams())
    assert memory.lookup([2], [3])[0] == pytest.approx(closed_form(0.5, deltas, 0.6))
    assert memory.lookup([3], [2])[0] == 0.5  # trust is directed


def test_duplicate_pairs_are_refused():
    with pytest.raises(ValueError, match="more than once"):
        observe_interactions(PairMemory(4, initial_trust=0.5), [0, 0], [1, 1], [1.0, 0.0], 0.6)


@settings(max_examples=50, deadline=None)
@given(
    x=st.lists(st.floats(0.0, 1000.0), min_size=0, max_size=25),
    owner_bits=st.integers(0, 2**25 - 1),
    r=st.floats(1.0, 300.0),
)
def test_scan_range_pairs_match_brute_force(x, owner_bits, r):
    x = np.array(x, dtype=float)
    owner = np.array([(owner_bits >> k) & 1 for k in range(x.size)], dtype=bool)
    pi, pj = pairs_in_scan_range(x, owner, r)
    got = set(zip(pi.tolist(), pj.tolist()))
    want = {(i, j) for i in range(x.size) for j in range(x.size)
            if owner[i] and i != j and abs(x[i] - x[j]) <= r}
    assert got == want and len(got) == pi.size


# --- Eq 13 -------------------------------------------------------------------

def test_cooperation_factor_clips_at_both_ends_and_is_linear_between():
    trust = np.array([0.0, 0.2, 0.4, 0.55, 0.7, 1.0, 1.3])
    np.testing.assert_allclose(cooperation_factor(trust, tau=0.4), [0, 0, 0, 0.25, 0.5, 1, 1])


def test_trust_for_cooperation_factor_prefers_partner_then_neighbour_mean():
    pair_i, pair_trust = np.array([0, 0, 1]), np.array([0.2, 0.6, 0.9])
    mean = mean_neighbour_trust(pair_i, pair_trust, n_slots=3)
    np.testing.assert_allclose(mean, [0.4, 0.9, np.nan])
    partner = np.array([np.nan, 0.1, np.nan])
    np.testing.assert_allclose(trust_for_cooperation_factor(partner, mean, initial_trust=0.5), [0.4, 0.1, 0.5])


# --- Eqs 8-11 ----------------------------------------------------------------

def test_safety_reward():
    np.testing.assert_array_equal(safety_reward([0.5, 3.99, 4.0, 50.0, np.inf], d_safe_m=4.0), [-1, -1, 0, 0, 0])


def test_comfort_and_efficiency_rewards():
    np.testing.assert_allclose(comfort_reward([-2.0, 0.0, 0.5]), [-2.0, 0.0, -0.5])
    np.testing.assert_allclose(efficiency_reward([30.0, 25.0, 33.0], v_desired_mps=30.0), [0.0, -5.0, -3.0])


def test_self_reward_weights_each_term():
    args = ([2.0, 10.0], [1.0, -0.5], [28.0, 30.0])
    np.testing.assert_allclose(self_reward(*args, TrustParams()), [-1 - 1 - 2, 0 - 0.5 - 0])
    weighted = TrustParams(w_safety=2.0, w_comfort=0.5, w_efficiency=0.1)
    np.testing.assert_allclose(self_reward(*args, params=weighted), [-2 - 0.5 - 0.2, -0.25])


# --- Eqs 12 and 7 ------------------------------------------------------------

def test_cooperative_reward_is_trust_weighted_mean():
    r_self = np.array([-1.0, -2.0, -4.0, -8.0])
    # slot 0 sees 1 (T 0.5) and 2 (T 0.25); slot 3 sees 0 (T 1.0); slots 1, 2 own no pairs
    coop = cooperative_reward([0, 0, 3], [1, 2, 0], [0.5, 0.25, 1.0], r_self)
    np.testing.assert_allclose(coop, [(0.5 * -2 + 0.25 * -4) / 0.75, -2.0, -4.0, -1.0])


def test_cooperative_reward_falls_back_to_self_reward_when_z_is_zero():
    r_self = np.array([-1.0, -3.0, -5.0])
    coop = cooperative_reward([0, 0], [1, 2], [0.0, 0.0], r_self)  # all trust exactly 0
    np.testing.assert_allclose(coop, r_self)
    np.testing.assert_allclose(cooperative_reward([], [], [], r_self), r_self)  # nobody in range
    np.testing.assert_allclose(total_reward(r_self, coop, np.array([0.0, 0.5, 1.0])), r_self)


def test_total_reward_interpolates():
    np.testing.assert_allclose(total_reward([-2.0, -2.0, -2.0], [-4.0, -4.0, -4.0], [0.0, 0.25, 1.0]), [-2.0, -2.5, -4.0])
