"""Benchmark: SUMO's own `simulationStep` under the stepper's external control against SUMO's LC2013 (issue 17).

Runs the same job as bench/episode.py (same network, demand and outputs, through `OpenEpisode`) under
several variants and times only the `simulationStep` calls: the thread's CPU time around the native call
(`--clock wall`: perf_counter), so a loaded or deprioritised process is not charged for the time others
run; everything else in the process, the stepper's Python included, is outside the timing. The variants
alternate run by run (A B C ... A B C ..., `--repeat` rounds), since the machine's load shifts. Per variant
the table gives the fastest run's total and the spread of the totals, and "step-min": the sum over steps of
each step's fastest run (a variant's step k is the same work in every run, so this drops what disturbed one
run's step), split into the steps right after a human-model decision step and the others.

    lc2013          SUMO drives everything (its own LC2013 lane changing), no TraCI call (bench/floor.py "step")
    lc2013+infl     setLaneChangeMode(1621) and setSpeedMode(31), SUMO's defaults, at departure: every vehicle
                    carries a TraCI influencer and the traffic stays LC2013's (checked: same speeds every step)
    lcm512          setLaneChangeMode(512) at departure, no command: nobody changes lanes, ramp vehicles wait
                    at the end of the acceleration lane and teleport after 300 s
    lcm512+sm27     the session's hand_over_lane_changes (modes 512 and 27), no command
    human           the real `human` method: the stepper, its modes and its changeLane / setAcceleration
    human-lcm768    `human` with laneChangeMode 768 instead of 512 (gap check, no speed adaptation for a
                    commanded change), 256 (collision avoidance only) or 0 (no check): the cost of the mode's
    human-lcm256    bits, at other traffic than `human`'s
    human-lcm0
    replay          the last `human` run's TraCI calls replayed at the same steps, with no decision logic in
                    between (the traffic is the human run's, checked): SUMO's work without our Python
    replay-cl0.1    the replay with every changeLane held 0.1 s instead of the decision interval (1 s)
    replay-nocl     the replay without the changeLane calls (modes and setAcceleration only)
    replay-noacc    the replay without the setAcceleration calls (modes and changeLane only)
    replay+flush    the replay with 1 MiB of memory rewritten between steps (no TraCI call, same traffic): what
                    other data moving through the caches between steps costs SUMO's step

The replay variants that change a call change the traffic; for each variant the table gives the vehicle
steps (the sum over steps of the vehicles in the network), SUMO's time per vehicle step, the lane changes
(a vehicle on another lane of the same edge than at the last step), the mean speed and the teleports, so
that a variant is compared at the traffic it produced.

    PYTHONPATH=. .venv/bin/python bench/sumo_step.py                               # 900 veh/h, 300 s + 600 s
    PYTHONPATH=. .venv/bin/python bench/sumo_step.py --warmup 1800 --duration 5400 --repeat 3
    PYTHONPATH=. .venv/bin/python bench/sumo_step.py --variants lc2013 human replay --repeat 5
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from episode import episode_parser, job_from  # noqa: E402

from trustmarl_cli.control import build_controller  # noqa: E402
from trustmarl_cli.control.params import EpisodeParams  # noqa: E402
from trustmarl_cli.episode.loop import OpenEpisode, drive  # noqa: E402
from trustmarl_cli.sim import session as session_module  # noqa: E402
from trustmarl_cli.sim.network import build_network  # noqa: E402
from trustmarl_cli.sim.session import SumoSession  # noqa: E402
from trustmarl_cli.spec import JobSpec  # noqa: E402

# How a simulationStep is timed (--clock).
CLOCKS = {"cpu": time.thread_time, "wall": time.perf_counter}
# replay+flush rewrites this much memory between steps: twice the development VM's 512 KiB L2 per core.
FLUSH_BYTES = 1 << 20
# The TraCI calls of the stepper, by SumoSession method: what `human` records and `replay` sends again.
RECORDED = ("hand_over_lane_changes", "change_lanes", "set_accelerations", "release_speeds", "remove")


@dataclass
class StepTiming:
    """One episode's simulationStep seconds and the traffic that produced them."""

    per_step: list[float] = field(default_factory=list)  # seconds of each simulationStep call
    vehicle_steps: int = 0
    lane_changes: int = 0
    speed_sum: float = 0.0
    teleports: int = 0
    speed_trace: list[float] = field(default_factory=list)  # sum of speeds after every step (same traffic?)

    @property
    def steps(self) -> int:
        return len(self.per_step)

    @property
    def step_s(self) -> float:
        return float(sum(self.per_step))

    @property
    def mean_speed(self) -> float:
        return self.speed_sum / max(self.vehicle_steps, 1)


class TimedSteps:
    """Replaces `session.step` on the instance: times the native call, then reads the traffic (untimed)."""

    def __init__(self, session: SumoSession, clock: Callable[[], float]):
        self.session, self.clock = session, clock
        self.native = session._step
        self.vehicle = session._sumo.vehicle  # bench only: the id list and the teleport count
        self.simulation = session._sumo.simulation
        self.timing = StepTiming()
        self._lane_of: dict[str, str] = {}
        session.step = self.step

    def step(self) -> None:
        clock = self.clock
        started = clock()
        self.native(0.0)
        seconds = clock() - started
        timing = self.timing
        timing.per_step.append(seconds)
        ids = self.vehicle.getIDList()
        lanes = self.session.lanes(ids)
        speeds = self.session.speeds(ids)
        last = self._lane_of
        for veh_id, lane in zip(ids, lanes):
            before = last.get(veh_id)
            if before is not None and before != lane and lane and before.rpartition("_")[0] == lane.rpartition("_")[0]:
                timing.lane_changes += 1
        self._lane_of = dict(zip(ids, lanes))
        timing.vehicle_steps += len(ids)
        total = float(speeds.sum())
        timing.speed_sum += total
        timing.speed_trace.append(total)
        timing.teleports += self.simulation.getStartingTeleportNumber()


@dataclass
class Recording:
    """The TraCI calls of one `human` run: (steps done before the call, SumoSession method, arguments)."""

    calls: list[tuple[int, str, tuple]] = field(default_factory=list)

    def install(self, session: SumoSession, timed: TimedSteps) -> None:
        for name in RECORDED:
            setattr(session, name, self._recorder(name, getattr(session, name), timed))

    def _recorder(self, name: str, send: Callable, timed: TimedSteps) -> Callable:
        def recorded(*args):
            self.calls.append((timed.timing.steps, name, tuple(map(_kept, args))))
            return send(*args)
        return recorded


def _kept(arg):
    """A copy of a call's argument that the caller's later writes cannot change."""
    if isinstance(arg, np.ndarray):
        return arg.copy()
    return list(arg) if isinstance(arg, (list, tuple)) else arg


def _steps_of(episode: OpenEpisode) -> int:
    return int(round(episode.clock.hard_end_s / episode.clock.step_length_s))


def sumo_alone(job: JobSpec, clock: Callable[[], float], lane_change_mode: int | None = None,
               speed_mode: int | None = None) -> StepTiming:
    """SUMO drives; at departure each vehicle gets the given modes (None: no call), and nothing else is sent."""
    episode = OpenEpisode(job)
    with episode:
        session = episode.session
        timed = TimedSteps(session, clock)
        vehicle = session._sumo.vehicle
        for _ in range(_steps_of(episode)):
            session.step()
            for veh_id in session.departed():
                if lane_change_mode is not None:
                    vehicle.setLaneChangeMode(veh_id, lane_change_mode)
                if speed_mode is not None:
                    vehicle.setSpeedMode(veh_id, speed_mode)
        return timed.timing


def human(job: JobSpec, clock: Callable[[], float], recording: Recording, lane_change_mode: int | None = None
          ) -> StepTiming:
    """The real method through `run_episode`'s pieces, its TraCI calls recorded into `recording`; with
    `lane_change_mode`, the session hands lane changes over with that mode instead of 512."""
    if lane_change_mode is not None:
        saved, session_module.EXTERNAL_LANE_CHANGES = session_module.EXTERNAL_LANE_CHANGES, lane_change_mode
        try:
            return human(job, clock, recording)
        finally:
            session_module.EXTERNAL_LANE_CHANGES = saved
    controller = build_controller(job.method, job.policy)
    params = EpisodeParams.for_scenario(job.scenario)
    controller.reset(job.seed, params)
    episode = OpenEpisode(job, None, getattr(controller, "decision_interval_s", None), params=params)
    recording.calls.clear()
    with episode:
        timed = TimedSteps(episode.session, clock)
        recording.install(episode.session, timed)
        drive(episode.stepper, controller)
    return timed.timing


def replay(job: JobSpec, clock: Callable[[], float], recording: Recording, skip: tuple[str, ...] = (),
           lane_hold_s: float | None = None, flush_bytes: int = 0) -> StepTiming:
    """The recorded calls sent again before the same steps, minus the methods in `skip`; with `lane_hold_s`,
    every changeLane is held that long instead of the recorded duration; with `flush_bytes`, a buffer of
    that size is rewritten between steps (other data through the caches, as the stepper's Python moves)."""
    episode = OpenEpisode(job)
    scratch = np.zeros(flush_bytes // 8)
    with episode:
        session = episode.session
        timed = TimedSteps(session, clock)
        calls, at = recording.calls, 0
        for _ in range(_steps_of(episode)):
            if scratch.size:
                scratch += 1.0
            done = timed.timing.steps
            while at < len(calls) and calls[at][0] == done:
                _, name, args = calls[at]
                at += 1
                if name in skip:
                    continue
                if name == "change_lanes" and lane_hold_s is not None:
                    args = (*args[:2], lane_hold_s)
                if skip or lane_hold_s is not None:  # the traffic differs: a recorded vehicle may be gone
                    args = _known_only(session, args)
                getattr(SumoSession, name)(session, *args)
            session.step()
    return timed.timing


def _known_only(session: SumoSession, args: tuple) -> tuple:
    """A recorded call's arguments (ids first, then any per-id values) cut to the vehicles still running."""
    known = set(session._sumo.vehicle.getIDList())
    keep = [k for k, veh_id in enumerate(args[0]) if veh_id in known]
    per_id = [arg[keep] if isinstance(arg, np.ndarray) else [arg[k] for k in keep] if isinstance(arg, (list, tuple))
              else arg for arg in args[1:]]
    return ([args[0][k] for k in keep], *per_id)


def variants(job: JobSpec, clock: Callable[[], float], recording: Recording) -> dict[str, Callable[[], StepTiming]]:
    step_s = job.scenario.step_length_s
    return {
        "lc2013": lambda: sumo_alone(job, clock),
        "lc2013+infl": lambda: sumo_alone(job, clock, 1621, 31),
        "lcm512": lambda: sumo_alone(job, clock, 512),
        "lcm512+sm27": lambda: sumo_alone(job, clock, 512, 27),
        "human": lambda: human(job, clock, recording),
        "human-lcm768": lambda: human(job, clock, Recording(), lane_change_mode=768),
        "human-lcm256": lambda: human(job, clock, Recording(), lane_change_mode=256),
        "human-lcm0": lambda: human(job, clock, Recording(), lane_change_mode=0),
        "replay": lambda: replay(job, clock, recording),
        "replay-cl0.1": lambda: replay(job, clock, recording, lane_hold_s=step_s),
        "replay-nocl": lambda: replay(job, clock, recording, skip=("change_lanes",)),
        "replay-noacc": lambda: replay(job, clock, recording, skip=("set_accelerations",)),
        "replay+flush": lambda: replay(job, clock, recording, flush_bytes=FLUSH_BYTES),
    }


def main() -> None:
    parser = episode_parser(__doc__.splitlines()[0], method="human", penetration=0.0)
    parser.set_defaults(warmup=300.0, duration=600.0)
    parser.add_argument("--clock", choices=tuple(CLOCKS), default="cpu",
                        help="cpu: the thread's CPU time (a loaded or deprioritised process is not charged for the "
                             "time others run; about 1 us a read on the development VM); wall: perf_counter")
    parser.add_argument("--variants", nargs="+", default=None, help="which variants, in this order (default all)")
    args = parser.parse_args()
    job = job_from(args)
    build_network(job.scenario.geometry)  # the one-off netconvert build outside every run
    recording = Recording()
    table = variants(job, CLOCKS[args.clock], recording)
    chosen = args.variants or list(table)
    unknown = [name for name in chosen if name not in table]
    if unknown:
        parser.error(f"unknown variants {unknown}; known: {', '.join(table)}")
    replays = [k for k, name in enumerate(chosen) if name.startswith("replay")]
    if replays and "human" not in chosen[:replays[0]]:
        chosen = [name for name in chosen if name != "human"]
        chosen.insert(replays[0], "human")  # a replay needs a recording, made by a human run before it
    runs: dict[str, list[StepTiming]] = {name: [] for name in chosen}
    for _ in range(max(args.repeat, 1)):
        for name in chosen:
            runs[name].append(table[name]())
    print(f"scenario: {job.density:g} veh/h, {job.penetration:g} % CAV, method {job.method}, "
          f"{job.scenario.end_of_collection_s:g} s simulated, {max(args.repeat, 1)} alternated runs per variant, "
          f"--clock {args.clock}; recorded calls of the last human run: {len(recording.calls)}")
    report(chosen, runs, job.scenario.decision_every_steps)


def report(chosen: list[str], runs: dict[str, list[StepTiming]], decision_every: int) -> None:
    """Per variant: the fastest run's total, the spread of the totals, and the sum over steps of each step's
    fastest run (a variant's step k is the same work in every run, so this drops the disturbances that hit
    one run's step; the robust figure on a loaded machine), split into the steps right after a human-model
    decision step (the stepper's decision logic ran just before them) and the others."""
    print(f"{'variant':<14} {'total min':>9} {'spread':>6} {'step-min':>8} {'vs ' + chosen[0]:>10} {'after dec.':>10} "
          f"{'others':>7} {'veh-steps':>9} {'us/veh-st':>9} {'lane ch.':>8} {'mean v':>6} {'tel.':>4}  same traffic as")
    rows = {}
    for name in chosen:
        timings = runs[name]
        per_step = np.min(np.array([t.per_step for t in timings]), axis=0)
        after = np.zeros(per_step.size, dtype=bool)
        after[decision_every::decision_every] = True  # index i is step i + 1; decisions follow steps k * every
        rows[name] = (per_step.sum(), per_step[after].sum(), per_step[~after].sum())
    base = rows[chosen[0]][0]
    for name in chosen:
        timings, (step_min, after_s, other_s) = runs[name], rows[name]
        fastest = min(t.step_s for t in timings)
        spread = max(t.step_s for t in timings) / fastest - 1.0
        last = timings[-1]
        same = [other for other in chosen if other != name and runs[other][-1].speed_trace == last.speed_trace]
        print(f"{name:<14} {fastest:9.3f} {spread:6.0%} {step_min:8.3f} {step_min / base:9.2f}x {after_s:10.3f} "
              f"{other_s:7.3f} {last.vehicle_steps:9d} {1e6 * step_min / max(last.vehicle_steps, 1):9.2f} "
              f"{last.lane_changes:8d} {last.mean_speed:6.2f} {last.teleports:4d}  {', '.join(same) or '-'}")


if __name__ == "__main__":
    main()
