"""Shared by the recorder's bit-for-bit tests: fresh recorders, and the comparison of their arrays."""

from __future__ import annotations

import numpy as np

from trustmarl_cli.metrics.recorder import VehicleRecorder


def empty_recorders(pool: int, step_length_s: float = 0.1) -> tuple[VehicleRecorder, VehicleRecorder]:
    """Two recorders with `pool` slots reserved: the reference's and the fast path's."""
    pair = VehicleRecorder(step_length_s), VehicleRecorder(step_length_s)
    for recorder in pair:
        recorder.reserve(pool)
    return pair


def assert_same_arrays(got: VehicleRecorder, want: VehicleRecorder, names: tuple[str, ...]) -> None:
    """Each named array equal bit for bit: dtype, values, NaN where NaN, and the sign of every zero."""
    for name in names:
        a, b = getattr(got, name), getattr(want, name)
        assert a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True), name
        assert np.array_equal(np.signbit(a), np.signbit(b)), name
