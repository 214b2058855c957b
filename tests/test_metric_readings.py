"""Pure tests of the jerk, merge-zone and delay formulas (docs/metrics.md)."""

import re
from pathlib import Path

import numpy as np
import pytest

from trustmarl_cli.metrics.recorder import VehicleRecorder, interval_share_in_zone
from trustmarl_cli.metrics.schema import EPISODES_SCHEMA, VEHICLES_SCHEMA
from trustmarl_cli.metrics.zone import RouteGeometry, free_flow_time_s, merge_zone_bounds
from trustmarl_cli.sim.network import build_network, read_lane_geometry
from trustmarl_cli.spec import GeometrySpec

STEP_S = 0.1


def test_interval_share_in_zone():
    share = interval_share_in_zone(
        x_start=np.array([0.0, 90.0, 110.0, 190.0, 50.0, 150.0, 150.0, 300.0]),
        x_end=np.array([50.0, 110.0, 130.0, 210.0, 250.0, 150.0, 300.0, 300.0]),
        zone_start_m=100.0, zone_end_m=200.0,
    )
    # before; entering halfway; inside; leaving halfway; spanning the zone (100 of 200 m);
    # standing inside; leaving (50 of 150 m); standing outside
    np.testing.assert_allclose(share, [0.0, 0.5, 1.0, 0.5, 0.5, 1.0, 1 / 3, 0.0])


def _drive(recorder, slots, accel_rows, positions, zone):
    """Feed 10 steps of accelerations per row, then a decision step at the given positions."""
    for accel, x in zip(accel_rows, positions):
        for a in accel:
            recorder.record_accelerations(slots, np.asarray(a, dtype=float))
        recorder.record_zone(slots, np.asarray(x, dtype=float), *zone)


def test_recorder_rms_and_merge_zone_jerk():
    recorder = VehicleRecorder(STEP_S)
    recorder.reserve(2)
    slots = np.array([0, 1])
    zone = (100.0, 200.0)
    # Vehicle 0 alternates its acceleration by 0.1 m/s^2 every step (|jerk| 1 m/s^3) in the first
    # interval, back to 0 at the start of the second, then holds it: 10 changes of 0.1 m/s^2.
    # Vehicle 1 has one pulse of 0.5 m/s^2 for one step: 2 changes of 0.5 m/s^2 (|jerk| 5 m/s^3).
    first = [[0.1 * (k % 2), 0.5 * (k == 5)] for k in range(10)]
    second = [[0.0, 0.0]] * 10
    # Vehicle 0 is in the zone for the first interval only (at 120 m and 180 m), then leaves it
    # halfway through the second one (180 -> 220 m). Vehicle 1 stays far upstream.
    _drive(recorder, slots, [first, second], [[120.0, 0.0], [180.0, 10.0]], zone)
    _drive(recorder, slots, [[[0.0, 0.0]] * 10], [[220.0, 20.0]], zone)
    mean = recorder.mean_abs_jerk(2)
    rms = recorder.rms_jerk(2)
    assert mean[0] == pytest.approx(10 * 1.0 / 30)  # over 30 steps of 0.1 s
    assert rms[0] == pytest.approx(np.sqrt(10 * 1.0 / 30))
    assert mean[1] == pytest.approx(2 * 5.0 / 30) and rms[1] == pytest.approx(np.sqrt(2 * 25.0 / 30))
    assert rms[1] > 3 * mean[1]  # RMS weighs a rare sharp change far more than mean |jerk| does
    assert np.all(rms >= mean)
    zone_mean, zone_rms = recorder.merge_zone_jerk(2)
    time_in_zone = recorder.merge_zone_time_s(2)
    # Vehicle 0: the samples before its first decision step count because it is in the zone then,
    # the second interval counts fully, the third (leaving halfway, no jerk) by half: 25 steps.
    assert time_in_zone[0] == pytest.approx(1.0 + 1.0 + 0.5)
    assert zone_mean[0] == pytest.approx(10 * 1.0 / 25) and zone_rms[0] == pytest.approx(np.sqrt(10 * 1.0 / 25))
    # Vehicle 1 never entered the zone: no time in it, and its merge-zone jerk is undefined (NaN), not 0.
    assert time_in_zone[1] == 0.0
    assert np.isnan(zone_mean[1]) and np.isnan(zone_rms[1])


def test_merge_zone_bounds_follow_the_geometry():
    geometry = GeometrySpec(merge_position_m=600, accel_lane_length_m=250, merge_exit_length_m=200,
                            mainline_length_m=1500, ramp_length_m=300)
    assert merge_zone_bounds(geometry) == (500.0, 1050.0)


def test_free_flow_time_caps_the_desired_speed_by_each_lane_limit():
    routes = RouteGeometry(upstream_m=5000.0, ramp_m=500.0, shared_m=5000.0, mainline_speed_mps=33.3,
                           ramp_speed_mps=22.2, vehicle_length_m=5.0)
    time_s = free_flow_time_s(np.array([30.0, 35.0, 30.0, 20.0]), np.array([False, False, True, True]), routes)
    np.testing.assert_allclose(time_s, [
        4995.0 / 30.0 + 5000.0 / 30.0,  # mainline, below the limit
        4995.0 / 33.3 + 5000.0 / 33.3,  # mainline, capped at 33.3 m/s
        495.0 / 22.2 + 5000.0 / 30.0,  # ramp part at the ramp limit, then its own speed
        495.0 / 20.0 + 5000.0 / 20.0,  # slower than both limits
    ])


def test_route_lengths_come_from_the_built_network():
    geometry = GeometrySpec(mainline_length_m=1500, merge_position_m=600, ramp_length_m=300)
    routes = RouteGeometry.from_lanes(read_lane_geometry(build_network(geometry)), geometry)
    assert routes.upstream_m == pytest.approx(600.0, abs=1.0)
    assert routes.ramp_m == pytest.approx(300.0, abs=1.0)
    assert routes.shared_m == pytest.approx(900.0, abs=1.0)
    assert (routes.mainline_speed_mps, routes.ramp_speed_mps) == (33.3, 22.2)


@pytest.mark.parametrize("schema", [EPISODES_SCHEMA, VEHICLES_SCHEMA], ids=["episodes", "vehicles"])
def test_every_column_is_documented(schema):
    documented = set(re.findall(r"`([a-z0-9_]+)`", (Path(__file__).parents[1] / "docs" / "metrics.md").read_text()))
    assert [name for name in schema.names if name not in documented] == []
