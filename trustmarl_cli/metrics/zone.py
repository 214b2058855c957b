"""The merge zone and the free-flow reference of every trip: the geometry the time and jerk metrics use.

Pure functions of the scenario geometry and of the built network's lane
lengths; definitions in docs/metrics.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trustmarl_cli.sim.network import MAINLINE_EDGES, RAMP_EDGE, LaneGeometry
from trustmarl_cli.sim.scenario import VEHICLE_LENGTH_M
from trustmarl_cli.spec import GeometrySpec

MERGE_ZONE_UPSTREAM_M = 100.0  # the merge zone starts this far before the acceleration lane [m]


def merge_zone_bounds(geometry: GeometrySpec) -> tuple[float, float]:
    """Corridor x [m] of the merge zone: 100 m before the acceleration lane to the end of the exit stretch.

    The same zone as the TTC of `min_ttc_s`; ramp vehicles lie on the same axis
    (the ramp ends where the acceleration lane starts).
    """
    start = geometry.merge_position_m - MERGE_ZONE_UPSTREAM_M
    end = geometry.merge_position_m + geometry.accel_lane_length_m + geometry.merge_exit_length_m
    return start, end


@dataclass(frozen=True)
class RouteGeometry:
    """Lengths [m] and speed limits [m/s] of the two routes, as the built network has them."""

    upstream_m: float  # mainline route before the acceleration lane ("up")
    ramp_m: float  # ramp route before the acceleration lane ("ramp")
    shared_m: float  # common to both routes: acceleration-lane edge, exit stretch, downstream ("merge" .. "down")
    mainline_speed_mps: float
    ramp_speed_mps: float
    vehicle_length_m: float

    @staticmethod
    def from_lanes(lanes: dict[str, LaneGeometry], geometry: GeometrySpec) -> RouteGeometry:
        length = {lane.edge_id: lane.length_m for lane in lanes.values() if lane.index == 0}
        return RouteGeometry(
            upstream_m=length[MAINLINE_EDGES[0]],
            ramp_m=length[RAMP_EDGE],
            shared_m=sum(length[edge] for edge in MAINLINE_EDGES[1:]),
            mainline_speed_mps=geometry.mainline_speed_mps,
            ramp_speed_mps=geometry.ramp_speed_mps,
            vehicle_length_m=VEHICLE_LENGTH_M,
        )


def free_flow_time_s(desired_speed_mps: np.ndarray, is_ramp: np.ndarray, routes: RouteGeometry) -> np.ndarray:
    """Trip time [s] at the driver's own desired speed, capped by each lane's speed limit.

    A vehicle departs with its rear at the start of the first edge (SUMO
    `departPos="base"`, so its front is one vehicle length in) and arrives when
    its front reaches the end of the route: it covers the first edge less one
    length, then the shared edges. The first edge is the ramp (limit
    `ramp_speed_mps`) or the upstream mainline; the shared edges have the
    mainline limit. SUMO drives at min(v_d, limit) (speedFactor 1), so the time
    is each part's length over that speed; the acceleration from the ramp limit
    to v_d is not part of the reference, so it shows as delay (docs/metrics.md).
    """
    v_d = np.asarray(desired_speed_mps, dtype=float)
    ramp = np.asarray(is_ramp, dtype=bool)
    first_m = np.where(ramp, routes.ramp_m, routes.upstream_m) - routes.vehicle_length_m
    first_speed = np.minimum(v_d, np.where(ramp, routes.ramp_speed_mps, routes.mainline_speed_mps))
    return first_m / first_speed + routes.shared_m / np.minimum(v_d, routes.mainline_speed_mps)
