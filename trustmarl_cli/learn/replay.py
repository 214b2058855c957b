"""Transition storage for agents that come and go: the off-policy replay buffer and the
on-policy rollout store share one ring of per-step agent transitions.

Each row is one agent at one decision step: its observation, mask, action, reward, whether the
step ended its task (terminal), and references (global write counters) to its previous and next
row and to the rows of its critic neighbours at the same step. The next state of a transition is
the agent's next row, so next observations are not stored twice; a window of k steps is found by
walking back along the agent's previous rows (short histories are left-padded, networks.py).

Terminal vs truncated: a CAV leaving the network at its destination has finished its task:
`done = True`, the target is the reward alone. A row with neither a successor nor `done` (the
agent's last row when the episode is cut off, or a live agent's row at the end of a rollout) is
truncated: it is never trained on as a transition; on-policy it still gives the bootstrap value
of its predecessor. Call `new_episode()` between episodes so that keys (e.g. fleet slots, which
repeat across episodes) do not link across them.

Bytes per transition: 4 D (obs, float32) + 3 (mask) + 1 (lateral, int8) + 3 x 4 (accel, pre-squash
accel, reward, float32) + 1 (done) + 2 x 8 (prev, next) + 8 M (neighbours) = 269 for D = 43, M = 8:
26.9 MB for the 100,000 transitions of Table 2.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from trustmarl_cli.learn.config import N_LATERAL


@dataclass(frozen=True)
class AgentSteps:
    """What every acting agent did at one decision step; one row per agent, same order everywhere."""

    keys: Sequence[Hashable]  # agent identity within an episode (fleet slot or vehicle id; int or str)
    obs: np.ndarray  # [n, D] float32, the observation the action was chosen on
    mask: np.ndarray  # [n, 3] bool, allowed lateral actions
    lateral: np.ndarray  # [n] action index 0 keep, 1 left, 2 right
    accel: np.ndarray  # [n] longitudinal action [m/s^2]
    raw_accel: np.ndarray  # [n] pre-squash u with accel = squash(u) (networks.py; `extras["raw_accel"]` of act())
    reward: np.ndarray  # [n] reward of the step (Eq 7)
    done: np.ndarray  # [n] bool, the step ended the agent's task (terminal)
    neighbours: np.ndarray  # [n, M] positions of the critic neighbours in this step, -1 padding
    # [n] the realisable acceleration range at this step [m/s^2] (control.learned.state_accel_bounds); None:
    # unbounded (the learner's own range binds)
    accel_lo: np.ndarray | None = None
    accel_hi: np.ndarray | None = None


@dataclass(frozen=True)
class Batch:
    """Windows of k steps (left-padded) and their successors, as torch tensors."""

    window: torch.Tensor  # [B, k, D]
    valid: torch.Tensor  # [B, k] bool
    mask: torch.Tensor  # [B, 3] bool
    lateral: torch.Tensor  # [B] int64
    accel: torch.Tensor  # [B]
    raw_accel: torch.Tensor  # [B]
    reward: torch.Tensor  # [B]
    done: torch.Tensor  # [B] float (1 terminal)
    nb_obs: torch.Tensor  # [B, M, D]
    nb_lateral: torch.Tensor  # [B, M] int64
    nb_accel: torch.Tensor  # [B, M]
    nb_mask: torch.Tensor  # [B, M] bool
    accel_lo: torch.Tensor  # [B] realisable range at s [m/s^2]; -inf/+inf where none was stored
    accel_hi: torch.Tensor  # [B]
    next_window: torch.Tensor
    next_valid: torch.Tensor
    next_mask: torch.Tensor
    next_nb_obs: torch.Tensor
    next_nb_lateral: torch.Tensor
    next_nb_accel: torch.Tensor
    next_nb_mask: torch.Tensor
    next_accel_lo: torch.Tensor  # [B] realisable range at s'
    next_accel_hi: torch.Tensor
    counters: np.ndarray  # [B] the rows' write counters


_ARRAYS = ("obs", "mask", "lateral", "accel", "raw_accel", "reward", "done", "prev", "next", "nb", "accel_lo", "accel_hi")
# Arrays added after training states were first written, with the value an old state's rows get on load.
_ADDED_ARRAYS = {"accel_lo": -np.inf, "accel_hi": np.inf}


class TransitionStore:
    """A ring of `capacity` agent transitions with per-agent links (see the module docstring)."""

    def __init__(self, capacity: int, obs_dim: int, max_neighbours: int):
        self.capacity = capacity
        self.obs_dim = obs_dim
        self.max_neighbours = max_neighbours
        self.obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.mask = np.zeros((capacity, N_LATERAL), dtype=bool)
        self.lateral = np.zeros(capacity, dtype=np.int8)
        self.accel = np.zeros(capacity, dtype=np.float32)
        self.raw_accel = np.zeros(capacity, dtype=np.float32)
        self.reward = np.zeros(capacity, dtype=np.float32)
        self.done = np.zeros(capacity, dtype=bool)
        self.prev = np.full(capacity, -1, dtype=np.int64)
        self.next = np.full(capacity, -1, dtype=np.int64)
        self.nb = np.full((capacity, max_neighbours), -1, dtype=np.int64)
        self.accel_lo = np.full(capacity, -np.inf, dtype=np.float32)
        self.accel_hi = np.full(capacity, np.inf, dtype=np.float32)
        self.total = 0  # rows ever written; row r lives at r % capacity while r >= total - capacity
        self._last: dict[Hashable, int] = {}  # counter of each live agent's latest row

    def __len__(self) -> int:
        return min(self.total, self.capacity)

    @property
    def nbytes_per_transition(self) -> int:
        return sum(getattr(self, name)[0].nbytes for name in _ARRAYS)

    def new_episode(self) -> None:
        """Forget which agent wrote which row last: keys do not link across episodes."""
        self._last.clear()

    def live(self, counter: np.ndarray) -> np.ndarray:
        counter = np.asarray(counter)
        return (counter >= 0) & (counter >= self.total - self.capacity)

    def add(self, steps: AgentSteps) -> np.ndarray:
        """Append one decision step; returns the rows' counters."""
        n = len(steps.keys)
        counters = self.total + np.arange(n, dtype=np.int64)
        rows = counters % self.capacity
        prev = np.array([self._last.get(key, -1) for key in steps.keys], dtype=np.int64)
        linked = self.live(prev)
        self.next[prev[linked] % self.capacity] = counters[linked]
        self.obs[rows] = steps.obs
        self.mask[rows] = steps.mask
        self.lateral[rows] = steps.lateral
        self.accel[rows] = steps.accel
        self.raw_accel[rows] = steps.raw_accel
        self.reward[rows] = steps.reward
        self.done[rows] = steps.done
        self.accel_lo[rows] = -np.inf if steps.accel_lo is None else steps.accel_lo
        self.accel_hi[rows] = np.inf if steps.accel_hi is None else steps.accel_hi
        self.prev[rows] = np.where(linked, prev, -1)
        self.next[rows] = -1
        nb = np.asarray(steps.neighbours, dtype=np.int64).reshape(n, -1)[:, : self.max_neighbours]
        self.nb[rows] = -1
        self.nb[rows, : nb.shape[1]] = np.where(nb >= 0, self.total + nb, -1)
        self.total += n
        for key, counter, done in zip(steps.keys, counters.tolist(), np.asarray(steps.done).tolist()):
            if done:
                self._last.pop(key, None)
            else:
                self._last[key] = counter
        return counters

    def trainable(self, since: int = 0) -> np.ndarray:
        """Counters of live rows written at or after `since` that are terminal or have a live successor."""
        start = max(since, self.total - self.capacity, 0)
        counters = np.arange(start, self.total, dtype=np.int64)
        rows = counters % self.capacity
        return counters[self.done[rows] | self.live(self.next[rows])]

    def windows(self, counters: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Counters [B, k] of the k-step history ending at each row (left: oldest), and valid [B, k]."""
        idx = np.full((counters.size, k), -1, dtype=np.int64)
        idx[:, -1] = counters
        for t in range(k - 2, -1, -1):
            later = idx[:, t + 1]
            ok = self.live(later)
            idx[:, t] = np.where(ok, self.prev[np.where(ok, later, 0) % self.capacity], -1)
        valid = self.live(idx)
        return np.where(valid, idx, 0), valid

    def inputs(self, counters: np.ndarray, k: int) -> dict[str, torch.Tensor]:
        """Network inputs of rows `counters`: windows, masks and critic neighbours (torch tensors)."""
        win, valid = self.windows(counters, k)
        rows = counters % self.capacity
        nb = self.nb[rows]
        nb_ok = self.live(nb)
        nb_rows = np.where(nb_ok, nb, 0) % self.capacity
        window = self.obs[win % self.capacity] * valid[..., None]
        return {
            "window": torch.from_numpy(window),
            "valid": torch.from_numpy(valid),
            "mask": torch.from_numpy(self.mask[rows]),
            "nb_obs": torch.from_numpy(self.obs[nb_rows] * nb_ok[..., None]),
            "nb_lateral": torch.from_numpy(np.where(nb_ok, self.lateral[nb_rows], 0).astype(np.int64)),
            "nb_accel": torch.from_numpy(np.where(nb_ok, self.accel[nb_rows], 0.0).astype(np.float32)),
            "nb_mask": torch.from_numpy(nb_ok),
            "accel_lo": torch.from_numpy(self.accel_lo[rows]),
            "accel_hi": torch.from_numpy(self.accel_hi[rows]),
        }

    def batch(self, counters: np.ndarray, k: int) -> Batch:
        """The transitions `counters` with their k-step windows; a terminal row's successor fields
        repeat the row itself (its target ignores them)."""
        counters = np.asarray(counters, dtype=np.int64)
        rows = counters % self.capacity
        nxt = self.next[rows]
        nxt = np.where(self.live(nxt), nxt, counters)
        now, after = self.inputs(counters, k), self.inputs(nxt, k)
        return Batch(
            lateral=torch.from_numpy(self.lateral[rows].astype(np.int64)),
            accel=torch.from_numpy(self.accel[rows]),
            raw_accel=torch.from_numpy(self.raw_accel[rows]),
            reward=torch.from_numpy(self.reward[rows]),
            done=torch.from_numpy(self.done[rows].astype(np.float32)),
            counters=counters,
            **now,
            **{f"next_{name}": value for name, value in after.items()},
        )

    def state_dict(self) -> dict:
        n = len(self)
        state = {name: torch.from_numpy(getattr(self, name)[:n].copy()) for name in _ARRAYS}
        state.update(total=self.total, last_keys=list(self._last), last_counters=list(self._last.values()))
        return state

    def load_state_dict(self, state: dict) -> None:
        n = state["obs"].shape[0]
        for name in _ARRAYS:
            if name in state:
                getattr(self, name)[:n] = state[name].numpy()
            else:  # a state written before the array was added
                getattr(self, name)[:n] = _ADDED_ARRAYS[name]
        self.total = int(state["total"])
        self._last = dict(zip(state["last_keys"], (int(c) for c in state["last_counters"])))


class ReplayBuffer(TransitionStore):
    """Off-policy replay (Table 2: 100,000 transitions, batches of 64)."""

    def sample(self, batch_size: int, k: int, rng: np.random.Generator) -> Batch:
        candidates = self.trainable()
        return self.batch(candidates[rng.integers(0, candidates.size, size=batch_size)], k)


class RolloutStore(TransitionStore):
    """On-policy rollouts: the rows written since the last update are trained once they end;
    older rows stay as history context for the windows."""

    def __init__(self, capacity: int, obs_dim: int, max_neighbours: int):
        super().__init__(capacity, obs_dim, max_neighbours)
        self.since = 0  # first counter of the current rollout

    def rollout(self) -> np.ndarray:
        """Counters of every live row of the current rollout (trainable or bootstrap-only), in write order."""
        start = max(self.since, self.total - self.capacity)
        return np.arange(start, self.total, dtype=np.int64)

    def finish(self) -> None:
        self.since = self.total

    def state_dict(self) -> dict:
        return {**super().state_dict(), "since": self.since}

    def load_state_dict(self, state: dict) -> None:
        super().load_state_dict(state)
        self.since = int(state["since"])


def gae(store: TransitionStore, counters: np.ndarray, values: np.ndarray, gamma: float, lam: float):
    """Generalized advantage estimation (Schulman 2016) along each agent's chain of rows.

    counters: the rollout's rows in write order; values: V of each. Returns (advantages,
    trainable): A_t = δ_t + γλ(1 - done_t) A_{t+1}, δ_t = r_t + γ(1 - done_t) V_{t+1} - V_t. A row
    without a successor in the rollout and not terminal is bootstrap-only (trainable False, A = 0).
    """
    rows = counters % store.capacity
    position = {c: p for p, c in enumerate(counters.tolist())}
    nxt = [position.get(c, -1) for c in store.next[rows].tolist()]
    reward = store.reward[rows].tolist()
    done = store.done[rows].tolist()
    v = values.tolist()
    adv = [0.0] * len(v)
    trainable = [False] * len(v)
    for p in range(len(v) - 1, -1, -1):
        if done[p]:
            adv[p], trainable[p] = reward[p] - v[p], True
        elif nxt[p] >= 0:
            q = nxt[p]
            adv[p] = reward[p] + gamma * v[q] - v[p] + gamma * lam * adv[q]
            trainable[p] = True
    return np.array(adv, dtype=np.float32), np.array(trainable, dtype=bool)
