"""Benchmark: throughput of a small matrix on 1 vs 2 loky workers, and Dask on loopback vs loky.

All three runs happen side by side in one invocation, on the same 8 jobs
(tiny geometry: 1.5 km mainline, 60 s warm-up, 1200 s collection by default), each into a
fresh results folder. A run is timed end to end through `run_jobs`, worker
start-up included; the Dask cluster (2 single-threaded workers on 127.0.0.1)
is started before its timing, as a user's cluster would be, while the loky
runs include starting their worker processes (about 1.5 s each, in parallel):
with episodes of a few seconds that start-up weighs on both ratios.

    .venv/bin/python bench/scaling.py                 # 8 jobs
    .venv/bin/python bench/scaling.py --jobs 16 --duration 600

Targets (issue 4): 2 workers >= 1.8x one worker on 2 cores; Dask overhead <= 10 %.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from trustmarl_cli import __version__
from trustmarl_cli.run.executor import QUIET_WORKER_CONFIG, RunOptions, run_jobs
from trustmarl_cli.sim.network import build_network
from trustmarl_cli.spec.models import GeometrySpec, JobSpec, ScenarioSpec


def tiny_jobs(n: int, duration_s: float) -> list[JobSpec]:
    scenario = ScenarioSpec(
        geometry=GeometrySpec(mainline_length_m=1500, merge_position_m=600, ramp_length_m=300),
        warmup_s=60, duration_s=duration_s, max_drain_s=120,
    )
    methods, densities = ("human", "rule-based"), (600.0, 900.0)
    return [
        JobSpec(method=methods[k % 2], penetration=50.0, density=densities[(k // 2) % 2], seed=k,
                scenario=scenario, code_version=__version__)
        for k in range(n)
    ]


def timed(label: str, root: Path, jobs: list[JobSpec], **kwargs) -> float:
    started = time.perf_counter()
    summary = run_jobs(jobs, root / label, options=RunOptions(**kwargs))
    elapsed = time.perf_counter() - started
    if summary.failed or summary.done != len(jobs):
        raise SystemExit(f"{label}: {summary.failed} failed: {[o.error for o in summary.failures]}")
    print(f"{label:<14}: {elapsed:7.2f} s  ({len(jobs) / elapsed:.2f} jobs/s)", flush=True)
    return elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=8, help="jobs in the matrix")
    parser.add_argument("--duration", type=float, default=1200.0, help="collection window of each job [s]")
    args = parser.parse_args()
    import dask
    from distributed import LocalCluster

    jobs = tiny_jobs(args.jobs, args.duration)
    build_network(jobs[0].scenario.geometry)  # the one-off netconvert build is in no timing
    with tempfile.TemporaryDirectory(prefix="bench-scaling-") as tmp:
        root = Path(tmp)
        one = timed("loky 1 worker", root, jobs, n_workers=1)
        two = timed("loky 2 workers", root, jobs, n_workers=2)
        # Workers started as docs/cluster.md recommends (QUIET_WORKER_CONFIG).
        with dask.config.set(QUIET_WORKER_CONFIG), LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
        ) as cluster:
            on_dask = timed("dask 2 workers", root, jobs, n_workers=1, backend="dask",
                            scheduler=cluster.scheduler_address)
    print(f"speed-up 2 vs 1 loky workers : {one / two:.2f}x   (target >= 1.8x on 2 cores)")
    print(f"dask overhead vs loky        : {100 * (on_dask / two - 1):+.1f} %   (target <= 10 %)")


if __name__ == "__main__":
    main()
