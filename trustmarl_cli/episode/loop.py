"""One SUMO episode: spec in, the metric tables out, composed from the stepper and a controller."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
import pyarrow as pa

import trustmarl_cli
from trustmarl_cli.control import build_controller
from trustmarl_cli.control.base import Controller
from trustmarl_cli.control.learned import LEARNED_METHODS
from trustmarl_cli.control.params import EpisodeParams
from trustmarl_cli.metrics.recorder import VehicleRecorder
from trustmarl_cli.metrics.tables import EpisodeOutputs, build_tables
from trustmarl_cli.metrics.zone import RouteGeometry
from trustmarl_cli.episode.fleet import Fleet
from trustmarl_cli.episode.stepper import EpisodeClock, EpisodeStepper, LaneTable
from trustmarl_cli.sim import outputs
from trustmarl_cli.sim.network import build_network, read_lane_geometry, sumo_version
from trustmarl_cli.sim.scenario import sumo_arguments, write_inputs
from trustmarl_cli.sim.session import SumoSession
from trustmarl_cli.spec import JobSpec
from trustmarl_cli.spec.models import SafeBoundSpec
from trustmarl_cli.traffic.demand import DemandPlan, plan_demand

DEMAND_STREAM = 1  # SeedSequence stream of arrivals, vehicle types and driver traits


def plan_job_demand(job: JobSpec, end_s: float) -> DemandPlan:
    scenario = job.scenario
    rng = np.random.default_rng(np.random.SeedSequence([job.seed, DEMAND_STREAM]))
    return plan_demand(rng, density_vph=job.density, penetration_pct=job.penetration,
                       ramp_share=scenario.ramp_share, end_s=end_s, population=scenario.drivers,
                       profile=scenario.demand_profile, penetration_schedule=scenario.penetration_schedule)


def learned_cav_bound(job: JobSpec) -> SafeBoundSpec | None:
    """The collision-avoidance bound whose vType the job's CAVs get (a learned method under
    `scenario.learned_accel_bound` "safe", sim/scenario.py `_vtype`); None: the IDM vType."""
    scenario = job.scenario
    if job.controller_method in LEARNED_METHODS and scenario.learned_accel_bound == "safe":
        return scenario.safe_bound
    return None


def drive(stepper: EpisodeStepper, controller: Controller) -> float:
    """Run the episode to its end with `controller` deciding for the CAVs; return simulated seconds."""
    while stepper.advance():
        state = stepper.observe()
        if state is None:
            continue
        cav_index = np.flatnonzero(state.is_cav)
        stepper.apply(controller.act(state, cav_index) if cav_index.size else None)
    return stepper.time_s


class OpenEpisode:
    """A job's episode, set up and running: its stepper, plus what the tables are built from.

    Used as a context manager by `run_episode` and by the learners' environment (train/env.py),
    so both run the same scenario, demand, drivers, recorder and tables. `params` is the episode's
    `EpisodeParams`, the object its controller was reset with (built here from the job's scenario when
    not given); the stepper runs on it. `end_crashed_cavs` (training only): CAVs in a collision or a
    teleport leave the simulation (`EpisodeStepper.take_ended`).
    """

    def __init__(self, job: JobSpec, wall_budget_s: float | None = None, controller_interval_s: float | None = None,
                 rewards_every_step: bool = False, params: EpisodeParams | None = None,
                 end_crashed_cavs: bool = False):
        self.job = job
        self.started = time.perf_counter()
        scenario = job.scenario
        if params is not None and params.scenario != scenario:
            raise ValueError("OpenEpisode: params were built for another scenario than the job's")
        self.params = params if params is not None else EpisodeParams.for_scenario(scenario)
        net = build_network(scenario.geometry)
        self.lanes = read_lane_geometry(net)
        self.clock = EpisodeClock.for_scenario(scenario, wall_budget_s)
        self.plan = plan_job_demand(job, self.clock.hard_end_s)
        self.fleet = Fleet(self.plan, scenario.drivers)
        self.recorder = VehicleRecorder(scenario.step_length_s)
        self.recorder.reserve(self.plan.size)
        self._tmp = tempfile.TemporaryDirectory(prefix="trustmarl-")
        self.workdir = Path(self._tmp.name)
        write_inputs(job, self.plan, self.lanes, self.workdir, learned_cav_bound(job))
        self.session = SumoSession(sumo_arguments(job, net, self.workdir, self.clock.hard_end_s + 1.0))
        self._controller_interval_s = controller_interval_s
        self._rewards_every_step = rewards_every_step
        self._end_crashed_cavs = end_crashed_cavs
        self.stepper: EpisodeStepper | None = None
        self.sumo_out: EpisodeOutputs | None = None

    def __enter__(self) -> OpenEpisode:
        try:
            self.session.__enter__()
            self.stepper = EpisodeStepper(self.session, self.fleet, LaneTable.build(self.lanes), self.recorder,
                                          self.params, self.clock, self._controller_interval_s,
                                          self._rewards_every_step, self._end_crashed_cavs,
                                          noise_key=self.job.seed, cav_bound=learned_cav_bound(self.job))
        except BaseException:
            try:
                self.session.__exit__(None, None, None)  # libsumo's one simulation is free for the next episode
            finally:
                self._tmp.cleanup()
            raise
        return self

    def __exit__(self, *exc_info) -> None:
        try:
            self.session.__exit__(*exc_info)
            if exc_info[0] is None:
                workdir = self.workdir
                self.sumo_out = EpisodeOutputs(
                    trips=outputs.read_tripinfo(workdir / "tripinfo.xml"),
                    collisions=outputs.read_collisions(workdir / "collisions.xml"),
                    loops=outputs.read_loops(workdir / "loops.xml"),
                    statistics=outputs.read_statistics(workdir / "statistics.xml"),
                )
        finally:
            self._tmp.cleanup()

    def tables(self) -> dict[str, pa.Table]:
        """The episode's tables; call after the context has closed (SUMO's output files are read then)."""
        job, scenario = self.job, self.job.scenario
        tables = build_tables(
            job=job, roster=self.fleet.roster(), recorder=self.recorder, sumo_out=self.sumo_out,
            routes=RouteGeometry.from_lanes(self.lanes, scenario.geometry), simulated_s=self.stepper.time_s,
            wall_time_s=time.perf_counter() - self.started, code_version=trustmarl_cli.__version__,
            sumo_version=sumo_version(), trust_means=self.stepper.totals.episode_means(),
            trust_intervals=self.stepper.totals.interval_columns(),
            shield_share=self.stepper.shield.window_share, authority=self.stepper.authority.collection_window(),
        )
        if self.stepper.timespace is not None:  # an optional table (metrics/schema.py OPTIONAL_TABLES)
            tables["timespace"] = self.stepper.timespace.table(job.job_id)
        if self.stepper.switch_trust is not None:  # optional too: only traffic with deceptive drivers has it
            tables["trust_since_switch"] = self.stepper.switch_trust.table(job.job_id, self.fleet.switch_s)
        return tables


def run_episode(job: JobSpec, wall_budget_s: float | None = None) -> dict[str, pa.Table]:
    """Run one job in SUMO and return its episodes, vehicles, flows and trust tables (and timespace when asked).

    wall_budget_s bounds the episode's wall-clock time: past it the episode
    raises SimulationError, so one runaway job cannot hold a worker forever.
    """
    controller = build_controller(job.controller_method, job.policy)  # an alias's job: the method it runs
    params = EpisodeParams.for_scenario(job.scenario)  # once: the controller and the stepper share this object
    controller.reset(job.seed, params)
    episode = OpenEpisode(job, wall_budget_s, getattr(controller, "decision_interval_s", None), params=params)
    with episode:
        drive(episode.stepper, controller)
    return episode.tables()
