"""How a learned policy's longitudinal action becomes the acceleration a CAV is sent (issue 28;
docs/decisions/learning.md, 'The policy chooses inside its bound').

`LearnerConfig.accel_mapping`:

- "range" (0.5.0 on): the action is a position in the CAV's realisable range [lo, hi] of this state. The actor's
  a_nom in [A_lo, A_hi] (the config's action range, [-4, 1] m/s^2) maps affinely onto [lo, hi]:
  a = lo + (hi − lo) (a_nom − A_lo) / (A_hi − A_lo), i.e. a = lo + (hi − lo) s with s = (tanh(u) + 1)/2.
  Every action runs as proposed (no clip), and the critic's slope reaches the actor through (hi − lo).
- "clip" (0.4.1-0.4.4): a = clip(a_nom, lo, hi), with a straight-through gradient in the learners.

Plain arithmetic on arrays, so the same functions serve numpy (the gate) and torch (the learners); no import of
either here.
"""

from __future__ import annotations

ACCEL_MAPPINGS = ("range", "clip")
RANGE_END_TOLERANCE_MPS2 = 0.1  # a sent acceleration this close to an end of its range is "at the bound" [m/s^2]


def onto_range(accel, lo, hi, accel_range: tuple[float, float]):
    """a_nom of `accel_range` mapped affinely onto [lo, hi] ("range"): A_lo -> lo, A_hi -> hi [m/s^2]."""
    a_lo, a_hi = accel_range
    return lo + (hi - lo) * ((accel - a_lo) / (a_hi - a_lo))


def from_range(accel, lo, hi, accel_range: tuple[float, float]):
    """The inverse of `onto_range`: the a_nom that maps onto `accel` in [lo, hi] (hi > lo) [m/s^2]."""
    a_lo, a_hi = accel_range
    return a_lo + (a_hi - a_lo) * ((accel - lo) / (hi - lo))


def at_range_end(accel, lo, hi, tolerance: float = RANGE_END_TOLERANCE_MPS2):
    """Per decision: the sent acceleration is within `tolerance` of either end of its range (the "range"
    mapping's `bound_share`: a policy that always saturates still reads near 1)."""
    return (accel - lo <= tolerance) | (hi - accel <= tolerance)


__all__ = ["ACCEL_MAPPINGS", "RANGE_END_TOLERANCE_MPS2", "at_range_end", "from_range", "onto_range"]
