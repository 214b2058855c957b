"""The trust observer's step of `trust_roles` (the four roles' δ, Eq 18, and the Eq 17 update), fused.

Same equations, same results bit for bit (tests/test_trust_kernel.py), far fewer numpy calls
(docs/decisions/speed.md, 'The fused trust kernels' and 'The compiled kernels'):

- one IDM evaluation (Eqs 1-2, the nominal Table 2 driver, numpy's power) for 2n rows: each vehicle
  towards its leader or the lane end, and each vehicle's follower towards it (close_follower);
- the four roles' conditions and δ per vehicle in one compiled loop (`trust_loop.judge_roles`), the judged
  pairs written in the reference's order (target followers, cut_in, close_follower, leader_brake);
- the Eq 17 update (or the robust one the scenario selects) of all roles in one look-up and one write when
  no pair is judged in two roles (always, in an episode: a target-lane follower is in another lane than the
  truster's own-lane leader and follower), else role by role as the reference; no loop over the four roles.
"""

from __future__ import annotations

import numpy as np

from trustmarl_cli.episode.trust_roles import Intents, PreviousStep, RoleEvidence, follower_own_law, update_by_role
from trustmarl_cli.spec.models import SafeBoundSpec, TrustEvidenceSpec
from trustmarl_cli.traffic import idm
from trustmarl_cli.traffic.human_driver import ACCEL_LANE, HumanDecisions, RoadState
from trustmarl_cli.trust.evidence import free_road_speed_mps
from trustmarl_cli.trust.params import TrustParams
from trustmarl_cli.trust.update import PairMemory, any_pair_repeats, observe_interactions, repeat_index


def role_evidence_fused(time_s: float, road: RoadState, human: HumanDecisions, accel_now: np.ndarray,
                        is_cav: np.ndarray, slots: np.ndarray, previous: PreviousStep, intents: Intents,
                        scan_range_m: float, evidence: TrustEvidenceSpec, cav_bound: SafeBoundSpec | None = None
                        ) -> RoleEvidence:
    """`trust_roles.role_evidence` (Eq 18 for the four roles), computed in one pass (same RoleEvidence, bit for bit).

    `accel_now` [m/s^2]; `intents` in local indices; `scan_range_m` is d_s (Table 2) [m]; `cav_bound` the CAVs'
    collision-avoidance bound (None: they drive by IDM).
    """
    n, m = road.x.size, intents.cav.size
    if n == 0:  # nobody here: no pair, no watcher
        none = np.zeros(0, dtype=np.int64)
        return RoleEvidence(none, none, none, np.zeros(0), none, none)
    from trustmarl_cli.episode.trust_loop import judge_roles  # numba, lazily: compiled once, cached on disk

    own, lane, x, speed = human.own, road.lane, road.x, road.speed
    leader, follower = own.leader, own.follower

    # Eqs 1-2 with the Table 2 defaults for 2n rows: each vehicle towards its leader or the standing
    # lane-end obstacle (Kesting et al. [48]), and each vehicle's follower towards it (`delta_close_follower`
    # passes max(gap, MIN_SPACING), which idm_acceleration takes again). numpy's power, as the reference's.
    obstacle_gap = road.accel_lane_end_x - x  # [m]
    closer = (lane == ACCEL_LANE) & (obstacle_gap < own.leader_gap)
    ahead_speed = np.where(leader >= 0, speed[leader], 0.0)  # [m/s]; 0 when none
    nominal = idm.idm_acceleration(
        np.concatenate([speed, speed[follower]]),
        np.concatenate([np.where(closer, obstacle_gap, own.leader_gap), own.follower_gap]),
        np.concatenate([np.where(closer, 0.0, ahead_speed), speed]),
    )  # [m/s^2]: rows 0..n-1 each vehicle's own nominal acceleration, n..2n-1 its follower's

    # each vehicle's follower judged by its own bound (a CAV under the safe bound), else NaN: by nominal IDM
    has_follower = follower >= 0
    own_law = follower_own_law(own.follower_gap, speed[follower], speed, has_follower & is_cav[follower], evidence,
                               cav_bound)  # [m/s^2]

    rows = m + 3 * n
    truster, trusted, role = (np.empty(rows, dtype=np.int64) for _ in range(3))
    delta, watching = np.empty(rows), np.empty(m, dtype=bool)
    count = judge_roles(
        float(time_s), float(previous.time_s), lane, x, road.length, speed, np.asarray(accel_now, dtype=float),
        is_cav, slots, leader, follower, own.leader_gap, own.follower_gap, human.merge_encounter, nominal, own_law,
        previous.speed, previous.lane, previous.leader, previous.follower, previous.follower_gap,
        intents.cav, intents.follower, intents.gap_m, intents.lane, intents.plan_mps2,
        _thresholds(scan_range_m, evidence), evidence.planned_followers == "by-plan",
        evidence.human_close_followers != "tailgating-only", truster, trusted, role, delta, watching)
    return RoleEvidence(truster[:count], trusted[:count], role[:count], delta[:count], intents.cav[watching],
                        intents.follower[watching])


def _thresholds(scan_range_m: float, evidence: TrustEvidenceSpec) -> np.ndarray:
    """d_s [m] and the evidence thresholds in the order `trust_loop.judge_roles` reads them."""
    return np.array([scan_range_m, evidence.relevant_time_gap_s, evidence.yield_margin_mps2, evidence.gap_tolerance_m,
                     evidence.courteous_time_gap_s, evidence.plan_margin_mps2, evidence.cut_in_min_time_gap_s,
                     evidence.cut_in_min_ttc_s, evidence.nominal_brake_margin_mps2, evidence.close_follow_headway_s,
                     evidence.min_judge_speed_mps, evidence.reason_brake_mps2, evidence.hard_brake_mps2,
                     free_road_speed_mps(evidence) if evidence.human_close_followers == "headway-at-free-road"
                     else np.inf], dtype=float)


def update_in_order(memory: PairMemory, ri: np.ndarray, rj: np.ndarray, role: np.ndarray, delta: np.ndarray,
                    params: TrustParams | float) -> np.ndarray:
    """`trust_roles.update_by_role` (Eq 17 with α̂ of Table 2, or the robust update `params.update` selects) in one
    look-up and one write unless a pair is judged in two roles; T_ij after each update, bit for bit.

    One role: the reference's one `observe_interactions` call, without its loop over ROLES. Several roles
    with no pair in two of them: no role reads what another wrote, so one call for all is the same. A pair
    in two roles (never within one observer step) falls back to the reference. (`PairMemory` may then grow
    its table once where the reference grows it role by role: another capacity, the same T_ij.)
    """
    if delta.size == 0:
        return np.empty(0)
    if role.min() != role.max() and any_pair_repeats(ri, rj):
        return update_by_role(memory, ri, rj, role, delta, params)
    return observe_interactions(memory, ri, rj, delta, params, check_unique=False)


def update_pooled(memory: PairMemory, ri: np.ndarray, rj: np.ndarray, role: np.ndarray, delta: np.ndarray,
                  params: TrustParams) -> np.ndarray:
    """Eq 17 (or the robust update) for judgements whose pairs may repeat, as fleet sharing lists them (every
    truster the fleet's row): one update per judgement, a pair's in ROLES order and then in listing order, as
    `update_by_role` orders them; T after each update.

    Round r applies each pair's r-th judgement (`repeat_index`), unique pairs, through `update_in_order`. With
    no pair repeated it is `update_in_order` itself."""
    if delta.size == 0:
        return np.empty(0)
    order = np.argsort(role, kind="stable")  # ROLES order, listing order within a role
    rounds = np.empty(delta.size, dtype=np.int64)
    rounds[order] = repeat_index(ri[order], rj[order])
    updated = np.empty(delta.size)
    for r in range(int(rounds.max()) + 1):
        mine = np.flatnonzero(rounds == r)
        updated[mine] = update_in_order(memory, ri[mine], rj[mine], role[mine], delta[mine], params)
    return updated
