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
from trustmarl_cli.metrics.recorder import VehicleRecorder
from trustmarl_cli.metrics.tables import EpisodeOutputs, build_tables
from trustmarl_cli.metrics.zone import RouteGeometry
from trustmarl_cli.run.fleet import Fleet
from trustmarl_cli.run.stepper import EpisodeClock, EpisodeStepper, LaneTable
from trustmarl_cli.sim import outputs
from trustmarl_cli.sim.network import build_network, read_lane_geometry, sumo_version
from trustmarl_cli.sim.scenario import sumo_arguments, write_inputs
from trustmarl_cli.sim.session import SumoSession
from trustmarl_cli.spec import JobSpec
from trustmarl_cli.traffic.demand import DemandPlan, plan_demand

DEMAND_STREAM = 1  # SeedSequence stream of arrivals, vehicle types and driver traits


def plan_job_demand(job: JobSpec, end_s: float) -> DemandPlan:
    scenario = job.scenario
    rng = np.random.default_rng(np.random.SeedSequence([job.seed, DEMAND_STREAM]))
    return plan_demand(rng, density_vph=job.density, penetration_pct=job.penetration,
                       ramp_share=scenario.ramp_share, end_s=end_s, population=scenario.drivers,
                       profile=scenario.demand_profile, penetration_schedule=scenario.penetration_schedule)


def drive(stepper: EpisodeStepper, controller: Controller) -> float:
    """Run the episode to its end with `controller` deciding for the CAVs; return simulated seconds."""
    while stepper.advance():
        state = stepper.observe()
        if state is None:
            continue
        cav_index = np.flatnonzero(state.is_cav)
        stepper.apply(controller.act(state, cav_index) if cav_index.size else None)
    return stepper.time_s


def run_episode(job: JobSpec, wall_budget_s: float | None = None) -> dict[str, pa.Table]:
    """Run one job in SUMO and return its episodes, vehicles, flows and trust tables.

    wall_budget_s bounds the episode's wall-clock time: past it the episode
    raises SimulationError, so one runaway job cannot hold a worker forever.
    """
    started = time.perf_counter()
    scenario = job.scenario
    net = build_network(scenario.geometry)
    lanes = read_lane_geometry(net)
    clock = EpisodeClock.for_scenario(scenario, wall_budget_s)
    controller = build_controller(job.method)
    controller.reset(job.seed, scenario)
    plan = plan_job_demand(job, clock.hard_end_s)
    fleet = Fleet(plan, scenario.drivers)
    recorder = VehicleRecorder(scenario.step_length_s)
    recorder.reserve(plan.size)
    with tempfile.TemporaryDirectory(prefix="trustmarl-") as tmp:
        workdir = Path(tmp)
        write_inputs(job, plan, lanes, workdir)
        with SumoSession(sumo_arguments(job, net, workdir, clock.hard_end_s + 1.0)) as session:
            stepper = EpisodeStepper(session, fleet, LaneTable.build(lanes), recorder, scenario, clock,
                                     getattr(controller, "decision_interval_s", None))
            simulated = drive(stepper, controller)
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
        sumo_version=sumo_version(), trust_means=stepper.totals.episode_means(),
        trust_intervals=stepper.totals.interval_columns(),
    )
