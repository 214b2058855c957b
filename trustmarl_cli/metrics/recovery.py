"""Recovery time after a penetration shift (Section 6.2.5, Table 4), from a throughput time series.

The paper: "the number of simulation steps required for the mainline
throughput to return to at least 90 % of its pre-shift value" after a sudden
drop of the CAV share (70 % -> 30 %). What it leaves open, and what this
module chooses (docs/decisions/scenario.md, "Recovery time"):

- the series: the `flows` table's downstream group (both mainline lanes,
  `detector_period_s` = 60 s intervals);
- the pre-shift value: the mean flow over every collection interval that ends
  by the shift (the longest reference available, so the least noisy);
- rolling windows: trailing means over RECOVERY_WINDOW_S (5 min) of
  consecutive intervals that lie wholly after the shift, one per interval,
  each dated by its end, so a pre-shift flow never masks a drop;
- a drop: the first window whose mean falls below 90 % of the reference;
  recovery: the first later window back at >= 90 %; the recovery time is
  that window's end minus the shift: the moment a 5-minute rolling monitor
  of throughput reads >= 90 % again. So a recovered run reads at least one
  window plus one interval (360 s by default).

A series that never drops is "no drop" (not 0 s); one that drops and never
comes back within the data is "> horizon" (with the horizon); one that leaves
no reference interval or no full window after the shift is "no data".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

RECOVERY_WINDOW_S = 300.0  # rolling window of mainline throughput [s] (5 min)
RECOVERY_THRESHOLD = 0.9  # share of the pre-shift throughput that counts as recovered [-] (Section 6.2.5)

RECOVERED, NO_DROP, BEYOND_HORIZON, NO_DATA = "recovered", "no drop", "> horizon", "no data"
STATUSES = (RECOVERED, NO_DROP, BEYOND_HORIZON, NO_DATA)


@dataclass(frozen=True)
class Recovery:
    """Recovery of mainline throughput after one shift."""

    status: str  # one of STATUSES
    time_s: float  # shift to the end of the first window back at >= threshold; NaN unless RECOVERED [s]
    reference_vph: float  # mean pre-shift throughput [veh/h]; NaN when there is none
    min_window_vph: float  # lowest rolling-window mean after the shift [veh/h]; NaN without a window
    horizon_s: float  # shift to the end of the last full window; NaN without a window [s]


def recovery_time(begin_s: np.ndarray, end_s: np.ndarray, flow_vph: np.ndarray, shift_s: float, *,
                  window_s: float = RECOVERY_WINDOW_S, threshold: float = RECOVERY_THRESHOLD) -> Recovery:
    """Recovery of a throughput series after a shift at `shift_s` (module docstring).

    `begin_s`, `end_s`, `flow_vph`: consecutive intervals of one detector group, of equal length.
    """
    begin_s, end_s, flow_vph = (np.asarray(a, dtype=float) for a in (begin_s, end_s, flow_vph))
    order = np.argsort(begin_s, kind="stable")
    begin_s, end_s, flow_vph = begin_s[order], end_s[order], flow_vph[order]
    nan = float("nan")
    before = end_s <= shift_s + 1e-9
    reference = float(flow_vph[before].mean()) if before.any() else nan
    after = begin_s >= shift_s - 1e-9
    period_s = float(np.median(end_s - begin_s)) if end_s.size else nan
    n_window = max(1, int(round(window_s / period_s))) if end_s.size else 0
    flows_after, ends_after = flow_vph[after], end_s[after]
    if not before.any() or reference <= 0.0 or flows_after.size < max(n_window, 1):
        return Recovery(NO_DATA, nan, reference, nan, nan)
    sums = np.concatenate([[0.0], np.cumsum(flows_after)])
    means = (sums[n_window:] - sums[:-n_window]) / n_window  # window k covers intervals k .. k + n_window - 1
    window_end = ends_after[n_window - 1:]
    horizon_s = float(window_end[-1] - shift_s)
    lowest = float(means.min())
    low = means < threshold * reference
    if not low.any():
        return Recovery(NO_DROP, nan, reference, lowest, horizon_s)
    first_low = int(np.argmax(low))
    back = ~low[first_low:]
    if not back.any():
        return Recovery(BEYOND_HORIZON, nan, reference, lowest, horizon_s)
    recovered_at = window_end[first_low + int(np.argmax(back))]
    return Recovery(RECOVERED, float(recovered_at - shift_s), reference, lowest, horizon_s)
