"""Micro-benchmark: the human driver model of one decision step, reference against the fused kernel.

Times `human_driver.human_decisions` (the per-equation reference) and
`human_kernel.human_decisions_fused` on the same road states and prints the
median µs per call and the numpy operations per call of each. The states are
synthetic (the paper network, 900-2700 veh/h: 50-150 vehicles over the ramp and
both mainline lanes, gaps and speeds of car following) or, with --episode,
recorded at every decision step of a short real episode on the 1.5 km test network.

    .venv/bin/python bench/human_model.py                  # synthetic states
    .venv/bin/python bench/human_model.py --episode        # also states of a real 600 s episode

"numpy operations" are counted by bench/numpy_ops.py (ufunc calls, array
functions and indexing that reach numpy from Python), for both functions alike.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from trustmarl_cli.spec import DriverPopulationSpec, GeometrySpec
from trustmarl_cli.traffic.drivers import CAV_STYLE, STYLES, sample_traits
from trustmarl_cli.traffic.human_driver import (
    ACCEL_LANE,
    LEFT_LANE,
    RIGHT_LANE,
    DriverParams,
    RoadState,
    human_decisions,
)
from trustmarl_cli.traffic.human_kernel import human_decisions_fused
from numpy_ops import count_numpy_operations

VEHICLE_LENGTH_M = 5.0  # [m], as sim/scenario.py
FUNCTIONS = {"reference": human_decisions, "fused": human_decisions_fused}


def driver_params(rng: np.random.Generator, n: int, population: DriverPopulationSpec) -> DriverParams:
    """Traits as the fleet draws them (no CAVs), with each style's yielding attributes."""
    traits = sample_traits(rng, population, np.zeros(n, dtype=bool))
    styles = [population.styles[name] for name in STYLES]
    yield_from = np.array([np.nan if s.yield_from_m is None else s.yield_from_m for s in styles])
    closes = np.array([s.closes_gaps for s in styles])
    style = np.where(traits.style == CAV_STYLE, 1, traits.style)
    return DriverParams(traits.desired_speed, traits.time_headway, traits.max_accel, traits.politeness,
                        yield_from[style], closes[style])


def _lane_positions(rng: np.random.Generator, start_m: float, end_m: float, speed_mps: float, headway_s: float):
    """Front bumpers of a car-following stream from start to end: gap = s0 + v T, times a lognormal spread."""
    x, positions = start_m + rng.uniform(0.0, 50.0), []
    while x < end_m:
        positions.append(x)
        x += VEHICLE_LENGTH_M + (2.0 + speed_mps * headway_s) * rng.lognormal(0.3, 0.6)
    return np.array(positions)


def synthetic_state(rng: np.random.Generator, headway_s: float, geometry: GeometrySpec,
                    population: DriverPopulationSpec) -> tuple[RoadState, DriverParams]:
    """One decision step on the paper network; headway_s sets the density of each mainline lane [s]."""
    merge, end = geometry.merge_position_m, geometry.merge_position_m + geometry.accel_lane_length_m
    lanes, xs, speeds = [], [], []
    for lane, mean_speed, headway, start in (
        (RIGHT_LANE, 27.0, headway_s, 0.0),
        (LEFT_LANE, 31.0, 1.3 * headway_s, 0.0),
        (ACCEL_LANE, 20.0, 2.0, merge - geometry.ramp_length_m),
    ):
        top = end if lane == ACCEL_LANE else geometry.mainline_length_m
        x = _lane_positions(rng, start, top, mean_speed, headway)
        lanes.append(np.full(x.size, lane))
        xs.append(x)
        speeds.append(np.clip(rng.normal(mean_speed, 3.0, x.size), 0.0, 36.0))
    lane, x, speed = np.concatenate(lanes), np.concatenate(xs), np.concatenate(speeds)
    shuffle = rng.permutation(x.size)  # SUMO lists vehicles in departure order, not by lane
    road = RoadState.build(lane[shuffle], x[shuffle], speed[shuffle], np.full(x.size, VEHICLE_LENGTH_M),
                           merge_start_x=merge, accel_lane_end_x=end)
    return road, driver_params(rng, x.size, population)


def recorded_states(density_vph: float, seed: int) -> list[tuple[RoadState, DriverParams]]:
    """The (road, params) of every human-model decision step of a short real episode (tests' 1.5 km net)."""
    from trustmarl_cli.episode import stepper
    from trustmarl_cli.episode.loop import run_episode
    from trustmarl_cli.spec import JobSpec, ScenarioSpec

    tiny = GeometrySpec(mainline_length_m=1500, merge_position_m=600, ramp_length_m=300)
    job = JobSpec(method="human", penetration=0.0, density=density_vph, seed=seed, code_version="bench",
                  scenario=ScenarioSpec(geometry=tiny, warmup_s=60, duration_s=600, max_drain_s=200))
    states, original = [], stepper.human_decisions_fused

    def recording(road, params):
        states.append((road, params))
        return original(road, params)

    stepper.human_decisions_fused = recording
    try:
        run_episode(job)
    finally:
        stepper.human_decisions_fused = original
    return states


def median_us(states, repeat: int) -> dict[str, float]:
    """Median wall time of one call of each function [µs], over `repeat` calls on every state.

    The functions alternate call by call, so a busy machine slows both alike.
    """
    times = {name: [] for name in FUNCTIONS}
    for road, params in states:
        for _ in range(repeat):
            for name, fn in FUNCTIONS.items():
                start = time.perf_counter_ns()
                fn(road, params)
                times[name].append(time.perf_counter_ns() - start)
    return {name: float(np.median(t)) / 1e3 for name, t in times.items()}


def report(label: str, states, repeat: int) -> None:
    sizes = [road.x.size for road, _ in states]
    print(f"{label}: {len(states)} states, {min(sizes)}-{max(sizes)} vehicles (median {int(np.median(sizes))})")
    median_us(states[:5], 3)  # warm up
    timings = median_us(states, repeat)
    sample = states[:: max(1, len(states) // 20)]
    ops = {name: np.median([count_numpy_operations(fn, *state) for state in sample], axis=0).astype(int)
           for name, fn in FUNCTIONS.items()}
    for name in FUNCTIONS:
        compute, indexing = ops[name]
        print(f"  {name:9s} {timings[name]:7.1f} µs/call  {compute + indexing:4d} numpy operations/call "
              f"({compute} ufuncs and array functions, {indexing} indexing)")
    print(f"  speed-up  {timings['reference'] / timings['fused']:.2f}x")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=int, default=40, help="synthetic states per density")
    parser.add_argument("--repeat", type=int, default=50, help="calls per state and function")
    parser.add_argument("--episode", action="store_true", help="also time the states of a real 600 s episode")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    geometry, population = GeometrySpec(), DriverPopulationSpec()
    for headway_s in (8.0, 4.0, 2.5):  # about 60, 110 and 150 vehicles
        states = [synthetic_state(rng, headway_s, geometry, population) for _ in range(args.states)]
        report(f"synthetic, right-lane headway {headway_s} s", states, args.repeat)
    if args.episode:
        states = recorded_states(density_vph=1800.0, seed=args.seed)
        report("recorded, 1.5 km network, 1800 veh/h, 600 s", states, max(1, args.repeat // 5))


if __name__ == "__main__":
    main()
