"""Leaders and followers of every vehicle, in its own lane and in the lanes beside it.

One sort per decision step (`LaneIndex`) and one `searchsorted` per query, no
per-vehicle loop. Positions are corridor x of the front bumper [m]; gaps are
bumper to bumper [m].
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


@dataclass(frozen=True)
class LaneIndex:
    """Vehicles sorted by (lane, x): built once, queried for any target lane."""

    lane: np.ndarray
    x: np.ndarray
    length: np.ndarray
    sorted_keys: np.ndarray
    sorted_lane: np.ndarray
    order: np.ndarray  # vehicle index at each sorted rank
    rank: np.ndarray  # sorted rank of each vehicle

    @staticmethod
    def build(lane, x, length) -> LaneIndex:
        lane = np.asarray(lane)
        x = np.asarray(x, dtype=float)
        keys = lane * _LANE_STRIDE + x
        order = np.argsort(keys, kind="stable")
        rank = np.empty(order.size, dtype=np.int64)
        rank[order] = np.arange(order.size)
        return LaneIndex(lane, x, np.asarray(length, dtype=float), keys[order], lane[order], order, rank)

    def neighbors(self, target_lane) -> LaneNeighbors:
        """Who leads and who follows each vehicle if it were in `target_lane` (scalar or one per vehicle).

        In its own lane a vehicle finds itself, and is stepped over.
        """
        return self.neighbors_of(slice(None), np.broadcast_to(target_lane, (self.x.size,)))

    def neighbors_of(self, rows, target_lane) -> LaneNeighbors:
        """`neighbors` for the vehicles at `rows` only (an index array, repeats allowed), each with its
        own `target_lane`; the results are in the order of `rows`."""
        lane, x, rank = self.lane[rows], self.x[rows], self.rank[rows]
        target_lane = np.asarray(target_lane)
        own = target_lane == lane
        query = target_lane * _LANE_STRIDE + x
        above = np.where(own, rank + 1, np.searchsorted(self.sorted_keys, query, side="right"))
        below = np.where(own, rank - 1, above - 1)
        leader = self._pick(above, target_lane)
        follower = self._pick(below, target_lane)
        leader_gap = np.where(leader >= 0, self.x[leader] - self.length[leader] - x, np.inf)
        follower_gap = np.where(follower >= 0, x - self.length[rows] - self.x[follower], np.inf)
        return LaneNeighbors(leader, leader_gap, follower, follower_gap)

    def _pick(self, rank, target_lane):
        """order[rank] where rank is in range and still in target_lane, else NO_VEHICLE."""
        n = self.order.size
        if n == 0:
            return np.empty(0, dtype=np.int64)
        safe_rank = np.minimum(np.maximum(rank, 0), n - 1)
        valid = (rank >= 0) & (rank < n) & (self.sorted_lane[safe_rank] == target_lane)
        return np.where(valid, self.order[safe_rank], NO_VEHICLE)
