"""`VehicleRecorder.record_decision_step` (one compiled pass) against the four calls it replaces.

The reference is what the stepper did at each decision step before: `record_lanes`, `record_zone`,
`record_ttc(merge_zone_ttc(...))` and `record_encounters`. Over random decision steps, with jerk readings
buffered in between, both recorders must hold the same arrays bit for bit (dtype, NaN and the sign of zero).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from trustmarl_cli.metrics.recorder import VehicleRecorder
from trustmarl_cli.metrics.safety import merge_zone_ttc, ttc_zone_bounds
from trustmarl_cli.traffic.human_driver import RoadState
from trustmarl_cli.traffic.neighbors import LaneNeighbors

from recorder_checks import assert_same_arrays, empty_recorders

ARRAYS = ("last_lane", "lane_changes", "jerk_sum", "jerk_sq_sum", "jerk_count", "zone_jerk_sum",
          "zone_jerk_sq_sum", "zone_steps", "_zone_last_x", "_zone_last_sum", "_zone_last_sq", "_zone_last_count",
          "min_ttc_s", "merge_encounters", "yields")
ZONE = (0.0, 400.0)  # merge zone on the corridor axis [m]
MERGE_START_M, ACCEL_LANE_END_M, EXIT_M = 250.0, 500.0, 60.0  # the TTC zone is 150-560 m

# The boundaries: the zones' ends, a move of exactly 1e-9 m across the zone's start (no move at or below it), a
# closing speed of exactly 1e-6 m/s over a standing leader (no TTC at or below it).
position = st.one_of(st.floats(-50.0, 700.0, allow_nan=False),
                     st.sampled_from([ZONE[0], ZONE[1], 150.0, 560.0, -5e-10, 5e-10]))
speed = st.one_of(st.floats(0.0, 35.0, allow_nan=False), st.sampled_from([0.0, 1e-6]))
gap = st.one_of(st.floats(-3.0, 200.0, allow_nan=False), st.just(-0.0), st.just(0.0))
acceleration = st.floats(-4.0, 1.5, allow_nan=False)


def _decision(data, slots: np.ndarray, x_before: dict[int, float]) -> dict:
    n = slots.size
    # Some vehicles stand still (moved = 0) and some come back to the x of their last decision step.
    x = np.array([data.draw(st.one_of(position, st.just(x_before.get(int(s), 0.0)))) for s in slots])
    leader = np.array([data.draw(st.integers(-1, n - 1)) for _ in range(n)], dtype=np.int64)
    leader_gap = np.array([data.draw(gap) if k >= 0 else np.inf for k in leader])
    return {
        "corridor": np.array(data.draw(st.lists(st.integers(-1, 2), min_size=n, max_size=n)), dtype=np.int8),
        "x": x,
        "speed": np.array(data.draw(st.lists(speed, min_size=n, max_size=n))),
        "own": LaneNeighbors(leader, leader_gap, np.full(n, -1, dtype=np.int64), np.full(n, np.inf)),
        "encounter": np.array(data.draw(st.lists(st.booleans(), min_size=n, max_size=n)), dtype=bool),
        "accel": np.array(data.draw(st.lists(acceleration, min_size=n, max_size=n))),
        "following": np.array(data.draw(st.lists(acceleration, min_size=n, max_size=n))),
    }


def _reference(recorder: VehicleRecorder, slots: np.ndarray, step: dict) -> None:
    recorder.record_lanes(slots, step["corridor"])
    recorder.record_zone(slots, step["x"], *ZONE)
    road = RoadState.build(np.maximum(step["corridor"], 0), step["x"], step["speed"], np.full(slots.size, 5.0),
                           MERGE_START_M, ACCEL_LANE_END_M)
    recorder.record_ttc(slots, merge_zone_ttc(road, step["own"], EXIT_M))
    recorder.record_encounters(slots, step["encounter"], step["accel"], step["following"])


def _fused(recorder: VehicleRecorder, slots: np.ndarray, step: dict) -> None:
    road = RoadState.build(np.maximum(step["corridor"], 0), step["x"], step["speed"], np.full(slots.size, 5.0),
                           MERGE_START_M, ACCEL_LANE_END_M)
    own = step["own"]
    recorder.record_decision_step(slots, step["corridor"], road.x, ZONE, road.speed, own.leader, own.leader_gap,
                                  ttc_zone_bounds(road, EXIT_M), step["encounter"], step["accel"], step["following"])


@pytest.mark.filterwarnings("ignore:overflow encountered")  # the reference divides where it then keeps inf
@settings(max_examples=300, deadline=None)
@given(st.data())
def test_the_fused_decision_step_equals_the_four_reference_calls_bit_for_bit(data):
    pool = 10
    reference, fused = empty_recorders(pool)
    x_before: dict[int, float] = {}
    for _ in range(data.draw(st.integers(1, 6))):
        slots = np.array(sorted(data.draw(st.sets(st.integers(0, pool - 1), min_size=1))), dtype=np.int64)
        for _ in range(data.draw(st.integers(0, 12))):  # jerk readings between decision steps
            raw = np.array(data.draw(st.lists(acceleration, min_size=slots.size, max_size=slots.size)))
            reference.buffer_readings(slots, raw.copy())
            fused.buffer_readings(slots, raw.copy())
        step = _decision(data, slots, x_before)
        _reference(reference, slots, step)
        _fused(fused, slots, step)
        x_before.update(zip(slots.tolist(), step["x"].tolist()))
    reference._flush()
    fused._flush()
    assert_same_arrays(fused, reference, ARRAYS)


def test_a_closing_vehicle_in_the_zone_gets_its_ttc_and_one_outside_does_not():
    recorder = VehicleRecorder(0.1)
    recorder.reserve(3)
    slots = np.arange(3)
    # vehicle 0 closes in on vehicle 1 by 5 m/s from 20 m inside the TTC zone; vehicle 2 closes in outside it
    step = {"corridor": np.array([1, 1, 1], dtype=np.int8), "x": np.array([300.0, 325.0, 650.0]),
            "speed": np.array([25.0, 20.0, 30.0]),
            "own": LaneNeighbors(np.array([1, -1, 1]), np.array([20.0, np.inf, 5.0]), np.full(3, -1), np.full(3, np.inf)),
            "encounter": np.array([True, False, False]), "accel": np.array([-1.0, 0.0, 0.0]),
            "following": np.array([0.5, 0.0, 0.0])}
    _fused(recorder, slots, step)
    assert recorder.min_ttc_s.tolist() == [4.0, np.inf, np.inf]
    assert recorder.merge_encounters.tolist() == [1, 0, 0] and recorder.yields.tolist() == [1, 0, 0]
