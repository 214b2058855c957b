"""Binned mean speed over (time, corridor x, lane) in the merge zone: the report's time-space diagram.

Recorded only when the scenario asks (`scenario.timespace.enabled`). At every
human-model decision step of the collection window the stepper hands over the
corridor x, speed and corridor lane of every vehicle; `timespace_bin_index`
turns them into flat bin indices (pure), the recorder keeps those and the
speeds, and `table` reduces them to one row per occupied bin. Memory is one
index and one speed per vehicle-step inside the zone (about 20 vehicles x the
number of decision steps), not a dense grid.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pyarrow as pa

from trustmarl_cli.metrics.schema import TIMESPACE_SCHEMA
from trustmarl_cli.metrics.zone import merge_zone_bounds
from trustmarl_cli.spec.models import ScenarioSpec

N_LANES = 3  # corridor lanes: 0 ramp/acceleration lane, 1 right, 2 left mainline lane


@dataclass(frozen=True)
class TimespaceGrid:
    """The bins: time from `begin_s` in steps of `resolution_s`; corridor x from `x0_m` to `x1_m` in `bin_m`."""

    begin_s: float
    end_s: float
    resolution_s: float
    x0_m: float
    x1_m: float
    bin_m: float

    @property
    def n_x(self) -> int:
        return int(np.ceil((self.x1_m - self.x0_m) / self.bin_m - 1e-9))

    @staticmethod
    def for_scenario(scenario: ScenarioSpec) -> TimespaceGrid:
        """The merge zone (metrics/zone.py) +- the margin, clipped to the mainline, over the collection window."""
        spec, geometry = scenario.timespace, scenario.geometry
        start, end = merge_zone_bounds(geometry)
        x0 = max(start - spec.margin_m, 0.0)
        x1 = min(end + spec.margin_m, geometry.mainline_length_m)
        return TimespaceGrid(scenario.warmup_s, scenario.end_of_collection_s, spec.resolution_s, x0, x1, spec.bin_m)


def timespace_bin_index(grid: TimespaceGrid, time_s: float, x: np.ndarray, lane: np.ndarray) -> np.ndarray:
    """Flat bin index ((t_bin * n_x + x_bin) * N_LANES + lane) of each vehicle; -1 outside the grid."""
    x = np.asarray(x, dtype=float)
    lane = np.asarray(lane, dtype=np.int64)
    if not grid.begin_s <= time_s < grid.end_s:
        return np.full(x.size, -1, dtype=np.int64)
    t_bin = int(np.floor((time_s - grid.begin_s) / grid.resolution_s + 1e-9))
    inside = (x >= grid.x0_m) & (x < grid.x1_m) & (lane >= 0) & (lane < N_LANES)
    x_bin = np.floor((np.where(inside, x, grid.x0_m) - grid.x0_m) / grid.bin_m).astype(np.int64)
    return np.where(inside, (t_bin * grid.n_x + x_bin) * N_LANES + lane, -1)


@dataclass
class TimespaceRecorder:
    """Collects (bin, speed) samples of one episode and reduces them to the `timespace` table."""

    grid: TimespaceGrid
    _index: list[np.ndarray] = field(default_factory=list)
    _speed: list[np.ndarray] = field(default_factory=list)

    @staticmethod
    def for_scenario(scenario: ScenarioSpec) -> TimespaceRecorder | None:
        """A recorder when the scenario enables the table, else None."""
        return TimespaceRecorder(TimespaceGrid.for_scenario(scenario)) if scenario.timespace.enabled else None

    def record(self, time_s: float, x: np.ndarray, speed: np.ndarray, lane: np.ndarray) -> None:
        index = timespace_bin_index(self.grid, time_s, x, lane)
        keep = index >= 0
        if keep.any():
            self._index.append(index[keep])
            self._speed.append(np.asarray(speed, dtype=float)[keep])

    def table(self, job_id: str) -> pa.Table:
        """One row per occupied bin: time and x bounds, lane, mean speed and the number of samples."""
        grid = self.grid
        if not self._index:
            return TIMESPACE_SCHEMA.empty_table()
        bins, inverse = np.unique(np.concatenate(self._index), return_inverse=True)
        counts = np.bincount(inverse)
        sums = np.bincount(inverse, weights=np.concatenate(self._speed))
        lane = bins % N_LANES
        x_bin = (bins // N_LANES) % grid.n_x
        t_bin = bins // (N_LANES * grid.n_x)
        begin = grid.begin_s + t_bin * grid.resolution_s
        x_start = grid.x0_m + x_bin * grid.bin_m
        columns = {
            "job_id": np.full(bins.size, job_id, dtype=object),
            "begin_s": begin,
            "end_s": np.minimum(begin + grid.resolution_s, grid.end_s),
            "x_start_m": x_start,
            "x_end_m": np.minimum(x_start + grid.bin_m, grid.x1_m),
            "lane": lane.astype(np.int64),
            "mean_speed_mps": sums / counts,
            "n_samples": counts.astype(np.int64),
        }
        return pa.Table.from_pydict(columns, schema=TIMESPACE_SCHEMA)
