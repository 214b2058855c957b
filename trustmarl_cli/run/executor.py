"""Run a set of jobs: check and repair what is on disk, then run the unfinished ones on a pool.

`run_jobs` holds the results folder's lock (run/lock.py) for the whole run,
checks every job's files (`JobKind.status`: for episodes, footers only), moves a
damaged job's files into `_quarantine/` and runs it again, skips finished jobs
and hands the rest to a pool (run/pools.py), local (loky) or distributed (Dask
futures). A job's own life in a worker is run/job.py. `retries` resubmits
failed jobs, and an interruption (Ctrl-C) stops the workers and removes the
temporary files of the jobs they were writing. Progress goes out through
callbacks, so this module stays free of rich and typer. The choices are argued
in docs/decisions/scaleout.md.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, replace
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING

from trustmarl_cli.run import store
from trustmarl_cli.run.job import (
    EPISODE_FN_ENV,
    JOB_TIMEOUT,
    WORKER_DIED,
    EpisodeJobs,
    Job,
    JobKind,
    JobOutcome,
    JobStatus,
    execute_job,
    resolve_episode_fn,
    skipped,
)
from trustmarl_cli.run.lock import output_lock
from trustmarl_cli.run.pools import QUIET_WORKER_CONFIG, Backend, PoolSetup, SchedulerError, ignore_sigint, open_pool
from trustmarl_cli.run.store import Problem
from trustmarl_cli.spec.models import JobSpec

if TYPE_CHECKING:
    from distributed import Client


@dataclass(frozen=True)
class Repair:
    """A job of the run found damaged, and what was done about it before any job ran."""

    job_id: str
    problems: tuple[str, ...]  # one line each: the file (relative to the results folder) and why
    moved_to: Path | None  # the _quarantine/<job_id>/<timestamp>/ folder of its damaged files, if any moved
    rerun: bool  # its files were damaged, so it runs again; otherwise a spec or record was fixed in place


@dataclass(frozen=True)
class RunPlan:
    """What a run found before running anything (the `on_plan` callback)."""

    total: int
    finished: int  # complete and consistent: skipped
    to_run: int  # absent or damaged
    repairs: tuple[Repair, ...]


@dataclass(frozen=True)
class RunSummary:
    """Counts of one run; `failures` holds the final outcome of every failed job."""

    total: int
    done: int
    skipped: int
    failed: int
    failures: tuple[JobOutcome, ...]
    retried: int = 0  # resubmissions after a failure, over all jobs
    repairs: tuple[Repair, ...] = ()  # damaged jobs found at the start (their reruns count in done/failed)


@dataclass(frozen=True)
class RunOptions:
    """How a run runs its jobs."""

    n_workers: int = 1  # local worker processes (loky); unused on Dask, where the cluster sets it
    backend: Backend = "loky"
    scheduler: str | Client | None = None  # Dask scheduler address or a connected Client (backend "dask")
    retries: int = 0  # resubmissions of a failed job
    wall_budget_s: float | None = None  # wall-clock budget of one job [s]

    def __post_init__(self) -> None:
        if self.n_workers < 1:
            raise ValueError(f"n_workers must be at least 1, got {self.n_workers}")
        if self.retries < 0:
            raise ValueError(f"retries must be at least 0, got {self.retries}")


@dataclass(frozen=True)
class RunHooks:
    """What a run tells its caller as it goes (the CLI's progress bar and notices)."""

    on_outcome: Callable[[JobOutcome], None] | None = None  # each job's final outcome, skips included
    on_plan: Callable[[RunPlan], None] | None = None  # the counts, before the first job starts
    on_notice: Callable[[str], None] | None = None  # e.g. a stale lock taken over


def job_status(out_dir: Path, job: Job, kind: JobKind | None = None) -> JobStatus:
    """A job's files as a run finds them (`JobKind.status`, episodes by default); changes nothing."""
    return (kind if kind is not None else EpisodeJobs()).status(Path(out_dir), job)


def _unique(jobs: Iterable[Job]) -> list[Job]:
    """Drop repeated specs: two workers must never write the same job at once."""
    seen: dict[str, Job] = {}
    for job in jobs:
        seen.setdefault(job.job_id, job)
    return list(seen.values())


def _relative(out_dir: Path, problem: Problem) -> str:
    try:
        where = problem.path.relative_to(out_dir).as_posix()
    except ValueError:
        where = str(problem.path)
    return f"{where}: {problem.detail}"


def _prepare(out_dir: Path, jobs: list[Job], kind: JobKind) -> tuple[list[Job], int, tuple[Repair, ...]]:
    """Repair what `kind.status` finds; return the jobs to run, the finished count and the repairs.

    Damaged files go to `_quarantine/<job_id>/<timestamp>/`, one timestamp per run.
    """
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    pending: list[Job] = []
    repairs: list[Repair] = []
    finished = 0
    for job in jobs:
        status = kind.status(out_dir, job)
        if status.damaged:
            moved_to = None
            if status.to_quarantine:
                moved_to = store.quarantine(out_dir, job.job_id, status.to_quarantine, stamp=stamp)
            kind.fix_in_place(out_dir, job, status)
            repairs.append(Repair(job.job_id, tuple(_relative(out_dir, p) for p in status.problems), moved_to,
                                  rerun=not status.finished))
        if status.finished:
            finished += 1
        else:
            pending.append(job)
    return pending, finished, tuple(repairs)


def run_jobs(jobs: Iterable[Job], out_dir: Path, kind: JobKind | None = None,
             options: RunOptions = RunOptions(), hooks: RunHooks = RunHooks()) -> RunSummary:
    """Run every unfinished job of `kind` (episodes by default); report each final outcome through hooks.

    The results folder's lock is held throughout: a second run on the same
    folder raises FolderInUseError before touching anything, and a stale lock
    (its holder died) is taken over with a message to `on_notice`. Then every
    job is checked and the damaged ones are repaired (`_prepare`); `on_plan`
    hears the counts before the first job starts.

    `kind` must pickle (it travels to the workers). A failing job is recorded
    and the others go on; it is resubmitted up to `options.retries` times. On
    KeyboardInterrupt the workers are stopped, partial files of the interrupted
    jobs are removed, and the interrupt propagates; finished jobs keep their files.
    """
    out_dir = Path(out_dir)
    kind = kind if kind is not None else EpisodeJobs()
    store.ensure_writable(out_dir)
    with output_lock(out_dir, on_notice=hooks.on_notice):
        return _run_locked(_unique(jobs), out_dir, kind, options, hooks)


def _run_locked(unique: list[Job], out_dir: Path, kind: JobKind, options: RunOptions,
                hooks: RunHooks) -> RunSummary:
    moved = store.migrate_variant_folders(out_dir)
    if moved and hooks.on_notice is not None:
        hooks.on_notice(f"renamed {len(moved)} variant folder(s) to the encoded form (\"=\" as %3D), "
                        "so that duckdb reads their variant column")
    pending, finished, repairs = _prepare(out_dir, unique, kind)
    if hooks.on_plan is not None:
        hooks.on_plan(RunPlan(total=len(unique), finished=finished, to_run=len(pending), repairs=repairs))
    pending_ids = {job.job_id for job in pending}
    outcomes: list[JobOutcome] = []

    def report(outcome: JobOutcome) -> None:
        outcomes.append(outcome)
        if outcome.ok and not outcome.skipped:
            store.clear_failure(out_dir, outcome.job_id)  # a failure record never outlives the job's success
        if hooks.on_outcome is not None:
            hooks.on_outcome(outcome)

    for job in unique:
        if job.job_id not in pending_ids:
            report(skipped(job.job_id))
    retried = 0
    if pending:
        setup = PoolSetup(out_dir, kind, options.wall_budget_s)
        pool = open_pool(options.backend, options.scheduler, min(options.n_workers, len(pending)), setup)
        attempts = {job.job_id: 1 for job in pending}
        try:
            for job in pending:
                pool.submit(job)
            remaining = len(pending)
            while remaining:
                job, outcome = pool.next_outcome()
                if not outcome.ok and attempts[job.job_id] <= options.retries:
                    attempts[job.job_id] += 1
                    retried += 1
                    pool.submit(job)
                    continue
                remaining -= 1
                # A job unfinished at the start that a worker found finished was completed in this run:
                # by an earlier attempt whose result was lost with its worker (Dask recomputes those).
                report(replace(outcome, attempts=attempts[job.job_id], skipped=False))
        except BaseException:
            restore = ignore_sigint()
            try:
                pool.close(interrupted=True)
            finally:
                restore()
            raise
        pool.close(interrupted=False)

    failures = tuple(outcome for outcome in outcomes if not outcome.ok)
    return RunSummary(
        total=len(unique),
        done=sum(outcome.ok and not outcome.skipped for outcome in outcomes),
        skipped=sum(outcome.skipped for outcome in outcomes),
        failed=len(failures),
        failures=failures,
        retried=retried,
        repairs=repairs,
    )


def failed_jobs(out_dir: Path) -> list[JobSpec]:
    """The jobs with a failure record in `out_dir`, from their saved specs (for --retry-failed)."""
    return store.failed_job_specs(out_dir)


__all__: Sequence[str] = (
    "EPISODE_FN_ENV", "JOB_TIMEOUT", "QUIET_WORKER_CONFIG", "WORKER_DIED", "EpisodeJobs", "JobOutcome",
    "JobStatus", "Repair", "RunHooks", "RunOptions", "RunPlan", "RunSummary", "SchedulerError",
    "execute_job", "failed_jobs", "job_status", "resolve_episode_fn", "run_jobs",
)
