"""`VehicleRecorder.buffer_readings` (a block of steps folded at once) against its per-step reference.

The reference is what the stepper did at every 0.1 s step before issue 17: hold the missing readings
(`held_accelerations` with `last_accelerations`, which flushes the sums) and `record_accelerations`. The
buffered path must give the same jerk sums bit for bit, through active-set changes, missing readings,
blocks longer than the buffer and every read that flushes in between (the zone credit at decision steps,
`jerk_totals`, `last_accelerations`).
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings, strategies as st

from trustmarl_cli.metrics.recorder import READINGS_BLOCK, VehicleRecorder, held_accelerations
from trustmarl_cli.sim.session import INVALID_READING

from recorder_checks import assert_same_arrays, empty_recorders

ARRAYS = ("prev_accel", "has_prev", "jerk_sum", "jerk_count", "jerk_sq_sum", "zone_jerk_sum", "zone_jerk_sq_sum",
          "zone_steps")
ZONE = (100.0, 200.0)  # merge zone on the corridor axis [m]


def _reference_step(recorder: VehicleRecorder, slots: np.ndarray, raw: np.ndarray) -> np.ndarray:
    held = raw
    if raw.size and raw.min() <= INVALID_READING:
        held = held_accelerations(raw, recorder.last_accelerations(slots))
    recorder.record_accelerations(slots, held)
    return held


reading = st.one_of(st.floats(-4.0, 1.5, allow_nan=False, width=64), st.sampled_from([0.0, -0.0, 1e-300]),
                    st.just(INVALID_READING))
event = st.sampled_from(["step"] * 8 + ["new active set", "decision", "jerk totals", "last readings"])


@settings(max_examples=300, deadline=None)
@given(st.data())
def test_buffered_readings_equal_the_per_step_reference_bit_for_bit(data):
    pool = 12
    reference, buffered = empty_recorders(pool)
    slots = np.array(sorted(data.draw(st.sets(st.integers(0, pool - 1), min_size=1))), dtype=np.int64)
    stepped = False
    for kind in data.draw(st.lists(event, min_size=1, max_size=3 * READINGS_BLOCK + 10)):
        if kind == "new active set":
            slots = np.array(sorted(data.draw(st.sets(st.integers(0, pool - 1), min_size=1))), dtype=np.int64)
            stepped = False
        elif kind == "step" or not stepped:
            raw = np.array(data.draw(st.lists(reading, min_size=slots.size, max_size=slots.size)))
            held = _reference_step(reference, slots, raw)
            buffered.buffer_readings(slots, raw.copy())
            stepped = True
            assert np.array_equal(buffered.latest_accelerations(), held)
        elif kind == "decision":
            x = np.array(data.draw(st.lists(st.floats(0.0, 300.0), min_size=slots.size, max_size=slots.size)))
            reference.record_zone(slots, x, *ZONE)
            buffered.record_zone(slots, x, *ZONE)
        elif kind == "jerk totals":
            for got, want in zip(buffered.jerk_totals(slots), reference.jerk_totals(slots)):
                assert np.array_equal(got, want)
        else:
            assert np.array_equal(buffered.last_accelerations(slots), reference.last_accelerations(slots))
    assert np.array_equal(buffered.rms_jerk(pool), reference.rms_jerk(pool), equal_nan=True)
    assert_same_arrays(buffered, reference, ARRAYS)


def test_a_block_of_steps_adds_its_changes_in_step_order():
    """Pairwise summation would round 1 + 1e-16 + 1e-16 + ... differently (1 + 1.4e-15, where step by step
    every 1e-16 is lost at 1): the fold must add step by step."""
    reference, buffered = VehicleRecorder(1.0), VehicleRecorder(1.0)
    slots = np.array([0])
    for recorder in (reference, buffered):
        recorder.reserve(1)
    readings = [1.0, 0.0] + [1e-16 * (k % 2 == 0) for k in range(READINGS_BLOCK - 2)]  # changes 1, 1e-16, ...
    for value in readings:
        reference.record_accelerations(slots, np.array([value]))
        buffered.buffer_readings(slots, np.array([value]))
    assert reference.mean_abs_jerk(1)[0] == 1.0 / len(readings)  # each 1e-16 lost, as added at its step
    assert buffered.mean_abs_jerk(1)[0] == reference.mean_abs_jerk(1)[0]
    assert buffered.rms_jerk(1)[0] == reference.rms_jerk(1)[0]
    assert buffered.jerk_count[0] == len(readings)


def test_latest_readings_hold_a_missing_one_at_its_last_value():
    recorder = VehicleRecorder(0.1)
    recorder.reserve(2)
    slots = np.array([0, 1])
    recorder.buffer_readings(slots, np.array([0.3, -0.4]))
    recorder.buffer_readings(slots, np.array([0.5, INVALID_READING]))
    assert recorder.latest_accelerations().tolist() == [0.5, -0.4]
    recorder.buffer_readings(slots, np.array([0.5, -0.4]))
    assert recorder.rms_jerk(2)[1] == 0.0  # the held reading added no jerk
