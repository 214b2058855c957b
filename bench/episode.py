"""Benchmark: one trustmarl episode against bare `sumo` on the same scenario, in one run.

Both runs use the same network, the same planned demand (same vehicles, same
traits), the same detectors and the same output files; bare SUMO drives with
its own LC2013 lane changing and no Python in the loop.

    .venv/bin/python bench/episode.py                      # paper episode: 900 veh/h, 1 h + 5 h
    .venv/bin/python bench/episode.py --method rule-based --penetration 70
    .venv/bin/python bench/episode.py --repeat 5 --duration 3600

Each benchmark alternates bare `sumo` and trustmarl `--repeat` times (default 3) and prints the ratio
of the minima, with the spread of every pair beside it: on a shared machine one run can be a third off.
"""

from __future__ import annotations

import argparse
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from trustmarl_cli import __version__
from trustmarl_cli.episode.loop import learned_cav_bound, plan_job_demand, run_episode
from trustmarl_cli.sim.scenario import sumo_arguments, write_inputs
from trustmarl_cli.sim.network import build_network, read_lane_geometry, sumo_binary
from trustmarl_cli.spec import JobSpec, ScenarioSpec
from trustmarl_cli.spec.models import POLICY_ARITHMETIC

LEARNED_TARGET_METHODS = ("trust-marl", "marl", "marl-gt", "noncoop-marl")


def bare_sumo_seconds(job: JobSpec) -> float:
    scenario = job.scenario
    net = build_network(scenario.geometry)
    lanes = read_lane_geometry(net)
    end = scenario.end_of_collection_s + scenario.max_drain_s
    with tempfile.TemporaryDirectory(prefix="bench-") as tmp:
        workdir = Path(tmp)
        write_inputs(job, plan_job_demand(job, end), lanes, workdir, learned_cav_bound(job))  # the job's own vTypes
        command = [str(sumo_binary("sumo")), *sumo_arguments(job, net, workdir, end)]
        started = time.perf_counter()
        subprocess.run(command, check=True, capture_output=True)
        return time.perf_counter() - started


def episode_parser(description: str, *, method: str, penetration: float) -> argparse.ArgumentParser:
    """The options every episode benchmark takes; defaults are one paper episode (1 h + 5 h)."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--method", default=method)
    parser.add_argument("--penetration", type=float, default=penetration)
    parser.add_argument("--density", type=float, default=900.0)
    parser.add_argument("--warmup", type=float, default=3600.0)
    parser.add_argument("--duration", type=float, default=18000.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--decision-interval", type=float, default=None, help="override decision_interval_s [s]")
    parser.add_argument("--policy-arithmetic", choices=POLICY_ARITHMETIC, default="blas",
                        help="scenario.policy_arithmetic of a learned method")
    parser.add_argument("--repeat", type=int, default=3,
                        help="alternate bare sumo and trustmarl this many times; the ratio is of the minima")
    return parser


def job_from(args: argparse.Namespace) -> JobSpec:
    overrides = {} if args.decision_interval is None else {"decision_interval_s": args.decision_interval}
    scenario = ScenarioSpec(warmup_s=args.warmup, duration_s=args.duration, max_drain_s=0.0,
                            policy_arithmetic=args.policy_arithmetic, **overrides)
    return JobSpec(method=args.method, penetration=args.penetration, density=args.density, seed=args.seed,
                   scenario=scenario, code_version=__version__)


@dataclass(frozen=True)
class Comparison:
    """Wall times of bare `sumo` and of trustmarl on one job, alternated run by run (issue 17, item 4)."""

    bare_s: list[float]
    ours_s: list[float]
    tables: dict  # trustmarl's tables of its last run

    @property
    def ratio(self) -> float:
        """Ratio of the minima: on a shared machine the fastest run of each is the least disturbed."""
        return min(self.ours_s) / min(self.bare_s)

    @property
    def ratio_spread(self) -> tuple[float, float]:
        """The lowest and highest ratio of any ours-against-bare pair of runs."""
        ratios = [o / b for b in self.bare_s for o in self.ours_s]
        return min(ratios), max(ratios)


def compare_with_bare_sumo(job: JobSpec, repeat: int = 1) -> Comparison:
    """Bare sumo and trustmarl on the same job, alternated `repeat` times (bare first each time)."""
    build_network(job.scenario.geometry)  # neither timing includes the one-off netconvert build
    bare, ours, tables = [], [], {}
    for _ in range(max(repeat, 1)):
        bare.append(bare_sumo_seconds(job))
        started = time.perf_counter()
        tables = run_episode(job)
        ours.append(time.perf_counter() - started)
    return Comparison(bare, ours, tables)


def print_comparison(job: JobSpec, comparison: Comparison, target: float) -> None:
    episode = comparison.tables["episodes"].to_pylist()[0]
    low, high = comparison.ratio_spread
    print(f"scenario: {job.density:g} veh/h, {job.penetration:g} % CAV, method {job.method}, "
          f"{episode['simulated_s']:g} s simulated, {episode['n_vehicles']} vehicles collected")
    print(f"bare sumo      : {min(comparison.bare_s):8.2f} s  (runs: {_seconds(comparison.bare_s)})")
    print(f"trustmarl      : {min(comparison.ours_s):8.2f} s  (runs: {_seconds(comparison.ours_s)})")
    print(f"ratio          : {comparison.ratio:8.2f}x of the minima (target <= {target:g}x); "
          f"every pair {low:.2f}-{high:.2f}x over {len(comparison.ours_s)} alternated runs")


def _seconds(values: list[float]) -> str:
    return ", ".join(f"{v:.2f}" for v in values)


def main() -> None:
    args = episode_parser(__doc__.splitlines()[0], method="human", penetration=0.0).parse_args()
    job = job_from(args)
    # Issue targets: 2x for the human model, 3x for a learned method (issue 16).
    target = 3.0 if args.method in LEARNED_TARGET_METHODS else 2.0
    print_comparison(job, compare_with_bare_sumo(job, args.repeat), target=target)


if __name__ == "__main__":
    main()
