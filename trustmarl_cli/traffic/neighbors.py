"""Leaders and followers of every vehicle, in its own lane and in the lanes beside it.

One sort and a few `searchsorted` calls per decision step, no per-vehicle loop.
Positions are corridor x of the front bumper [m]; gaps are bumper to bumper [m].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

NO_VEHICLE = -1  # index meaning "nobody there"
_LANE_STRIDE = 1.0e7  # sort key separating lanes; exceeds any corridor length [m]


@dataclass(frozen=True)
class LaneNeighbors:
    """Leader and follower of each vehicle in one lane (its own, or one beside it)."""

    leader: np.ndarray  # index into the vehicle arrays, NO_VEHICLE when none
    leader_gap: np.ndarray  # [m], +inf when no leader
    follower: np.ndarray
    follower_gap: np.ndarray  # [m], +inf when no follower


def _sorted_keys(lane: np.ndarray, x: np.ndarray):
    keys = lane.astype(float) * _LANE_STRIDE + x
    order = np.argsort(keys, kind="stable")
    return keys[order], order


def neighbors_in_lane(lane, x, length, target_lane) -> LaneNeighbors:
    """Who leads and who follows each vehicle if it were in `target_lane` (an array, one per vehicle).

    When target_lane equals the vehicle's own lane, the vehicle itself is skipped.
    """
    lane = np.asarray(lane)
    x = np.asarray(x, dtype=float)
    length = np.asarray(length, dtype=float)
    n = x.size
    sorted_keys, order = _sorted_keys(lane, x)
    query = target_lane.astype(float) * _LANE_STRIDE + x
    own = target_lane == lane

    above = np.searchsorted(sorted_keys, query, side="right")
    below = np.searchsorted(sorted_keys, query, side="left") - 1
    # In its own lane a vehicle finds itself at `below + 1`; step over it.
    self_rank = np.empty(n, dtype=np.int64)
    self_rank[order] = np.arange(n)
    below = np.where(own, self_rank - 1, below)
    above = np.where(own, self_rank + 1, above)

    leader = _pick(order, sorted_keys, above, target_lane)
    follower = _pick(order, sorted_keys, below, target_lane)
    leader_gap = np.where(leader >= 0, x[leader] - length[leader] - x, np.inf)
    follower_gap = np.where(follower >= 0, x - length - x[follower], np.inf)
    return LaneNeighbors(leader, leader_gap, follower, follower_gap)


def _pick(order, sorted_keys, rank, target_lane):
    """order[rank] where rank is in range and still in target_lane, else NO_VEHICLE."""
    n = order.size
    if n == 0:
        return np.empty(0, dtype=np.int64)
    valid = (rank >= 0) & (rank < n)
    safe_rank = np.clip(rank, 0, n - 1)
    in_lane = np.floor(sorted_keys[safe_rank] / _LANE_STRIDE + 0.5) == target_lane
    # keys are lane*stride + x with 0 <= x < stride/2, so rounding recovers the lane
    return np.where(valid & in_lane, order[safe_rank], NO_VEHICLE)
