"""A job's life inside a worker: run it, publish its files, record or clear its failure.

The job farm runs two kinds of job through one path: an episode (its Parquet
tables, `EpisodeJobs` here) and a training (its checkpoints and curves,
`train.jobs.TrainingJobs`). A `JobKind` says, for its jobs, when one is
finished, how it runs and publishes, and what an interrupted one leaves
behind; the farm (`run.pools`, `run.executor`) knows nothing else about them.

`execute_job` never raises for a job's own error, and it returns only strings
and numbers, because libsumo exceptions cannot be pickled back to the parent.
"""

from __future__ import annotations

import importlib
import threading
import time
import traceback as traceback_module
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import pyarrow as pa
from pydantic import BaseModel

from trustmarl_cli.errors import TrustmarlError
from trustmarl_cli.run import store
from trustmarl_cli.spec.models import JobSpec

# An episode function is called as episode_fn(job, wall_budget_s=...) and returns the job's tables.
EpisodeFn = Callable[..., dict[str, pa.Table]]

EPISODE_FN_ENV = "TRUSTMARL_EPISODE_FN"  # testing hook: "module:function" replaces run_episode
WORKER_DIED = "WorkerDied"  # error type of a job whose worker process died under it
JOB_TIMEOUT = "JobTimeout"  # error type of a job its worker was killed for (past the hard deadline)


class Job(Protocol):
    """What the farm reads of a job spec: a content-addressed id (the spec is a frozen pydantic model)."""

    @property
    def job_id(self) -> str: ...


class JobKind(Protocol):
    """One kind of job, as the farm sees it; an instance must pickle (it travels to the workers)."""

    def is_finished(self, out_dir: Path, job: Job) -> bool:
        """Its published files are complete (cheap: the worker asks before running it)."""

    def execute(self, job: Job, out_dir: Path, wall_budget_s: float | None) -> None:
        """Do the job's work and publish its files; raise on the job's own error."""

    def remove_partial_files(self, out_dir: Path, job: Job) -> None:
        """What a worker killed half-way through this job may have left (temporary files)."""

    def status(self, out_dir: Path, job: Job) -> JobStatus:
        """The job's files as a run finds them, read only: finished, damaged, or to run."""

    def fix_in_place(self, out_dir: Path, job: Job, status: JobStatus) -> None:
        """Repair what needs no rerun (after the damaged files went to _quarantine/)."""


@dataclass(frozen=True)
class JobStatus:
    """A job's files as a run finds them, before it changes anything (read-only: `JobKind.status`)."""

    job: Job
    finished: bool  # its files are complete and consistent
    problems: tuple[store.Problem, ...] = ()  # what a run repairs; empty when there is nothing to repair
    to_quarantine: tuple[Path, ...] = ()  # the damaged files a run moves into _quarantine/
    stale_failure: bool = False  # a failure record of a finished job

    @property
    def damaged(self) -> bool:
        return bool(self.problems)


@dataclass(frozen=True)
class EpisodeJobs:
    """Episode jobs: one SUMO episode each, published as its Parquet tables (run.store)."""

    episode_fn: EpisodeFn | None = None  # None: episode.loop.run_episode (tests hand in fakes)

    def is_finished(self, out_dir: Path, job: JobSpec) -> bool:
        return store.is_complete(out_dir, job)

    def execute(self, job: JobSpec, out_dir: Path, wall_budget_s: float | None) -> None:
        # What a killed attempt left (it died with its run or its worker): this attempt is the job's only writer.
        store.remove_partial_files(out_dir, job)
        store.write_job_spec(out_dir, job)
        run_episode = self.episode_fn if self.episode_fn is not None else _default_episode_fn()
        store.write_job_tables(out_dir, job, run_episode(job, wall_budget_s=wall_budget_s))

    def remove_partial_files(self, out_dir: Path, job: JobSpec) -> None:
        store.remove_partial_files(out_dir, job)

    def status(self, out_dir: Path, job: JobSpec) -> JobStatus:
        """Check the job's tables (store.check_job), its `_jobs/` spec and its failure record.

        Damaged tables put all the job's table files in `to_quarantine`: a run
        moves them and runs the job again. A spec that does not hash to its name is
        quarantined and rewritten; it does not make sound tables suspect, so that
        job is not rerun. A finished job's missing spec or stale failure record is
        fixed in place.
        """
        check = store.check_job(out_dir, job)
        job_id, finished = check.job_id, check.state == "finished"
        problems = list(check.problems)
        to_move = list(check.files) if check.state == "damaged" else []
        spec_path = store.job_spec_path(out_dir, job_id)
        if spec_path.is_file():
            _, spec_problem = store.check_job_spec(out_dir, job_id)
            if spec_problem is not None:
                problems.append(spec_problem)
                to_move.append(spec_path)
        elif finished:
            problems.append(store.Problem(spec_path, "missing job spec", job_id))
        failure = store.failure_path(out_dir, job_id)
        stale = finished and failure.is_file()
        if stale:
            problems.append(store.Problem(failure, "failure record of a finished job", job_id))
        return JobStatus(job, finished, tuple(problems), tuple(to_move), stale)

    def fix_in_place(self, out_dir: Path, job: JobSpec, status: JobStatus) -> None:
        if status.finished:
            store.write_job_spec(out_dir, job)  # a no-op when the spec is sound
        if status.stale_failure:
            store.clear_failure(out_dir, job.job_id)


def _default_episode_fn() -> EpisodeFn:
    # Imported inside the worker: libsumo is loaded only where an episode runs.
    from trustmarl_cli.episode.loop import run_episode

    return run_episode


def resolve_episode_fn(reference: str | None) -> EpisodeFn | None:
    """Import "module:function" (the TRUSTMARL_EPISODE_FN testing hook); None when unset."""
    if not reference:
        return None
    module_name, _, function_name = reference.partition(":")
    try:
        function = getattr(importlib.import_module(module_name), function_name)
    except (ImportError, AttributeError, ValueError) as exc:
        raise TrustmarlError(f"{EPISODE_FN_ENV}={reference}: cannot import it ({exc})") from None
    if not callable(function):
        raise TrustmarlError(f"{EPISODE_FN_ENV}={reference}: not a function")
    return function


@dataclass(frozen=True)
class JobOutcome:
    """What the parent learns about one job: plain data only."""

    job_id: str
    ok: bool
    error: str | None
    traceback: str | None
    wall_time_s: float
    skipped: bool
    attempts: int = 1


def describe(exc: BaseException) -> tuple[str, str]:
    """Error type and message as plain strings, even if str(exc) itself fails."""
    error_type = type(exc).__name__
    try:
        message = str(exc)
    except Exception:  # noqa: BLE001 - a broken __str__ must not hide the failure
        message = f"<{error_type} with an unprintable message>"
    return error_type, message


def failed(job: BaseModel, out_dir: Path, error_type: str, message: str, trace: str, wall_s: float) -> JobOutcome:
    """Record a failure (best effort) and return its outcome."""
    error = f"{error_type}: {message}"
    try:
        store.write_failure(out_dir, job, error_type, message, trace)
    except Exception as record_exc:  # noqa: BLE001 - e.g. a full disk; still report the job
        error += f" (failure record not written: {describe(record_exc)[1]})"
    return JobOutcome(job.job_id, ok=False, error=error, traceback=trace, wall_time_s=wall_s, skipped=False)


def skipped(job_id: str) -> JobOutcome:
    return JobOutcome(job_id, ok=True, error=None, traceback=None, wall_time_s=0.0, skipped=True)


def execute_job(job: Job, out_dir: Path, kind: JobKind | None = None, *,
                wall_budget_s: float | None = None) -> JobOutcome:
    """Run one job to completion or to a recorded failure; never raises for the job's own errors.

    `kind` defaults to episode jobs. `wall_budget_s` goes to the job, which
    abandons itself (a recorded failure) once it has run that long.
    """
    kind = kind if kind is not None else EpisodeJobs()
    out_dir = Path(out_dir)
    started = time.perf_counter()
    if kind.is_finished(out_dir, job):
        store.clear_failure(out_dir, job.job_id)  # an earlier attempt finished it after failing once
        return skipped(job.job_id)
    try:
        kind.execute(job, out_dir, wall_budget_s)
        store.clear_failure(out_dir, job.job_id)
    except Exception as exc:  # noqa: BLE001 - every job error becomes a failure record
        error_type, message = describe(exc)
        return failed(job, out_dir, error_type, message, traceback_module.format_exc(),
                      time.perf_counter() - started)
    return JobOutcome(job.job_id, ok=True, error=None, traceback=None,
                      wall_time_s=time.perf_counter() - started, skipped=False)


# The one piece of process state the farm keeps: libsumo's one simulation per process is itself process
# state, so the lock that guards it must be too.
_ONE_SIMULATION = threading.Lock()


def execute_job_exclusive(job: Job, out_dir: Path, kind: JobKind | None = None, *,
                          wall_budget_s: float | None = None) -> JobOutcome:
    """`execute_job` under a per-process lock: the Dask task, safe even on a multi-threaded worker.

    libsumo holds one simulation per process; a second start silently replaces
    the first. The connect check refuses workers with more than one thread, and
    this lock covers any that join later.
    """
    with _ONE_SIMULATION:
        return execute_job(job, out_dir, kind, wall_budget_s=wall_budget_s)


def worker_died(job: Job, out_dir: Path, kind: JobKind, detail: str, wall_s: float) -> JobOutcome:
    """The parent's record of a job whose worker died: the worker could not write one itself."""
    kind.remove_partial_files(out_dir, job)
    message = f"the worker process running this job died ({detail})"
    return failed(job, out_dir, WORKER_DIED, message, f"{WORKER_DIED}: {message}\n", wall_s)
