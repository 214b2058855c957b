"""Trust and rewards observed during a SUMO episode: the simulation side of Eqs 7-13 and 17-18.

`TrustTracker` runs at every decision step of every method (it is an observer):
it works out δ for the neighbours that are in an interaction role with a CAV,
updates the remembered T_ij (Eq 17), computes every CAV's self, cooperative and
total reward (Eqs 7-13), and aggregates what the `trust` table and the episode
row report. Only trust-using controllers read its `TrustView`.

Everything is vectorized over the vehicles of the step; pairs are index arrays.
Vehicles are fleet slots (never reused in an episode); the pair table uses
compact rows that are handed back when a vehicle leaves, so it stays the size
of the vehicles present, not of the demand plan. The definitions of δ and the
alternatives we rejected are in docs/decisions/trust_integration.md.

The true driving style (`group`) enters only the report aggregates, never δ,
trust or any decision.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from trustmarl_cli.traffic import idm
from trustmarl_cli.traffic.human_driver import (
    ACCEL_LANE,
    LEFT,
    HumanDecisions,
    RoadState,
    leader_speed,
    with_lane_end_obstacle,
)
from trustmarl_cli.traffic.neighbors import LaneNeighbors
from trustmarl_cli.trust.params import TrustParams
from trustmarl_cli.trust.rewards import (
    cooperation_factor,
    cooperative_reward,
    mean_neighbour_trust,
    self_reward,
    total_reward,
    trust_for_cooperation_factor,
)
from trustmarl_cli.trust.update import INITIAL_CAPACITY, PairMemory, pairs_in_scan_range, update_trust

ROLES = ("leader", "cut_in", "target_follower")  # interaction roles of j towards i (Eq 18)
N_GROUPS = 4  # reporting groups of the trusted vehicle: cooperative, normal, aggressive (STYLES order), CAV
REASON_FRACTION = 0.5  # a leader has a reason to brake when its own situation asks for this share of the threshold [-]
YIELD_DECEL_MPS2 = 0.3  # a target-lane follower slowing at least this much over the step makes room [m/s^2]
CUT_IN_FRACTION = 0.5  # a cut-in is courteous when i need not brake harder than this share of b [-]
MERGER_APPROACH_M = 50.0  # a CAV this close before the acceleration lane already wants to merge [m]


@dataclass(frozen=True)
class TrustDefaults:
    """δ thresholds of the simulation layer (ours; docs/decisions/trust_integration.md)."""

    yield_decel_mps2: float = YIELD_DECEL_MPS2
    """Target-lane follower: slowing this much over the interaction step counts as making room [m/s^2]."""
    reason_fraction: float = REASON_FRACTION
    """Leader: braking is provoked when its own leader, lane end or merger asks for this share of the
    brake threshold [-]."""
    cut_in_fraction: float = CUT_IN_FRACTION
    """Cut-in: courteous (δ = 1) when i's nominal IDM behind j brakes at most this share of the
    brake threshold; at the desired IDM gap and 27 m/s that is about -0.7 m/s^2 [-]."""


@dataclass(frozen=True)
class TrustView:
    """What a controller may read: T_ij between vehicles of the current step (local indices)."""

    memory: PairMemory
    rows: np.ndarray  # memory row of each vehicle of the step
    tau: float

    def between(self, i, j) -> np.ndarray:
        """T_ij for local index arrays i (truster) and j (trusted); T(0) for pairs never met [-]."""
        i, j = np.asarray(i, dtype=np.int64), np.asarray(j, dtype=np.int64)
        return self.memory.lookup(self.rows[i], self.rows[j])


@dataclass
class IntervalTotals:
    """Sums per trust-table interval (rows) accumulated over decision steps."""

    n: int
    trust_sum: np.ndarray = field(init=False)  # (n, N_GROUPS): T_ij after each δ observation, by j's group
    trust_count: np.ndarray = field(init=False)
    observations: np.ndarray = field(init=False)
    cooperative_observations: np.ndarray = field(init=False)
    games: np.ndarray = field(init=False)
    cooperative_games: np.ndarray = field(init=False)
    lambda_sum: np.ndarray = field(init=False)
    reward_sum: np.ndarray = field(init=False)
    agent_steps: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.trust_sum = np.zeros((self.n, N_GROUPS))
        self.trust_count = np.zeros((self.n, N_GROUPS), dtype=np.int64)
        for name in ("observations", "cooperative_observations", "games", "cooperative_games", "agent_steps"):
            setattr(self, name, np.zeros(self.n, dtype=np.int64))
        self.lambda_sum = np.zeros(self.n)
        self.reward_sum = np.zeros(self.n)


class TrustTracker:
    """Trust memory, δ observation and reward bookkeeping of one episode."""

    def __init__(self, n_slots: int, *, warmup_s: float, end_s: float, interval_s: float,
                 params: TrustParams = TrustParams(), defaults: TrustDefaults = TrustDefaults()):
        self.params, self.defaults = params, defaults
        self.memory = PairMemory(INITIAL_CAPACITY, params.initial_trust)
        self.warmup_s, self.end_s, self.interval_s = float(warmup_s), float(end_s), float(interval_s)
        self.totals = IntervalTotals(max(1, math.ceil((end_s - warmup_s) / interval_s - 1e-9)))
        self._row_of = np.full(n_slots, -1, dtype=np.int64)
        self._row_used = np.zeros(INITIAL_CAPACITY, dtype=bool)
        self._departed: list[np.ndarray] = []
        self._local = np.full(n_slots, -1, dtype=np.int64)
        self._prev_speed = np.full(n_slots, np.nan)
        self._prev_lane = np.full(n_slots, -1, dtype=np.int64)
        self._prev_leader = np.full(n_slots, -1, dtype=np.int64)
        self._prev_jerk_sum = np.zeros(n_slots)
        self._prev_jerk_count = np.zeros(n_slots, dtype=np.int64)
        self._prev_time = np.nan
        self._intent = (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), np.zeros(0, np.int64))
        # episode means over CAV decision steps in the collection window
        self.sums = {"lambda": 0.0, "self": 0.0, "coop": 0.0, "total": 0.0}
        self.agent_steps = 0
        # δ observations of the whole episode by role, group of j and δ (diagnostics and tests)
        self.role_counts = np.zeros((len(ROLES), N_GROUPS, 2), dtype=np.int64)

    # ------------------------------------------------------------------ slots
    def departed(self, slots: np.ndarray) -> None:
        """Vehicles left the network: their trust (as truster and as trusted) is forgotten at the next step."""
        self._departed.append(np.asarray(slots, dtype=np.int64))

    def _rows_for(self, slots: np.ndarray) -> np.ndarray:
        if self._departed:
            gone = np.concatenate(self._departed)
            self._departed.clear()
            rows = self._row_of[gone]
            rows = rows[rows >= 0]
            self.memory.forget(rows)
            self._row_used[rows] = False
            self._row_of[gone] = -1
        rows = self._row_of[slots]
        new = rows < 0
        if new.any():
            free = np.flatnonzero(~self._row_used)
            k = int(new.sum())
            if free.size < k:
                grown = np.zeros(2 * self._row_used.size + k, dtype=bool)
                grown[: self._row_used.size] = self._row_used
                self._row_used = grown
                free = np.flatnonzero(~self._row_used)
            given = free[:k]  # lowest free rows first (PairMemory's contract)
            self._row_used[given] = True
            self._row_of[slots[new]] = given
            rows = self._row_of[slots]
        return rows

    def _interval(self, time_s: float) -> int:
        if not self.warmup_s <= time_s < self.end_s:
            return -1
        return min(int((time_s - self.warmup_s) // self.interval_s), self.totals.n - 1)

    # ------------------------------------------------------------------ per decision step
    def observe(self, time_s: float, road: RoadState, human: HumanDecisions, is_cav: np.ndarray,
                slots: np.ndarray, group: np.ndarray, jerk_sum: np.ndarray, jerk_count: np.ndarray) -> TrustView:
        """δ for every CAV's interaction partners since the last step, Eq 17, and the rewards of Eqs 7-13.

        `group` is the true style code of each vehicle (report aggregates only); `jerk_sum` and
        `jerk_count` are the recorder's cumulative |jerk| per vehicle (Eq 10 over the step).
        """
        p, n = self.params, slots.size
        rows = self._rows_for(slots)
        if not is_cav.any() and self._intent[0].size == 0:
            # No CAV observes anyone: nothing to judge or reward (all-human traffic costs nothing here).
            self._remember(time_s, road, human.own, slots, jerk_sum, jerk_count)
            return TrustView(self.memory, rows, p.tau)
        local = self._local
        local[slots] = np.arange(n)
        k = self._interval(time_s)
        own = human.own
        dt = time_s - self._prev_time
        accel = (road.speed - self._prev_speed[slots]) / dt if dt > 0 else np.full(n, np.nan)  # NaN: new vehicle
        cav = np.flatnonzero(is_cav)

        # --- leader and cut-in roles: j = i's own-lane leader within the scan range
        leader = own.leader[cav]
        has_leader = (leader >= 0) & (own.leader_gap[cav] <= p.scan_range_m)
        li, lj = cav[has_leader], leader[has_leader]
        # Does the leader have a reason to brake? Its own leader or the lane end (nominal IDM), its
        # own leader braking, or a merger beside or ahead of it.
        gap_j, speed_ahead_j = with_lane_end_obstacle(
            road, own.leader_gap, leader_speed(road, own.leader))
        asked = -idm.idm_acceleration(road.speed, gap_j, speed_ahead_j)
        ahead_brakes = np.where(own.leader >= 0, -accel[np.maximum(own.leader, 0)], 0.0)
        reason_level = self.defaults.reason_fraction * p.leader_brake_threshold_mps2
        with np.errstate(invalid="ignore"):
            reason = (asked >= reason_level) | (ahead_brakes >= reason_level) | human.merge_encounter
            braked = -accel[lj] > p.leader_brake_threshold_mps2  # NaN (new leader) is False
        cut_in = (self._prev_lane[slots[lj]] >= 0) & (self._prev_lane[slots[lj]] != road.lane[lj]) & (
            self._prev_leader[slots[li]] != slots[lj])
        # A cut-in is cooperative when it leaves i about its desired gap: i's nominal IDM behind j
        # brakes at most cut_in_fraction of b. A tighter cut-in takes the gap at i's expense.
        after_cut_in = idm.idm_acceleration(road.speed[li], own.leader_gap[li], road.speed[lj])
        courteous = after_cut_in >= -self.defaults.cut_in_fraction * p.leader_brake_threshold_mps2
        leader_event = braked | cut_in
        delta_lead = np.where(braked & ~reason[lj], 0.0, 1.0)
        delta_lead = np.where(cut_in & ~courteous, 0.0, delta_lead)
        ei, ej, ed = [li[leader_event]], [lj[leader_event]], [delta_lead[leader_event]]

        # --- target-lane follower role: pairs i recorded last step because it wanted to change
        pi_slot, pj_slot, gap0, lane0 = self._intent
        fi, fj = local[pi_slot], local[pj_slot]
        present = (fi >= 0) & (fj >= 0)
        fi, fj, gap0, lane0 = fi[present], fj[present], gap0[present], lane0[present]
        gap1 = road.x[fi] - road.length[fi] - road.x[fj]
        with np.errstate(invalid="ignore"):
            made_room = ((gap1 - gap0) >= -p.gap_tolerance_m) | (accel[fj] <= -self.defaults.yield_decel_mps2) | (
                road.lane[fj] != lane0)  # kept or opened the gap, slowed for i, or left the lane
        ei.append(fi)
        ej.append(fj)
        ed.append(made_room.astype(float))

        obs_i, obs_j, delta = np.concatenate(ei), np.concatenate(ej), np.concatenate(ed)
        if obs_i.size:
            role = np.concatenate([np.where(cut_in[leader_event], 1, 0), np.full(fi.size, 2)])
            np.add.at(self.role_counts, (role, group[obs_j], delta.astype(np.int64)), 1)
            key = obs_i * n + obs_j
            order = np.lexsort((delta, key))  # a pair with two roles keeps its smaller δ
            first = np.ones(order.size, dtype=bool)
            first[1:] = key[order[1:]] != key[order[:-1]]
            keep = order[first]
            obs_i, obs_j, delta = obs_i[keep], obs_j[keep], delta[keep]
            ri, rj = rows[obs_i], rows[obs_j]
            updated = update_trust(self.memory.lookup(ri, rj), delta, p.alpha_hat)
            self.memory.write(ri, rj, updated)
        else:
            updated = np.zeros(0)

        # --- rewards of every CAV (Eqs 7-13) and trust towards its neighbours
        pair_i, pair_j = pairs_in_scan_range(road.x, is_cav, p.scan_range_m)
        pair_trust = self.memory.lookup(rows[pair_i], rows[pair_j])
        jerk_steps = jerk_count - self._prev_jerk_count[slots]
        jerk = np.divide(jerk_sum - self._prev_jerk_sum[slots], jerk_steps, out=np.zeros(n), where=jerk_steps > 0)
        r_self = self_reward(own.leader_gap, jerk, road.speed, p)
        r_coop = cooperative_reward(pair_i, pair_j, pair_trust, r_self)
        # λ's partner: the target-lane follower i was watching, else its leader in scan range
        partner = np.full(n, -1, dtype=np.int64)
        partner[li] = lj
        partner[fi] = fj
        partner_trust = np.full(n, np.nan)
        has_partner = np.flatnonzero(partner >= 0)
        partner_trust[has_partner] = self.memory.lookup(rows[has_partner], rows[partner[has_partner]])
        lam = cooperation_factor(
            trust_for_cooperation_factor(partner_trust, mean_neighbour_trust(pair_i, pair_trust, n),
                                         p.initial_trust), p.tau)
        r_total = total_reward(r_self, r_coop, lam)

        if k >= 0:
            t = self.totals
            g = group[obs_j]
            t.trust_sum[k] += np.bincount(g, weights=updated, minlength=N_GROUPS)
            t.trust_count[k] += np.bincount(g, minlength=N_GROUPS)
            t.observations[k] += delta.size
            t.cooperative_observations[k] += int(delta.sum())
            if cav.size:
                lam_sum, tot_sum = float(lam[cav].sum()), float(r_total[cav].sum())
                t.lambda_sum[k] += lam_sum
                t.reward_sum[k] += tot_sum
                t.agent_steps[k] += cav.size
                self.sums["lambda"] += lam_sum
                self.sums["self"] += float(r_self[cav].sum())
                self.sums["coop"] += float(r_coop[cav].sum())
                self.sums["total"] += tot_sum
                self.agent_steps += cav.size

        self._remember(time_s, road, own, slots, jerk_sum, jerk_count)
        local[slots] = -1  # only this step's vehicles are ever mapped
        return TrustView(self.memory, rows, p.tau)

    def _remember(self, time_s: float, road: RoadState, own: LaneNeighbors, slots: np.ndarray,
                  jerk_sum: np.ndarray, jerk_count: np.ndarray) -> None:
        """What the next step compares against: speeds, lanes, leaders and jerk totals of this one."""
        self._prev_speed[slots] = road.speed
        self._prev_lane[slots] = road.lane
        self._prev_leader[slots] = np.where(own.leader >= 0, slots[np.maximum(own.leader, 0)], -1)
        self._prev_jerk_sum[slots] = jerk_sum
        self._prev_jerk_count[slots] = jerk_count
        self._prev_time = time_s

    def record_intents(self, time_s: float, road: RoadState, is_cav: np.ndarray, slots: np.ndarray,
                       lateral: np.ndarray, n_games: int = 0, n_cooperative_games: int = 0) -> None:
        """After the controller acted: remember whom each CAV that wants to change lanes watches.

        A CAV wants to change when it was commanded to (lateral != 0) or when it is still to merge
        (on or just before the acceleration lane). Its target-lane follower within the scan range
        is judged at the next step (`observe`).
        """
        merging = is_cav & (road.lane == ACCEL_LANE) & (road.x >= road.merge_start_x - MERGER_APPROACH_M)
        direction = np.where(merging, LEFT, np.where(is_cav, lateral, 0)).astype(np.int64)
        wants = np.flatnonzero(direction != 0)
        empty = (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), np.zeros(0, np.int64))
        if wants.size:
            target = road.index.neighbors(road.lane + direction)
            f = target.follower[wants]
            ok = (f >= 0) & (target.follower_gap[wants] <= self.params.scan_range_m)
            w = wants[ok]
            self._intent = (slots[w], slots[f[ok]], target.follower_gap[w], road.lane[w] + direction[w])
        else:
            self._intent = empty
        k = self._interval(time_s)
        if k >= 0 and n_games:
            self.totals.games[k] += n_games
            self.totals.cooperative_games[k] += n_cooperative_games

    # ------------------------------------------------------------------ results
    def episode_means(self) -> dict[str, float]:
        """Mean λ and rewards over every CAV decision step of the collection window (NaN without CAVs)."""
        n = self.agent_steps
        nan = float("nan")
        return {
            "mean_lambda": self.sums["lambda"] / n if n else nan,
            "mean_reward_self": self.sums["self"] / n if n else nan,
            "mean_reward_coop": self.sums["coop"] / n if n else nan,
            "mean_reward_total": self.sums["total"] / n if n else nan,
        }

    def interval_columns(self) -> dict[str, np.ndarray]:
        """Columns of the `trust` table (docs/decisions/trust_integration.md), one row per interval."""
        t = self.totals
        begin = self.warmup_s + self.interval_s * np.arange(t.n)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean_trust = t.trust_sum / t.trust_count
            share = lambda num, den: np.where(den > 0, num / np.maximum(den, 1), np.nan)  # noqa: E731
            return {
                "begin_s": begin,
                "end_s": np.minimum(begin + self.interval_s, self.end_s),
                "mean_trust_cooperative": mean_trust[:, 0],
                "mean_trust_normal": mean_trust[:, 1],
                "mean_trust_aggressive": mean_trust[:, 2],
                "mean_trust_cav": mean_trust[:, 3],
                "n_trust_cooperative": t.trust_count[:, 0],
                "n_trust_normal": t.trust_count[:, 1],
                "n_trust_aggressive": t.trust_count[:, 2],
                "n_trust_cav": t.trust_count[:, 3],
                "n_observations": t.observations,
                "cooperative_observation_share": share(t.cooperative_observations, t.observations),
                "n_games": t.games,
                "n_cooperative_games": t.cooperative_games,
                "cooperative_game_share": share(t.cooperative_games, t.games),
                "mean_lambda": share(t.lambda_sum, t.agent_steps),
                "mean_reward_total": share(t.reward_sum, t.agent_steps),
            }
