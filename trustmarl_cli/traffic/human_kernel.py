"""The human driver model of `human_driver.human_decisions`, fused into one kernel per decision step.

Same equations, same results bit for bit (tests/test_human_kernel.py), far
fewer numpy calls (docs/decisions/speed.md, 'The fused human-model kernel'):

- one neighbour query for the three lanes every vehicle needs (its own, the
  one MOBIL may move it to, and the acceleration lane beside it), stacked
  into 3n rows;
- one IDM evaluation (Eqs 1-2) for the six (vehicle, scenario) pairs the
  model needs, stacked into 6n rows: car following, the virtual leader of a
  yielding driver, the short headway of a gap-closing one, and the ego, new
  follower and old follower after a lane change (MOBIL, Eqs 3-4);
- masks instead of branches and subsets: a value computed for a vehicle it
  does not apply to is discarded by the same mask that discards it in the
  reference. Indices of NO_VEHICLE (-1) then read the last vehicle; every such
  read is masked, as the reference's max(index, 0) reads are.

`human_driver` keeps the per-equation functions, the tested reference.
"""

from __future__ import annotations

import numpy as np

from trustmarl_cli.traffic import idm, mobil
from trustmarl_cli.traffic.human_driver import (
    ACCEL_LANE,
    ENCOUNTER_BEHIND_M,
    GAP_CLOSING_HEADWAY,
    GAP_CLOSING_HORIZON_M,
    KEEP,
    MERGER_APPROACH_M,
    RIGHT_LANE,
    YIELD_HORIZON_M,
    YIELD_MAX_DECEL,
    DriverParams,
    HumanDecisions,
    RoadState,
    lane_change_direction,
)
from trustmarl_cli.traffic.neighbors import NO_VEHICLE, LaneNeighbors

# Blocks of the stacked IDM evaluation, n rows each, in this order.
_CAR_FOLLOWING, _VIRTUAL, _TIGHT, _EGO_AFTER, _NEW_AFTER, _OLD_AFTER = range(6)


def human_decisions_fused(road: RoadState, params: DriverParams) -> HumanDecisions:
    """`human_driver.human_decisions`, computed in one pass (same HumanDecisions, bit for bit)."""
    n = road.x.size
    lane, x, speed, length = road.lane, road.x, road.speed, road.length
    repeated = np.arange(4 * n) % n  # 0..n-1, four times
    direction = lane_change_direction(road)

    # Who leads and follows each vehicle in its own lane, its MOBIL target lane and the acceleration lane.
    found = road.index.neighbors_of(repeated[:3 * n], np.concatenate([lane, lane + direction, np.zeros_like(lane)]))
    own = LaneNeighbors(found.leader[:n], found.leader_gap[:n], found.follower[:n], found.follower_gap[:n])
    target_leader_gap, target_follower, target_follower_gap = (
        found.leader_gap[n:2 * n], found.follower[n:2 * n], found.follower_gap[n:2 * n])
    ahead_speed = np.where(found.leader >= 0, speed[found.leader], 0.0)  # leader speed [m/s]; 0 when none
    own_leader_speed, target_leader_speed = ahead_speed[:n], ahead_speed[n:2 * n]

    # Car following: the lane end is a standing obstacle on the acceleration lane (Kesting et al. [48]).
    obstacle_gap = road.accel_lane_end_x - x  # [m]
    closer = (lane == ACCEL_LANE) & (obstacle_gap < own.leader_gap)
    cf_gap = np.where(closer, obstacle_gap, own.leader_gap)
    cf_leader_speed = np.where(closer, 0.0, own_leader_speed)

    # Mergers beside each vehicle: its leader and follower on the acceleration lane, if they are mergers.
    is_merger = (lane == ACCEL_LANE) & (x >= road.merge_start_x - MERGER_APPROACH_M)
    beside = np.concatenate([found.leader[2 * n:], found.follower[2 * n:]])
    merger = np.where((beside >= 0) & is_merger[beside], beside, NO_VEHICLE)
    ahead, behind = merger[:n], merger[n:]
    offset = x[merger] - np.concatenate([x, x])  # merger minus driver position [m]; read only where a merger is
    offset_ahead, offset_behind = offset[:n], offset[n:]
    near_merge = (lane == RIGHT_LANE) & (x >= road.merge_start_x - YIELD_HORIZON_M) & (x <= road.accel_lane_end_x)
    has_ahead, has_behind = near_merge & (ahead >= 0), near_merge & (behind >= 0)
    reach = params.yield_from_m  # [m]; NaN never yields
    ahead_in_horizon = has_ahead & (offset_ahead <= YIELD_HORIZON_M)
    with np.errstate(invalid="ignore"):
        yields_behind = has_behind & (-offset_behind <= reach)
        yields_ahead = ahead_in_horizon & (offset_ahead >= -reach)
    encounter = (has_behind & (-offset_behind <= ENCOUNTER_BEHIND_M)) | ahead_in_horizon
    yield_to = np.where(yields_behind, behind, np.where(yields_ahead, ahead, NO_VEHICLE))
    yields = yield_to >= 0
    virtual_gap = np.maximum(x[yield_to] - length[yield_to] - x, idm.MIN_SPACING)  # [m]

    # MOBIL's old follower closes up to the old leader once the ego has left (Eq 3).
    old_gap_after = np.where(own.leader >= 0, own.leader_gap + length + own.follower_gap, np.inf)  # [m]

    # Eqs 1-2 once for all six scenarios; rows of the new and old follower carry their own parameters.
    who = np.concatenate([repeated, target_follower, own.follower])
    time_headway = params.time_headway[who]
    time_headway[_TIGHT * n:(_TIGHT + 1) * n] = GAP_CLOSING_HEADWAY
    accel = idm.idm_acceleration(
        speed[who],
        np.concatenate([cf_gap, virtual_gap, own.leader_gap, target_leader_gap, target_follower_gap, old_gap_after]),
        np.concatenate([cf_leader_speed, speed[yield_to], own_leader_speed, target_leader_speed, speed,
                        own_leader_speed]),
        desired_speed=params.desired_speed[who], time_headway=time_headway, max_accel=params.max_accel[who],
    ).reshape(6, n)
    cf_accel = accel[_CAR_FOLLOWING]

    # Yielding: the merger as a virtual leader, braking at most YIELD_MAX_DECEL, commanded only where it
    # asks for less than the real leader; gap closing: the short headway, at most the driver's a.
    yield_accel = np.maximum(accel[_VIRTUAL], -YIELD_MAX_DECEL)
    binding = yields & (yield_accel < cf_accel)
    closes = has_ahead & params.closes_gaps & (offset_ahead <= GAP_CLOSING_HORIZON_M) & ~yields
    override = np.where(binding, yield_accel,
                        np.where(closes, np.minimum(params.max_accel, accel[_TIGHT]), np.nan))

    # MOBIL (Eqs 3-4); a yielding driver also weighs its virtual leader in its current-lane acceleration.
    current = np.where(yields, np.fmin(override, cf_accel), cf_accel)
    has_new, has_old = target_follower >= 0, own.follower >= 0
    followers_now = current[np.concatenate([target_follower, own.follower])]
    new_now = np.where(has_new, followers_now[:n], 0.0)
    old_now = np.where(has_old, followers_now[n:], 0.0)
    new_after = np.where(has_new, accel[_NEW_AFTER], 0.0)
    old_after = np.where(has_old, accel[_OLD_AFTER], 0.0)
    gain = mobil.incentive(accel[_EGO_AFTER] - current, new_after - new_now, old_after - old_now,
                           politeness=params.politeness)
    room = (target_leader_gap > 0) & (target_follower_gap > 0)
    wants = (direction != KEEP) & room & mobil.wants_change(gain, new_after)

    # One per platoon: of two consecutive vehicles wanting the same change, only the one with more to gain.
    score = np.where(wants, gain, -np.inf)
    platoon = np.concatenate([own.leader, own.follower])
    neighbour_score = np.where(platoon >= 0, score[platoon], -np.inf)
    goes = wants & (score > neighbour_score[:n]) & (score >= neighbour_score[n:])
    lateral = np.where(goes, direction, KEEP).astype(np.int8)
    return HumanDecisions(lateral=lateral, accel_override=override, car_following_accel=cf_accel,
                          merge_encounter=encounter, own=own)
