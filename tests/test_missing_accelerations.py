"""SUMO's invalid reading (-2^30 m/s^2, a vehicle in a collision or teleporting) is held, not recorded.

Raw, it entered the jerk sums (mean RMS jerk of 10^5-10^7 m/s^3 in near-capacity runs with collisions),
counted as a yield and reached the learned policies' observations (docs/metrics.md).
"""

from __future__ import annotations

import numpy as np

from trustmarl_cli.metrics.recorder import VehicleRecorder, held_accelerations
from trustmarl_cli.sim.session import INVALID_READING


def test_a_missing_reading_is_replaced_by_the_last_one_and_others_pass_through():
    accel = np.array([0.4, INVALID_READING, -1.2])
    held = held_accelerations(accel, last=np.array([9.0, -0.7, 9.0]))
    assert held.tolist() == [0.4, -0.7, -1.2]


def test_holding_adds_no_jerk_where_the_raw_reading_would_explode():
    slots = np.array([0, 1])
    recorder = VehicleRecorder(step_length_s=0.1)
    recorder.reserve(2)
    recorder.record_accelerations(slots, np.array([0.5, 0.0]))
    recorder.record_accelerations(slots, np.array([0.6, 0.0]))
    raw = np.array([0.6, INVALID_READING])
    recorder.record_accelerations(slots, held_accelerations(raw, recorder.last_accelerations(slots)))
    recorder.record_accelerations(slots, np.array([0.6, 0.0]))
    rms = recorder.rms_jerk(2)
    assert rms[1] == 0.0  # the held reading equals the last one: no change, no jerk
    assert 0.0 < rms[0] < 1.0  # 0.1 m/s^2 in 0.1 s once: about 0.5 m/s^3 RMS over 3 steps


def test_last_accelerations_reads_through_an_active_set_change():
    recorder = VehicleRecorder(step_length_s=0.1)
    recorder.reserve(3)
    recorder.record_accelerations(np.array([0, 1]), np.array([0.3, -0.4]))
    assert recorder.last_accelerations(np.array([1, 0, 2])).tolist() == [-0.4, 0.3, 0.0]  # 2: no reading yet
