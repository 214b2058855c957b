"""How much of what a learned method's CAVs do is the policy's own (issue 28, item 2; docs/metrics.md).

Per CAV decision that comes with `Actions.authority` (only `control.learned.LateralGate.execute` sets it):

- `bound_share`: the share of decisions whose sent acceleration lies at its realisable bound
  (`control.learned.ActionMapping.send`: within 0.1 m/s^2 of either end of the range under the "range"
  mapping; moved by the clip by more than 0.1 m/s^2 under "clip", 0.4.4's meaning).
- `speed_cap_share`: the part of `bound_share` at the top of a range that the speed cap sets (cruising at, or
  reaching, the desired speed or the edge's limit in one interval): free-flow driving, not the car-following
  bound, so `bound_share − speed_cap_share` is the share held at the collision-avoidance (or IDM) bound or at
  the range's bottom.
- `accel_vs_idm_rms_mps2`: the RMS over decisions of the realised acceleration (what ran over the interval,
  metrics/shield.py) minus the CAV's own IDM acceleration on the decision's state, that one taken into the
  learner's action range (IDM near a zero gap asks for -1e6 m/s^2). Decisions without a realised reading
  (the vehicle left, or the episode ended) count in neither part.
- `policy_lane_change_share`: of the executed CAV lane changes, the share that the policy proposed where
  MOBIL wanted none and no merge was forced.

Two counts, as `ShieldCounts`: over the whole episode (the training curves) and over the decisions taken in
the collection window [warmup_s, end_s) (the episodes table). Non-learned methods read NaN. `fixed_order`
(`scenario.policy_arithmetic` "fixed-order") sums the squared deviations with numpy's own sum, whose order is the
same on every machine, instead of a BLAS dot product, whose kernel the CPU picks.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class _Tally:
    decisions: int = 0
    at_bound: int = 0
    at_cap: int = 0
    deviations: int = 0
    squared_deviation: float = 0.0
    changes: int = 0
    own_changes: int = 0

    def ratios(self) -> dict[str, float]:
        def share(part: float, whole: float) -> float:
            return part / whole if whole else float("nan")

        return {"bound_share": share(self.at_bound, self.decisions),
                "speed_cap_share": share(self.at_cap, self.decisions),
                "accel_vs_idm_rms_mps2": float(np.sqrt(share(self.squared_deviation, self.deviations))),
                "policy_lane_change_share": share(self.own_changes, self.changes)}


@dataclass
class AuthorityCounts:
    """The authority tallies of an episode: `whole` over every decision, `window` over the collection window."""

    warmup_s: float
    end_s: float
    fixed_order: bool = False
    whole: _Tally = field(default_factory=_Tally)
    window: _Tally = field(default_factory=_Tally)

    def _tallies(self, time_s: float) -> tuple[_Tally, ...]:
        return (self.whole, self.window) if self.warmup_s <= time_s < self.end_s else (self.whole,)

    def add_decision(self, time_s: float, at_bound: np.ndarray, at_cap: np.ndarray, changed: np.ndarray | None,
                     own_change: np.ndarray | None) -> None:
        """The decisions of one step taken at `time_s` (lane changes: None between game steps)."""
        n, hits, capped = int(np.size(at_bound)), int(np.count_nonzero(at_bound)), int(np.count_nonzero(at_cap))
        n_changes = int(np.count_nonzero(changed)) if changed is not None else 0
        n_own = int(np.count_nonzero(own_change)) if own_change is not None else 0
        for tally in self._tallies(time_s):
            tally.decisions += n
            tally.at_bound += hits
            tally.at_cap += capped
            tally.changes += n_changes
            tally.own_changes += n_own

    def add_realised(self, time_s: float, realised: np.ndarray, idm_accel: np.ndarray) -> None:
        """The realised accelerations of the decisions taken at `time_s` against their IDM accelerations."""
        deviation = np.asarray(realised, dtype=float) - np.asarray(idm_accel, dtype=float)
        deviation = deviation[~np.isnan(deviation)]
        for tally in self._tallies(time_s):
            tally.deviations += deviation.size
            tally.squared_deviation += float(np.sum(deviation * deviation) if self.fixed_order
                                             else deviation @ deviation)

    def episode(self) -> dict[str, float]:
        """The ratios over the whole episode (training curves)."""
        return self.whole.ratios()

    def collection_window(self) -> dict[str, float]:
        """The ratios over the collection window (episodes table)."""
        return self.window.ratios()


AUTHORITY_COLUMNS = ("bound_share", "speed_cap_share", "accel_vs_idm_rms_mps2", "policy_lane_change_share")

__all__ = ["AUTHORITY_COLUMNS", "AuthorityCounts"]
