"""The loop of `episode.trust_kernel.role_evidence_fused` (Eq 18 for the four roles), compiled by numba.

Imported only where trust is observed; numba caches the machine code beside this file. No fast-math: every
operation rounds as numpy's does. Per vehicle it computes what the kernel's docstring lists, in the
reference's order of the judged pairs: target followers (intent order), then cut_in, close_follower and
leader_brake (each in vehicle order).
"""

from __future__ import annotations

import numpy as np

from trustmarl_cli.compiled import cached_jit
from trustmarl_cli.episode.trust_roles import CLOSE_FOLLOWER, CUT_IN, LEADER_BRAKE, TARGET_FOLLOWER

# numba freezes the values above into its cached code but checks only this file: the digest of those values
# keeps the cache honest (trustmarl_cli.compiled; tests/test_compiled_cache.py names the new one after an edit).
FROZEN_VALUES_DIGEST = "bccfcd70ea9e6e31"
_jit = cached_jit(globals(), FROZEN_VALUES_DIGEST)


@_jit(inline="always")
def _time_gap(gap, speed):
    """`evidence._time_gap`: max(gap, 0) / v, +inf for a standing vehicle [s]."""
    positive = gap if (gap != gap or gap > 0.0) else 0.0  # np.maximum(gap, 0.0)
    return positive / speed if speed > 0.0 else np.inf


@_jit
def judge_roles(time_s, prev_time_s, lane, x, length, speed, accel_now, is_cav, slots, leader, follower,
                leader_gap, follower_gap, merge_encounter, nominal, own_law, prev_speed, prev_lane, prev_leader,
                prev_follower, prev_follower_gap, intent_cav, intent_follower, intent_gap, intent_lane, intent_plan,
                thresholds, by_plan, credit_gaps, truster, trusted, role, delta, watching):
    """Fill the judged pairs into `truster`, `trusted`, `role`, `delta` (m + 3n rows each) and `watching` (m);
    return how many pairs were judged. `nominal` is the kernel's IDM of 2n rows (each vehicle, then its
    follower towards it); `own_law` per vehicle what its follower's own bound allows towards it (NaN: judged by
    nominal IDM); `thresholds` the evidence's, in the order `trust_kernel._thresholds` lists them; `by_plan`
    and `credit_gaps` the readings `planned_followers` and `human_close_followers` pick (`credit_gaps`: a
    settled longer gap of a follower judged by nominal IDM earns δ = 1)."""
    (scan, relevant_gap, yield_margin, gap_tol, courteous_gap, plan_margin, cut_gap_min, cut_ttc_min,
     brake_margin, close_headway, judge_speed, reason_brake, hard_brake, free_road_speed) = (
        thresholds[0], thresholds[1], thresholds[2], thresholds[3], thresholds[4], thresholds[5], thresholds[6],
        thresholds[7], thresholds[8], thresholds[9], thresholds[10], thresholds[11], thresholds[12],
        thresholds[13])
    n, m = x.shape[0], intent_cav.shape[0]
    count = 0
    # target_follower (`delta_target_follower`): j yields, or leaves a courteous gap that does not shrink; a
    # follower with a game plan (by-plan): did it keep it
    for k in range(m):
        i, j = intent_cav[k], intent_follower[k]
        watch = i >= 0 and j >= 0 and lane[i] != intent_lane[k] and lane[j] == intent_lane[k]
        watching[k] = watch
        if not watch:
            continue
        gap_now = x[i] - length[i] - x[j]  # bumper gap from j to i [m]
        if not _time_gap(gap_now, speed[j]) <= relevant_gap:
            continue
        yielded = accel_now[j] < nominal[j] - yield_margin
        not_shrinking = (gap_now - intent_gap[k]) >= -gap_tol
        room = yielded or (_time_gap(gap_now, speed[j]) >= courteous_gap and not_shrinking)
        plan = intent_plan[k]
        if by_plan and plan == plan:
            room = accel_now[j] <= plan + plan_margin  # `evidence.kept_plan`
        truster[count], trusted[count], role[count], delta[count] = i, j, TARGET_FOLLOWER, 1.0 if room else 0.0
        count += 1
    # cut_in (`delta_cut_in`): the leader within d_s is new and changed lanes since the last step
    for v in range(n):
        lead = leader[v]
        if not (is_cav[v] and lead >= 0 and leader_gap[v] <= scan):
            continue
        if prev_leader[slots[v]] == slots[lead]:
            continue
        lane_before = prev_lane[slots[lead]]
        if not (lane_before >= 0 and lane_before != lane[lead] and prev_speed[slots[v]] == prev_speed[slots[v]]):
            continue
        positive = leader_gap[v] if (leader_gap[v] != leader_gap[v] or leader_gap[v] > 0.0) else 0.0
        closing = speed[v] - speed[lead]  # CAV minus cutter speed [m/s]
        ttc = positive / closing if closing > 1e-6 else np.inf  # `evidence._closing_ttc` [s]
        courteous = _time_gap(leader_gap[v], speed[v]) >= cut_gap_min and ttc >= cut_ttc_min
        truster[count], trusted[count], role[count], delta[count] = v, lead, CUT_IN, 1.0 if courteous else 0.0
        count += 1
    # close_follower (`delta_close_follower`): the same follower within d_s as at the last step; no evidence from a
    # close follower dropping back or a far enough one still closing in
    for v in range(n):
        back = follower[v]
        if not (is_cav[v] and back >= 0 and follower_gap[v] <= scan and prev_follower[slots[v]] == slots[back]):
            continue
        change = follower_gap[v] - prev_follower_gap[slots[v]]  # [m]
        follow_gap = _time_gap(follower_gap[v], speed[back])
        credit = True  # whether a longer gap earns δ = 1 (`human_close_followers`)
        if own_law[v] == own_law[v]:  # a CAV follower judged by its own bound: no headway norm
            too_close = own_law[v] < -brake_margin
        elif speed[back] >= free_road_speed:  # headway-at-free-road: the headway rule alone
            credit = False
            too_close = follow_gap < close_headway
        else:
            credit = credit_gaps
            too_close = nominal[n + v] < -brake_margin or follow_gap < close_headway
        if not (too_close or credit):
            continue
        unsettled = change > gap_tol if too_close else change < -gap_tol
        if not (speed[back] >= judge_speed and follow_gap <= relevant_gap and not unsettled):
            continue
        truster[count], trusted[count], role[count], delta[count] = v, back, CLOSE_FOLLOWER, 0.0 if too_close else 1.0
        count += 1
    # leader_brake (`delta_leader_brake`, `brake_reason`): the same leader braked hard without a reason. A leader
    # not seen at the last step (NaN) is no braking, as the reference's nan_to_num(decel, nan=0.0).
    dt = time_s - prev_time_s  # [s]
    for v in range(n):
        lead = leader[v]
        if not (is_cav[v] and lead >= 0 and leader_gap[v] <= scan and prev_leader[slots[v]] == slots[lead]):
            continue
        leader_decel = -(speed[lead] - prev_speed[slots[lead]]) / dt if dt > 0 else np.nan  # [m/s^2]
        if not leader_decel > hard_brake:
            continue
        # the leader's own reason: its nominal braking, its leader's braking, a merge encounter
        ahead_of_leader = leader[lead]
        ahead_decel = 0.0
        if ahead_of_leader >= 0:
            ahead_decel = (-(speed[ahead_of_leader] - prev_speed[slots[ahead_of_leader]]) / dt if dt > 0
                           else np.nan)
        if nominal[lead] <= -reason_brake or ahead_decel >= reason_brake or merge_encounter[lead]:
            continue
        truster[count], trusted[count], role[count], delta[count] = v, lead, LEADER_BRAKE, 0.0
        count += 1
    return count
