"""The human driver model, vectorized over every vehicle at a decision step.

IDM (Eqs 1-2) for car following; MOBIL (Eqs 3-4) for lane changes, with the
end of the acceleration lane as a standing obstacle so that the mandatory
merge falls out of the same criteria (Kesting et al. [48]); and the
yielding style of each driver towards vehicles merging from the ramp.

Corridor lanes: 0 is the ramp and its acceleration lane, 1 the right and 2 the
left mainline lane. Everything here is pure: arrays in, decisions out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trustmarl_cli.traffic import idm, mobil
from trustmarl_cli.traffic.neighbors import NO_VEHICLE, LaneIndex, LaneNeighbors

ACCEL_LANE = 0  # corridor lane of the ramp and acceleration lane
RIGHT_LANE = 1
LEFT_LANE = 2
KEEP, LEFT, RIGHT = 0, 1, -1  # lateral decisions
YIELD_HORIZON_M = 100.0  # a merger farther ahead than this is not yet an interaction [m]
MERGER_APPROACH_M = 50.0  # ramp vehicles this close to the acceleration lane count as mergers [m]
# Yielding brakes at most b: SUMO's followers keep gaps assuming their leader brakes no harder than its
# decel (b), and a 1 s command harder than that produced rear-end collisions.
YIELD_MAX_DECEL = idm.COMFORT_DECEL  # yielding drivers brake at most this hard to open a gap [m/s^2]
GAP_CLOSING_HEADWAY = 0.6  # time headway an aggressive driver adopts to deny a merger the gap [s]
GAP_CLOSING_HORIZON_M = 40.0  # aggressive drivers close gaps to mergers at most this far ahead [m]
ENCOUNTER_BEHIND_M = 10.0  # a merger this far behind a right-lane driver still competes for its gap [m]


@dataclass(frozen=True)
class RoadState:
    """Every vehicle at one decision step (one row per vehicle)."""

    lane: np.ndarray  # corridor lane, int
    x: np.ndarray  # corridor position of the front bumper [m]
    speed: np.ndarray  # [m/s]
    length: np.ndarray  # [m]
    merge_start_x: float  # start of the acceleration lane [m]
    accel_lane_end_x: float  # end of the acceleration lane [m]
    index: LaneIndex  # the vehicles sorted by lane and position, for neighbour queries

    @staticmethod
    def build(lane, x, speed, length, merge_start_x: float, accel_lane_end_x: float) -> RoadState:
        lane = np.asarray(lane, dtype=np.int64)
        x = np.asarray(x, dtype=float)
        length = np.asarray(length, dtype=float)
        return RoadState(lane, x, np.asarray(speed, dtype=float), length, merge_start_x, accel_lane_end_x,
                         LaneIndex.build(lane, x, length))


@dataclass(frozen=True)
class DriverParams:
    """Per-vehicle parameters of the driver model (one row per vehicle)."""

    desired_speed: np.ndarray  # v_d [m/s]
    time_headway: np.ndarray  # T [s]
    max_accel: np.ndarray  # a [m/s^2]
    politeness: np.ndarray  # p [-]
    yield_from_m: np.ndarray  # yields to mergers at most this far behind [m]; NaN: never yields
    closes_gaps: np.ndarray  # bool


@dataclass(frozen=True)
class HumanDecisions:
    lateral: np.ndarray  # KEEP, LEFT or RIGHT
    accel_override: np.ndarray  # [m/s^2]; NaN leaves SUMO's IDM in charge
    car_following_accel: np.ndarray  # IDM towards the real leader or the lane-end obstacle [m/s^2]
    merge_encounter: np.ndarray  # bool: right-lane driver with a merger beside or ahead of it
    own: LaneNeighbors  # neighbours in the own lane, reused by controllers and metrics


def _idm(params: DriverParams, who, speed, gap, leader_speed, time_headway=None):
    """IDM with the parameters of vehicles `who` (None: every vehicle, in order)."""
    def pick(values):
        return values if who is None else values[who]

    return idm.idm_acceleration(
        speed, gap, leader_speed,
        desired_speed=pick(params.desired_speed),
        time_headway=pick(params.time_headway) if time_headway is None else time_headway,
        max_accel=pick(params.max_accel),
    )


def leader_speed(road: RoadState, leader: np.ndarray) -> np.ndarray:
    """Speed of each vehicle's leader [m/s]; 0 where there is none (its gap is then +inf)."""
    return np.where(leader >= 0, road.speed[leader], 0.0)


def with_lane_end_obstacle(road: RoadState, gap, leader_speed):
    """On the acceleration lane the lane end acts as a standing vehicle (Kesting et al. [48])."""
    on_accel_lane = road.lane == ACCEL_LANE
    obstacle_gap = road.accel_lane_end_x - road.x
    closer = on_accel_lane & (obstacle_gap < gap)
    return np.where(closer, obstacle_gap, gap), np.where(closer, 0.0, leader_speed)


def car_following(road: RoadState, params: DriverParams, own: LaneNeighbors) -> np.ndarray:
    """IDM acceleration of every vehicle towards its leader or the lane-end obstacle (Eqs 1-2)."""
    gap, ahead_speed = with_lane_end_obstacle(road, own.leader_gap, leader_speed(road, own.leader))
    return _idm(params, None, road.speed, gap, ahead_speed)


def mergers(road: RoadState) -> np.ndarray:
    """Vehicles on (or about to reach) the acceleration lane, still to merge."""
    return (road.lane == ACCEL_LANE) & (road.x >= road.merge_start_x - MERGER_APPROACH_M)


def yielding_accel(road: RoadState, params: DriverParams, cf_accel: np.ndarray, own: LaneNeighbors):
    """Accelerations of right-lane drivers that yield to, or close the gap on, a merger.

    Returns (accel, yields, closes, encounter): accel is NaN where the driver
    does neither; encounter marks every right-lane driver with a merger within
    ENCOUNTER_BEHIND_M behind to YIELD_HORIZON_M ahead, whatever its style.
    A yielding driver treats the merger as a virtual leader (IDM, braking at
    most YIELD_MAX_DECEL); an aggressive one shortens its headway to its real
    leader so the merger finds no gap.
    """
    n = road.x.size
    is_merger = mergers(road)
    if not is_merger.any():
        nothing = np.zeros(n, dtype=bool)
        return np.full(n, np.nan), nothing, nothing, nothing
    beside = road.index.neighbors(ACCEL_LANE)
    ahead = np.where((beside.leader >= 0) & is_merger[np.maximum(beside.leader, 0)], beside.leader, NO_VEHICLE)
    behind = np.where((beside.follower >= 0) & is_merger[np.maximum(beside.follower, 0)], beside.follower, NO_VEHICLE)
    near_merge = (road.lane == RIGHT_LANE) & (road.x >= road.merge_start_x - YIELD_HORIZON_M) & (
        road.x <= road.accel_lane_end_x
    )
    offset_ahead = np.where(ahead >= 0, road.x[ahead] - road.x, np.inf)
    offset_behind = np.where(behind >= 0, road.x[behind] - road.x, -np.inf)  # <= 0
    reach = params.yield_from_m  # NaN never yields
    with np.errstate(invalid="ignore"):
        yields_behind = near_merge & (behind >= 0) & (-offset_behind <= reach)
        yields_ahead = near_merge & (ahead >= 0) & (offset_ahead >= -reach) & (offset_ahead <= YIELD_HORIZON_M)
    encounter = near_merge & (
        ((behind >= 0) & (-offset_behind <= ENCOUNTER_BEHIND_M)) | ((ahead >= 0) & (offset_ahead <= YIELD_HORIZON_M))
    )
    target = np.where(yields_behind, behind, np.where(yields_ahead, ahead, NO_VEHICLE))
    yields = target >= 0
    safe_target = np.maximum(target, 0)
    virtual_gap = road.x[safe_target] - road.length[safe_target] - road.x
    virtual = _idm(params, None, road.speed, np.maximum(virtual_gap, idm.MIN_SPACING), road.speed[safe_target])
    yield_accel = np.maximum(virtual, -YIELD_MAX_DECEL)
    # Command only where the merger asks for less than the real leader does; elsewhere SUMO's own
    # IDM, updated every step, beats a value held for a whole decision interval.
    binding = yields & (yield_accel < cf_accel)

    closes = near_merge & params.closes_gaps & (ahead >= 0) & (offset_ahead <= GAP_CLOSING_HORIZON_M) & ~yields
    accel = np.full(n, np.nan)
    accel[binding] = yield_accel[binding]
    if closes.any():
        who = np.flatnonzero(closes)
        tight = _idm(params, who, road.speed[who], own.leader_gap[who], leader_speed(road, own.leader)[who],
                     time_headway=GAP_CLOSING_HEADWAY)
        accel[who] = np.minimum(params.max_accel[who], tight)
    return accel, yields, closes, encounter


def lane_change_direction(road: RoadState) -> np.ndarray:
    """The only lane change each vehicle may consider: LEFT, RIGHT or KEEP (none).

    Left from the right lane anywhere, or from the acceleration lane along it
    up to and including its end; right from the left lane. Nobody enters the
    acceleration lane from the mainline: it ends. With two mainline lanes no
    vehicle has two options, so MOBIL needs one pass.

    Lane 0 downstream of the merge start is the acceleration lane only (a dead
    end), so it has no upper bound: SUMO stops a merger that found no gap with
    its front bumper at the lane end, x = accel_lane_end_x, still on the lane
    and still to merge (docs/decisions/learning.md, 'A merger at the lane end').
    """
    on_accel_lane = (road.lane == ACCEL_LANE) & (road.x >= road.merge_start_x)
    left = (road.lane == RIGHT_LANE) | on_accel_lane
    return np.where(left, LEFT, np.where(road.lane == LEFT_LANE, RIGHT, KEEP)).astype(np.int8)


def lane_change_allowed(road: RoadState, direction: int) -> np.ndarray:
    return lane_change_direction(road) == direction


def new_follower_accel_after(road: RoadState, params: DriverParams, target: LaneNeighbors) -> np.ndarray:
    """IDM acceleration of the new follower once the ego is in front of it; 0 when there is none."""
    nf = np.maximum(target.follower, 0)
    after = _idm(params, nf, road.speed[nf], target.follower_gap, road.speed)
    return np.where(target.follower >= 0, after, 0.0)


def mobil_lateral(road: RoadState, params: DriverParams, own: LaneNeighbors, cf_accel: np.ndarray) -> np.ndarray:
    """MOBIL decision of every vehicle (Eqs 3-4); cf_accel is its current-lane acceleration."""
    direction = lane_change_direction(road)
    target = road.index.neighbors(road.lane + direction)
    ego_after = _idm(params, None, road.speed, target.leader_gap, leader_speed(road, target.leader))

    has_new = target.follower >= 0
    new_now = np.where(has_new, cf_accel[np.maximum(target.follower, 0)], 0.0)
    new_after = new_follower_accel_after(road, params, target)

    has_old = own.follower >= 0
    of = np.maximum(own.follower, 0)
    old_gap_after = np.where(own.leader >= 0, own.leader_gap + road.length + own.follower_gap, np.inf)
    old_now = np.where(has_old, cf_accel[of], 0.0)
    old_after = np.where(has_old, _idm(params, of, road.speed[of], old_gap_after, leader_speed(road, own.leader)), 0.0)

    gain = mobil.incentive(ego_after - cf_accel, new_after - new_now, old_after - old_now,
                           politeness=params.politeness)
    room = (target.leader_gap > 0) & (target.follower_gap > 0)
    wants = (direction != KEEP) & room & mobil.wants_change(gain, new_after)
    return np.where(_one_per_platoon(wants, gain, own), direction, KEEP).astype(np.int8)


def _one_per_platoon(wants: np.ndarray, gain: np.ndarray, own: LaneNeighbors) -> np.ndarray:
    """Of two consecutive vehicles that both want the same change, only the one with more to gain goes.

    MOBIL evaluates everyone on the same snapshot; without this a slow leader
    that moves aside out of politeness and the follower that wanted to pass
    it would both change, and meet again in the other lane.
    """
    score = np.where(wants, gain, -np.inf)
    leader_score = np.where(own.leader >= 0, score[np.maximum(own.leader, 0)], -np.inf)
    follower_score = np.where(own.follower >= 0, score[np.maximum(own.follower, 0)], -np.inf)
    return wants & (score > leader_score) & (score >= follower_score)


def human_decisions(road: RoadState, params: DriverParams) -> HumanDecisions:
    """What every vehicle would do if a human with these parameters drove it."""
    own = road.index.neighbors(road.lane)
    cf_accel = car_following(road, params, own)
    accel, yields, _, encounter = yielding_accel(road, params, cf_accel, own)
    # A yielding driver also weighs its virtual leader when it considers moving left (courtesy change).
    current_lane_accel = np.where(yields, np.fmin(accel, cf_accel), cf_accel)
    lateral = mobil_lateral(road, params, own, current_lane_accel)
    return HumanDecisions(lateral=lateral, accel_override=accel, car_following_accel=cf_accel,
                          merge_encounter=encounter, own=own)
