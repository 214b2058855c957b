"""The episode stepper: one seam between a running SUMO episode and whatever decides for its CAVs.

    stepper.advance()           step SUMO (0.1 s steps) to the next decision step; False when over
    state = stepper.observe()   read the state, run the human model, observe trust, hand out rewards
    stepper.apply(actions)      the CAVs' actions plus the human model's decisions, sent to SUMO

`run_episode` drives it with a registered controller; the learners' environment
drives the same object with policy actions. Every step reads only what must be
read every step (accelerations for jerk, lanes of vehicles about to merge); the
full state is read at decision steps, where everything runs vectorized.

Two rates: the human model (MOBIL, yielding), trust observation and the metrics
that need the full state run every `scenario.decision_interval_s` (1 s by
default); a controller may ask for decisions more often (`decision_interval_s`
on the controller, a divisor of the scenario's), and then gets light states
in between (`TrafficState.human` is None, nothing but its CAVs is commanded).

Between a controller's decisions its accelerations are held (one setAcceleration
with the interval as duration), or, where `Actions.ramp` asks for it (the learned
methods), ramped: re-sent at every 0.1 s step on a line from the CAV's realised
acceleration at the decision to the command, reached at the interval's last step
(`_Ramp`; docs/decisions/learning.md, 'Decision rate').
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, field

import numpy as np

from trustmarl_cli.control.base import Actions, TrafficState
from trustmarl_cli.control.params import EpisodeParams
from trustmarl_cli.errors import SimulationError, SpecError
from trustmarl_cli.metrics.recorder import VehicleRecorder
from trustmarl_cli.metrics.safety import closing_ttc, time_to_reach, ttc_zone_bounds
from trustmarl_cli.metrics.authority import AuthorityCounts
from trustmarl_cli.metrics.shield import ShieldCounts
from trustmarl_cli.metrics.timespace import TimespaceRecorder
from trustmarl_cli.metrics.trust_switch import SwitchTrustRecorder
from trustmarl_cli.metrics.trust_totals import TrustTotals
from trustmarl_cli.metrics.zone import merge_zone_bounds
from trustmarl_cli.episode.human_noise import HumanNoise
from trustmarl_cli.episode.trust_observer import TrustObserver
from trustmarl_cli.episode.fleet import Fleet
from trustmarl_cli.sim.network import LaneGeometry
from trustmarl_cli.sim.scenario import VEHICLE_LENGTH_M
from trustmarl_cli.sim.session import SumoSession
from trustmarl_cli.spec import ScenarioSpec
from trustmarl_cli.spec.models import SafeBoundSpec
from trustmarl_cli.traffic.drivers import DECEPTIVE_STYLE
from trustmarl_cli.traffic.human_driver import RoadState
from trustmarl_cli.traffic.human_kernel import human_decisions_fused
from trustmarl_cli.trust.rewards import AgentRewards
from trustmarl_cli.trust.rewards_kernel import step_rewards_fused

PET_LOOKAROUND_M = 200.0  # neighbours farther than this do not enter the merge PET [m]


@dataclass(frozen=True)
class LaneTable:
    """Lane id -> corridor lane, corridor x offset and SUMO lane index, as arrays indexed by a lane code."""

    code_of: dict[str, int]
    corridor: np.ndarray
    offset: np.ndarray
    index: np.ndarray

    @staticmethod
    def build(lanes: dict[str, LaneGeometry]) -> LaneTable:
        ordered = list(lanes.values())
        code_of = {lane.lane_id: k for k, lane in enumerate(ordered)}
        # The last code stands for "not on a known lane" (teleporting, or not yet inserted).
        corridor = np.array([lane.corridor_lane for lane in ordered] + [-1], dtype=np.int8)
        offset = np.array([lane.x_offset_m for lane in ordered] + [np.nan])
        index = np.array([lane.index for lane in ordered] + [-1], dtype=np.int64)
        return LaneTable(code_of, corridor, offset, index)

    def codes(self, lane_ids: list[str]) -> np.ndarray:
        unknown = itertools.repeat(len(self.code_of))
        return np.fromiter(map(self.code_of.get, lane_ids, unknown), dtype=np.int64, count=len(lane_ids))


@dataclass
class EpisodeClock:
    step_length_s: float
    warmup_s: float
    end_of_collection_s: float
    hard_end_s: float
    human_every: int  # steps between human-model decisions
    budget_s: float | None  # simulated-time budget [s]
    wall_deadline: float | None  # time.monotonic() after which the episode is abandoned

    @staticmethod
    def for_scenario(scenario: ScenarioSpec, wall_budget_s: float | None) -> EpisodeClock:
        return EpisodeClock(
            scenario.step_length_s, scenario.warmup_s, scenario.end_of_collection_s,
            scenario.end_of_collection_s + scenario.max_drain_s, scenario.decision_every_steps,
            scenario.sim_time_budget_s, None if wall_budget_s is None else time.monotonic() + wall_budget_s,
        )


@dataclass(frozen=True)
class MergeEncounter:
    pet_s: float  # NaN when nobody is near
    ttc_s: float  # inf when nobody closes in
    follower_id: str | None


def merge_encounter(session: SumoSession, veh_id: str, speed: float) -> MergeEncounter:
    """PET and TTC with the new leader and follower at the instant of the merge.

    PET is estimated as the time until the new follower reaches the point the
    merger now occupies, or since the new leader left it, at current speeds
    (docs/metrics.md): SUMO's SSM device reports no PET for these merges.
    """
    pet, ttc, follower_id = np.inf, np.inf, None
    leader = session.leader(veh_id, PET_LOOKAROUND_M)
    if leader is not None:
        leader_speed = session.speeds([leader[0]])[0]
        pet = min(pet, time_to_reach(leader[1], speed))
        ttc = min(ttc, closing_ttc(leader[1], speed, leader_speed))
    follower = session.follower(veh_id, PET_LOOKAROUND_M)
    if follower is not None:
        follower_id = follower[0]
        follower_speed = session.speeds([follower_id])[0]
        pet = min(pet, time_to_reach(follower[1], follower_speed))
        ttc = min(ttc, closing_ttc(follower[1], follower_speed, speed))
    return MergeEncounter(float(pet) if np.isfinite(pet) else np.nan, float(ttc), follower_id)


@dataclass
class MergeWatch:
    """Ramp vehicles not yet merged: their lane is read every step, so merges are timed to 0.1 s."""

    pending: list[str] = field(default_factory=list)

    def update(self, session: SumoSession, fleet: Fleet, recorder: VehicleRecorder, time_s: float) -> None:
        if not self.pending:
            return
        still = []
        for veh_id, lane_id in zip(self.pending, session.lanes(self.pending)):
            slot = fleet.slot_of[veh_id]
            if lane_id == "merge_0":
                recorder.record_accel_lane_entry(slot, time_s)
            merged = lane_id != "merge_0" and lane_id.startswith(("merge_", "exit_", "down_"))
            if merged:
                position = session.positions([veh_id])[0] if lane_id.startswith("merge_") else np.nan
                encounter = merge_encounter(session, veh_id, session.speeds([veh_id])[0])
                follower_slot = fleet.slot_of.get(encounter.follower_id, -1)
                style = fleet.plan.traits.style[follower_slot] if follower_slot >= 0 else -1
                recorder.record_merge(slot, time_s, position, encounter.pet_s, int(style))
                involved = [slot] if follower_slot < 0 else [slot, follower_slot]
                recorder.record_ttc(np.array(involved), np.full(len(involved), encounter.ttc_s))
                fleet.has_merged[slot] = True
            else:  # still on the ramp or the acceleration lane, or teleporting (lane "")
                still.append(veh_id)
        self.pending = still

    def forget(self, arrived: set[str]) -> None:
        self.pending = [v for v in self.pending if v not in arrived]


@dataclass
class _Decision:
    """What `observe` read, kept for `apply` (ids and lane codes of the vehicles of the step)."""

    state: TrafficState
    ids: list[str]
    code: np.ndarray
    hold_s: float


@dataclass
class _Ramp:
    """CAV accelerations ramping over one controller interval of `steps` simulation steps: step j (1..steps)
    commands a0 + (a1 - a0) j / steps, a0 the realised acceleration at the decision, a1 the command.

    Each value is sent for one step (the speed line restarts from the realised speed every step, so a step
    SUMO's safe speed cut short is not made up for later). Of the commands a_j the speed change over the
    interval is their sum, so the mean acceleration is a0 + (a1 - a0)(steps + 1)/(2 steps): `command_for`
    inverts that, giving the ramp target a realised mean corresponds to (what ran, in action terms).
    """

    ids: list[str]
    slots: np.ndarray
    start: np.ndarray  # a0 [m/s^2]
    target: np.ndarray  # a1 [m/s^2]
    steps: int
    sent: int = 0  # steps commanded so far

    def next_values(self) -> np.ndarray:
        return self.start + (self.target - self.start) * (self.sent / self.steps)

    def forget(self, arrived: set[str]) -> None:
        keep = np.array([veh_id not in arrived for veh_id in self.ids], dtype=bool)
        if not keep.all():
            self.ids = [veh_id for veh_id, kept in zip(self.ids, keep) if kept]
            self.slots, self.start, self.target = self.slots[keep], self.start[keep], self.target[keep]

    def command_for(self, slots: np.ndarray, realised: np.ndarray) -> np.ndarray:
        """The ramp target whose ramp gives each realised mean acceleration, for the ramped `slots`; others
        keep their realised value (a held command's mean is the command) [m/s^2]."""
        out = np.asarray(realised, dtype=float).copy()
        if not self.slots.size:
            return out
        order = np.argsort(self.slots, kind="stable")
        at = np.minimum(np.searchsorted(self.slots[order], slots), self.slots.size - 1)
        ramped = self.slots[order[at]] == slots
        start = self.start[order[at[ramped]]]
        out[ramped] = start + (out[ramped] - start) * (2.0 * self.steps / (self.steps + 1.0))
        return out


@dataclass(frozen=True)
class _Probe:
    """The CAVs of one commanded decision with a policy proposal, kept until the next decision reads them."""

    time_s: float
    slots: np.ndarray
    speed: np.ndarray  # v(t) [m/s]
    proposed: np.ndarray  # the policy's acceleration [m/s^2]
    idm_accel: np.ndarray | None = None  # the CAVs' own IDM accelerations on the decision's state [m/s^2]


@dataclass(frozen=True)
class ExecutedAccel:
    """What ran at the last decision with a policy proposal, per CAV of that decision (its CAV order)."""

    time_s: float  # when that decision was taken [s]
    slots: np.ndarray
    realised: np.ndarray  # (v(t+Δ) − v(t))/Δ [m/s^2]; NaN where the vehicle was not read at t+Δ
    proposed: np.ndarray  # the policy's acceleration [m/s^2]
    idm_accel: np.ndarray | None = None  # the CAVs' own IDM accelerations on the decision's state [m/s^2]


class EpisodeStepper:
    """A running episode, advanced decision step by decision step (see the module docstring).

    `params` is the episode's `EpisodeParams` (its scenario included), the object the controller was
    reset with: the trust observer (Eqs 17-18) and the rewards (Eqs 7-13) run on its `trust`.
    """

    def __init__(self, session: SumoSession, fleet: Fleet, lanes: LaneTable, recorder: VehicleRecorder,
                 params: EpisodeParams, clock: EpisodeClock, controller_interval_s: float | None = None,
                 rewards_every_step: bool = False, end_crashed_cavs: bool = False, noise_key: int | None = None,
                 cav_bound: SafeBoundSpec | None = None):
        self.session, self.fleet, self.lanes, self.recorder = session, fleet, lanes, recorder
        self.params, self.clock = params, clock
        self.scenario = scenario = params.scenario
        # the CAVs' own car-following bound (`loop.learned_cav_bound`), by which trust judges a CAV follower
        self.observer = TrustObserver(fleet.size, params.trust, scenario.trust.evidence, cav_bound)
        self.totals = TrustTotals(warmup_s=scenario.warmup_s, end_s=scenario.end_of_collection_s,
                                  interval_s=scenario.detector_period_s)
        self.controller_every = self._controller_every(controller_interval_s)
        # Rewards at every controller step are for training; episode means use the human-model steps of
        # every method alike, so evaluation runs skip the steps in between.
        self.rewards_every_step = rewards_every_step
        self.timespace = TimespaceRecorder.for_scenario(scenario)  # None unless the spec asks for it
        # Trust towards deceptive drivers by the time since their switch; None without deceptive drivers.
        self.switch_trust = (SwitchTrustRecorder(scenario.warmup_s, scenario.end_of_collection_s)
                             if fleet.deceives else None)
        self.watch = MergeWatch()
        self.step_count = 0
        self.time_s = 0.0
        self.finished = False
        self._prev_jerk_sum = np.zeros(fleet.size)
        self._prev_jerk_count = np.zeros(fleet.size, dtype=np.int64)
        self._pending: _Decision | None = None
        # The learned methods' proposals against what ran (metrics/shield.py): the realised acceleration of a
        # decision is its speed change up to the next decision, read from the speeds `observe` reads anyway.
        self.shield = ShieldCounts(warmup_s=scenario.warmup_s, end_s=scenario.end_of_collection_s)
        self.authority = AuthorityCounts(warmup_s=scenario.warmup_s, end_s=scenario.end_of_collection_s,
                                         fixed_order=scenario.policy_arithmetic == "fixed-order")
        self._probe: _Probe | None = None
        self._executed: ExecutedAccel | None = None
        self._ramp: _Ramp | None = None  # the learned CAVs' accelerations ramping to the last decision's
        # Training only: a CAV in a collision or starting a teleport leaves the simulation at once, its
        # trajectory ended (`take_ended`); evaluation keeps it, and the tables count every collision.
        self.end_crashed_cavs = end_crashed_cavs
        self._ended: list[int] = []
        # The human drivers' acceleration noise (drivers.accel_noise_mps2), keyed by the job's seed `noise_key`;
        # None without it (episode/human_noise.py).
        self.human_noise = HumanNoise.for_episode(scenario, fleet.plan.is_cav, noise_key)

    def _controller_every(self, interval_s: float | None) -> int:
        human_every = self.clock.human_every
        if interval_s is None:
            return human_every
        every = int(round(interval_s / self.clock.step_length_s))
        if every < 1 or abs(every * self.clock.step_length_s - interval_s) > 1e-9 or human_every % every:
            raise SpecError(f"decision_interval_s: a controller's interval {interval_s:g} s must be a whole number of "
                            f"steps dividing the scenario's {self.scenario.decision_interval_s:g} s")
        return every

    @property
    def human_step(self) -> bool:
        return self.step_count % self.clock.human_every == 0

    # ------------------------------------------------------------------ time
    def advance(self) -> bool:
        """Step SUMO to the next decision step; False when the episode is over (collection done or hard end)."""
        if self.finished:
            return False
        clock = self.clock
        while True:
            if self.step_count and self.step_count % clock.human_every == 0:
                if self.time_s >= clock.end_of_collection_s and self._collection_done():
                    self.finished = True
                    return False
            if self.time_s >= clock.hard_end_s and self.step_count:
                self.finished = True
                return False
            self._step_once()
            if self.step_count % self.controller_every == 0:
                return True

    def _step_once(self) -> None:
        session, fleet, clock = self.session, self.fleet, self.clock
        if self._ramp is not None:
            self._continue_ramp()
        session.step()
        self.step_count += 1
        self.time_s = time_s = self.step_count * clock.step_length_s
        departed = session.departed()
        if departed:
            fleet.add(departed, time_s)
            session.hand_over_lane_changes(departed)
            self.watch.pending.extend(v for v in departed if fleet.plan.is_ramp[fleet.slot_of[v]])
        if self.end_crashed_cavs:
            self._end_crashed_cavs()
        arrived = session.arrived()
        if arrived:
            fleet.remove(arrived)
            self.watch.forget(set(arrived))
            if self._ramp is not None:
                self._ramp.forget(set(arrived))
            self.observer.departed(fleet.slots_of(arrived))
        if self.human_noise is not None and fleet.active_ids:  # before the readings: they include the noise
            self.human_noise.apply(session, fleet.active_ids, fleet.active_slots, self.step_count)
        if fleet.active_ids:
            # Every vehicle's acceleration at every step (the jerk metric); the recorder holds missing readings.
            self.recorder.buffer_readings(fleet.active_slots, session.accelerations(fleet.active_ids))
            self.watch.update(session, fleet, self.recorder, time_s)
        if clock.budget_s is not None and time_s > clock.budget_s:
            raise SimulationError(f"simulated time budget of {clock.budget_s:g} s exceeded at t={time_s:g} s")
        if clock.wall_deadline is not None and self.step_count % 1000 == 0 and time.monotonic() > clock.wall_deadline:
            raise SimulationError(f"wall-clock budget exceeded at simulated t={time_s:g} s")

    def _end_crashed_cavs(self) -> None:
        """Remove every CAV in a collision or starting a teleport at this step (docs/decisions/learning.md,
        'Collisions count'); SUMO lists them in this step's `arrived()`, so they leave the fleet there."""
        colliding, teleports = self.session.colliding(), self.session.starting_teleports()
        if not colliding and not teleports:
            return
        slot_of, is_cav = self.fleet.slot_of, self.fleet.plan.is_cav
        ended = sorted(v for v in colliding.union(teleports) if is_cav[slot_of[v]])
        if ended:
            self.session.remove(ended)
            self._ended.extend(slot_of[v] for v in ended)

    def take_ended(self) -> np.ndarray:
        """Slots of the CAVs removed for a collision or a teleport since the last call (`end_crashed_cavs`)."""
        ended, self._ended = np.array(self._ended, dtype=np.int64), []
        return ended

    def _collection_done(self) -> bool:
        departs = self.fleet.depart_s[self.fleet.active_slots]
        return not np.any((departs >= self.clock.warmup_s) & (departs < self.clock.end_of_collection_s))

    # ------------------------------------------------------------------ observe
    def observe(self) -> TrafficState | None:
        """The state of every vehicle on a known lane at this decision step; None when there is none."""
        fleet, lanes, scenario = self.fleet, self.lanes, self.scenario
        ids, slots = fleet.active_ids, fleet.active_slots
        self._pending = None
        if not ids:
            self._resolve_probe(slots, np.zeros(0))
            return None
        accel_now = self.recorder.latest_accelerations()  # this step's, of `slots`: read at every step
        code = lanes.codes(self.session.lanes(ids))
        on_lane = lanes.corridor[code] >= 0
        if not on_lane.all():
            keep = np.flatnonzero(on_lane)
            ids, slots, code, accel_now = [ids[k] for k in keep], slots[keep], code[keep], accel_now[keep]
        if not ids:
            self._resolve_probe(slots, np.zeros(0))
            return None
        corridor = lanes.corridor[code]
        x = lanes.offset[code] + self.session.positions(ids)
        speed = self.session.speeds(ids)
        self._resolve_probe(slots, speed)
        geometry = scenario.geometry
        road = RoadState.build(
            corridor, x, speed, np.full(len(ids), VEHICLE_LENGTH_M),
            merge_start_x=geometry.merge_position_m,
            accel_lane_end_x=geometry.merge_position_m + geometry.accel_lane_length_m,
        )
        if self.human_step and fleet.deceives:  # deceptive drivers due now drive by their switched traits from here
            switching = fleet.switch_deceptive(slots, road, self.time_s)
            if switching.size:
                self.session.set_driver_traits([ids[k] for k in switching], *fleet.sumo_traits(slots[switching]))
        params = fleet.driver_params(slots)
        is_cav = fleet.plan.is_cav[slots]
        human = None
        if self.human_step:
            if self.timespace is not None:
                self.timespace.record(self.time_s, x, speed, corridor)
            human = human_decisions_fused(road, params)  # = human_driver.human_decisions, fused for speed
            if fleet.deceives:
                fleet.count_encounters(slots, human.merge_encounter)
            # = record_lanes, record_zone, record_ttc(merge_zone_ttc(...)) and record_encounters, fused for speed
            self.recorder.record_decision_step(
                slots, corridor, x, merge_zone_bounds(geometry), speed, human.own.leader, human.own.leader_gap,
                ttc_zone_bounds(road, geometry.merge_exit_length_m), human.merge_encounter, accel_now,
                human.car_following_accel)
            # The observer sees behaviour only (road, human decisions, SUMO's accelerations); the true style and
            # the switch enter only here, where the totals bin its observations for reporting.
            observation = self.observer.observe(self.time_s, road, human, accel_now, is_cav, slots)
            trusted = slots[observation.trusted]
            self.totals.add_observations(self.time_s, fleet.plan.traits.style[trusted], observation.role,
                                         observation.delta, observation.trust,
                                         fleet.switched_before(trusted, self.time_s) if fleet.deceives else None)
            if self.switch_trust is not None:
                deceptive = fleet.plan.traits.style[trusted] == DECEPTIVE_STYLE
                self.switch_trust.record(self.time_s, trusted[deceptive], observation.trust[deceptive])
            view, partner, leader_gap = observation.view, observation.partner, human.own.leader_gap
        else:
            view = self.observer.view_for(slots)
        # Rewards are the CAV agents' (Eqs 7-13); traffic without CAVs has no agent to reward.
        wanted = is_cav.any() and (human is not None or self.rewards_every_step)
        rewards = None
        if wanted:
            if human is None:
                own = road.index.neighbors(road.lane)
                partner, leader_gap = np.where(is_cav, own.leader, -1), own.leader_gap
            rewards = self._rewards(road, is_cav, slots, view, partner, leader_gap, human is not None)
        state = TrafficState(
            time_s=self.time_s, road=road, params=params, human=human, is_cav=is_cav,
            is_ramp=fleet.plan.is_ramp[slots], has_merged=fleet.has_merged[slots], slot=slots, trust=view,
            rewards=rewards, accel=accel_now,
        )
        hold = scenario.decision_interval_s if human is not None else self.controller_every * self.clock.step_length_s
        self._pending = _Decision(state, ids, code, hold)
        return state

    def _rewards(self, road: RoadState, is_cav: np.ndarray, slots: np.ndarray, view, partner: np.ndarray,
                 leader_gap: np.ndarray, counted: bool) -> AgentRewards:
        """Eqs 7-13 for every vehicle of the step (jerk over the last decision interval); totals for CAVs."""
        p = self.params.trust
        jerk_sum, jerk_count = self.recorder.jerk_totals(slots)
        steps = jerk_count - self._prev_jerk_count[slots]
        jerk = np.divide(jerk_sum - self._prev_jerk_sum[slots], steps, out=np.zeros(slots.size), where=steps > 0)
        self._prev_jerk_sum[slots], self._prev_jerk_count[slots] = jerk_sum, jerk_count
        # = rewards.step_rewards (N_i of Eq 12, the pairs' and partners' T_ij, agent_rewards), fused for speed
        rewards = step_rewards_fused(road.x, is_cav, partner, leader_gap, jerk, road.speed, view, p)
        if counted:  # the episode means: human-model steps, the same for every method
            cav = is_cav
            self.totals.add_rewards(self.time_s, rewards.cooperation_factor[cav], rewards.self_reward[cav],
                                    rewards.cooperative[cav], rewards.total[cav])
        return rewards

    def _resolve_probe(self, slots: np.ndarray, speed: np.ndarray) -> None:
        """The realised accelerations of the last proposed decision, from the speeds of this step's vehicles."""
        probe, self._probe = self._probe, None
        if probe is None:
            return
        row_of = np.full(self.fleet.size, -1, dtype=np.int64)
        row_of[slots] = np.arange(slots.size)
        rows = row_of[probe.slots]
        seen = rows >= 0
        interval = self.time_s - probe.time_s
        realised = np.full(probe.slots.size, np.nan)
        if interval > 0.0:
            realised[seen] = (speed[rows[seen]] - probe.speed[seen]) / interval
        if self._ramp is not None:  # a ramped command's mean is not the command: the target that explains it
            realised = self._ramp.command_for(probe.slots, realised)
        self._executed = ExecutedAccel(probe.time_s, probe.slots, realised, probe.proposed)
        self.shield.add(probe.time_s, realised, probe.proposed)
        if probe.idm_accel is not None:
            self.authority.add_realised(probe.time_s, realised, probe.idm_accel)

    def take_executed(self) -> ExecutedAccel | None:
        """What ran at the last proposed decision (read at the decision after it), once; None when not read
        (no decision came after it: the episode ended)."""
        executed, self._executed = self._executed, None
        return executed

    # ------------------------------------------------------------------ apply
    def apply(self, actions: Actions | None) -> None:
        """Send this step's decisions: the human model for every vehicle, `actions` for the CAVs (in CAV order)."""
        pending, self._pending = self._pending, None
        if pending is None:
            return
        state = pending.state
        cav_index = np.flatnonzero(state.is_cav)
        self._ramp = None  # the last decision's ramp ended at this step
        ramp = self._ramped(actions, cav_index.size)
        if actions is not None and actions.proposed_accel is not None and cav_index.size:
            self._executed = None  # the last one, if nobody took it, is not this decision's
            authority = actions.authority
            self._probe = _Probe(state.time_s, state.slot[cav_index], state.road.speed[cav_index],
                                 np.asarray(actions.proposed_accel, dtype=float),
                                 None if authority is None else authority.idm_accel)
            if authority is not None:
                self.authority.add_decision(state.time_s, authority.at_bound, authority.at_cap, authority.changed,
                                           authority.own_change)
        human = state.human
        if human is None:  # between human-model steps only the CAVs' accelerations are commanded
            self._apply_between(pending, cav_index, actions, ramp)
            return
        lateral, accel = human.lateral.copy(), human.accel_override.copy()
        ramp_rows = follower_plan = None
        if actions is not None and cav_index.size:
            lateral[cav_index] = actions.lateral
            accel[cav_index] = actions.accel
            if actions.follower_plan is not None:
                follower_plan = np.full(lateral.size, np.nan)
                follower_plan[cav_index] = actions.follower_plan
            self.totals.add_games(self.time_s, actions.n_games, actions.n_cooperative_games,
                                  actions.n_trust_typed_games, actions.n_trust_changed_games)
            if ramp is not None:
                ramp_rows = np.zeros(lateral.size, dtype=bool)
                ramp_rows[cav_index] = ramp
        self.observer.note_intents(state.road, state.is_cav, state.slot, lateral, follower_plan)
        self._command(pending, np.arange(lateral.size), lateral, accel, ramp_rows)

    def _apply_between(self, pending: _Decision, cav_index: np.ndarray, actions: Actions | None,
                       ramp: np.ndarray | None = None) -> None:
        """A controller step between human-model steps: only the CAVs are commanded."""
        if actions is None or not cav_index.size:
            return
        self.totals.add_games(self.time_s, actions.n_games, actions.n_cooperative_games,
                              actions.n_trust_typed_games, actions.n_trust_changed_games)
        self._command(pending, cav_index, np.asarray(actions.lateral), np.asarray(actions.accel, dtype=float), ramp)

    @staticmethod
    def _ramped(actions: Actions | None, n_cavs: int) -> np.ndarray | None:
        """Per CAV, whether its acceleration ramps (`Actions.ramp`): where the command is the controller's own
        (its `proposed_accel`; a binding game cap holds as a game method's plan does). None: none ramps."""
        if actions is None or not actions.ramp or not n_cavs:
            return None
        if actions.proposed_accel is None:
            return np.ones(n_cavs, dtype=bool)
        return np.asarray(actions.accel, dtype=float) == np.asarray(actions.proposed_accel, dtype=float)

    def _command(self, pending: _Decision, rows: np.ndarray, lateral: np.ndarray, accel: np.ndarray,
                 ramp: np.ndarray | None = None) -> None:
        """Send the lane changes (lateral != 0) and accelerations (not NaN) of the vehicles at `rows`: held for
        `hold_s`, or, where `ramp` (per row) is True, ramped over the controller's interval (`_Ramp`, sent from
        the next step on, one value per step)."""
        ids, code = pending.ids, pending.code
        changing = lateral != 0
        if changing.any():
            who = rows[changing]
            self.session.change_lanes([ids[k] for k in who], self.lanes.index[code[who]] + lateral[changing],
                                      pending.hold_s)
        sent = ~np.isnan(accel)
        ramped = sent & ramp if ramp is not None else np.zeros(sent.size, dtype=bool)
        held = sent & ~ramped
        if held.any():
            self.session.set_accelerations([ids[k] for k in rows[held]], accel[held], pending.hold_s)
            if self.human_noise is not None:  # a held command runs as sent, without noise, for its steps
                steps = int(round(pending.hold_s / self.clock.step_length_s))
                self.human_noise.hold(pending.state.slot[rows[held]], self.step_count + steps)
        if ramped.any():
            who, state = rows[ramped], pending.state
            start = state.accel[who] if state.accel is not None else np.zeros(who.size)
            self._ramp = _Ramp([ids[k] for k in who], state.slot[who], np.asarray(start, dtype=float),
                               accel[ramped], self.controller_every)

    def _continue_ramp(self) -> None:
        """Before a simulation step: the ramping accelerations of this step, each sent for one step."""
        ramp = self._ramp
        ramp.sent += 1
        if ramp.sent > ramp.steps:
            self._ramp = None
        elif ramp.ids:
            self.session.set_accelerations(ramp.ids, ramp.next_values(), self.clock.step_length_s)
