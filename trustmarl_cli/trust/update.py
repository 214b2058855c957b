"""Trust update (Eq 17, and the asymmetric update beside it) and memory of T_ij per vehicle pair; δ (Eq 18) is in
`trust.evidence`.

Pairs are two integer arrays `i` (the trusting CAV) and `j` (the trusted
neighbour), both vehicle slots: small integers that the simulation layer hands
out and reuses when vehicles leave. `PairMemory` is a dense slot-by-slot
table, NaN meaning "never met"; see docs/decisions/trust_game.md for why a
dense table rather than a sorted key array.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trustmarl_cli.trust.params import TrustParams

INITIAL_CAPACITY = 256  # vehicle slots allocated up front; the table doubles when a larger slot arrives [-]


def update_trust(trust: np.ndarray, delta: np.ndarray, alpha_hat: float) -> np.ndarray:
    """Eq 17: T_ij(t+1) = (1 - α̂) T_ij(t) + α̂ δ(a_j^t), elementwise over pairs; α̂ is `TrustParams.alpha_hat`
    (Table 2) [-]."""
    return (1.0 - alpha_hat) * np.asarray(trust, dtype=float) + alpha_hat * np.asarray(delta, dtype=float)


def update_trust_asymmetric(trust: np.ndarray, delta: np.ndarray, alpha_up: float, alpha_down: float) -> np.ndarray:
    """Eq 17 with a rate per direction: T_ij(t+1) = (1 - a) T_ij(t) + a δ(a_j^t), a = α_down where δ < T_ij(t)
    (a defection pulls trust down) and α_up elsewhere (a cooperation), elementwise over pairs [-].

    Trust "is created slowly and destroyed in an instant" (Slovic 1993's asymmetry principle; Yu and Singh
    2000's update with a larger weight on negative evidence). The rates are `TrustParams.alpha_up` and
    `alpha_down`, argued in docs/decisions/robust_trust.md, 'The rates'; equal rates are Eq 17.
    """
    trust, delta = np.asarray(trust, dtype=float), np.asarray(delta, dtype=float)
    rate = np.where(delta < trust, alpha_down, alpha_up)
    return (1.0 - rate) * trust + rate * delta


def next_trust(trust: np.ndarray, delta: np.ndarray, params: TrustParams) -> np.ndarray:
    """T_ij after one observation under the episode's update (`TrustParams.update`): Eq 17 ("ewma", the
    default), or `update_trust_asymmetric` ("asymmetric") [-]."""
    if params.update == "asymmetric":
        return update_trust_asymmetric(trust, delta, params.alpha_up, params.alpha_down)
    return update_trust(trust, delta, params.alpha_hat)


def pairs_in_scan_range(x_m, is_owner, scan_range_m: float):
    """N_i(t) of Eq 12: every (i, j), i an owner (a CAV), j != i, with |x_i - x_j| <= d_s (Table 2).

    `x_m` is each vehicle's corridor position [m] (slot order); returns two int arrays,
    grouped by i. One sort and two searchsorted calls, no loop over vehicles.
    """
    x = np.asarray(x_m, dtype=float)
    order = np.argsort(x, kind="stable")
    x_sorted = x[order]
    owners = np.flatnonzero(np.asarray(is_owner, dtype=bool))
    lo = np.searchsorted(x_sorted, x[owners] - scan_range_m, side="left")
    hi = np.searchsorted(x_sorted, x[owners] + scan_range_m, side="right")
    counts = hi - lo
    pair_i = np.repeat(owners, counts)
    starts = np.repeat(np.cumsum(counts) - counts, counts)
    ranks = np.arange(counts.sum()) - starts + np.repeat(lo, counts)
    pair_j = order[ranks]
    not_self = pair_i != pair_j
    return pair_i[not_self], pair_j[not_self]


class PairMemory:
    """T_ij remembered per slot pair while both vehicles stay in the network (Section 4.2.1).

    Dense (capacity x capacity) float table, NaN = never met. Memory stays bounded
    because slots are reused: call `forget` for departed vehicles before their slot
    is handed to a new vehicle.
    """

    def __init__(self, capacity: int = INITIAL_CAPACITY, *, initial_trust: float):
        """`initial_trust` is T_ij(0) (Table 2, `TrustParams.initial_trust`), what a pair never met reads."""
        self._table = np.full((capacity, capacity), np.nan)
        self.initial_trust = float(initial_trust)

    @property
    def capacity(self) -> int:
        """Number of vehicle slots the table holds now [-]."""
        return self._table.shape[0]

    @property
    def table(self) -> np.ndarray:
        """The (capacity x capacity) table itself, NaN = never met, for compiled readers (`lookup`'s rule);
        read-only to them: writes go through `write`."""
        return self._table

    @property
    def n_known(self) -> int:
        """Number of pairs with a remembered value [-]."""
        return int(np.count_nonzero(~np.isnan(self._table)))

    def known(self, i, j) -> np.ndarray:
        """Whether each pair (i, j) has a remembered value."""
        i, j = np.asarray(i, dtype=np.int64), np.asarray(j, dtype=np.int64)
        inside = (i < self.capacity) & (j < self.capacity)
        out = np.zeros(i.shape, dtype=bool)
        out[inside] = ~np.isnan(self._table[i[inside], j[inside]])
        return out

    def lookup(self, i, j) -> np.ndarray:
        """T_ij for each pair; pairs never met get the initial trust T_ij(0) (Table 2)."""
        i, j = np.asarray(i, dtype=np.int64), np.asarray(j, dtype=np.int64)
        inside = (i < self.capacity) & (j < self.capacity)
        out = np.full(i.shape, self.initial_trust)
        stored = self._table[i[inside], j[inside]]
        out[inside] = np.where(np.isnan(stored), self.initial_trust, stored)
        return out

    def write(self, i, j, values) -> None:
        """Store T_ij for each pair (the last value wins if a pair repeats)."""
        i, j = np.asarray(i, dtype=np.int64), np.asarray(j, dtype=np.int64)
        if i.size:
            self._ensure_capacity(int(max(i.max(), j.max())) + 1)
        self._table[i, j] = values

    def forget(self, slots) -> None:
        """Drop every pair involving a departed vehicle, as truster and as trusted."""
        slots = np.asarray(slots, dtype=np.int64)
        slots = slots[slots < self.capacity]
        self._table[slots, :] = np.nan
        self._table[:, slots] = np.nan

    def _ensure_capacity(self, needed: int) -> None:
        if needed <= self.capacity:
            return
        grown = np.full((max(needed, 2 * self.capacity),) * 2, np.nan)
        grown[: self.capacity, : self.capacity] = self._table
        self._table = grown


def pair_keys(i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """One integer per pair (i[k], j[k]) of non-negative int64 rows, equal exactly where the pairs are; j.size > 0."""
    return i * (int(j.max()) + 1) + j


def any_pair_repeats(i: np.ndarray, j: np.ndarray) -> bool:
    """Whether some pair (i[k], j[k]) of non-negative int64 rows is listed more than once; j.size > 0."""
    keys = np.sort(pair_keys(i, j))
    return bool(np.any(keys[1:] == keys[:-1]))


def observe_interactions(memory: PairMemory, i, j, delta, params: TrustParams | float, *,
                         check_unique: bool = True) -> np.ndarray:
    """Eq 17 (or the episode's robust update) applied to remembered trust: look up T_ij, update with δ, write
    back, return the new T_ij.

    `params` are the episode's `TrustParams` (`next_trust` reads its update and rates); a bare number is α̂ of
    Eq 17, as callers before the robust update passed it. Each pair must appear at most once per call (one call
    per interaction role, or combine a pair's δ first); callers whose pairs are unique by construction may skip
    the check.
    """
    i, j = np.asarray(i, dtype=np.int64), np.asarray(j, dtype=np.int64)
    if check_unique and i.size:
        if any_pair_repeats(i, j):
            raise ValueError("observe_interactions: a pair (i, j) appears more than once")
    if isinstance(params, TrustParams):
        new = next_trust(memory.lookup(i, j), delta, params)
    else:
        new = update_trust(memory.lookup(i, j), delta, float(params))
    memory.write(i, j, new)
    return new


def repeat_index(ri, rj) -> np.ndarray:
    """For each pair (ri[k], rj[k]) in listing order, how often the same pair was listed before it (0 the first
    time). Pooled trust (`TrustParams.sharing` "fleet") lists one shared truster row many times: the updates of
    round r (repeat index r) are then unique pairs, applied after round r - 1's."""
    ri, rj = np.asarray(ri, dtype=np.int64), np.asarray(rj, dtype=np.int64)
    if ri.size == 0:
        return np.zeros(0, dtype=np.int64)
    key = pair_keys(ri, rj)
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    starts = np.r_[0, np.flatnonzero(sorted_key[1:] != sorted_key[:-1]) + 1]
    group_start = np.repeat(starts, np.diff(np.r_[starts, key.size]))
    out = np.empty(key.size, dtype=np.int64)
    out[order] = np.arange(key.size) - group_start
    return out


@dataclass(frozen=True)
class TrustView:
    """What a controller may read: T_ij between the vehicles of the current step (local indices)."""

    memory: PairMemory
    rows: np.ndarray  # memory row of each vehicle of the step
    tau: float
    initial_trust: float
    truster_rows: np.ndarray | None = None  # memory row of each vehicle as truster; None: `rows` (pairwise trust)

    @property
    def trusting_rows(self) -> np.ndarray:
        """The memory row each vehicle of the step trusts from: its own, or under fleet sharing the fleet's."""
        return self.rows if self.truster_rows is None else self.truster_rows

    def between(self, i, j) -> np.ndarray:
        """T_ij for local index arrays i (truster) and j (trusted); T(0) for pairs never met [-]. Under fleet
        sharing every truster reads the fleet's row: T_j."""
        i, j = np.asarray(i, dtype=np.int64), np.asarray(j, dtype=np.int64)
        return self.memory.lookup(self.trusting_rows[i], self.rows[j])


@dataclass(frozen=True)
class UniformTrust:
    """A view with every pair at T(0): methods without trust, and states that carry none."""

    tau: float
    initial_trust: float

    def between(self, i, j) -> np.ndarray:
        """T(0) for every pair (i, j) [-]."""
        return np.full(np.asarray(i).shape, self.initial_trust)
