"""Run jobs in worker processes and turn each into a plain, picklable outcome.

`execute_job` is the whole life of one job inside a worker: run the episode,
publish its tables, record or clear its failure. It never raises for a job's
own error, and it returns only strings and numbers, because libsumo exceptions
cannot be pickled back to the parent. `run_jobs` skips finished jobs and hands
the rest to a backend; progress goes out through a callback so that this module
stays free of rich and typer.
"""

from __future__ import annotations

import time
import traceback as traceback_module
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import pyarrow as pa

from trustmarl_cli.run import store
from trustmarl_cli.spec.models import JobSpec

EpisodeFn = Callable[[JobSpec], dict[str, pa.Table]]
Backend = Literal["loky"]


@dataclass(frozen=True)
class JobOutcome:
    """What the parent learns about one job: plain data only."""

    job_id: str
    ok: bool
    error: str | None
    traceback: str | None
    wall_time_s: float
    skipped: bool


@dataclass(frozen=True)
class RunSummary:
    """Counts of one run; `failures` holds the outcome of every failed job."""

    total: int
    done: int
    skipped: int
    failed: int
    failures: tuple[JobOutcome, ...]


def _default_episode_fn() -> EpisodeFn:
    # Imported inside the worker: libsumo is loaded only where an episode runs.
    from trustmarl_cli.run.episode import run_episode

    return run_episode


def _describe(exc: BaseException) -> tuple[str, str]:
    """Error type and message as plain strings, even if str(exc) itself fails."""
    error_type = type(exc).__name__
    try:
        message = str(exc)
    except Exception:  # noqa: BLE001 - a broken __str__ must not hide the failure
        message = f"<{error_type} with an unprintable message>"
    return error_type, message


def execute_job(job: JobSpec, out_dir: Path, episode_fn: EpisodeFn | None = None) -> JobOutcome:
    """Run one job to completion or to a recorded failure; never raises for the job's own errors."""
    out_dir = Path(out_dir)
    started = time.perf_counter()
    if store.is_complete(out_dir, job):
        return JobOutcome(job.job_id, ok=True, error=None, traceback=None, wall_time_s=0.0, skipped=True)
    try:
        store.write_job_spec(out_dir, job)
        run_episode = episode_fn if episode_fn is not None else _default_episode_fn()
        tables = run_episode(job)
        store.write_job_tables(out_dir, job, tables)
        store.clear_failure(out_dir, job.job_id)
    except Exception as exc:  # noqa: BLE001 - every job error becomes a failure record
        error_type, message = _describe(exc)
        trace = traceback_module.format_exc()
        error = f"{error_type}: {message}"
        try:
            store.write_failure(out_dir, job, error_type, message, trace)
        except Exception as record_exc:  # noqa: BLE001 - e.g. a full disk; still report the job
            error += f" (failure record not written: {_describe(record_exc)[1]})"
        return JobOutcome(
            job.job_id, ok=False, error=error, traceback=trace,
            wall_time_s=time.perf_counter() - started, skipped=False,
        )
    return JobOutcome(
        job.job_id, ok=True, error=None, traceback=None,
        wall_time_s=time.perf_counter() - started, skipped=False,
    )


def _run_loky(
    jobs: Sequence[JobSpec], out_dir: Path, n_workers: int, episode_fn: EpisodeFn | None
) -> Iterator[JobOutcome]:
    """One process per worker (libsumo allows one simulation per process), results as they finish."""
    from joblib import Parallel, delayed

    parallel = Parallel(n_jobs=n_workers, backend="loky", return_as="generator_unordered")
    yield from parallel(delayed(execute_job)(job, out_dir, episode_fn) for job in jobs)


def _outcomes(
    backend: Backend, jobs: Sequence[JobSpec], out_dir: Path, n_workers: int, episode_fn: EpisodeFn | None
) -> Iterator[JobOutcome]:
    """The backend switch: each backend maps `execute_job` over the jobs and yields outcomes unordered."""
    match backend:
        case "loky":
            return _run_loky(jobs, out_dir, n_workers, episode_fn)
        case _:
            raise ValueError(f"unknown backend {backend!r}; known: loky")


def _unique(jobs: Iterable[JobSpec]) -> list[JobSpec]:
    """Drop repeated specs: two workers must never write the same job at once."""
    seen: dict[str, JobSpec] = {}
    for job in jobs:
        seen.setdefault(job.job_id, job)
    return list(seen.values())


def run_jobs(
    jobs: Iterable[JobSpec],
    out_dir: Path,
    n_workers: int,
    on_outcome: Callable[[JobOutcome], None] | None = None,
    episode_fn: EpisodeFn | None = None,
    *,
    backend: Backend = "loky",
) -> RunSummary:
    """Run every unfinished job; report each outcome (skips included) through `on_outcome`.

    `episode_fn` must be picklable by reference (a module-level function) since
    it travels to the workers. A failing job is recorded and the others go on.
    """
    if n_workers < 1:
        raise ValueError(f"n_workers must be at least 1, got {n_workers}")
    out_dir = Path(out_dir)
    store.ensure_writable(out_dir)
    unique = _unique(jobs)
    pending = [job for job in unique if not store.is_complete(out_dir, job)]
    pending_ids = {job.job_id for job in pending}
    outcomes: list[JobOutcome] = []

    def report(outcome: JobOutcome) -> None:
        outcomes.append(outcome)
        if on_outcome is not None:
            on_outcome(outcome)

    for job in unique:
        if job.job_id not in pending_ids:
            report(JobOutcome(job.job_id, ok=True, error=None, traceback=None, wall_time_s=0.0, skipped=True))
    if pending:
        for outcome in _outcomes(backend, pending, out_dir, min(n_workers, len(pending)), episode_fn):
            report(outcome)

    failures = tuple(outcome for outcome in outcomes if not outcome.ok)
    return RunSummary(
        total=len(unique),
        done=sum(outcome.ok and not outcome.skipped for outcome in outcomes),
        skipped=sum(outcome.skipped for outcome in outcomes),
        failed=len(failures),
        failures=failures,
    )
