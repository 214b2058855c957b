"""Benchmark: a `trust-sensitive-hv` episode (trust, rewards, games every decision step) against bare `sumo`.

Same scenario for both, in one run (helpers of bench/episode.py): 900 veh/h,
70 % CAVs, paper timing (1 h warm-up + 5 h collection). Target: within 2.5x.

    .venv/bin/python bench/trust.py
    .venv/bin/python bench/trust.py --method game-theory --duration 3600
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from episode import bare_sumo_seconds  # noqa: E402  (bench/episode.py)

from trustmarl_cli import __version__  # noqa: E402
from trustmarl_cli.run.episode import run_episode  # noqa: E402
from trustmarl_cli.sim.network import build_network  # noqa: E402
from trustmarl_cli.spec import JobSpec, ScenarioSpec  # noqa: E402

TARGET_RATIO = 2.5


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--method", default="trust-sensitive-hv")
    parser.add_argument("--penetration", type=float, default=70.0)
    parser.add_argument("--density", type=float, default=900.0)
    parser.add_argument("--warmup", type=float, default=3600.0)
    parser.add_argument("--duration", type=float, default=18000.0)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    scenario = ScenarioSpec(warmup_s=args.warmup, duration_s=args.duration, max_drain_s=0.0)
    job = JobSpec(method=args.method, penetration=args.penetration, density=args.density, seed=args.seed,
                  scenario=scenario, code_version=__version__)
    build_network(scenario.geometry)  # neither timing includes the one-off netconvert build
    bare = bare_sumo_seconds(job)
    started = time.perf_counter()
    tables = run_episode(job)
    ours = time.perf_counter() - started
    episode = tables["episodes"].to_pylist()[0]
    trust = tables["trust"].to_pandas()
    print(f"scenario: {args.density:g} veh/h, {args.penetration:g} % CAV, method {args.method}, "
          f"{episode['simulated_s']:g} s simulated, {episode['n_vehicles']} vehicles collected")
    print(f"games played: {int(trust.n_games.sum())}, cooperative: {int(trust.n_cooperative_games.sum())}, "
          f"δ observations: {int(trust.n_observations.sum())}, mean λ: {episode['mean_lambda']:.3f}")
    print(f"bare sumo      : {bare:8.2f} s")
    print(f"trustmarl      : {ours:8.2f} s")
    print(f"ratio          : {ours / bare:8.2f}x (target <= {TARGET_RATIO:g}x)")


if __name__ == "__main__":
    main()
