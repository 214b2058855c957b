"""δ of Eq 18 for each interaction role, judged against what a nominal Table 2 driver would do.

Every function is pure and vectorized over pairs (i the CAV that judges, j the
neighbour judged). It returns δ per pair: 1.0 (j helped i towards its goal),
0.0 (j hindered it) or NaN (the relation gave no evidence this time: no update).
The thresholds come from the scenario's `TrustEvidenceSpec`; the definitions and
the readings we rejected are in docs/decisions/trust_integration.md.
"""

from __future__ import annotations

import numpy as np

from trustmarl_cli.spec.models import TrustEvidenceSpec
from trustmarl_cli.traffic import idm

NO_EVIDENCE = np.nan


def _time_gap(gap_m, speed_mps) -> np.ndarray:
    """Bumper gap divided by the follower's speed [s]; inf at standstill."""
    gap, speed = np.asarray(gap_m, dtype=float), np.asarray(speed_mps, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(speed > 0.0, np.maximum(gap, 0.0) / speed, np.inf)


def _closing_ttc(gap_m, follower_speed_mps, leader_speed_mps) -> np.ndarray:
    """Time to collision of a follower closing on its leader at constant speeds [s]; inf when not closing."""
    closing = np.asarray(follower_speed_mps, dtype=float) - np.asarray(leader_speed_mps, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(closing > 1e-6, np.maximum(np.asarray(gap_m, dtype=float), 0.0) / closing, np.inf)


def delta_target_follower(accel_mps2, nominal_accel_mps2, gap_now_m, gap_before_m, follower_speed_mps,
                          evidence: TrustEvidenceSpec, plan_mps2=np.nan) -> np.ndarray:
    """j follows in the lane CAV i is trying to enter (i not yet in it).

    δ = 1 when j yields (its acceleration lies `yield_margin_mps2` below nominal IDM towards its own
    leader) or keeps a time gap of at least `courteous_time_gap_s` to i that does not shrink by more
    than `gap_tolerance_m` over the judging period; δ = 0 when it closes the gap or holds a short one.
    A CAV follower that a lane-change game asked to keep its speed or open a gap (`plan_mps2`, the
    acceleration its game planned for it; NaN: none) is judged by that plan instead when
    `evidence.planned_followers` is 'by-plan' (`kept_plan`): i's goal in the game is the game's outcome.
    No evidence when j is farther back than `relevant_time_gap_s` (it does not interact yet).
    """
    accel = np.asarray(accel_mps2, dtype=float)
    yielded = accel < np.asarray(nominal_accel_mps2, dtype=float) - evidence.yield_margin_mps2
    time_gap = _time_gap(gap_now_m, follower_speed_mps)
    not_shrinking = (np.asarray(gap_now_m, dtype=float) - np.asarray(gap_before_m, dtype=float)) >= (
        -evidence.gap_tolerance_m)
    room = yielded | ((time_gap >= evidence.courteous_time_gap_s) & not_shrinking)
    plan = np.broadcast_to(np.asarray(plan_mps2, dtype=float), accel.shape)
    if evidence.planned_followers == "by-plan":
        room = np.where(np.isnan(plan), room, kept_plan(accel, plan, evidence))
    relevant = time_gap <= evidence.relevant_time_gap_s
    return np.where(relevant, room.astype(float), NO_EVIDENCE)


def kept_plan(accel_mps2, plan_mps2, evidence: TrustEvidenceSpec) -> np.ndarray:
    """Whether a follower kept the acceleration its game planned for it (Table 1's response): it accelerated
    at most `plan_margin_mps2` above the plan (keep: 0; decelerate: the gap creation's braking; accelerate:
    +inf, anything) [bool]."""
    return np.asarray(accel_mps2, dtype=float) <= np.asarray(plan_mps2, dtype=float) + evidence.plan_margin_mps2


def delta_cut_in(gap_m, cav_speed_mps, cutter_speed_mps, evidence: TrustEvidenceSpec) -> np.ndarray:
    """j changed into i's lane and became its leader: courteous when it left i a safe time gap and TTC.

    δ = 1 when the time gap left to the CAV is at least `cut_in_min_time_gap_s` and the TTC at least
    `cut_in_min_ttc_s`; else 0. It is judged by what j left to i, never by how i reacted.
    """
    time_gap = _time_gap(gap_m, cav_speed_mps)
    ttc = _closing_ttc(gap_m, cav_speed_mps, cutter_speed_mps)
    courteous = (time_gap >= evidence.cut_in_min_time_gap_s) & (ttc >= evidence.cut_in_min_ttc_s)
    return courteous.astype(float)


def free_road_speed_mps(evidence: TrustEvidenceSpec) -> float:
    """The speed from which nominal IDM's wish to speed up, a(1 - (v/v_d)^δ) (Eq 1, Table 2's a and v_d),
    is no larger than `nominal_brake_margin_mps2` [m/s]: 27.4 m/s with Table 2's values.

    From there on the nominal driver 'brakes harder than the margin' behind gaps whose interaction term is as
    small as that wish (at v_d, below about 2.3 s of headway), so its verdict on a follower's gap judges the
    follower's desired speed, not its courtesy; 0 when the margin is at least a (no speed is judged then).
    """
    headroom = 1.0 - evidence.nominal_brake_margin_mps2 / idm.MAX_ACCEL
    return idm.DESIRED_SPEED * headroom ** (1.0 / idm.DELTA) if headroom > 0.0 else 0.0


def delta_close_follower(gap_now_m, gap_before_m, follower_speed_mps, leader_speed_mps,
                         evidence: TrustEvidenceSpec, own_law_accel_mps2=np.nan) -> np.ndarray:
    """j has followed CAV i in its lane since the last judging: does it keep the gap a nominal driver would?

    A nominal Table 2 driver in j's place (IDM, Eqs 1-2, same speed, same gap to i) would brake harder
    than `nominal_brake_margin_mps2` (Table 2's MOBIL threshold Δa_th) when the gap is short for its
    speed. j holding or closing such a gap, or any headway below `close_follow_headway_s`, is δ = 0
    (unless j is dropping back: the gap grows by more than `gap_tolerance_m`). A gap at which the
    nominal driver would not brake is δ = 1 once it is settled (not shrinking by more than
    `gap_tolerance_m`). No evidence otherwise, beyond `relevant_time_gap_s` (not following), or below
    `min_judge_speed_mps` (queues).

    A follower known to drive by another car-following law (a learned method's CAV under the `safe`
    bound) is judged by that law instead: `own_law_accel_mps2` is the acceleration its own bound allows
    at this gap (`traffic.safe_following.safe_following_accel`; NaN: judged by nominal IDM), and it is too
    close only where that bound brakes harder than `nominal_brake_margin_mps2` (docs/decisions/
    trust_integration.md, 'CAV followers'). The headway rule is a human driver's norm and does not apply.

    `human_close_followers` picks how a follower judged by nominal IDM is read: 'by-idm' as above;
    'headway-at-free-road': at or above `free_road_speed_mps` the headway rule alone, a longer gap no evidence;
    'tailgating-only': too close is δ = 0, a longer gap no evidence (docs/decisions/trust_integration.md,
    'Human close followers').
    """
    gap = np.asarray(gap_now_m, dtype=float)
    speed = np.asarray(follower_speed_mps, dtype=float)
    headway = _time_gap(gap, speed)
    change = gap - np.asarray(gap_before_m, dtype=float)
    dropping_back = change > evidence.gap_tolerance_m
    closing_in = change < -evidence.gap_tolerance_m
    nominal = idm.idm_acceleration(speed, np.maximum(gap, idm.MIN_SPACING), np.asarray(leader_speed_mps, dtype=float))
    tailgating = headway < evidence.close_follow_headway_s
    by_idm = (nominal < -evidence.nominal_brake_margin_mps2) | tailgating
    own_law = np.broadcast_to(np.asarray(own_law_accel_mps2, dtype=float), by_idm.shape)
    by_nominal = np.isnan(own_law)
    reading = evidence.human_close_followers
    free_road = by_nominal & (reading == "headway-at-free-road") & (speed >= free_road_speed_mps(evidence))
    too_close = np.where(by_nominal, np.where(free_road, tailgating, by_idm),
                         own_law < -evidence.nominal_brake_margin_mps2)
    no_credit = free_road | (by_nominal & (reading == "tailgating-only"))  # a longer gap is no evidence
    delta = np.full(headway.shape, NO_EVIDENCE)
    delta = np.where(too_close & ~dropping_back, 0.0, delta)
    delta = np.where(~too_close & ~closing_in & ~no_credit, 1.0, delta)
    judged = (speed >= evidence.min_judge_speed_mps) & (headway <= evidence.relevant_time_gap_s)
    return np.where(judged, delta, NO_EVIDENCE)


def delta_leader_brake(leader_decel_mps2, leader_has_reason, evidence: TrustEvidenceSpec) -> np.ndarray:
    """j leads i in its lane: braking harder than `hard_brake_mps2` without a reason is δ = 0.

    `leader_decel_mps2` is j's mean deceleration over the judging period (positive when braking);
    `leader_has_reason` says whether j's own situation asked for braking (judged by the caller).
    Any other behaviour of a leader is no evidence: driving on is not a favour to i.
    """
    decel = np.asarray(leader_decel_mps2, dtype=float)
    unprovoked = (decel > evidence.hard_brake_mps2) & ~np.asarray(leader_has_reason, dtype=bool)
    return np.where(unprovoked, 0.0, NO_EVIDENCE)
