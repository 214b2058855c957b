"""The trust observer's step of `trust_roles` (the four roles' δ, Eq 18, and the Eq 17 update), fused.

Same equations, same results bit for bit (tests/test_trust_kernel.py), far fewer
numpy calls (docs/decisions/speed.md, 'The fused trust kernels'):

- every vehicle is a candidate truster in each own-lane role, as rows of masks, instead of the
  reference's subsets of CAVs with a leader, of those the same leader, a cut-in, and so on;
- one IDM evaluation (Eqs 1-2, the nominal Table 2 driver) for 2n rows: each vehicle towards its
  leader or the lane end, and each vehicle's follower towards it (close_follower);
- one time gap (`evidence._time_gap`) for the m target-follower rows and the 2n own-lane rows
  that need one (cut_in, close_follower), and one final selection of the judged pairs;
- the Eq 17 update of all roles in one look-up and one write when no pair is judged in two roles
  (always, in an episode: a target-lane follower is in another lane than the truster's own-lane
  leader and follower), else role by role as the reference; no loop over the four roles.

A value computed for a row it does not apply to is discarded by the mask that stands for the
reference's subset. Indices of NO_VEHICLE (-1) then read the last vehicle; every such read is masked.
"""

from __future__ import annotations

import numpy as np

from trustmarl_cli.episode.trust_roles import (
    CLOSE_FOLLOWER,
    CUT_IN,
    LEADER_BRAKE,
    TARGET_FOLLOWER,
    Intents,
    PreviousStep,
    RoleEvidence,
    update_by_role,
)
from trustmarl_cli.spec.models import TrustEvidenceSpec
from trustmarl_cli.traffic import idm
from trustmarl_cli.traffic.human_driver import ACCEL_LANE, HumanDecisions, RoadState
from trustmarl_cli.trust.evidence import kept_plan
from trustmarl_cli.trust.update import PairMemory, observe_interactions

_BLOCK_ROLES = (TARGET_FOLLOWER, CUT_IN, CLOSE_FOLLOWER, LEADER_BRAKE)  # the role of each block of rows


def role_evidence_fused(time_s: float, road: RoadState, human: HumanDecisions, accel_now: np.ndarray,
                        is_cav: np.ndarray, slots: np.ndarray, previous: PreviousStep, intents: Intents,
                        scan_range_m: float, evidence: TrustEvidenceSpec) -> RoleEvidence:
    """`trust_roles.role_evidence` (Eq 18 for the four roles), computed in one pass (same RoleEvidence, bit for bit).

    `accel_now` [m/s^2]; `intents` in local indices; `scan_range_m` is d_s (Table 2) [m].
    """
    n, m = road.x.size, intents.cav.size
    if n == 0:  # nobody here: no pair, no watcher
        none = np.zeros(0, dtype=np.int64)
        return RoleEvidence(none, none, none, np.zeros(0), none, none)
    own, lane, x, speed = human.own, road.lane, road.x, road.speed
    leader, follower = own.leader, own.follower
    has_leader = leader >= 0

    # Each vehicle's leader and follower (rows 0..n-1 and n..2n-1): their fleet slots and speeds.
    neighbour = np.concatenate([leader, follower])
    neighbour_slot, neighbour_speed = slots[neighbour], speed[neighbour]
    leader_slot, follower_slot = neighbour_slot[:n], neighbour_slot[n:]
    follower_speed = neighbour_speed[n:]  # [m/s]

    # Target followers: the pairs of the last step's intents, while i is not yet in the lane and j still is.
    i, j = intents.cav, intents.follower
    watching = (i >= 0) & (j >= 0) & (lane[i] != intents.lane) & (lane[j] == intents.lane)
    gap_now = x[i] - road.length[i] - x[j]  # bumper gap from j to i [m]

    # Eqs 1-2 with the Table 2 defaults for 2n rows: each vehicle towards its leader or the standing
    # lane-end obstacle (Kesting et al. [48]), and each vehicle's follower towards it (`delta_close_follower`
    # passes max(gap, MIN_SPACING), which idm_acceleration takes again).
    obstacle_gap = road.accel_lane_end_x - x  # [m]
    closer = (lane == ACCEL_LANE) & (obstacle_gap < own.leader_gap)
    ahead_speed = np.where(has_leader, neighbour_speed[:n], 0.0)  # [m/s]; 0 when none
    nominal = idm.idm_acceleration(
        np.concatenate([speed, follower_speed]),
        np.concatenate([np.where(closer, obstacle_gap, own.leader_gap), own.follower_gap]),
        np.concatenate([np.where(closer, 0.0, ahead_speed), speed]),
    )  # [m/s^2]: rows 0..n-1 each vehicle's own nominal acceleration, n..2n-1 its follower's

    # Time gaps (`evidence._time_gap`) of the target follower to i, of i to its leader (cut_in), and of
    # i's follower to i (close_follower) [s].
    gap = np.concatenate([gap_now, own.leader_gap, own.follower_gap])  # [m]
    gap_speed = np.concatenate([speed[j], speed, follower_speed])  # [m/s]
    positive_gap = np.maximum(gap, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        time_gap = np.where(gap_speed > 0.0, positive_gap / gap_speed, np.inf)
        relevant = time_gap <= evidence.relevant_time_gap_s
        target_gap, cut_gap, follow_gap = time_gap[:m], time_gap[m:m + n], time_gap[m + n:]

        # target_follower (`delta_target_follower`): j yields, or leaves a courteous gap that does not shrink.
        yielded = accel_now[j] < nominal[j] - evidence.yield_margin_mps2
        not_shrinking = (gap_now - intents.gap_m) >= -evidence.gap_tolerance_m
        room = yielded | ((target_gap >= evidence.courteous_time_gap_s) & not_shrinking)
        if evidence.planned_followers == "by-plan":  # a follower with a game plan: did it keep it
            plan = intents.plan_mps2
            room = np.where(np.isnan(plan), room, kept_plan(accel_now[j], plan, evidence))

        # cut_in (`delta_cut_in`): the leader within d_s is new and changed lanes since the last step.
        ahead = is_cav & has_leader & (own.leader_gap <= scan_range_m)
        same_leader = previous.leader[slots] == leader_slot
        leader_lane_before = previous.lane[leader_slot]
        changed_lane = (leader_lane_before >= 0) & (leader_lane_before != lane[leader])
        cut = ahead & ~same_leader & changed_lane & ~np.isnan(previous.speed[slots])
        closing = speed - neighbour_speed[:n]  # CAV minus cutter speed [m/s]
        ttc = np.where(closing > 1e-6, positive_gap[m:m + n] / closing, np.inf)  # `evidence._closing_ttc` [s]
        courteous = (cut_gap >= evidence.cut_in_min_time_gap_s) & (ttc >= evidence.cut_in_min_ttc_s)

        # close_follower (`delta_close_follower`): the same follower within d_s as at the last step.
        behind = (is_cav & (follower >= 0) & (own.follower_gap <= scan_range_m)
                  & (previous.follower[slots] == follower_slot))
        change = own.follower_gap - previous.follower_gap[slots]  # [m]
        too_close = (nominal[n:] < -evidence.nominal_brake_margin_mps2) | (follow_gap < evidence.close_follow_headway_s)
        # no evidence: a close follower dropping back, a far enough one still closing in
        unsettled = np.where(too_close, change > evidence.gap_tolerance_m, change < -evidence.gap_tolerance_m)
        judged = (follower_speed >= evidence.min_judge_speed_mps) & relevant[m + n:] & ~unsettled

        # leader_brake (`delta_leader_brake`, `brake_reason`): the same leader braked hard without a reason.
        dt = time_s - previous.time_s  # [s]
        decel = -(speed - previous.speed[slots]) / dt if dt > 0 else np.full(n, np.nan)  # [m/s^2]
        leader_decel = decel[leader]
        reason = ((nominal[:n] <= -evidence.reason_brake_mps2)  # = -nominal >= level
                  | (np.where(has_leader, leader_decel, 0.0) >= evidence.reason_brake_mps2) | human.merge_encounter)
        # NaN (a leader not seen at the last step) is no braking: NaN > hard_brake_mps2 (> 0) is False,
        # as the reference's nan_to_num(decel, nan=0.0) > hard_brake_mps2.
        unprovoked = ahead & same_leader & (leader_decel > evidence.hard_brake_mps2) & ~reason[leader]

    # The judged pairs in the reference's order: target followers, then cut_in, close_follower, leader_brake
    # (each in vehicle order); δ = 1 where the role's condition for a favour holds, else 0.
    keep = np.concatenate([watching & relevant[:m], cut, behind & judged, unprovoked])
    every = np.arange(n)
    truster = np.concatenate([i, every, every, every])[keep]
    trusted = np.concatenate([j, leader, follower, leader])[keep]
    role = np.repeat(_BLOCK_ROLES, [m, n, n, n])[keep]
    delta = np.concatenate([room, courteous, ~too_close, np.zeros(n, dtype=bool)])[keep].astype(float)
    return RoleEvidence(truster, trusted, role, delta, i[watching], j[watching])


def update_in_order(memory: PairMemory, ri: np.ndarray, rj: np.ndarray, role: np.ndarray, delta: np.ndarray,
                    alpha_hat: float) -> np.ndarray:
    """`trust_roles.update_by_role` (Eq 17, α̂ of Table 2) in one look-up and one write unless a pair is judged in
    two roles; T_ij after each update, bit for bit.

    One role: the reference's one `observe_interactions` call, without its loop over ROLES. Several roles
    with no pair in two of them: no role reads what another wrote, so one call for all is the same. A pair
    in two roles (never within one observer step) falls back to the reference. (`PairMemory` may then grow
    its table once where the reference grows it role by role: another capacity, the same T_ij.)
    """
    if delta.size == 0:
        return np.empty(0)
    if role.min() != role.max():
        key = np.sort(ri * (int(rj.max()) + 1) + rj)
        if np.any(key[1:] == key[:-1]):
            return update_by_role(memory, ri, rj, role, delta, alpha_hat)
    return observe_interactions(memory, ri, rj, delta, alpha_hat, check_unique=False)
