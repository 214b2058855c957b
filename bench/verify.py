"""Benchmark: the completeness check of every job (what each `trustmarl run` does first) and `trustmarl verify`.

Builds a synthetic results folder with the 480 jobs of experiments/paper.yaml:
one real short SUMO episode (tiny network) is run once, and its four tables
are published for every job id of the matrix through the store (job_id column
rewritten, so every job is sound). Then, side by side, several times each:

- the run's check: `executor.job_status` for every job (footers of 4 files, the spec, the failure record);
- `verify_folder` on the whole folder (discovery, specs, orphans, footers);
- `trustmarl verify DIR` as a fresh process, Python start-up and imports included.

The files are in the page cache after the build, as on a rerun of a recent
run; a cold cache (a freshly mounted network filesystem) costs one metadata
read per file more.

    .venv/bin/python bench/verify.py
    .venv/bin/python bench/verify.py --repeat 5 --keep /tmp/verify-480

Target (issue 10): well under 1-2 s for the 480-job paper matrix.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pyarrow as pa

from trustmarl_cli import __version__
from trustmarl_cli.control import available_methods
from trustmarl_cli.plan import expand_matrix
from trustmarl_cli.run import store
from trustmarl_cli.episode.loop import run_episode
from trustmarl_cli.run.executor import job_status
from trustmarl_cli.run.verify import verify_folder
from trustmarl_cli.spec.load import load_matrix
from trustmarl_cli.spec.models import GeometrySpec, JobSpec, ScenarioSpec

ROOT = Path(__file__).resolve().parent.parent


def short_tables() -> dict[str, pa.Table]:
    """The four tables of one real, short episode (1.5 km network, 900 veh/h, 50 % rule-based CAVs)."""
    scenario = ScenarioSpec(
        geometry=GeometrySpec(mainline_length_m=1500, merge_position_m=600, ramp_length_m=300),
        warmup_s=60, duration_s=240, max_drain_s=120,
    )
    job = JobSpec(method="rule-based", penetration=50, density=900, seed=0, scenario=scenario,
                  code_version=__version__)
    return run_episode(job)


def as_job(tables: dict[str, pa.Table], job: JobSpec) -> dict[str, pa.Table]:
    """The same rows under another job's id."""
    out = {}
    for name, table in tables.items():
        index = table.schema.get_field_index("job_id")
        out[name] = table.set_column(index, "job_id", pa.array([job.job_id] * table.num_rows, pa.string()))
    return out


def build(out_dir: Path, jobs: list[JobSpec]) -> float:
    started = time.perf_counter()
    tables = short_tables()
    for job in jobs:
        store.write_job_spec(out_dir, job)
        store.write_job_tables(out_dir, job, as_job(tables, job))
    return time.perf_counter() - started


def timed(repeat: int, action) -> list[float]:
    times = []
    for _ in range(repeat):
        started = time.perf_counter()
        action()
        times.append(time.perf_counter() - started)
    return times


def show(label: str, times: list[float]) -> None:
    print(f"{label:<44}: median {statistics.median(times):6.3f} s, min {min(times):6.3f} s "
          f"over {len(times)} runs", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--matrix", type=Path, default=ROOT / "experiments" / "paper.yaml")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--keep", type=Path, default=None, help="build the folder here and keep it")
    args = parser.parse_args()

    jobs = expand_matrix(load_matrix(args.matrix), __version__, known_methods=available_methods())
    with tempfile.TemporaryDirectory() as scratch:
        out_dir = args.keep if args.keep is not None else Path(scratch) / "results"
        print(f"building {len(jobs)} jobs in {out_dir} ...", flush=True)
        print(f"built in {build(out_dir, jobs):.1f} s ({len(list(out_dir.rglob('*.parquet')))} Parquet files)")

        def run_check() -> None:
            statuses = [job_status(out_dir, job) for job in jobs]
            assert all(status.finished and not status.damaged for status in statuses)

        def verify() -> None:
            result = verify_folder(out_dir)
            assert result.sound and result.finished == len(jobs), result.problems[:3]

        def verify_cli() -> None:
            done = subprocess.run([sys.executable, "-c", "from trustmarl_cli.cli import app; app()",
                                   "verify", str(out_dir)], capture_output=True, text=True)
            assert done.returncode == 0, done.stderr

        show(f"run's check of {len(jobs)} jobs (job_status)", timed(args.repeat, run_check))
        show(f"verify_folder on {len(jobs)} jobs", timed(args.repeat, verify))
        show("`trustmarl verify DIR` (fresh process)", timed(args.repeat, verify_cli))
        started = time.perf_counter()
        subprocess.run([sys.executable, "-c", "import trustmarl_cli.cli"], check=True)
        print(f"{'  of which Python start-up and imports':<44}: {time.perf_counter() - started:6.3f} s")


if __name__ == "__main__":
    main()
