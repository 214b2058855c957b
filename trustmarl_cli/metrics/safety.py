"""Surrogate safety measures: time to collision and the post-encroachment estimate (docs/metrics.md).

Pure functions over gaps and speeds. SUMO's SSM device logs no encounter on this
network with the 1.28 wheels (docs/decisions.md), so TTC and PET are computed here.
"""

from __future__ import annotations

import numpy as np

from trustmarl_cli.traffic.human_driver import RoadState
from trustmarl_cli.metrics.zone import MERGE_ZONE_UPSTREAM_M
from trustmarl_cli.traffic.neighbors import LaneNeighbors


def time_to_reach(gap_m: float, speed_mps: float) -> float:
    """Time to cover a gap at the current speed [s]; inf when (nearly) standing."""
    return max(gap_m, 0.0) / speed_mps if speed_mps > 0.1 else np.inf


def closing_ttc(gap_m: float, follower_speed_mps: float, leader_speed_mps: float) -> float:
    """Time to collision at constant speeds [s]; inf when the follower is not closing in."""
    closing = follower_speed_mps - leader_speed_mps
    return max(gap_m, 0.0) / closing if closing > 1e-6 else np.inf


def ttc_zone_bounds(road: RoadState, exit_length_m: float) -> tuple[float, float]:
    """Corridor x [m] from MERGE_ZONE_UPSTREAM_M before the acceleration lane to `exit_length_m` after it."""
    return road.merge_start_x - MERGE_ZONE_UPSTREAM_M, road.accel_lane_end_x + exit_length_m


def in_merge_zone(road: RoadState, exit_length_m: float) -> np.ndarray:
    """Vehicles inside `ttc_zone_bounds`."""
    start, end = ttc_zone_bounds(road, exit_length_m)
    return (road.x >= start) & (road.x <= end)


def merge_zone_ttc(road: RoadState, own: LaneNeighbors, exit_length_m: float) -> np.ndarray:
    """Time to collision with the own-lane leader inside the merge zone [s]; inf elsewhere or when not closing."""
    leader_speed = np.where(own.leader >= 0, road.speed[np.maximum(own.leader, 0)], np.inf)
    closing = road.speed - leader_speed
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(in_merge_zone(road, exit_length_m) & (closing > 1e-6),
                        np.maximum(own.leader_gap, 0.0) / closing, np.inf)
