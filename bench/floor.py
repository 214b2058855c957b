"""Benchmark: the floor under an episode's wall time, i.e. what the libsumo traffic alone costs.

Runs the same job as bench/episode.py (same network, demand, outputs) several
times, each with only the SUMO traffic of a method class and no decision logic,
and bare `sumo` once, side by side. SUMO keeps its own lane changing (LC2013)
and the per-CAV command is `setSpeed(-1)` (a setter call of the same cost as
`setAcceleration` that hands the speed back to SUMO), so the traffic, and with
it SUMO's own work, stays that of bare `sumo`. Each level runs `--repeat` times
and the fastest counts (this VM's timings vary by 10-50 %):

    step          simulationStep, departures and arrivals (no reads at all)
    +jerk         + every vehicle's acceleration every 0.1 s step (what the jerk metric needs)
    +1 Hz state   + lane, position and speed of every vehicle once per second (the human model's reads)
    10 Hz I/O     a learned method's traffic: lane, position, speed of every vehicle and
                  setAcceleration for every CAV at every 0.1 s step, plus the jerk reads
    +policy       10 Hz I/O plus the shipped trust-marl policy's numpy forward pass (its k-decision
                  window, Eqs 15-16) for every CAV on zero observations once a second, at the
                  default policy decision interval (no observation building, no games); until
                  0.4.3 this pass ran at every 0.1 s step

Each floor is a lower bound on a method's ratio to bare SUMO: `human`,
`rule-based` and the games pay at least "+1 Hz state", a learned method at
least "+policy". Last, the job's own method runs once (`--method`, default
`human`; `none` skips it), and the gap to its floor is the decision logic in Python.

    .venv/bin/python bench/floor.py                                 # paper episode: 900 veh/h, 70 %, 1 h + 5 h
    .venv/bin/python bench/floor.py --method trust-marl --warmup 600 --duration 3000
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from episode import LEARNED_TARGET_METHODS, bare_sumo_seconds, episode_parser, job_from  # noqa: E402

from trustmarl_cli.episode.loop import OpenEpisode, run_episode  # noqa: E402
from trustmarl_cli.sim.network import build_network  # noqa: E402

LEVELS = ("step", "+jerk", "+1 Hz state", "10 Hz I/O", "+policy")


def traffic_seconds(job, level: str) -> float:
    """Wall seconds of one episode that does only the libsumo traffic of `level` (module docstring)."""
    policy = None
    if level == "+policy":
        from trustmarl_cli.control.learned import default_policy_path
        from trustmarl_cli.learn.policy import PolicyRunner

        policy = PolicyRunner.from_checkpoint(default_policy_path("trust-marl"))
        policy.reset(0)
    episode = OpenEpisode(job)
    with episode:
        session, fleet, clock = episode.session, episode.fleet, episode.clock
        is_cav = fleet.plan.is_cav
        human_every = clock.human_every
        every_step = level in ("10 Hz I/O", "+policy")  # a learned method's reads and commands
        steps = int(round(clock.hard_end_s / clock.step_length_s))
        started = time.perf_counter()
        for step in range(1, steps + 1):
            session.step()
            departed, arrived = session.departed(), session.arrived()
            if departed:
                fleet.add(departed, step * clock.step_length_s)
            if arrived:
                fleet.remove(arrived)
            ids = fleet.active_ids
            if level == "step" or not ids:
                continue
            session.accelerations(ids)
            if level == "+jerk" or (not every_step and step % human_every):
                continue
            session.lanes(ids)
            session.positions(ids)
            session.speeds(ids)
            if not every_step:
                continue
            cav = np.flatnonzero(is_cav[fleet.active_slots])
            if policy is not None and cav.size and step % human_every == 0:  # decisions at the 1 s default
                obs = np.zeros((cav.size, policy.layout.dim), dtype=np.float32)
                policy.act(fleet.active_slots[cav], obs, np.ones((cav.size, 3), dtype=bool))
            session.release_speeds([ids[k] for k in cav])
        return time.perf_counter() - started


def main() -> None:
    parser = episode_parser(__doc__.splitlines()[0], method="human", penetration=70.0)
    parser.set_defaults(repeat=2)  # seven runs a repeat: two keep the whole benchmark under 20 minutes
    args = parser.parse_args()
    job = job_from(args)
    build_network(job.scenario.geometry)
    bare = min(bare_sumo_seconds(job) for _ in range(args.repeat))
    print(f"scenario: {job.density:g} veh/h, {job.penetration:g} % CAV, "
          f"{job.scenario.end_of_collection_s:g} s simulated")
    print(f"{'bare sumo':<14}: {bare:8.2f} s")
    floors = {}
    for level in LEVELS:
        floors[level] = seconds = min(traffic_seconds(job, level) for _ in range(args.repeat))
        print(f"{level:<14}: {seconds:8.2f} s  {seconds / bare:5.2f}x")
    if args.method != "none":
        started = time.perf_counter()
        run_episode(job)
        ours = time.perf_counter() - started
        floor_level = "+policy" if args.method in LEARNED_TARGET_METHODS else "+1 Hz state"
        print(f"{args.method:<14}: {ours:8.2f} s  {ours / bare:5.2f}x  (decision logic in Python: "
              f"{ours - floors[floor_level]:.2f} s above the '{floor_level}' floor)")


if __name__ == "__main__":
    main()
