"""Who did what to which CAV: the interaction roles of Eq 18, observed along the whole corridor.

`TrustObserver` is the stateful side of Section 4.2 inside a SUMO episode. At each
of its steps it finds every neighbour j that is in an interaction role towards a
CAV i, asks the pure δ functions of `trust.evidence` for a verdict, and applies
Eq 17 (or the robust update the scenario's `trust.update` selects) through
`trust.update.observe_interactions` (the per-role reference in
episode/trust_roles.py; episode/trust_kernel.py, the same fused, is what runs).
It remembers what the next step compares against (speeds, lanes, leaders,
followers, intents) and when each pair was last judged in each role, so that a
pair gets at most one update per role per judging period.

Roles (docs/decisions/trust_integration.md):
- target_follower: j follows in the lane i is trying to enter, until i is in it;
- cut_in: j changed into i's lane and became its leader (a ramp merger included);
- close_follower: j has followed i in its lane since the last step;
- leader_brake: j, i's leader since the last step, braked hard without a reason.

Everything is vectorized over the vehicles of the step; pairs are index arrays.
Fleet slots are never reused in an episode, so they map to compact rows of the
pair tables, handed back when a vehicle leaves. The true driving style never
enters here: the metrics layer bins the returned observations by style.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trustmarl_cli.episode.trust_kernel import role_evidence_fused, update_in_order, update_pooled
from trustmarl_cli.episode.trust_roles import ROLES, Intents, PreviousStep
from trustmarl_cli.spec.models import SafeBoundSpec, TrustEvidenceSpec
from trustmarl_cli.traffic.human_driver import ACCEL_LANE, LEFT, HumanDecisions, RoadState
from trustmarl_cli.trust.params import TrustParams
from trustmarl_cli.trust.update import INITIAL_CAPACITY, PairMemory, TrustView

MERGER_APPROACH_M = 50.0  # a CAV on the ramp this close to the acceleration lane is already trying to enter [m]
NEVER = -np.inf  # last-judged time of a pair never judged [s]
FLEET_ROW = 0  # under fleet sharing, the memory row every CAV trusts from; never a vehicle's


@dataclass(frozen=True)
class TrustObservation:
    """What one observer step produced (local indices into the step's vehicles)."""

    truster: np.ndarray  # i, a CAV
    trusted: np.ndarray  # j
    role: np.ndarray  # index into ROLES
    delta: np.ndarray  # 0.0 or 1.0
    trust: np.ndarray  # T_ij after the update (Eq 17)
    partner: np.ndarray  # per vehicle: its interaction partner for λ (Eq 13), -1 when none
    view: TrustView

    @staticmethod
    def empty(n: int, view: TrustView) -> TrustObservation:
        none = np.zeros(0, dtype=np.int64)
        return TrustObservation(none, none, none, np.zeros(0), np.zeros(0), np.full(n, -1, dtype=np.int64), view)


class TrustObserver:
    """Trust memory of one episode, updated from observed interactions (Eqs 17-18)."""

    def __init__(self, n_slots: int, params: TrustParams, evidence: TrustEvidenceSpec,
                 cav_bound: SafeBoundSpec | None = None):
        """`cav_bound`: the collision-avoidance bound the CAVs drive by (a learned method under the `safe`
        bound), by which a CAV close follower is judged (`trust_roles.follower_own_law`); None: IDM."""
        self.params, self.evidence, self.cav_bound = params, evidence, cav_bound
        self.memory = PairMemory(INITIAL_CAPACITY, initial_trust=params.initial_trust)
        self._periods = np.array([evidence.target_follower_period_s, 0.0, evidence.close_follower_period_s,
                                  evidence.leader_brake_period_s])
        self._last_judged = np.full((INITIAL_CAPACITY, INITIAL_CAPACITY, len(ROLES)), NEVER)
        self._row_of = np.full(n_slots, -1, dtype=np.int64)
        self._row_used = np.zeros(INITIAL_CAPACITY, dtype=bool)
        self._fleet = params.sharing == "fleet"
        self._row_used[FLEET_ROW] = self._fleet  # reserved: no vehicle gets it, no departure forgets it
        self._departed: list[np.ndarray] = []
        self._local = np.full(n_slots, -1, dtype=np.int64)
        self._previous = PreviousStep.unseen(n_slots)
        self._intents = Intents.none()

    # ------------------------------------------------------------------ slots and rows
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
            self._last_judged[rows, :, :] = NEVER
            self._last_judged[:, rows, :] = NEVER
            self._row_used[rows] = False
            self._row_of[gone] = -1
        rows = self._row_of[slots]
        new = rows < 0
        if new.any():
            free = np.flatnonzero(~self._row_used)
            k = int(new.sum())
            if free.size < k:
                self._grow(2 * self._row_used.size + k)
                free = np.flatnonzero(~self._row_used)
            given = free[:k]  # lowest free rows first (PairMemory's contract)
            self._row_used[given] = True
            self._row_of[slots[new]] = given
            rows = self._row_of[slots]
        return rows

    def _grow(self, capacity: int) -> None:
        used = np.zeros(capacity, dtype=bool)
        used[: self._row_used.size] = self._row_used
        self._row_used = used
        old = self._last_judged
        self._last_judged = np.full((capacity, capacity, len(ROLES)), NEVER)
        self._last_judged[: old.shape[0], : old.shape[1]] = old

    def view(self, rows: np.ndarray) -> TrustView:
        trusters = np.full(rows.shape, FLEET_ROW, dtype=np.int64) if self._fleet else None
        return TrustView(self.memory, rows, self.params.tau, self.params.initial_trust, trusters)

    def view_for(self, slots: np.ndarray) -> TrustView:
        """Trust between these vehicles without observing anything (steps between observer steps)."""
        return self.view(self._rows_for(slots))

    # ------------------------------------------------------------------ one step
    def observe(self, time_s: float, road: RoadState, human: HumanDecisions, accel_now: np.ndarray,
                is_cav: np.ndarray, slots: np.ndarray) -> TrustObservation:
        """Judge every role pair of this step (Eq 18), update T_ij (Eq 17), and remember the step.

        `accel_now` is SUMO's acceleration of each vehicle at this step [m/s^2].
        """
        n = slots.size
        rows = self._rows_for(slots)
        view = self.view(rows)
        if not is_cav.any() and self._intents.cav.size == 0:
            self._remember(time_s, road, human, slots)  # nobody judges: all-human traffic costs nothing here
            return TrustObservation.empty(n, view)
        intents = self._intents
        self._local[slots] = np.arange(n)
        watching = Intents(self._local[intents.cav], self._local[intents.follower], intents.gap_m, intents.lane,
                           intents.plan_mps2)
        self._local[slots] = -1  # only this step's vehicles are ever mapped
        found = role_evidence_fused(time_s, road, human, accel_now, is_cav, slots, self._previous, watching,
                                    self.params.scan_range_m, self.evidence, self.cav_bound)  # = role_evidence, fused
        truster, trusted, role, delta = found.truster, found.trusted, found.role, found.delta
        ri, rj = rows[truster], rows[trusted]
        due = time_s - self._last_judged[ri, rj, role] >= self._periods[role]  # per judging pair, shared or not
        truster, trusted, role, delta, ri, rj = (a[due] for a in (truster, trusted, role, delta, ri, rj))
        self._last_judged[ri, rj, role] = time_s
        if self._fleet:  # the same judgements, pooled in the fleet's row: one T_j per trusted vehicle
            updated = update_pooled(self.memory, np.full(ri.shape, FLEET_ROW, dtype=np.int64), rj, role, delta,
                                    self.params)
        else:  # = update_by_role, fused for speed
            updated = update_in_order(self.memory, ri, rj, role, delta, self.params)  # Eq 17, or the robust update
        partner = self._partners(human, is_cav, (found.watcher, found.watched))
        self._remember(time_s, road, human, slots)
        return TrustObservation(truster, trusted, role, delta, updated, partner, view)

    @staticmethod
    def _partners(human: HumanDecisions, is_cav: np.ndarray, watched) -> np.ndarray:
        """λ's partner (Eq 13): the target-lane follower i watched, else its own-lane leader [local index]."""
        partner = np.where(is_cav, human.own.leader, -1).astype(np.int64)
        watcher, follower = watched
        partner[watcher] = follower
        return partner

    def _remember(self, time_s: float, road: RoadState, human: HumanDecisions, slots: np.ndarray) -> None:
        own = human.own
        previous = self._previous
        previous.speed[slots] = road.speed
        previous.lane[slots] = road.lane
        previous.leader[slots] = np.where(own.leader >= 0, slots[np.maximum(own.leader, 0)], -1)
        previous.follower[slots] = np.where(own.follower >= 0, slots[np.maximum(own.follower, 0)], -1)
        previous.follower_gap[slots] = own.follower_gap
        previous.time_s = time_s

    # ------------------------------------------------------------------ after the controller acted
    def note_intents(self, road: RoadState, is_cav: np.ndarray, slots: np.ndarray, lateral: np.ndarray,
                     follower_plan: np.ndarray | None = None) -> None:
        """Remember which CAVs try to enter a lane, and their follower there within the scan range.

        A CAV tries when it is on (or MERGER_APPROACH_M before) the acceleration lane, or when it was
        commanded to change (lateral != 0). `follower_plan` (per vehicle, `Actions.follower_plan`; None: no
        game planned for anyone) is the acceleration a game asked of each vehicle as a target-lane follower
        [m/s^2], NaN where none. The pair is judged at the next step.
        """
        merging = is_cav & (road.lane == ACCEL_LANE) & (road.x >= road.merge_start_x - MERGER_APPROACH_M)
        direction = np.where(merging, LEFT, np.where(is_cav, lateral, 0)).astype(np.int64)
        wants = np.flatnonzero(direction != 0)
        if not wants.size:
            self._intents = Intents.none()
            return
        target = road.index.neighbors(road.lane + direction)
        f = target.follower[wants]
        ok = (f >= 0) & (target.follower_gap[wants] <= self.params.scan_range_m)
        w, f = wants[ok], f[ok]
        plan = np.full(f.size, np.nan) if follower_plan is None else follower_plan[f]
        self._intents = Intents(slots[w], slots[f], target.follower_gap[w], road.lane[w] + direction[w], plan)
