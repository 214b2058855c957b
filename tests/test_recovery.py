"""Recovery time (Section 6.2.5, Table 4) on synthetic throughput series: recovered, no drop, > horizon, no data."""

from __future__ import annotations

import math

import numpy as np
import pytest

from trustmarl_cli.metrics.recovery import (
    BEYOND_HORIZON,
    NO_DATA,
    NO_DROP,
    RECOVERED,
    RECOVERY_WINDOW_S,
    recovery_time,
)
from trustmarl_cli.metrics.tables import recovery_columns
from trustmarl_cli.spec.models import JobSpec, ScenarioSpec

PERIOD_S = 60.0  # the flows table's intervals [s]


def series(flow_of_begin, start_s: float = 0.0, end_s: float = 7200.0):
    begin = np.arange(start_s, end_s, PERIOD_S)
    return begin, begin + PERIOD_S, np.array([flow_of_begin(b) for b in begin], dtype=float)


def test_a_dip_and_its_recovery_are_timed_from_the_shift():
    # 1,000 veh/h, the shift at 1,800 s; from 2,100 s to 2,700 s only 400 veh/h.
    begin, end, flow = series(lambda b: 400.0 if 2100 <= b < 2700 else 1000.0)
    result = recovery_time(begin, end, flow, 1800.0)
    assert result.status == RECOVERED
    assert result.reference_vph == pytest.approx(1000.0)
    assert result.min_window_vph == pytest.approx(400.0)
    # The first 5-minute window back at >= 900 holds at most one dipped interval (4 x 1000 + 400 = 4400 < 4500,
    # so it must hold none): it starts at 2,700 s and ends at 3,000 s, 1,200 s after the shift.
    assert result.time_s == pytest.approx(3000.0 - 1800.0)
    assert result.horizon_s == pytest.approx(7200.0 - 1800.0)


def test_the_threshold_is_ninety_percent_of_the_pre_shift_mean():
    # Pre-shift 1,000; after it 905 (recovered level) with one 5-minute hole at 850: 850 < 900 is a drop.
    begin, end, flow = series(lambda b: 1000.0 if b < 1800 else (850.0 if 2400 <= b < 2700 else 905.0))
    dipped = recovery_time(begin, end, flow, 1800.0)
    assert dipped.status == RECOVERED
    assert dipped.time_s == pytest.approx(3000.0 - 1800.0)  # the first window wholly past the hole
    # At 895 throughout after the shift it never comes back.
    begin, end, flow = series(lambda b: 1000.0 if b < 1800 else 895.0)
    assert recovery_time(begin, end, flow, 1800.0).status == BEYOND_HORIZON


def test_no_drop_is_not_zero_seconds():
    # Noise of +-5 % around the pre-shift level never takes a 5-minute mean below 90 %.
    rng = np.random.default_rng(0)
    begin, end, _ = series(lambda b: 0.0)
    flow = 1000.0 * (1.0 + rng.uniform(-0.05, 0.05, begin.size))
    result = recovery_time(begin, end, flow, 3600.0)
    assert result.status == NO_DROP
    assert math.isnan(result.time_s)
    assert result.min_window_vph >= 900.0


def test_never_recovers_within_the_horizon():
    begin, end, flow = series(lambda b: 1000.0 if b < 1800 else 500.0)
    result = recovery_time(begin, end, flow, 1800.0)
    assert result.status == BEYOND_HORIZON
    assert math.isnan(result.time_s)
    assert result.horizon_s == pytest.approx(7200.0 - 1800.0)
    assert result.min_window_vph == pytest.approx(500.0)


def test_a_single_bad_minute_is_smoothed_by_the_window():
    # One minute at 0 veh/h takes a 5-minute mean to 80 %: a drop; one minute at 550 veh/h only to 91 %: none.
    begin, end, flow = series(lambda b: 0.0 if b == 2400 else 1000.0)
    assert recovery_time(begin, end, flow, 1800.0).status == RECOVERED
    begin, end, flow = series(lambda b: 550.0 if b == 2400 else 1000.0)  # window mean 910 >= 900
    assert recovery_time(begin, end, flow, 1800.0).status == NO_DROP


def test_a_pre_shift_drop_is_not_seen_and_the_input_order_does_not_matter():
    begin, end, flow = series(lambda b: 300.0 if 600 <= b < 900 else 1000.0)
    reference = (1000.0 * 25 + 300.0 * 5) / 30  # the pre-shift mean includes the early dip
    result = recovery_time(begin[::-1], end[::-1], flow[::-1], 1800.0)
    assert result.status == NO_DROP
    assert result.reference_vph == pytest.approx(reference)


def test_no_data_without_a_reference_or_a_full_window():
    begin, end, flow = series(lambda b: 1000.0, start_s=1800.0)
    assert recovery_time(begin, end, flow, 1800.0).status == NO_DATA  # nothing before the shift
    begin, end, flow = series(lambda b: 1000.0, end_s=1800.0 + RECOVERY_WINDOW_S - PERIOD_S)
    assert recovery_time(begin, end, flow, 1800.0).status == NO_DATA  # less than one window after it
    begin, end, flow = series(lambda b: 0.0)
    assert recovery_time(begin, end, flow, 1800.0).status == NO_DATA  # a reference of 0 veh/h


def test_episode_columns_follow_the_schedule():
    flows = {"group": [], "begin_s": [], "end_s": [], "flow_vph": []}
    for group in ("upstream", "downstream"):
        for b in np.arange(0.0, 5400.0, PERIOD_S):
            flows["group"].append(group)
            flows["begin_s"].append(b)
            flows["end_s"].append(b + PERIOD_S)
            # only the downstream group dips, so a wrong group would read "no drop"
            flows["flow_vph"].append(200.0 if group == "downstream" and 2400 <= b < 3000 else 1000.0)
    plain = JobSpec(method="human", penetration=70, density=900, seed=0, scenario=ScenarioSpec(), code_version="t")
    columns = recovery_columns(plain, flows)
    assert columns["recovery_status"] == ""
    assert all(math.isnan(v) for k, v in columns.items() if k != "recovery_status")

    shifted = plain.model_copy(update={"scenario": ScenarioSpec(penetration_schedule=[(1800.0, 30.0)])})
    columns = recovery_columns(shifted, flows)
    assert (columns["recovery_status"], columns["recovery_shift_s"]) == (RECOVERED, 1800.0)
    assert columns["recovery_time_s"] == pytest.approx(3300.0 - 1800.0)

    # A second step ends the first shift's data: the dip at 2,400 s then lies after the horizon.
    two_steps = plain.model_copy(update={"scenario": ScenarioSpec(penetration_schedule=[(1800.0, 30.0),
                                                                                       (2400.0, 70.0)])})
    columns = recovery_columns(two_steps, flows)
    assert columns["recovery_status"] == NO_DROP
    assert columns["recovery_horizon_s"] == pytest.approx(600.0)
