"""The fused trust kernels equal their per-equation references, bit for bit: the four roles' δ (Eq 18), the
Eq 17 update (and the asymmetric one, and the fleet's pooled one) and the rewards of Eqs 7-13 on random states,
and every table of five short SUMO episodes (one under the asymmetric update, one with fleet-shared trust)."""

import copy

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from same_tables import assert_same_tables
from test_episode import _job
from test_human_kernel import road_states

from trustmarl_cli.episode import stepper, trust_observer
from trustmarl_cli.episode.loop import run_episode
from trustmarl_cli.episode.trust_kernel import role_evidence_fused, update_in_order, update_pooled
from trustmarl_cli.episode.trust_roles import (ROLES, Intents, PreviousStep, role_evidence, update_by_role,
                                               update_one_by_one)
from trustmarl_cli.spec.models import SafeBoundSpec, TrustEvidenceSpec
from trustmarl_cli.traffic.human_driver import human_decisions
from trustmarl_cli.trust.params import TrustParams
from trustmarl_cli.trust.rewards import step_rewards
from trustmarl_cli.trust.rewards_kernel import step_rewards_fused
from trustmarl_cli.trust.update import PairMemory, TrustView, repeat_index

EVIDENCE = (
    TrustEvidenceSpec(),
    # every margin at its lower bound, so that equalities sit on the thresholds
    TrustEvidenceSpec(yield_margin_mps2=0.0, gap_tolerance_m=0.0, nominal_brake_margin_mps2=0.0,
                      reason_brake_mps2=0.0, min_judge_speed_mps=0.0, plan_margin_mps2=0.0),
    TrustEvidenceSpec(planned_followers="by-gap"),  # the 0.4.3 reading: plans are not looked at
    TrustEvidenceSpec(cav_followers="by-idm"),  # the 0.5.0 reading: CAV followers judged by nominal IDM too
    TrustEvidenceSpec(human_close_followers="tailgating-only"),  # a longer gap is no evidence
    TrustEvidenceSpec(human_close_followers="headway-at-free-road"),  # the headway rule alone at the free-road speed
    # no brake margin: the free-road speed is v_d itself, where the draws' speeds sit on it
    TrustEvidenceSpec(human_close_followers="headway-at-free-road", nominal_brake_margin_mps2=0.0),
)
# the CAVs' car-following bound: IDM (None), the learned methods' safe bound, and a tighter one
CAV_BOUNDS = (None, SafeBoundSpec(), SafeBoundSpec(reaction_time_s=0.5, max_decel_mps2=6.0, min_gap_m=0.0))


def _assert_identical(got, want, fields) -> None:
    for name in fields:
        a, b = getattr(got, name), getattr(want, name)
        assert a.dtype == b.dtype and a.shape == b.shape, name
        # bit for bit: the same float operations on the same operands, NaN where the reference has NaN
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), name


def _near(draw, value: float, offsets) -> float:
    """value, or value plus one of the offsets (the thresholds of the δ rules), or NaN."""
    return draw(st.one_of(st.just(value), st.sampled_from(offsets).map(lambda d: value + d), st.just(np.nan)))


@st.composite
def observer_steps(draw):
    """A road with its human decisions, CAVs, fleet slots, the observer's memory of the last step and intents."""
    road, params = draw(road_states())
    human = human_decisions(road, params)
    n = road.x.size
    n_slots = n + draw(st.integers(0, 5))
    slots = np.array(draw(st.permutations(range(n_slots)))[:n], dtype=np.int64)
    is_cav = np.array(draw(st.lists(st.booleans(), min_size=n, max_size=n)), dtype=bool)
    accel_now = np.array(draw(st.lists(st.floats(-6.0, 3.0), min_size=n, max_size=n)), dtype=float)

    # The last step: mostly the same leader, follower and lane, speeds and gaps at the rules' thresholds.
    previous = PreviousStep.unseen(n_slots)
    own = human.own
    for k in range(n):
        s = slots[k]
        others = st.sampled_from([-1, *range(n_slots)])
        leader_slot = int(slots[own.leader[k]]) if own.leader[k] >= 0 else -1
        follower_slot = int(slots[own.follower[k]]) if own.follower[k] >= 0 else -1
        previous.leader[s] = draw(st.one_of(st.just(leader_slot), st.just(leader_slot), others))
        previous.follower[s] = draw(st.one_of(st.just(follower_slot), st.just(follower_slot), others))
        previous.lane[s] = draw(st.sampled_from([int(road.lane[k]), int(road.lane[k]), -1, 0, 1, 2]))
        previous.speed[s] = _near(draw, float(road.speed[k]), (0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 5.0, -1.0, 0.25))
        previous.follower_gap[s] = _near(draw, float(own.follower_gap[k]), (0.0, 0.5, -0.5, 2.0, -2.0))
    time_s = 100.0
    previous.time_s = draw(st.sampled_from([time_s - 1.0, time_s - 1.0, time_s - 2.0, time_s, np.nan]))

    # Intents: CAVs watching a follower in another lane (or one that left it, or a vehicle gone: -1).
    m = draw(st.integers(0, min(n, 6)))
    cav = np.array(draw(st.lists(st.integers(-1, n - 1), min_size=m, max_size=m)), dtype=np.int64)
    follower = np.array(draw(st.lists(st.integers(-1, n - 1), min_size=m, max_size=m)), dtype=np.int64)
    lane = np.array([int(road.lane[f]) if f >= 0 and draw(st.booleans()) else draw(st.sampled_from([0, 1, 2]))
                     for f in follower], dtype=np.int64)
    gap = np.array([_near(draw, float(road.x[c] - road.length[c] - road.x[f]) if c >= 0 and f >= 0 else 10.0,
                          (0.5, -0.5, 3.0)) for c, f in zip(cav, follower)], dtype=float)
    # the follower's game plan: none, keep (0), a gap creation's braking, accelerate (+inf), or the
    # follower's own acceleration (on the plan_margin threshold)
    plan = np.array([draw(st.sampled_from([np.nan, np.nan, 0.0, -1.5, np.inf]
                                          + ([float(accel_now[f])] if f >= 0 else []))) for f in follower])
    intents = Intents(cav, follower, gap, lane, plan)
    scan_range = draw(st.sampled_from([100.0, 30.0]))
    return (time_s, road, human, accel_now, is_cav, slots, previous, intents, scan_range,
            draw(st.sampled_from(EVIDENCE)), draw(st.sampled_from(CAV_BOUNDS)))


# speeds of a few 1e-300 m/s overflow a time gap to inf, in the reference as in the kernel
@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(observer_steps())
def test_fused_role_evidence_equals_the_reference(step):
    reference = role_evidence(*step)
    _assert_identical(role_evidence_fused(*step), reference,
                      ("truster", "trusted", "role", "delta", "watcher", "watched"))
    # what the examples exercise (pytest --hypothesis-show-statistics)
    for r, name in enumerate(ROLES):
        judged = reference.delta[reference.role == r]
        event(f"{name}: {'none' if not judged.size else 'both' if np.ptp(judged) else int(judged[0])}")


# Eq 17 at Table 2's α̂ and another, the asymmetric update at its defaults and at other rates, and a bare α̂
UPDATES = (TrustParams(), TrustParams(alpha_hat=0.3), TrustParams(update="asymmetric"),
           TrustParams(update="asymmetric", alpha_up=0.6, alpha_down=0.7), 0.6)


@st.composite
def updates(draw):
    """A pair memory and one step's judged pairs in role order: unique within a role, sometimes across roles."""
    capacity = draw(st.sampled_from([4, 8]))
    memory = PairMemory(capacity, initial_trust=draw(st.sampled_from([0.5, 0.3])))
    known = draw(st.lists(st.tuples(st.integers(0, capacity - 1), st.integers(0, capacity - 1),
                                    st.floats(0.0, 1.0)), max_size=20))
    for i, j, t in known:
        memory.write([i], [j], [t])
    ri, rj, role = [], [], []
    for r in range(len(ROLES)):
        pairs = draw(st.lists(st.tuples(st.integers(0, capacity + 2), st.integers(0, capacity + 2)),
                              unique=True, max_size=6))  # rows past the capacity: the table grows
        ri += [i for i, _ in pairs]
        rj += [j for _, j in pairs]
        role += [r] * len(pairs)
    delta = draw(st.lists(st.sampled_from([0.0, 1.0]), min_size=len(ri), max_size=len(ri)))
    return memory, np.array(ri, dtype=np.int64), np.array(rj, dtype=np.int64), np.array(role, dtype=np.int64), \
        np.array(delta), draw(st.sampled_from(UPDATES))


def _same_as_the_reference(update, fused, reference) -> bool:
    """Run `fused` and `reference` on copies of one drawn memory and judgements: the same T after each update, and
    every pair (one row past the larger capacity too) reads the same T and known flag. Whether a pair repeated."""
    memory, ri, rj, *rest = update
    got_memory, want_memory = copy.deepcopy(memory), copy.deepcopy(memory)
    got, want = fused(got_memory, ri, rj, *rest), reference(want_memory, ri, rj, *rest)
    assert got.dtype == want.dtype and np.array_equal(got, want)
    everyone = np.arange(max(got_memory.capacity, want_memory.capacity) + 1)
    i, j = np.repeat(everyone, everyone.size), np.tile(everyone, everyone.size)
    assert np.array_equal(got_memory.lookup(i, j), want_memory.lookup(i, j))
    assert np.array_equal(got_memory.known(i, j), want_memory.known(i, j))
    return len(set(zip(ri.tolist(), rj.tolist()))) < ri.size


@settings(max_examples=300, deadline=None)
@given(updates())
def test_fused_update_equals_the_reference(update):
    event(f"a pair in two roles: {_same_as_the_reference(update, update_in_order, update_by_role)}")


def test_repeat_index_counts_earlier_listings_of_the_same_pair():
    ri, rj = np.array([0, 0, 1, 0, 0, 1]), np.array([5, 6, 5, 5, 5, 5])
    assert repeat_index(ri, rj).tolist() == [0, 0, 0, 1, 2, 1]
    assert repeat_index(np.zeros(0), np.zeros(0)).size == 0


@st.composite
def pooled_updates(draw):
    """A memory and judgements whose trusters are a few rows (the fleet's one, or several), pairs repeating."""
    memory, ri, rj, role, delta, params = draw(updates())
    trusters = draw(st.lists(st.integers(0, 2), min_size=ri.size, max_size=ri.size))
    order = draw(st.permutations(range(ri.size)))  # listing order is not role order
    return memory, np.array(trusters, dtype=np.int64)[order], rj[order], role[order], delta[order], params


@settings(max_examples=300, deadline=None)
@given(pooled_updates())
def test_the_pooled_update_equals_one_update_per_judgement_in_role_then_listing_order(update):
    event(f"a pair judged twice: {_same_as_the_reference(update, update_pooled, update_one_by_one)}")


def test_two_judgements_of_one_vehicle_by_the_fleet_both_count():
    memory, params = PairMemory(4, initial_trust=0.5), TrustParams(alpha_hat=0.6)
    got = update_pooled(memory, np.array([0, 0]), np.array([3, 3]), np.array([2, 0]), np.array([1.0, 0.0]), params)
    # role 0 (target_follower) first, then role 2: 0.5 -> 0.2 -> 0.68
    assert np.allclose(got, [0.68, 0.2]) and np.isclose(memory.lookup([0], [3])[0], 0.68)


def test_a_fleet_view_reads_every_trusters_trust_from_the_fleets_row():
    memory = PairMemory(4, initial_trust=0.5)
    memory.write([0, 2], [3, 3], [0.1, 0.9])  # the fleet's row 0 and a vehicle's own row 2
    rows = np.array([1, 2, 3])
    pairwise = TrustView(memory, rows, 0.4, 0.5)
    fleet = TrustView(memory, rows, 0.4, 0.5, truster_rows=np.zeros(3, dtype=np.int64))
    assert pairwise.between([0, 1], [2, 2]).tolist() == [0.5, 0.9]
    assert fleet.between([0, 1], [2, 2]).tolist() == [0.1, 0.1]


PARAMS = (
    TrustParams(),
    TrustParams(initial_trust=0.0, tau=0.0, w_safety=0.0, d_safe_m=0.0),
    TrustParams(initial_trust=0.3, tau=0.7, w_comfort=0.0, w_efficiency=2.0, scan_range_m=20.0),
)


@st.composite
def reward_steps(draw):
    """Positions with ties and neighbours exactly d_s apart, CAVs, partners, and a memory with known pairs."""
    params = draw(st.sampled_from(PARAMS))
    n = draw(st.integers(1, 30))
    x = []
    for _ in range(n):
        if x and draw(st.booleans()):
            x.append(draw(st.sampled_from(x)) + draw(st.sampled_from([0.0, params.scan_range_m, -params.scan_range_m,
                                                                        0.5, -0.5])))
        else:
            x.append(draw(st.integers(0, 4000)) * 0.5)
    x = np.array(x, dtype=float)  # [m]
    is_cav = np.array(draw(st.lists(st.booleans(), min_size=n, max_size=n)), dtype=bool)
    partner = np.array(draw(st.lists(st.integers(-1, n - 1), min_size=n, max_size=n)), dtype=np.int64)
    headway = np.array(draw(st.lists(st.one_of(st.just(np.inf), st.just(params.d_safe_m), st.floats(0.0, 200.0)),
                                     min_size=n, max_size=n)), dtype=float)  # [m]
    jerk = np.array(draw(st.lists(st.one_of(st.just(0.0), st.floats(-20.0, 20.0)), min_size=n, max_size=n)))
    speed = np.array(draw(st.lists(st.one_of(st.just(params.v_desired_mps), st.floats(0.0, 40.0)),
                                   min_size=n, max_size=n)))  # [m/s]
    memory = PairMemory(8, initial_trust=params.initial_trust)
    rows = np.array(draw(st.permutations(range(n + 3)))[:n], dtype=np.int64)
    for _ in range(draw(st.integers(0, 3 * n))):
        memory.write([draw(st.sampled_from(rows))], [draw(st.sampled_from(rows))],
                     [draw(st.one_of(st.just(0.0), st.floats(0.0, 1.0)))])
    view = TrustView(memory, rows, params.tau, params.initial_trust)
    return x, is_cav, partner, headway, jerk, speed, view, params


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(reward_steps())
def test_fused_rewards_equal_the_reference(step):
    reference = step_rewards(*step)
    _assert_identical(step_rewards_fused(*step), reference,
                      ("self_reward", "cooperative", "cooperation_factor", "total", "cooperative_uniform"))
    event(f"a CAV with neighbours: {bool((reference.cooperative != reference.self_reward).any())}")


@pytest.mark.parametrize("method, penetration, update, sharing", [
    ("human", 50.0, "ewma", "pairwise"), ("trust-sensitive-hv", 70.0, "ewma", "pairwise"),
    ("game-theory", 60.0, "ewma", "pairwise"), ("trust-sensitive-hv", 70.0, "asymmetric", "pairwise"),
    ("trust-sensitive-hv", 70.0, "ewma", "fleet")])
def test_episode_tables_are_the_same_with_the_references(monkeypatch, method, penetration, update, sharing):
    """The observer and the stepper run the fused kernels; with the references in their place every table is
    the same, under Eq 17, under the asymmetric update, and with the fleet's trust pooled."""
    job = _job(method=method, penetration=penetration, density=1200, trust={"update": update, "sharing": sharing})
    fused = run_episode(job)
    monkeypatch.setattr(trust_observer, "role_evidence_fused", role_evidence)
    monkeypatch.setattr(trust_observer, "update_in_order", update_by_role)
    monkeypatch.setattr(trust_observer, "update_pooled", update_one_by_one)
    monkeypatch.setattr(stepper, "step_rewards_fused", step_rewards)
    reference = run_episode(job)
    assert_same_tables(fused, reference)
