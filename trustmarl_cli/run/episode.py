"""One SUMO episode: spec in, the three metric tables out.

The loop reads the cheapest measured way (direct getters, sumo-facts): every
step only the accelerations (for jerk) and the lanes of vehicles still to
merge; the full state (lane, position, speed) at decision steps only, where
MOBIL, the yielding model and the controller run vectorized over all vehicles.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa

import trustmarl_cli
from trustmarl_cli.control import build_controller
from trustmarl_cli.control.base import Controller, TrafficState
from trustmarl_cli.errors import SimulationError
from trustmarl_cli.metrics.recorder import VehicleRecorder
from trustmarl_cli.metrics.tables import EpisodeOutputs, build_tables
from trustmarl_cli.metrics.zone import MERGE_ZONE_UPSTREAM_M, RouteGeometry, merge_zone_bounds
from trustmarl_cli.run.fleet import Fleet
from trustmarl_cli.sim import outputs
from trustmarl_cli.sim.network import LaneGeometry, build_network, read_lane_geometry, sumo_version
from trustmarl_cli.sim.scenario import VEHICLE_LENGTH_M, plan_detectors, write_demand, write_detectors
from trustmarl_cli.sim.session import SumoSession
from trustmarl_cli.spec import JobSpec, ScenarioSpec
from trustmarl_cli.traffic.demand import DemandPlan, plan_demand
from trustmarl_cli.traffic.human_driver import RoadState, human_decisions
from trustmarl_cli.trust.params import TrustParams
from trustmarl_cli.trust.tracker import TrustTracker

TELEPORT_AFTER_S = 300.0  # SUMO removes a vehicle stuck this long [s]
PET_LOOKAROUND_M = 200.0  # neighbours farther than this do not enter the merge PET [m]
DEMAND_STREAM = 1  # SeedSequence stream of arrivals, vehicle types and driver traits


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
        unknown = len(self.code_of)
        get = self.code_of.get
        return np.fromiter((get(lane, unknown) for lane in lane_ids), dtype=np.int64, count=len(lane_ids))


@dataclass
class EpisodeClock:
    step_length_s: float
    warmup_s: float
    end_of_collection_s: float
    hard_end_s: float
    decision_every: int
    budget_s: float | None  # simulated-time budget [s]
    wall_deadline: float | None  # time.monotonic() after which the episode is abandoned


def sumo_arguments(job: JobSpec, net: Path, workdir: Path, end_s: float) -> list[str]:
    scenario = job.scenario
    return [
        "--net-file", str(net),
        "--route-files", str(workdir / "demand.rou.xml"),
        "--additional-files", str(workdir / "detectors.add.xml"),
        "--step-length", f"{scenario.step_length_s:g}",
        "--begin", "0", "--end", f"{end_s:g}",
        "--seed", str(job.seed),
        "--no-step-log", "true", "--no-warnings", "true",
        "--time-to-teleport", f"{TELEPORT_AFTER_S:g}",
        "--collision.action", "warn", "--collision.check-junctions", "true",
        "--collision.mingap-factor", "0",
        "--collision-output", str(workdir / "collisions.xml"),
        "--tripinfo-output", str(workdir / "tripinfo.xml"),
        "--tripinfo-output.write-unfinished", "true",
        "--statistic-output", str(workdir / "statistics.xml"),
    ]


def plan_job_demand(job: JobSpec, end_s: float) -> DemandPlan:
    scenario = job.scenario
    rng = np.random.default_rng(np.random.SeedSequence([job.seed, DEMAND_STREAM]))
    return plan_demand(rng, density_vph=job.density, penetration_pct=job.penetration,
                       ramp_share=scenario.ramp_share, end_s=end_s, population=scenario.drivers)


def write_inputs(job: JobSpec, plan: DemandPlan, lanes: dict[str, LaneGeometry], workdir: Path) -> None:
    write_demand(workdir / "demand.rou.xml", plan)
    detectors = plan_detectors(lanes, job.scenario.geometry.detector_spacing_m)
    write_detectors(workdir / "detectors.add.xml", detectors, job.scenario.detector_period_s, "loops.xml")


@dataclass(frozen=True)
class MergeEncounter:
    pet_s: float  # NaN when nobody is near
    ttc_s: float  # inf when nobody closes in
    follower_id: str | None


def _time_to(gap_m: float, speed_mps: float) -> float:
    return max(gap_m, 0.0) / speed_mps if speed_mps > 0.1 else np.inf


def _closing_ttc(gap_m: float, follower_speed: float, leader_speed: float) -> float:
    closing = follower_speed - leader_speed
    return max(gap_m, 0.0) / closing if closing > 1e-6 else np.inf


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
        pet = min(pet, _time_to(leader[1], speed))
        ttc = min(ttc, _closing_ttc(leader[1], speed, leader_speed))
    follower = session.follower(veh_id, PET_LOOKAROUND_M)
    if follower is not None:
        follower_id = follower[0]
        follower_speed = session.speeds([follower_id])[0]
        pet = min(pet, _time_to(follower[1], follower_speed))
        ttc = min(ttc, _closing_ttc(follower[1], follower_speed, speed))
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


def merge_zone_ttc(road: RoadState, human, exit_length_m: float) -> np.ndarray:
    """Time to collision with the own-lane leader inside the merge zone [s]; inf elsewhere or when not closing."""
    own = human.own
    leader_speed = np.where(own.leader >= 0, road.speed[np.maximum(own.leader, 0)], np.inf)
    closing = road.speed - leader_speed
    in_zone = (road.x >= road.merge_start_x - MERGE_ZONE_UPSTREAM_M) & (
        road.x <= road.accel_lane_end_x + exit_length_m
    )
    with np.errstate(divide="ignore", invalid="ignore"):
        ttc = np.where(in_zone & (closing > 1e-6), np.maximum(own.leader_gap, 0.0) / closing, np.inf)
    return ttc


def _decide(session: SumoSession, fleet: Fleet, lanes: LaneTable, recorder: VehicleRecorder,
            controller: Controller, scenario: ScenarioSpec, time_s: float, accel_now: np.ndarray,
            tracker: TrustTracker) -> None:
    """Read the full state, observe trust and rewards, run the driver model and the controller, send commands."""
    ids, slots = fleet.active_ids, fleet.active_slots
    code = lanes.codes(session.lanes(ids))
    on_lane = lanes.corridor[code] >= 0
    if not on_lane.all():
        keep = np.flatnonzero(on_lane)
        ids, slots, code, accel_now = [ids[k] for k in keep], slots[keep], code[keep], accel_now[keep]
    if not ids:
        return
    corridor = lanes.corridor[code]
    x = lanes.offset[code] + session.positions(ids)
    speed = session.speeds(ids)
    recorder.record_lanes(slots, corridor)
    geometry = scenario.geometry
    recorder.record_zone(slots, x, *merge_zone_bounds(geometry))
    road = RoadState.build(
        corridor, x, speed, np.full(len(ids), VEHICLE_LENGTH_M),
        merge_start_x=geometry.merge_position_m,
        accel_lane_end_x=geometry.merge_position_m + geometry.accel_lane_length_m,
    )
    params = fleet.driver_params(slots)
    human = human_decisions(road, params)
    recorder.record_ttc(slots, merge_zone_ttc(road, human, geometry.merge_exit_length_m))
    recorder.record_encounters(slots, human.merge_encounter, accel_now, human.car_following_accel)
    is_cav = fleet.plan.is_cav[slots]
    # The true style enters only the trust table's per-style means, never trust or a decision.
    trust = tracker.observe(time_s, road, human, is_cav, slots, fleet.plan.traits.style[slots],
                            *recorder.jerk_totals(slots))
    state = TrafficState(
        time_s=time_s, road=road, params=params, human=human, is_cav=is_cav,
        is_ramp=fleet.plan.is_ramp[slots], has_merged=fleet.has_merged[slots], slot=slots, trust=trust,
    )
    cav_index = np.flatnonzero(is_cav)
    lateral = human.lateral.copy()
    accel = human.accel_override.copy()
    n_games = n_cooperative_games = 0
    if cav_index.size:
        actions = controller.act(state, cav_index)
        lateral[cav_index] = actions.lateral
        accel[cav_index] = actions.accel
        n_games, n_cooperative_games = actions.n_games, actions.n_cooperative_games
    tracker.record_intents(time_s, road, is_cav, slots, lateral, n_games, n_cooperative_games)
    hold = scenario.decision_interval_s
    changing = np.flatnonzero(lateral != 0)
    if changing.size:
        session.change_lanes([ids[k] for k in changing], lanes.index[code[changing]] + lateral[changing], hold)
    commanded = np.flatnonzero(~np.isnan(accel))
    if commanded.size:
        session.set_accelerations([ids[k] for k in commanded], accel[commanded], hold)


def simulate(session: SumoSession, fleet: Fleet, lanes: LaneTable, recorder: VehicleRecorder,
             controller: Controller, scenario: ScenarioSpec, clock: EpisodeClock,
             tracker: TrustTracker) -> float:
    """Step SUMO until the collected vehicles have finished (or the drain limit); return simulated seconds."""
    watch = MergeWatch()
    step = 0
    time_s = 0.0
    while True:
        session.step()
        step += 1
        time_s = step * clock.step_length_s
        departed = session.departed()
        if departed:
            fleet.add(departed, time_s)
            session.hand_over_lane_changes(departed)
            watch.pending.extend(v for v in departed if fleet.plan.is_ramp[fleet.slot_of[v]])
        arrived = session.arrived()
        if arrived:
            fleet.remove(arrived)
            watch.forget(set(arrived))
            tracker.departed(fleet.slots_of(arrived))
        accel_now = session.accelerations(fleet.active_ids)
        if fleet.active_ids:
            recorder.record_accelerations(fleet.active_slots, accel_now)
            watch.update(session, fleet, recorder, time_s)
        if step % clock.decision_every == 0:
            _decide(session, fleet, lanes, recorder, controller, scenario, time_s, accel_now, tracker)
            if time_s >= clock.end_of_collection_s and _collection_done(fleet, clock):
                break
        if time_s >= clock.hard_end_s:
            break
        if clock.budget_s is not None and time_s > clock.budget_s:
            raise SimulationError(f"simulated time budget of {clock.budget_s:g} s exceeded at t={time_s:g} s")
        if clock.wall_deadline is not None and step % 1000 == 0 and time.monotonic() > clock.wall_deadline:
            raise SimulationError(f"wall-clock budget exceeded at simulated t={time_s:g} s")
    return time_s


def _collection_done(fleet: Fleet, clock: EpisodeClock) -> bool:
    departs = fleet.depart_s[fleet.active_slots]
    return not np.any((departs >= clock.warmup_s) & (departs < clock.end_of_collection_s))


def run_episode(job: JobSpec, wall_budget_s: float | None = None) -> dict[str, pa.Table]:
    """Run one job in SUMO and return its episodes, vehicles, flows and trust tables.

    wall_budget_s bounds the episode's wall-clock time: past it the episode
    raises SimulationError, so one runaway job cannot hold a worker forever.
    """
    started = time.perf_counter()
    scenario = job.scenario
    net = build_network(scenario.geometry)
    lanes = read_lane_geometry(net)
    hard_end = scenario.end_of_collection_s + scenario.max_drain_s
    clock = EpisodeClock(
        scenario.step_length_s, scenario.warmup_s, scenario.end_of_collection_s, hard_end,
        scenario.decision_every_steps, scenario.sim_time_budget_s,
        None if wall_budget_s is None else time.monotonic() + wall_budget_s,
    )
    controller = build_controller(job.method)
    controller.reset(job.seed, scenario)
    plan = plan_job_demand(job, hard_end)
    fleet = Fleet(plan, scenario.drivers)
    recorder = VehicleRecorder(scenario.step_length_s)
    recorder.reserve(plan.size)
    tracker = TrustTracker(plan.size, warmup_s=scenario.warmup_s, end_s=scenario.end_of_collection_s,
                           interval_s=scenario.detector_period_s,
                           params=TrustParams(scan_range_m=scenario.cav_scan_range_m))
    with tempfile.TemporaryDirectory(prefix="trustmarl-") as tmp:
        workdir = Path(tmp)
        write_inputs(job, plan, lanes, workdir)
        with SumoSession(sumo_arguments(job, net, workdir, hard_end + 1.0)) as session:
            simulated = simulate(session, fleet, LaneTable.build(lanes), recorder, controller, scenario, clock,
                                 tracker)
        sumo_out = EpisodeOutputs(
            trips=outputs.read_tripinfo(workdir / "tripinfo.xml"),
            collisions=outputs.read_collisions(workdir / "collisions.xml"),
            loops=outputs.read_loops(workdir / "loops.xml"),
            statistics=outputs.read_statistics(workdir / "statistics.xml"),
        )
    return build_tables(
        job=job, roster=fleet.roster(), recorder=recorder, sumo_out=sumo_out,
        routes=RouteGeometry.from_lanes(lanes, scenario.geometry), simulated_s=simulated,
        wall_time_s=time.perf_counter() - started, code_version=trustmarl_cli.__version__,
        sumo_version=sumo_version(), trust_means=tracker.episode_means(), trust_intervals=tracker.interval_columns(),
    )
