"""How often what ran differs from what the policy proposed: the `shield_share` of episodes and curves.

A learned CAV's acceleration passes through the game's cap (control/learned.py), SUMO's vType limits and
SUMO's safe speed before it runs. The realised acceleration of a decision taken at t and held for Δ is
(v(t+Δ) − v(t))/Δ, from the speeds the stepper reads at both decisions (episode/stepper.py). A decision is
*shielded* when that differs from the policy's proposal by more than SHIELD_TOLERANCE_MPS2; decisions
whose vehicle has no reading at t+Δ (it arrived, is teleporting, or the episode ended) count in neither
the numerator nor the denominator. Only the learned methods hand over a proposal (`Actions.proposed_accel`);
for every other method the command is the controller's own and the share is NaN (docs/metrics.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SHIELD_TOLERANCE_MPS2 = 0.1  # realised minus proposed beyond this counts as shielded [m/s^2]


def shielded(realised: np.ndarray, proposed: np.ndarray, tolerance: float = SHIELD_TOLERANCE_MPS2) -> np.ndarray:
    """Per decision: True where both are known and differ by more than `tolerance` [-]."""
    with np.errstate(invalid="ignore"):
        return np.abs(np.asarray(realised, dtype=float) - np.asarray(proposed, dtype=float)) > tolerance


@dataclass
class ShieldCounts:
    """CAV decisions with a proposal and a realised reading, and how many were shielded.

    Two counts: over the whole episode (what a training episode stores in replay) and over the decisions
    taken inside the collection window [warmup_s, end_s) (the episodes table, like the other per-step means).
    """

    warmup_s: float
    end_s: float
    decisions: int = 0
    shielded: int = 0
    window_decisions: int = 0
    window_shielded: int = 0

    def add(self, time_s: float, realised: np.ndarray, proposed: np.ndarray) -> None:
        """Count the decisions of one step taken at `time_s` (NaN realised or proposed: not counted)."""
        realised, proposed = np.asarray(realised, dtype=float), np.asarray(proposed, dtype=float)
        known = ~np.isnan(realised) & ~np.isnan(proposed)
        n, hit = int(known.sum()), int(shielded(realised[known], proposed[known]).sum())
        self.decisions += n
        self.shielded += hit
        if self.warmup_s <= time_s < self.end_s:
            self.window_decisions += n
            self.window_shielded += hit

    @property
    def share(self) -> float:
        """Shielded share over the whole episode; NaN without a counted decision [-]."""
        return self.shielded / self.decisions if self.decisions else float("nan")

    @property
    def window_share(self) -> float:
        """Shielded share over the collection window; NaN without a counted decision [-]."""
        return self.window_shielded / self.window_decisions if self.window_decisions else float("nan")
