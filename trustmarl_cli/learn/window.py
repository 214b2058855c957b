"""The k-decision sliding window each agent acts on (Eqs 15-16), kept the way the replay builds it.

Training encodes, for every stored transition, the agent's last k observations from a zero LSTM
state (`replay.TransitionStore.windows`): the row itself and up to k - 1 predecessors along the
agent's chain, LEFT-padded with zero observations marked invalid when the chain is shorter, so
padded steps leave the state at zero (`networks.Encoder.forward`). Acting does the same:
`ObservationWindows.push(slots, obs)` appends each agent's new observation to its window and
returns the [n, k, D] windows and [n, k] valid flags of the call, built exactly like a replay
window at the same point of the agent's chain, for one batched encoder pass over all agents.

A chain ends where the replay's does: an agent missing from a call (its vehicle left; the trainer
stores it as done) is forgotten, and `forget(slots)` ends the windows of agents whose stored
transition was terminal while they stay in the network. numpy only: the trainer (torch) and
`policy.PolicyRunner` (numpy inference) share it.
"""

from __future__ import annotations

import numpy as np


class ObservationWindows:
    """Each present agent's last `k` rows (observations, or any per-decision vector of `dim` floats).

    Agents are non-negative integer keys (fleet slots). Storage holds the agents of the last call
    only, so its size follows the agents present, not the slots an episode ever used.
    """

    def __init__(self, k: int, dim: int, dtype=np.float32):
        if k < 1 or dim < 1:
            raise ValueError("ObservationWindows: k and dim must be positive")
        self.k, self.dim, self.dtype = int(k), int(dim), dtype
        self.reset()

    def reset(self) -> None:
        """Forget every agent (a new episode)."""
        self._window = np.zeros((0, self.k, self.dim), dtype=self.dtype)
        self._keys = np.zeros(0, dtype=np.int64)  # the agents of the last push, in its order
        self._length = np.zeros(0, dtype=np.int64)  # real rows in each window, 1..k
        self._row = np.full(0, -1, dtype=np.int64)  # key -> row of `_window`, -1: no window

    def _rows_of(self, keys: np.ndarray) -> np.ndarray:
        if keys.size and int(keys.max()) >= self._row.size:
            grow = max(int(keys.max()) + 1, 2 * self._row.size) - self._row.size
            self._row = np.concatenate([self._row, np.full(grow, -1, dtype=np.int64)])
        return self._row[keys]

    def push(self, keys, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Append `rows` [n, dim] as the newest entry of the agents `keys` [n] (distinct); every agent
        not in `keys` is forgotten. Returns (window [n, k, dim], valid [n, k] bool), oldest first, zeros
        where invalid; the window array is the store itself: read it, do not write it."""
        keys = np.asarray(keys, dtype=np.int64).reshape(-1)
        rows = np.asarray(rows, dtype=self.dtype).reshape(keys.size, self.dim)
        before = self._rows_of(keys)
        known = before >= 0
        window = np.zeros((keys.size, self.k, self.dim), dtype=self.dtype)
        window[known, :-1] = self._window[before[known], 1:]
        window[:, -1] = rows
        length = np.ones(keys.size, dtype=np.int64)
        length[known] = np.minimum(self._length[before[known]] + 1, self.k)
        self._row[self._keys] = -1
        self._row[keys] = np.arange(keys.size)
        self._keys, self._window, self._length = keys, window, length
        return window, np.arange(self.k) >= (self.k - length)[:, None]

    def forget(self, keys) -> None:
        """End the windows of `keys`: their next push starts a fresh window (as a new replay chain)."""
        keys = np.asarray(keys, dtype=np.int64).reshape(-1)
        keys = keys[keys < self._row.size]
        self._row[keys] = -1
