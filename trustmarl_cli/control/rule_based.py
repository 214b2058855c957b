"""`rule-based`: fixed-rule cooperative merging after Zhang, Zhuang and Zhu (paper ref [56]).

The rules, as implemented (docs/decisions.md, 'Rule-based baseline'):

1. Control zone: the last CONTROL_ZONE_M before the acceleration lane, on the
   ramp and on the right mainline lane, plus the acceleration lane itself.
2. Virtual mapping: ramp vehicles are projected onto the right mainline lane
   at the same distance to the merge; the corridor x already is that axis.
3. First come, first served: every vehicle in the zone (CAV or human) joins
   one merging sequence in the order it entered the zone.
4. Each CAV in the zone follows its sequence predecessor as a virtual leader
   with IDM (Eqs 1-2), braking at most MAX_COOPERATIVE_DECEL; a mainline CAV
   thereby opens the gap its ramp predecessor will merge into, and a ramp CAV
   slots in behind a mainline predecessor.
5. A ramp CAV on the acceleration lane merges as soon as its predecessor is
   no longer behind it on the mainline and the merge is safe for the new
   follower (MOBIL's safety criterion, Eq 4).
6. A missed slot is given up: a predecessor behind the CAV in its own lane, or
   more than MISSED_SLOT_M behind it in the other merging lane, can no longer
   take the place ahead of it; the CAV then neither brakes for it nor (on the
   acceleration lane) waits for it, and merges by gap acceptance alone.
7. Outside the zone a CAV drives as the nominal human model: IDM and MOBIL.
"""

from __future__ import annotations

import numpy as np

from trustmarl_cli.control.base import Actions, TrafficState
from trustmarl_cli.control.params import EpisodeParams
from trustmarl_cli.traffic import idm, mobil
from trustmarl_cli.traffic.human_driver import (
    ACCEL_LANE,
    ENCOUNTER_BEHIND_M,
    LEFT,
    RIGHT_LANE,
    lane_change_allowed,
    new_follower_accel_after,
)

CONTROL_ZONE_M = 300.0  # length of the control zone upstream of the acceleration lane [m]
# At most b (Table 2), what SUMO's followers assume a leader may brake: a 1 s command of 3 m/s^2
# gave 17 rear-end collisions in a 5 h episode at 900 veh/h and 100 % CAVs.
MAX_COOPERATIVE_DECEL = idm.COMFORT_DECEL  # strongest braking a CAV accepts to open a gap [m/s^2]
# A predecessor farther behind than this has missed its slot. It is the reach of the most cooperative
# human driver (a merger up to 10 m behind still competes for its gap); letting a vehicle that far behind
# pass at equal speeds takes about 5 s at b and 7 m/s of speed (10 m + length + s0 of relative travel).
MISSED_SLOT_M = ENCOUNTER_BEHIND_M  # farthest a sequence predecessor may be behind and keep its slot [m]
NEVER = np.inf  # zone-entry time of a vehicle not (yet) in the zone [s]


def in_control_zone(state: TrafficState) -> np.ndarray:
    road = state.road
    on_merging_lanes = (road.lane == ACCEL_LANE) | (road.lane == RIGHT_LANE)
    return on_merging_lanes & (road.x >= road.merge_start_x - CONTROL_ZONE_M) & (road.x < road.accel_lane_end_x)


def sequence_predecessor(entry_time: np.ndarray, x: np.ndarray, member: np.ndarray) -> np.ndarray:
    """Index of the vehicle just before each member in first-come-first-served order (-1 for the first).

    Ties in entry time are broken by position: the vehicle farther ahead goes first.
    """
    n = x.size
    predecessor = np.full(n, -1, dtype=np.int64)
    who = np.flatnonzero(member)
    if who.size < 2:
        return predecessor
    order = who[np.lexsort((-x[who], entry_time[who]))]
    predecessor[order[1:]] = order[:-1]
    return predecessor


def slot_missed(lane: np.ndarray, x: np.ndarray, predecessor: np.ndarray) -> np.ndarray:
    """Has each vehicle's predecessor missed the slot ahead of it (False where there is no predecessor)?

    Behind in the same lane it can never pass; more than MISSED_SLOT_M behind (front bumpers) in the
    other merging lane the vehicle could only let it in by braking far below the traffic around it.
    Holding such a slot is what jams the merge near capacity (docs/decisions.md, 'Rule-based baseline').
    """
    p = np.maximum(predecessor, 0)
    behind = x[p] - x  # < 0: the predecessor is behind [m]
    same_lane = lane[p] == lane
    return (predecessor >= 0) & (((behind < 0) & same_lane) | (behind < -MISSED_SLOT_M))


class RuleBasedController:
    """Virtual-vehicle mapping with FCFS sequencing (ref [56])."""

    def __init__(self) -> None:
        self._entry_time = np.full(0, NEVER)

    def reset(self, seed: int, params: EpisodeParams) -> None:
        self._entry_time = np.full(0, NEVER)

    def _zone_entry_times(self, state: TrafficState, zone: np.ndarray) -> np.ndarray:
        """Remember, per vehicle slot, when it first entered the zone."""
        if state.slot.size and state.slot.max() >= self._entry_time.size:
            grown = np.full(2 * (state.slot.max() + 1), NEVER)
            grown[: self._entry_time.size] = self._entry_time
            self._entry_time = grown
        entry = self._entry_time[state.slot]
        first_time = zone & np.isinf(entry)
        entry = np.where(first_time, state.time_s, entry)
        self._entry_time[state.slot] = np.where(zone, entry, self._entry_time[state.slot])
        return np.where(zone, entry, NEVER)

    def act(self, state: TrafficState, cav_index: np.ndarray) -> Actions:
        road, params = state.road, state.params
        zone = in_control_zone(state)
        entry = self._zone_entry_times(state, zone)
        pred = sequence_predecessor(entry, road.x, zone)

        has_pred = (pred >= 0) & ~slot_missed(road.lane, road.x, pred)
        p = np.maximum(pred, 0)
        virtual_gap = np.maximum(road.x[p] - road.length[p] - road.x, idm.MIN_SPACING)
        virtual_accel = idm.idm_acceleration(
            road.speed, virtual_gap, road.speed[p],
            desired_speed=params.desired_speed, time_headway=params.time_headway, max_accel=params.max_accel,
        )
        follows_virtual = zone & has_pred & (pred != state.human.own.leader)
        cooperative_accel = np.maximum(virtual_accel, -MAX_COOPERATIVE_DECEL)
        # Command only where the virtual leader binds; elsewhere SUMO's IDM follows the real leader.
        binding = follows_virtual & (cooperative_accel < state.human.car_following_accel)
        accel = np.where(binding, cooperative_accel, np.nan)

        lateral = state.human.lateral.copy()
        can_merge = lane_change_allowed(road, LEFT) & (road.lane == ACCEL_LANE)
        target = road.index.neighbors(road.lane + 1)
        safe = mobil.is_safe(new_follower_accel_after(road, params, target)) & (target.leader_gap > idm.MIN_GAP)
        predecessor_clear = ~has_pred | (road.x[p] > road.x) | (road.lane[p] != RIGHT_LANE)
        merge_now = can_merge & safe & predecessor_clear & (target.follower_gap > idm.MIN_GAP)
        lateral = np.where(can_merge, np.where(merge_now, LEFT, 0), lateral).astype(np.int8)
        return Actions(accel=accel[cav_index], lateral=lateral[cav_index])
