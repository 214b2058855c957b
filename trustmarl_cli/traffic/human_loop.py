"""The two loops of `traffic.human_kernel.human_decisions_fused`, compiled by numba.

`prepare` finds every vehicle's neighbours (`LaneIndex.neighbors_of`'s rule) in its own lane, its MOBIL
target lane and the acceleration lane, the mergers it may yield to, and the inputs of the six IDM rows per
vehicle; numpy then evaluates Eqs 1-2 (its power, as the reference's); `decide` turns those accelerations
into the yielding or gap-closing override, MOBIL (Eqs 3-4) and the one-per-platoon rule. Imported only
where the human model runs; numba caches the machine code beside this file. No fast-math: every
operation rounds as numpy's does. Indices of NO_VEHICLE (-1) read the last vehicle, as the reference's
do, and every such read is masked where the reference masks it.
"""

from __future__ import annotations

import numpy as np

from trustmarl_cli.compiled import cached_jit
from trustmarl_cli.traffic import idm, mobil
from trustmarl_cli.traffic.human_driver import (
    ACCEL_LANE,
    ENCOUNTER_BEHIND_M,
    GAP_CLOSING_HEADWAY,
    GAP_CLOSING_HORIZON_M,
    KEEP,
    LEFT,
    LEFT_LANE,
    MERGER_APPROACH_M,
    RIGHT,
    RIGHT_LANE,
    YIELD_HORIZON_M,
    YIELD_MAX_DECEL,
)
from trustmarl_cli.traffic.neighbors import _LANE_STRIDE, NO_VEHICLE

_MIN_SPACING = idm.MIN_SPACING  # [m]
_THRESHOLD, _SAFE_DECEL = mobil.CHANGE_THRESHOLD, mobil.SAFE_DECEL  # [m/s^2]

# numba freezes the values above into its cached code but checks only this file: the digest of those values
# keeps the cache honest (trustmarl_cli.compiled; tests/test_compiled_cache.py names the new one after an edit).
FROZEN_VALUES_DIGEST = "a8e4eb7473ea8fe1"
_jit = cached_jit(globals(), FROZEN_VALUES_DIGEST)


@_jit(inline="always")
def _pick(rank, target, sorted_lane, order):
    """`LaneIndex._pick`: order[rank] where rank is in range and still in the target lane, else NO_VEHICLE."""
    n = order.shape[0]
    if rank < 0 or rank >= n or sorted_lane[rank] != target:
        return NO_VEHICLE
    return order[rank]


@_jit(inline="always")
def lane_neighbours(v, target, lane, x, length, sorted_keys, sorted_lane, order, rank, out, slot):
    """`LaneIndex.neighbors_of` of vehicle v in lane `target`, into out[slot] (leader, follower) and the gaps."""
    if target == lane[v]:
        above, below = rank[v] + 1, rank[v] - 1
    else:
        above = np.searchsorted(sorted_keys, target * _LANE_STRIDE + x[v], side="right")
        below = above - 1
    leader, follower = _pick(above, target, sorted_lane, order), _pick(below, target, sorted_lane, order)
    out[0, slot], out[1, slot] = leader, follower
    leader_gap = x[leader] - length[leader] - x[v] if leader >= 0 else np.inf
    follower_gap = x[v] - length[v] - x[follower] if follower >= 0 else np.inf
    return leader_gap, follower_gap


@_jit
def prepare(lane, x, speed, length, sorted_keys, sorted_lane, order, rank, merge_start_x, accel_lane_end_x,
            desired_speed, time_headway, max_accel, yield_from, direction, found, gaps, flags, offset_ahead,
            yield_to, idm_speed, idm_gap, idm_leader_speed, idm_desired, idm_headway, idm_max_accel):
    """Neighbours, mergers and the six IDM rows of every vehicle (blocks of n: car following, the virtual leader
    of a yielding driver, the gap-closing headway, the ego, new and old follower after a lane change).
    `found` [3, 2, n] leader and follower in the own, target and acceleration lane; `gaps` [4, n] own leader,
    own follower, target leader, target follower gap [m]; `flags` [3, n] has a merger ahead, yields, merge
    encounter."""
    n = x.shape[0]
    for v in range(n):  # `lane_change_direction`
        if lane[v] == RIGHT_LANE or (lane[v] == ACCEL_LANE and x[v] >= merge_start_x):
            direction[v] = LEFT
        elif lane[v] == LEFT_LANE:
            direction[v] = RIGHT
        else:
            direction[v] = KEEP
    for v in range(n):
        own_leader_gap, own_follower_gap = lane_neighbours(v, lane[v], lane, x, length, sorted_keys, sorted_lane,
                                                           order, rank, found[0], v)
        target_leader_gap, target_follower_gap = lane_neighbours(v, lane[v] + direction[v], lane, x, length,
                                                                 sorted_keys, sorted_lane, order, rank, found[1], v)
        lane_neighbours(v, 0, lane, x, length, sorted_keys, sorted_lane, order, rank, found[2], v)
        gaps[0, v], gaps[1, v], gaps[2, v], gaps[3, v] = (own_leader_gap, own_follower_gap, target_leader_gap,
                                                          target_follower_gap)
        own_leader, own_follower = found[0, 0, v], found[0, 1, v]
        target_leader, target_follower = found[1, 0, v], found[1, 1, v]
        own_leader_speed = speed[own_leader] if own_leader >= 0 else 0.0  # [m/s]; 0 when none
        target_leader_speed = speed[target_leader] if target_leader >= 0 else 0.0

        # Car following: the lane end is a standing obstacle on the acceleration lane (Kesting et al. [48]).
        obstacle_gap = accel_lane_end_x - x[v]  # [m]
        closer = lane[v] == ACCEL_LANE and obstacle_gap < own_leader_gap

        # Mergers beside the vehicle: its leader and follower on the acceleration lane, if they are mergers.
        ahead, behind = found[2, 0, v], found[2, 1, v]
        if not (ahead >= 0 and lane[ahead] == ACCEL_LANE and x[ahead] >= merge_start_x - MERGER_APPROACH_M):
            ahead = NO_VEHICLE
        if not (behind >= 0 and lane[behind] == ACCEL_LANE and x[behind] >= merge_start_x - MERGER_APPROACH_M):
            behind = NO_VEHICLE
        off_ahead, off_behind = x[ahead] - x[v], x[behind] - x[v]  # [m]; read only where a merger is
        near_merge = lane[v] == RIGHT_LANE and x[v] >= merge_start_x - YIELD_HORIZON_M and x[v] <= accel_lane_end_x
        has_ahead, has_behind = near_merge and ahead >= 0, near_merge and behind >= 0
        reach = yield_from[v]  # [m]; NaN never yields
        ahead_in_horizon = has_ahead and off_ahead <= YIELD_HORIZON_M
        yields_behind = has_behind and -off_behind <= reach
        yields_ahead = ahead_in_horizon and off_ahead >= -reach
        flags[0, v] = has_ahead
        flags[2, v] = (has_behind and -off_behind <= ENCOUNTER_BEHIND_M) or ahead_in_horizon
        target = behind if yields_behind else (ahead if yields_ahead else NO_VEHICLE)
        yield_to[v] = target
        flags[1, v] = target >= 0
        offset_ahead[v] = off_ahead
        virtual_gap = x[target] - length[target] - x[v]
        virtual_gap = virtual_gap if (virtual_gap != virtual_gap or virtual_gap > _MIN_SPACING) else _MIN_SPACING

        # MOBIL's old follower closes up to the old leader once the ego has left (Eq 3).
        old_gap_after = own_leader_gap + length[v] + own_follower_gap if own_leader >= 0 else np.inf  # [m]

        rows = (v, v + n, v + 2 * n, v + 3 * n, v + 4 * n, v + 5 * n)
        who = (v, v, v, v, target_follower, own_follower)
        row_gap = (own_leader_gap if not closer else obstacle_gap, virtual_gap, own_leader_gap, target_leader_gap,
                   target_follower_gap, old_gap_after)
        row_leader = (0.0 if closer else own_leader_speed, speed[target], own_leader_speed, target_leader_speed,
                      speed[v], own_leader_speed)
        for k in range(6):
            r, w = rows[k], who[k]
            idm_speed[r], idm_gap[r], idm_leader_speed[r] = speed[w], row_gap[k], row_leader[k]
            idm_desired[r], idm_max_accel[r] = desired_speed[w], max_accel[w]
            idm_headway[r] = GAP_CLOSING_HEADWAY if k == 2 else time_headway[w]


@_jit
def decide(accel, found, gaps, flags, offset_ahead, direction, max_accel, politeness, closes_gaps, override,
           current, lateral):
    """The override (yielding, gap closing), MOBIL (Eqs 3-4) and one change per platoon, from `prepare`'s
    arrays and the six IDM rows `accel` [6, n] [m/s^2]."""
    n = accel.shape[1]
    score = np.empty(n)
    for v in range(n):
        # Yielding: the merger as a virtual leader, braking at most YIELD_MAX_DECEL, commanded only where it
        # asks for less than the real leader; gap closing: the short headway, at most the driver's a.
        cf, virtual = accel[0, v], accel[1, v]
        yield_accel = virtual if (virtual != virtual or virtual > -YIELD_MAX_DECEL) else -YIELD_MAX_DECEL
        yields = flags[1, v]
        if yields and yield_accel < cf:
            value = yield_accel
        elif flags[0, v] and closes_gaps[v] and offset_ahead[v] <= GAP_CLOSING_HORIZON_M and not yields:
            tight = accel[2, v]
            value = max_accel[v] + tight if (max_accel[v] != max_accel[v] or tight != tight) else min(max_accel[v],
                                                                                                       tight)
        else:
            value = np.nan
        override[v] = value
        # a yielding driver also weighs its virtual leader in its current-lane acceleration (np.fmin)
        current[v] = (cf if value != value else (value if cf != cf else min(value, cf))) if yields else cf
    for v in range(n):  # MOBIL (Eqs 3-4)
        new, old = found[1, 1, v], found[0, 1, v]
        new_now = current[new] if new >= 0 else 0.0
        old_now = current[old] if old >= 0 else 0.0
        new_after = accel[4, v] if new >= 0 else 0.0
        old_after = accel[5, v] if old >= 0 else 0.0
        gain = (accel[3, v] - current[v]) + politeness[v] * ((new_after - new_now) + (old_after - old_now))
        room = gaps[2, v] > 0 and gaps[3, v] > 0
        wants = direction[v] != KEEP and room and gain > _THRESHOLD and new_after > -_SAFE_DECEL
        score[v] = gain if wants else -np.inf
    # one per platoon: of two consecutive vehicles wanting the same change, only the one with more to gain
    for v in range(n):
        leader, follower = found[0, 0, v], found[0, 1, v]
        ahead = score[leader] if leader >= 0 else -np.inf
        behind = score[follower] if follower >= 0 else -np.inf
        wants = score[v] != -np.inf
        lateral[v] = direction[v] if (wants and score[v] > ahead and score[v] >= behind) else KEEP
