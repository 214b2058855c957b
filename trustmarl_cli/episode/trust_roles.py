"""The interaction roles of Eq 18 and their δ, one step at a time: the per-role reference.

At each observer step every neighbour j in an interaction role towards a CAV i is
found and judged by the pure δ functions of `trust.evidence` (Eq 18); the judged
pairs are then updated by Eq 17 (`trust.update.observe_interactions`), role by role.
`TrustObserver` (episode/trust_observer.py) holds what these functions read from
the last step; `trust_kernel` computes the same in one pass (tests/test_trust_kernel.py).

Roles (docs/decisions/trust_integration.md):
- target_follower: j follows in the lane i is trying to enter, until i is in it;
- cut_in: j changed into i's lane and became its leader (a ramp merger included);
- close_follower: j has followed i in its lane since the last step;
- leader_brake: j, i's leader since the last step, braked hard without a reason.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trustmarl_cli.spec.models import SafeBoundSpec, TrustEvidenceSpec
from trustmarl_cli.traffic import idm
from trustmarl_cli.traffic.human_driver import HumanDecisions, RoadState, leader_speed, with_lane_end_obstacle
from trustmarl_cli.traffic.safe_following import safe_following_accel
from trustmarl_cli.trust.evidence import (
    delta_close_follower,
    delta_cut_in,
    delta_leader_brake,
    delta_target_follower,
)
from trustmarl_cli.trust.params import TrustParams
from trustmarl_cli.trust.update import PairMemory, observe_interactions

ROLES = ("target_follower", "cut_in", "close_follower", "leader_brake")  # j's role towards i (Eq 18)
TARGET_FOLLOWER, CUT_IN, CLOSE_FOLLOWER, LEADER_BRAKE = range(len(ROLES))


@dataclass
class Intents:
    """CAVs trying to enter a lane at the last step, and whom they watched there.

    The observer keeps fleet slots; `role_evidence` gets local indices of this step (-1: no longer here).
    """

    cav: np.ndarray
    follower: np.ndarray
    gap_m: np.ndarray  # bumper gap from the follower to the CAV when noted [m]
    lane: np.ndarray  # the corridor lane the CAV tried to enter
    plan_mps2: np.ndarray  # the follower's acceleration planned by a game when noted [m/s^2]; NaN: none

    @staticmethod
    def none() -> Intents:
        empty = np.zeros(0, dtype=np.int64)
        return Intents(empty, empty, np.zeros(0), empty, np.zeros(0))


@dataclass
class PreviousStep:
    """What the observer remembered of each vehicle at its last step, by fleet slot (NaN, -1: not seen)."""

    speed: np.ndarray  # [m/s]
    lane: np.ndarray  # corridor lane
    leader: np.ndarray  # the leader's fleet slot, -1 when none
    follower: np.ndarray  # the follower's fleet slot, -1 when none
    follower_gap: np.ndarray  # [m], +inf when no follower
    time_s: float  # [s], NaN before the first step

    @staticmethod
    def unseen(n_slots: int) -> PreviousStep:
        never = np.full(n_slots, -1, dtype=np.int64)
        return PreviousStep(np.full(n_slots, np.nan), never.copy(), never.copy(), never.copy(),
                            np.full(n_slots, np.nan), np.nan)


@dataclass(frozen=True)
class RoleEvidence:
    """δ of one step's role pairs (Eq 18), before the judging periods, in role order (local indices)."""

    truster: np.ndarray  # i, a CAV
    trusted: np.ndarray  # j
    role: np.ndarray  # index into ROLES
    delta: np.ndarray  # 0.0 or 1.0 (pairs without evidence are left out)
    watcher: np.ndarray  # CAVs with a target-lane follower to judge, evidence or not (λ's partner, Eq 13)
    watched: np.ndarray  # that follower


def role_evidence(time_s: float, road: RoadState, human: HumanDecisions, accel_now: np.ndarray,
                  is_cav: np.ndarray, slots: np.ndarray, previous: PreviousStep, intents: Intents,
                  scan_range_m: float, evidence: TrustEvidenceSpec, cav_bound: SafeBoundSpec | None = None
                  ) -> RoleEvidence:
    """Every role pair of this step and its δ (Eq 18); pairs whose δ is NaN (no evidence) are left out.

    `accel_now` is SUMO's acceleration of each vehicle [m/s^2]; `intents` are in local indices; `scan_range_m`
    is d_s (Table 2) [m]; `cav_bound` the collision-avoidance bound the CAVs drive by (a learned method under
    `learned_accel_bound` "safe"; None: IDM). The per-role reference of `trust_kernel.role_evidence_fused`
    (tests/test_trust_kernel.py).
    """
    nominal = nominal_accel(road, human)
    pairs = [target_followers(road, accel_now, nominal, intents, evidence),
             *own_lane_roles(time_s, road, human, is_cav, slots, nominal, previous, scan_range_m, evidence,
                             cav_bound)]
    truster, trusted, role, delta = (np.concatenate(column) for column in zip(*pairs))
    judged = ~np.isnan(delta)
    return RoleEvidence(truster[judged], trusted[judged], role[judged], delta[judged], *pairs[0][:2])


def target_followers(road: RoadState, accel_now: np.ndarray, nominal: np.ndarray, intents: Intents,
                     evidence: TrustEvidenceSpec):
    """Role target_follower: the pairs noted by `note_intents` at the last step, judged now."""
    i, j = intents.cav, intents.follower
    present = (i >= 0) & (j >= 0)
    i, j, gap_before, lane = i[present], j[present], intents.gap_m[present], intents.lane[present]
    plan = intents.plan_mps2[present]
    # Judging stops once i is in the lane, and there is nothing to judge once j has left it.
    still = (road.lane[i] != lane) & (road.lane[j] == lane)
    i, j, gap_before, plan = i[still], j[still], gap_before[still], plan[still]
    gap_now = road.x[i] - road.length[i] - road.x[j]
    delta = delta_target_follower(accel_now[j], nominal[j], gap_now, gap_before, road.speed[j], evidence, plan)
    return i, j, np.full(i.size, TARGET_FOLLOWER), delta


def own_lane_roles(time_s: float, road: RoadState, human: HumanDecisions, is_cav: np.ndarray, slots: np.ndarray,
                   nominal: np.ndarray, previous: PreviousStep, scan_range_m: float, evidence: TrustEvidenceSpec,
                   cav_bound: SafeBoundSpec | None = None):
    """Roles cut_in, leader_brake (j = i's leader) and close_follower (j = i's follower), i a CAV; a CAV
    follower is judged by `cav_bound` when given (`follower_own_law`)."""
    d_s, own = scan_range_m, human.own
    cav = np.flatnonzero(is_cav)
    # --- j = the leader within the scan range
    has_leader = (own.leader[cav] >= 0) & (own.leader_gap[cav] <= d_s)
    li, lj = cav[has_leader], own.leader[cav[has_leader]]
    same_leader = previous.leader[slots[li]] == slots[lj]
    changed_lane = (previous.lane[slots[lj]] >= 0) & (previous.lane[slots[lj]] != road.lane[lj])
    cut = ~same_leader & changed_lane & ~np.isnan(previous.speed[slots[li]])
    ci, cj = li[cut], lj[cut]
    cut_delta = delta_cut_in(own.leader_gap[ci], road.speed[ci], road.speed[cj], evidence)

    bi, bj = li[same_leader], lj[same_leader]
    dt = time_s - previous.time_s
    decel = -(road.speed - previous.speed[slots]) / dt if dt > 0 else np.full(slots.size, np.nan)
    brake_delta = delta_leader_brake(np.nan_to_num(decel[bj], nan=0.0),
                                     brake_reason(human, decel, nominal, evidence)[bj], evidence)
    # --- j = the follower within the scan range, the same one as at the last step
    has_follower = (own.follower[cav] >= 0) & (own.follower_gap[cav] <= d_s)
    fi, fj = cav[has_follower], own.follower[cav[has_follower]]
    stable = previous.follower[slots[fi]] == slots[fj]
    fi, fj = fi[stable], fj[stable]
    follow_delta = delta_close_follower(own.follower_gap[fi], previous.follower_gap[slots[fi]], road.speed[fj],
                                        road.speed[fi], evidence,
                                        follower_own_law(own.follower_gap[fi], road.speed[fj], road.speed[fi],
                                                         is_cav[fj], evidence, cav_bound))
    return ((ci, cj, np.full(ci.size, CUT_IN), cut_delta),
            (fi, fj, np.full(fi.size, CLOSE_FOLLOWER), follow_delta),
            (bi, bj, np.full(bi.size, LEADER_BRAKE), brake_delta))


def follower_own_law(gap_m, follower_speed_mps, leader_speed_mps, follower_is_cav, evidence: TrustEvidenceSpec,
                     cav_bound: SafeBoundSpec | None) -> np.ndarray:
    """The acceleration a CAV follower's own bound allows behind its leader at this gap [m/s^2], the law
    `delta_close_follower` judges it by; NaN for human followers, and for every follower when the CAVs drive
    by IDM (`cav_bound` None) or `evidence.cav_followers` is "by-idm"."""
    gap = np.asarray(gap_m, dtype=float)
    if cav_bound is None or evidence.cav_followers != "by-own-law":
        return np.full(gap.shape, np.nan)
    allowed = safe_following_accel(gap, follower_speed_mps, leader_speed_mps, reaction_time_s=cav_bound.reaction_time_s,
                                   max_decel=cav_bound.max_decel_mps2, min_gap=cav_bound.min_gap_m)
    return np.where(np.asarray(follower_is_cav, dtype=bool), allowed, np.nan)


def nominal_accel(road: RoadState, human: HumanDecisions) -> np.ndarray:
    """What a nominal Table 2 driver would do in each vehicle's place: IDM (Eqs 1-2) towards its leader or the
    lane end [m/s^2]."""
    gap, speed_ahead = with_lane_end_obstacle(road, human.own.leader_gap, leader_speed(road, human.own.leader))
    return idm.idm_acceleration(road.speed, gap, speed_ahead)


def brake_reason(human: HumanDecisions, decel: np.ndarray, nominal: np.ndarray,
                 evidence: TrustEvidenceSpec) -> np.ndarray:
    """Whether each vehicle's own situation asked for braking: nominal IDM, its leader braking, or a merger."""
    level = evidence.reason_brake_mps2
    own = human.own
    ahead_brakes = np.where(own.leader >= 0, decel[np.maximum(own.leader, 0)], 0.0)
    with np.errstate(invalid="ignore"):
        return (-nominal >= level) | (ahead_brakes >= level) | human.merge_encounter


def update_by_role(memory: PairMemory, ri: np.ndarray, rj: np.ndarray, role: np.ndarray, delta: np.ndarray,
                   params: TrustParams | float) -> np.ndarray:
    """Eq 17 (or the episode's robust update, `params.update`) for each judged pair (memory rows ri, rj), role by
    role, in ROLES order; T_ij after each update.

    A pair may be judged in several roles: one update per role. The reference of
    `trust_kernel.update_in_order`. A bare number for `params` is α̂ of Eq 17 (`observe_interactions`).
    """
    updated = np.empty(delta.size)
    for r in range(len(ROLES)):
        mine = np.flatnonzero(role == r)
        if mine.size:  # within a role each CAV judges one neighbour at most, so pairs are unique
            updated[mine] = observe_interactions(memory, ri[mine], rj[mine], delta[mine], params,
                                                 check_unique=False)
    return updated


def update_one_by_one(memory: PairMemory, ri: np.ndarray, rj: np.ndarray, role: np.ndarray, delta: np.ndarray,
                      params: TrustParams) -> np.ndarray:
    """Eq 17 (or the robust update) once per judgement, in ROLES order and then in listing order, pairs free to
    repeat (fleet sharing: every truster is the fleet's row); T after each update. The reference of
    `trust_kernel.update_pooled`."""
    updated = np.empty(delta.size)
    for k in np.argsort(role, kind="stable"):
        updated[k] = observe_interactions(memory, ri[k:k + 1], rj[k:k + 1], delta[k:k + 1], params)[0]
    return updated
