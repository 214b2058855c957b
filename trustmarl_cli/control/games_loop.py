"""The two loops of `control.games_kernel.solve_games_fused` (finding the step's games), compiled by numba.

`find_egos` picks the egos (`lane_change_games.find_lane_change_games`: mergers, ramp CAVs in the control
zone, CAVs MOBIL wants to move), queries their target lanes and every vehicle's other mainline lane
(`LaneIndex.neighbors_of`'s rule) and lays out the IDM rows; numpy then evaluates Eqs 1-2 (its power, as
the reference's); `situations` applies `keeps_gaps` and MOBIL's Eq 4 and writes each pair's
`LaneChangeSituation`. Imported only where games are found; numba caches the machine code beside this
file. No fast-math: every operation rounds as numpy's does.
"""

from __future__ import annotations

import numpy as np

from trustmarl_cli.compiled import cached_jit
from trustmarl_cli.traffic import idm, mobil
from trustmarl_cli.traffic.human_driver import ACCEL_LANE, LEFT, LEFT_LANE, RIGHT, RIGHT_LANE
from trustmarl_cli.traffic.human_loop import lane_neighbours

_MIN_GAP, _MIN_SPACING = idm.MIN_GAP, idm.MIN_SPACING  # [m]
_SAFE_DECEL = mobil.SAFE_DECEL  # [m/s^2]

# numba freezes the values above into its cached code but checks only this file: the digest of those values
# keeps the cache honest (trustmarl_cli.compiled; tests/test_compiled_cache.py names the new one after an edit).
FROZEN_VALUES_DIGEST = "fd519c2444fe6255"
_jit = cached_jit(globals(), FROZEN_VALUES_DIGEST)


@_jit
def find_egos(cav_index, lane, x, speed, length, lateral, sorted_keys, sorted_lane, order, rank, merge_start_x,
              control_zone_m, scan_range_m, ego, direction, mandatory, can_change_now, away, found, gaps, idm_speed,
              idm_gap, idm_leader_speed):
    """The egos (ascending) with their direction, and the m + n neighbour rows: each ego in its target lane, then
    every vehicle in its other mainline lane (left from the right lane, else right); the IDM rows of each
    row's new follower behind it, then of each ego's follower behind it as a virtual leader (`_gap_creation`);
    returns m. `found` [2, 2n] leader and follower, `gaps` [2, 2n] their gaps [m]."""
    n = x.shape[0]
    cav = np.zeros(n, dtype=np.bool_)
    for c in cav_index:
        cav[c] = True
    m = 0
    for v in range(n):
        on_ramp = cav[v] and lane[v] == ACCEL_LANE
        approaching = on_ramp and x[v] >= merge_start_x - control_zone_m and x[v] < merge_start_x
        forced = (on_ramp and x[v] >= merge_start_x) or approaching
        heading = LEFT if forced else (lateral[v] if cav[v] else 0)
        away[v] = LEFT if lane[v] == RIGHT_LANE else RIGHT
        if heading != 0:
            ego[m], direction[m], mandatory[m], can_change_now[m] = v, heading, forced, not approaching
            m += 1
    for k in range(m + n):
        v = ego[k] if k < m else k - m
        target = lane[v] + direction[k] if k < m else lane[v] + away[v]
        gaps[0, k], gaps[1, k] = lane_neighbours(v, target, lane, x, length, sorted_keys, sorted_lane, order, rank,
                                                 found, k)
    for k in range(m + n):
        new_follower = found[1, k] if found[1, k] > 0 else 0
        v = ego[k] if k < m else k - m
        idm_speed[k], idm_gap[k], idm_leader_speed[k] = speed[new_follower], gaps[1, k], speed[v]
    for k in range(m):  # the partner within d_s (else vehicle 0, masked later) behind its ego
        f = found[1, k]
        fs = f if (f >= 0 and gaps[1, k] <= scan_range_m) else 0
        v = ego[k]
        virtual_gap = x[v] - length[v] - x[fs]  # [m]
        virtual_gap = virtual_gap if (virtual_gap != virtual_gap or virtual_gap > _MIN_SPACING) else _MIN_SPACING
        idm_speed[m + n + k], idm_gap[m + n + k], idm_leader_speed[m + n + k] = speed[fs], virtual_gap, speed[v]
    return m


@_jit
def situations(m, predicted, ego, mandatory, found, gaps, lane, x, speed, length, is_cav, own_leader,
               own_leader_gap, accel_lane_end_x, scan_range_m, follower, near, partner_cav, keeps_ego, escape,
               situation, flags):
    """`keeps_gaps` (s0 to the new leader and follower, MOBIL's Eq 4 for the new follower) of every row, each
    pair's partner within d_s, and its situation: `situation` [7, m] the ego speed, follower speed, rear gap,
    target front gap, target leader speed, current front gap, current leader speed, then the distance to
    the lane end; `flags` the follower can change."""
    n = x.shape[0]
    for k in range(m + n):
        rear = found[1, k] < 0 or (gaps[1, k] > _MIN_GAP and predicted[k] > -_SAFE_DECEL)
        keeps = rear and gaps[0, k] > _MIN_GAP
        if k < m:
            keeps_ego[k] = keeps
        else:
            v = k - m
            escape[v] = keeps and (lane[v] == RIGHT_LANE or lane[v] == LEFT_LANE)  # safe now, from a mainline lane
    for k in range(m):
        v, f = ego[k], found[1, k]
        close = f >= 0 and gaps[1, k] <= scan_range_m  # a partner within d_s
        near[k] = close
        follower[k] = f if close else -1
        fs = f if close else 0
        partner_cav[k] = close and is_cav[fs]
        flags[k] = escape[fs] and partner_cav[k]
        target_leader, current_leader = found[0, k], own_leader[v]
        situation[0, k] = speed[v]
        situation[1, k] = speed[fs] if close else speed[v]
        situation[2, k] = gaps[1, k] if close else np.inf
        situation[3, k] = gaps[0, k]
        situation[4, k] = speed[target_leader] if target_leader >= 0 else 0.0
        situation[5, k] = own_leader_gap[v]
        situation[6, k] = speed[current_leader] if current_leader >= 0 else 0.0
        situation[7, k] = accel_lane_end_x - x[v] if mandatory[k] else np.inf

