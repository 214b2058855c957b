"""Per-job SUMO input files: demand (routes and flows), detectors and the SSM edge filter.

Pure file writers: they decide what SUMO simulates, not how it is driven.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from trustmarl_cli.sim.network import LaneGeometry
from trustmarl_cli.spec import JobSpec
from trustmarl_cli.spec.models import SafeBoundSpec
from trustmarl_cli.traffic import idm
from trustmarl_cli.traffic.demand import DemandPlan

VEHICLE_LENGTH_M = 5.0  # passenger car [m]
EMERGENCY_DECEL = 9.0  # physical braking limit [m/s^2]
MAINLINE_ROUTE = ("up", "merge", "exit", "down")
RAMP_ROUTE = ("ramp", "merge", "exit", "down")
GROUP_OFFSETS_M = {  # where each flow-detector group sits, relative to its reference point [m]
    "upstream": -200.0,  # before the start of the acceleration lane
    "bottleneck": 50.0,  # after the end of the acceleration lane
    "downstream": -200.0,  # before the end of the mainline
}
def _vtype(type_id: str, desired_speed: float, time_headway: float, max_accel: float, color: str,
           safe_bound: SafeBoundSpec | None = None) -> str:
    """One vehicle's vType: IDM with its traits (Eqs 1-2, Table 2), or, for a CAV of a learned method under
    `scenario.learned_accel_bound` "safe", Krauss with sigma 0, decel b and tau ρ of `safe_bound`, whose safe
    speed is collision avoidance only, so that SUMO's safe-speed check (speedMode 27) lets through any command
    the bound allows (docs/decisions/learning.md, 'The safety bound')."""
    # lcCooperativeSpeed 0: SUMO's LC2013 would otherwise make every follower
    # slow down for a merging vehicle; yielding is the driver model's choice.
    if safe_bound is None:
        model = (f'carFollowModel="IDM" accel="{max_accel:.4f}" decel="{idm.COMFORT_DECEL}" '
                 f'emergencyDecel="{EMERGENCY_DECEL}" tau="{time_headway:.4f}" minGap="{idm.MIN_GAP}" delta="{idm.DELTA}"')
    else:
        model = (f'carFollowModel="Krauss" sigma="0" accel="{max_accel:.4f}" decel="{safe_bound.max_decel_mps2:.4f}" '
                 f'emergencyDecel="{EMERGENCY_DECEL}" tau="{safe_bound.reaction_time_s:.4f}" '
                 f'minGap="{safe_bound.min_gap_m:.4f}"')
    return (
        f'    <vType id="{type_id}" {model} '
        f'maxSpeed="{desired_speed:.4f}" speedFactor="1" speedDev="0" length="{VEHICLE_LENGTH_M}" '
        f'lcCooperativeSpeed="0" lcAssertive="2" color="{color}"/>\n'
    )


def write_demand(path: Path, plan: DemandPlan, cav_safe_bound: SafeBoundSpec | None = None) -> None:
    """One vehicle, with a vType of its own traits, per planned arrival.

    Giving SUMO the traits at insertion (rather than setting them after
    departure) avoids the hard speed cut that setMaxSpeed would cause, and
    keeps every trait a function of the job's seed alone. `cav_safe_bound`: the CAVs' vType is the
    collision-avoidance one (`_vtype`); None: IDM like every other vehicle.
    """
    lines = ['<?xml version="1.0" encoding="UTF-8"?>\n<routes>\n']
    lines.append(f'    <route id="r_main" edges="{" ".join(MAINLINE_ROUTE)}"/>\n')
    lines.append(f'    <route id="r_ramp" edges="{" ".join(RAMP_ROUTE)}"/>\n')
    traits = plan.traits
    for k, veh_id in enumerate(plan.vehicle_id):
        color = "cyan" if plan.is_cav[k] else "yellow"
        lines.append(_vtype(f"t_{veh_id}", traits.desired_speed[k], traits.time_headway[k], traits.max_accel[k], color,
                            cav_safe_bound if plan.is_cav[k] else None))
        route, lane = ("r_ramp", "0") if plan.is_ramp[k] else ("r_main", "random")
        lines.append(
            f'    <vehicle id="{veh_id}" type="t_{veh_id}" route="{route}" depart="{plan.depart_s[k]:.1f}" '
            f'departLane="{lane}" departSpeed="desired" departPos="base"/>\n'
        )
    lines.append("</routes>\n")
    path.write_text("".join(lines))


@dataclass(frozen=True)
class Detector:
    detector_id: str
    lane_id: str
    position_m: float
    group: str  # flow group, or "" for a plain grid loop


def plan_detectors(lanes: dict[str, LaneGeometry], spacing_m: float) -> list[Detector]:
    """E1 loops every `spacing_m` on each lane, plus the four flow-group cross-sections."""
    detectors: list[Detector] = []
    for lane in lanes.values():
        start = lane.x_offset_m if lane.edge_id != "ramp" else 0.0
        first = (int(start // spacing_m) + 1) * spacing_m
        x = first
        while x < start + lane.length_m - 1.0:
            pos = x - start
            if pos >= 1.0:
                detectors.append(Detector(f"e1_{lane.lane_id}_{int(round(x))}", lane.lane_id, pos, ""))
            x += spacing_m
    merge_start = lanes["merge_1"].x_offset_m
    bottleneck_x = lanes["exit_0"].x_offset_m + GROUP_OFFSETS_M["bottleneck"]
    down_end = lanes["down_0"].x_offset_m + lanes["down_0"].length_m
    group_x = {
        "upstream": merge_start + GROUP_OFFSETS_M["upstream"],
        "bottleneck": bottleneck_x,
        "downstream": down_end + GROUP_OFFSETS_M["downstream"],
    }
    for group, x in group_x.items():
        for lane in lanes.values():
            if lane.corridor_lane >= 1 and lane.x_offset_m <= x < lane.x_offset_m + lane.length_m:
                detectors.append(Detector(f"grp_{group}_{lane.lane_id}", lane.lane_id, x - lane.x_offset_m, group))
    ramp = lanes["ramp_0"]
    detectors.append(Detector("grp_ramp_ramp_0", "ramp_0", ramp.length_m / 2.0, "ramp"))
    return detectors


def write_detectors(path: Path, detectors: list[Detector], period_s: float, output_name: str) -> None:
    """E1 additional file; the output path is relative to this file (sumo-facts)."""
    lines = ['<?xml version="1.0" encoding="UTF-8"?>\n<additional>\n']
    for d in detectors:
        lines.append(
            f'    <inductionLoop id="{d.detector_id}" lane="{d.lane_id}" pos="{d.position_m:.2f}" '
            f'period="{period_s:g}" file="{output_name}"/>\n'
        )
    lines.append("</additional>\n")
    path.write_text("".join(lines))


TELEPORT_AFTER_S = 300.0  # SUMO removes a vehicle stuck this long [s]


def sumo_arguments(job: JobSpec, net: Path, workdir: Path, end_s: float) -> list[str]:
    """SUMO's command line for one job: its inputs in `workdir`, collisions counted but not resolved."""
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


def write_inputs(job: JobSpec, plan: DemandPlan, lanes: dict[str, LaneGeometry], workdir: Path,
                 cav_safe_bound: SafeBoundSpec | None = None) -> None:
    """The demand and detector files of one job into `workdir` (`cav_safe_bound`: `write_demand`'s)."""
    write_demand(workdir / "demand.rou.xml", plan, cav_safe_bound)
    detectors = plan_detectors(lanes, job.scenario.geometry.detector_spacing_m)
    write_detectors(workdir / "detectors.add.xml", detectors, job.scenario.detector_period_s, "loops.xml")
