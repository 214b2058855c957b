"""Run jobs in worker processes and turn each into a plain, picklable outcome.

`execute_job` is the whole life of one job inside a worker: run the episode,
publish its tables, record or clear its failure. It never raises for a job's
own error, and it returns only strings and numbers, because libsumo exceptions
cannot be pickled back to the parent.

`run_jobs` holds the results folder's lock (run/lock.py) for the whole run,
checks every job's files (footers only, store.check_job), moves a damaged
job's files into `_quarantine/` and runs it again, skips finished jobs and
hands the rest to a pool, local (loky) or distributed (Dask futures). Either pool reports one result per submitted job,
so a worker that dies (segfault, SIGKILL, out of memory) fails only the job it
was running; `retries` resubmits failed jobs, and an interruption (Ctrl-C)
stops the workers and removes the temporary files of the jobs they were
writing. Progress goes out through a callback, so this module stays free of
rich and typer. The choices are argued in docs/decisions/scaleout.md.
"""

from __future__ import annotations

import importlib
import re
import signal
import threading
import time
import traceback as traceback_module
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, wait
from contextlib import contextmanager
from dataclasses import dataclass, replace
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING, Literal, Protocol

import pyarrow as pa

from trustmarl_cli.errors import TrustmarlError
from trustmarl_cli.run import store
from trustmarl_cli.run.lock import output_lock
from trustmarl_cli.run.store import Problem
from trustmarl_cli.spec.models import JobSpec

if TYPE_CHECKING:
    from distributed import Client

# An episode function is called as episode_fn(job, wall_budget_s=...) and returns the three tables.
EpisodeFn = Callable[..., dict[str, pa.Table]]
Backend = Literal["loky", "dask"]

EPISODE_FN_ENV = "TRUSTMARL_EPISODE_FN"  # testing hook: "module:function" replaces run_episode
WORKER_DIED = "WorkerDied"  # error type of a job whose worker process died under it
JOB_TIMEOUT = "JobTimeout"  # error type of a job its worker was killed for (past the hard deadline)
POLL_S = 0.5  # how often the local pool looks at its deadlines [s]
CONNECT_TIMEOUT_S = 20.0  # how long to try reaching a Dask scheduler [s]
WORKER_WAIT_S = 60.0  # how long to wait for the first Dask worker to join [s]


# Dask settings for worker processes, applied when they start (env vars or dask.config before
# `dask worker` / LocalCluster). A worker's event loop and sampling profiler wake every 10-20 ms
# and take the GIL from the episode thread each time; measured on a 2-core machine, one tiny
# episode took 3.8 s in a default worker, 3.4 s with these settings and 3.15 s in a plain process.
QUIET_WORKER_CONFIG = {
    "distributed.admin.tick.interval": "1s",  # event-loop health check (default 20 ms)
    "distributed.worker.profile.enabled": False,  # statistical profiler (default: sample every 10 ms)
    "distributed.admin.system-monitor.interval": "2s",  # CPU/memory sampling (default 500 ms)
}


class SchedulerError(TrustmarlError):
    """The Dask scheduler cannot be reached or its workers cannot run SUMO safely."""

    exit_code = 7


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


@dataclass(frozen=True)
class Repair:
    """A job of the run found damaged, and what was done about it before any job ran."""

    job_id: str
    problems: tuple[str, ...]  # one line each: the file (relative to the results folder) and why
    moved_to: Path | None  # the _quarantine/<job_id>/<timestamp>/ folder of its damaged files, if any moved
    rerun: bool  # its tables were damaged, so it runs again; otherwise a spec or record was fixed in place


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


# ---------------------------------------------------------------- one job, inside a worker


def _default_episode_fn() -> EpisodeFn:
    # Imported inside the worker: libsumo is loaded only where an episode runs.
    from trustmarl_cli.run.episode import run_episode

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


def _describe(exc: BaseException) -> tuple[str, str]:
    """Error type and message as plain strings, even if str(exc) itself fails."""
    error_type = type(exc).__name__
    try:
        message = str(exc)
    except Exception:  # noqa: BLE001 - a broken __str__ must not hide the failure
        message = f"<{error_type} with an unprintable message>"
    return error_type, message


def _failed(job: JobSpec, out_dir: Path, error_type: str, message: str, trace: str, wall_s: float) -> JobOutcome:
    """Record a failure (best effort) and return its outcome."""
    error = f"{error_type}: {message}"
    try:
        store.write_failure(out_dir, job, error_type, message, trace)
    except Exception as record_exc:  # noqa: BLE001 - e.g. a full disk; still report the job
        error += f" (failure record not written: {_describe(record_exc)[1]})"
    return JobOutcome(job.job_id, ok=False, error=error, traceback=trace, wall_time_s=wall_s, skipped=False)


def execute_job(
    job: JobSpec, out_dir: Path, episode_fn: EpisodeFn | None = None, *, wall_budget_s: float | None = None
) -> JobOutcome:
    """Run one job to completion or to a recorded failure; never raises for the job's own errors.

    `wall_budget_s` goes to the episode, which abandons itself (a recorded
    failure) once it has run that long.
    """
    out_dir = Path(out_dir)
    started = time.perf_counter()
    if store.is_complete(out_dir, job):
        store.clear_failure(out_dir, job.job_id)  # an earlier attempt finished it after failing once
        return JobOutcome(job.job_id, ok=True, error=None, traceback=None, wall_time_s=0.0, skipped=True)
    try:
        store.write_job_spec(out_dir, job)
        run_episode = episode_fn if episode_fn is not None else _default_episode_fn()
        tables = run_episode(job, wall_budget_s=wall_budget_s)
        store.write_job_tables(out_dir, job, tables)
        store.clear_failure(out_dir, job.job_id)
    except Exception as exc:  # noqa: BLE001 - every job error becomes a failure record
        error_type, message = _describe(exc)
        return _failed(job, out_dir, error_type, message, traceback_module.format_exc(),
                       time.perf_counter() - started)
    return JobOutcome(
        job.job_id, ok=True, error=None, traceback=None,
        wall_time_s=time.perf_counter() - started, skipped=False,
    )


_ONE_SIMULATION = threading.Lock()


def execute_job_exclusive(
    job: JobSpec, out_dir: Path, episode_fn: EpisodeFn | None = None, *, wall_budget_s: float | None = None
) -> JobOutcome:
    """`execute_job` under a per-process lock: the Dask task, safe even on a multi-threaded worker.

    libsumo holds one simulation per process; a second start silently replaces
    the first. The connect check refuses workers with more than one thread, and
    this lock covers any that join later.
    """
    with _ONE_SIMULATION:
        return execute_job(job, out_dir, episode_fn, wall_budget_s=wall_budget_s)


def _worker_died(job: JobSpec, out_dir: Path, detail: str, wall_s: float) -> JobOutcome:
    """The parent's record of a job whose worker died: the worker could not write one itself."""
    store.remove_partial_files(out_dir, job)
    message = f"the worker process running this job died ({detail})"
    return _failed(job, out_dir, WORKER_DIED, message, f"{WORKER_DIED}: {message}\n", wall_s)


# ---------------------------------------------------------------- pools


class _Pool(Protocol):
    def submit(self, job: JobSpec) -> None: ...

    def next_outcome(self) -> tuple[JobSpec, JobOutcome]: ...

    def close(self, *, interrupted: bool) -> None: ...


_EXIT_CODES = re.compile(r"exit codes of the workers are \{([^}]*)\}")


class _LokyPool:
    """One single-process loky executor per slot, so a broken executor names exactly one job.

    A loky (or concurrent.futures) pool whose worker dies marks every pending
    future broken; with one process per executor the only pending future is
    the job that killed it. A broken slot is replaced by a fresh executor and
    the run goes on. Workers are reused from job to job.
    """

    def __init__(self, n_workers: int, out_dir: Path, episode_fn: EpisodeFn | None,
                 wall_budget_s: float | None) -> None:
        self._out_dir, self._episode_fn, self._wall_budget_s = out_dir, episode_fn, wall_budget_s
        self._executors: list[object | None] = [None] * n_workers
        self._running: dict[Future, tuple[int, JobSpec, float]] = {}
        self._queue: deque[JobSpec] = deque()
        # A job stuck where the episode cannot check its own budget (inside a C call) is killed here.
        self._hard_limit_s = None if wall_budget_s is None else wall_budget_s + max(30.0, 0.1 * wall_budget_s)

    def _executor(self, slot: int):
        if self._executors[slot] is None:
            from joblib.externals.loky import ProcessPoolExecutor

            self._executors[slot] = ProcessPoolExecutor(max_workers=1)
        return self._executors[slot]

    def _discard(self, slot: int) -> None:
        executor, self._executors[slot] = self._executors[slot], None
        if executor is not None:
            executor.shutdown(wait=True, kill_workers=True)

    def _fill(self) -> None:
        busy = {slot for slot, _, _ in self._running.values()}
        for slot in range(len(self._executors)):
            if not self._queue:
                return
            if slot in busy:
                continue
            job = self._queue.popleft()
            future = self._executor(slot).submit(
                execute_job, job, self._out_dir, self._episode_fn, wall_budget_s=self._wall_budget_s
            )
            self._running[future] = (slot, job, time.monotonic())

    def submit(self, job: JobSpec) -> None:
        self._queue.append(job)
        self._fill()

    def _overdue(self) -> tuple[Future, int, JobSpec, float] | None:
        if self._hard_limit_s is None:
            return None
        now = time.monotonic()
        for future, (slot, job, started) in self._running.items():
            if now - started > self._hard_limit_s:
                return future, slot, job, now - started
        return None

    def next_outcome(self) -> tuple[JobSpec, JobOutcome]:
        while True:
            with _sigint_deferred():
                done, _ = wait(list(self._running), timeout=POLL_S, return_when=FIRST_COMPLETED)
            if done:
                break
            overdue = self._overdue()
            if overdue is not None:
                future, slot, job, elapsed = overdue
                del self._running[future]
                self._discard(slot)
                store.remove_partial_files(self._out_dir, job)
                message = f"still running {elapsed:.0f} s after its {self._wall_budget_s:g} s budget; worker killed"
                outcome = _failed(job, self._out_dir, JOB_TIMEOUT, message, f"{JOB_TIMEOUT}: {message}\n", elapsed)
                self._fill()
                return job, outcome
        future = done.pop()
        slot, job, started = self._running.pop(future)
        elapsed = time.monotonic() - started
        try:
            outcome = future.result()
        except Exception as exc:  # noqa: BLE001 - a dead worker or a result that did not come back
            from joblib.externals.loky.process_executor import BrokenProcessPool

            if isinstance(exc, BrokenProcessPool):
                self._discard(slot)
                codes = _EXIT_CODES.search(str(exc))
                detail = f"exit code {codes.group(1)}" if codes else _describe(exc)[0]
                outcome = _worker_died(job, self._out_dir, detail, elapsed)
            else:
                error_type, message = _describe(exc)
                trace = "".join(traceback_module.format_exception(exc))
                outcome = _failed(job, self._out_dir, error_type, message, trace, elapsed)
        self._fill()
        return job, outcome

    def close(self, *, interrupted: bool) -> None:
        self._queue.clear()
        for slot in range(len(self._executors)):
            if self._executors[slot] is not None:
                self._executors[slot].shutdown(wait=True, kill_workers=interrupted)
                self._executors[slot] = None
        if interrupted:  # the killed workers may have been half-way through a file
            for _, job, _ in self._running.values():
                store.remove_partial_files(self._out_dir, job)
        self._running.clear()


class _DaskPool:
    """Dask futures with `as_completed`: a dead worker errs only the tasks Dask gives up on.

    The scheduler reschedules the tasks of a dead worker; a task that was on
    `distributed.scheduler.allowed-failures` + 1 dying workers (default 3 + 1)
    ends in KilledWorker, which fails that job alone.
    """

    def __init__(self, scheduler: str | Client, out_dir: Path, episode_fn: EpisodeFn | None,
                 wall_budget_s: float | None) -> None:
        from distributed import Client

        self._out_dir, self._episode_fn, self._wall_budget_s = out_dir, episode_fn, wall_budget_s
        if isinstance(scheduler, str):
            try:
                self._client = Client(scheduler, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
            except (OSError, TimeoutError) as exc:
                raise SchedulerError(f"{scheduler}: cannot connect to the Dask scheduler ({exc})") from None
            self._owns_client = True
        else:
            self._client, self._owns_client = scheduler, False
        try:
            self._check_workers(str(scheduler if isinstance(scheduler, str) else scheduler.scheduler.address))
        except BaseException:
            self.close(interrupted=False)
            raise
        from distributed import as_completed

        self._completed = as_completed(loop=self._client.loop)  # the client need not be the default one
        self._jobs: dict[object, tuple[JobSpec, float]] = {}
        self._queue: deque[JobSpec] = deque()
        self._attempt = 0

    def _check_workers(self, address: str) -> None:
        try:
            self._client.wait_for_workers(1, timeout=WORKER_WAIT_S)
        except TimeoutError:
            raise SchedulerError(f"{address}: no Dask worker joined within {WORKER_WAIT_S:g} s") from None
        threaded = {worker: n for worker, n in self._client.nthreads().items() if n > 1}
        if threaded:
            worker, n = next(iter(threaded.items()))
            raise SchedulerError(
                f"{address}: worker {worker} has {n} threads; libsumo runs one simulation per process, "
                "so start workers with `dask worker ADDRESS --nthreads 1 --nworkers N`"
            )

    def submit(self, job: JobSpec) -> None:
        self._queue.append(job)
        self._fill()

    def _fill(self) -> None:
        """Keep at most one task per worker thread in flight.

        A task queued on a worker counts towards Dask's allowed-failures when
        that worker dies, so jobs waiting behind a crashing one would share its
        fate; held back here they wait on the client instead. The thread count
        is read each time, so workers that join later are used.
        """
        if not self._queue:
            return
        capacity = max(1, sum(self._client.nthreads().values()))
        while self._queue and len(self._jobs) < capacity:
            job = self._queue.popleft()
            self._attempt += 1
            future = self._client.submit(
                execute_job_exclusive, job, self._out_dir, self._episode_fn, wall_budget_s=self._wall_budget_s,
                key=f"trustmarl-{job.job_id}-{self._attempt}", pure=False, retries=0,
            )
            self._jobs[future] = (job, time.monotonic())
            self._completed.add(future)

    def next_outcome(self) -> tuple[JobSpec, JobOutcome]:
        from distributed import KilledWorker

        future = next(self._completed)
        job, started = self._jobs.pop(future)
        elapsed = time.monotonic() - started
        try:
            outcome = future.result()
        except KilledWorker as exc:
            outcome = _worker_died(job, self._out_dir, f"Dask KilledWorker: {_describe(exc)[1]}", elapsed)
        except Exception as exc:  # noqa: BLE001 - e.g. a cancelled task or one that did not deserialize
            error_type, message = _describe(exc)
            outcome = _failed(job, self._out_dir, error_type, message,
                              "".join(traceback_module.format_exception(exc)), elapsed)
        future.release()
        self._fill()
        return job, outcome

    def close(self, *, interrupted: bool) -> None:
        # Dask cannot stop a task that is already running: it finishes on its worker and
        # publishes whole files (a rerun then skips it). Queued tasks are cancelled.
        if getattr(self, "_queue", None):
            self._queue.clear()
        if interrupted and getattr(self, "_jobs", None):
            self._client.cancel(list(self._jobs))
        if self._owns_client:
            self._client.close()


# ---------------------------------------------------------------- the run


def _unique(jobs: Iterable[JobSpec]) -> list[JobSpec]:
    """Drop repeated specs: two workers must never write the same job at once."""
    seen: dict[str, JobSpec] = {}
    for job in jobs:
        seen.setdefault(job.job_id, job)
    return list(seen.values())


def _relative(out_dir: Path, problem: Problem) -> str:
    try:
        where = problem.path.relative_to(out_dir).as_posix()
    except ValueError:
        where = str(problem.path)
    return f"{where}: {problem.detail}"


@dataclass(frozen=True)
class JobStatus:
    """A job's files as a run finds them, before it changes anything (read-only: `job_status`)."""

    job: JobSpec
    finished: bool  # its tables are complete and consistent
    problems: tuple[Problem, ...]  # what a run repairs; empty when there is nothing to repair
    to_quarantine: tuple[Path, ...]  # the damaged files a run moves into _quarantine/
    stale_failure: bool  # a failure record of a finished job

    @property
    def damaged(self) -> bool:
        return bool(self.problems)


def job_status(out_dir: Path, job: JobSpec) -> JobStatus:
    """Check one job's tables (store.check_job), its `_jobs/` spec and its failure record; change nothing.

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
        problems.append(Problem(spec_path, "missing job spec", job_id))
    failure = store.failure_path(out_dir, job_id)
    stale = finished and failure.is_file()
    if stale:
        problems.append(Problem(failure, "failure record of a finished job", job_id))
    return JobStatus(job, finished, tuple(problems), tuple(to_move), stale)


def _prepare(out_dir: Path, jobs: list[JobSpec]) -> tuple[list[JobSpec], int, tuple[Repair, ...]]:
    """Repair what `job_status` finds; return the jobs to run, the finished count and the repairs.

    Damaged files go to `_quarantine/<job_id>/<timestamp>/`, one timestamp per run.
    """
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    pending: list[JobSpec] = []
    repairs: list[Repair] = []
    finished = 0
    for job in jobs:
        status = job_status(out_dir, job)
        if status.damaged:
            moved_to = None
            if status.to_quarantine:
                moved_to = store.quarantine(out_dir, job.job_id, status.to_quarantine, stamp=stamp)
            if status.finished:
                store.write_job_spec(out_dir, job)  # a no-op when the spec is sound
            if status.stale_failure:
                store.clear_failure(out_dir, job.job_id)
            repairs.append(Repair(job.job_id, tuple(_relative(out_dir, p) for p in status.problems), moved_to,
                                  rerun=not status.finished))
        if status.finished:
            finished += 1
        else:
            pending.append(job)
    return pending, finished, tuple(repairs)


def _open_pool(backend: Backend, scheduler: str | Client | None, n_workers: int, out_dir: Path,
               episode_fn: EpisodeFn | None, wall_budget_s: float | None) -> _Pool:
    match backend:
        case "loky":
            return _LokyPool(n_workers, out_dir, episode_fn, wall_budget_s)
        case "dask":
            if scheduler is None:
                raise ValueError("the dask backend needs a scheduler address or a Client")
            return _DaskPool(scheduler, out_dir, episode_fn, wall_budget_s)
        case _:
            raise ValueError(f"unknown backend {backend!r}; known: loky, dask")


@contextmanager
def _sigint_deferred() -> Iterator[None]:
    """Hold a Ctrl-C back until the block has finished, then raise KeyboardInterrupt.

    `concurrent.futures.wait` holds every future's lock while it looks at them; a
    KeyboardInterrupt landing there can leave one held, and loky's shutdown then waits on it
    forever. Deferring the signal to the end of the (at most POLL_S long) wait avoids that.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if caught:
        raise KeyboardInterrupt


def _ignore_sigint() -> Callable[[], None]:
    """Keep a second Ctrl-C from interrupting the clean-up; return the restorer."""
    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    return lambda: signal.signal(signal.SIGINT, previous)


def run_jobs(
    jobs: Iterable[JobSpec],
    out_dir: Path,
    n_workers: int,
    on_outcome: Callable[[JobOutcome], None] | None = None,
    episode_fn: EpisodeFn | None = None,
    *,
    backend: Backend = "loky",
    scheduler: str | Client | None = None,
    retries: int = 0,
    wall_budget_s: float | None = None,
    on_plan: Callable[[RunPlan], None] | None = None,
    on_notice: Callable[[str], None] | None = None,
) -> RunSummary:
    """Run every unfinished job; report each final outcome (skips included) through `on_outcome`.

    The results folder's lock is held throughout: a second run on the same
    folder raises FolderInUseError before touching anything, and a stale lock
    (its holder died) is taken over with a message to `on_notice`. Then every
    job is checked and the damaged ones are repaired (`_prepare`); `on_plan`
    hears the counts before the first job starts.

    `episode_fn` must be picklable by reference (a module-level function) since
    it travels to the workers. A failing job is recorded and the others go on;
    it is resubmitted up to `retries` times. With `backend="dask"`, `scheduler`
    is the scheduler address (or a connected Client) and `n_workers` is unused:
    the cluster's workers set the parallelism. On KeyboardInterrupt the workers
    are stopped, partial files of the interrupted jobs are removed, and the
    interrupt propagates; finished jobs keep their files.
    """
    if n_workers < 1:
        raise ValueError(f"n_workers must be at least 1, got {n_workers}")
    if retries < 0:
        raise ValueError(f"retries must be at least 0, got {retries}")
    out_dir = Path(out_dir)
    store.ensure_writable(out_dir)
    with output_lock(out_dir, on_notice=on_notice):
        return _run_locked(_unique(jobs), out_dir, n_workers, on_outcome, episode_fn, backend=backend,
                           scheduler=scheduler, retries=retries, wall_budget_s=wall_budget_s, on_plan=on_plan)


def _run_locked(
    unique: list[JobSpec], out_dir: Path, n_workers: int, on_outcome: Callable[[JobOutcome], None] | None,
    episode_fn: EpisodeFn | None, *, backend: Backend, scheduler: str | Client | None, retries: int,
    wall_budget_s: float | None, on_plan: Callable[[RunPlan], None] | None,
) -> RunSummary:
    pending, finished, repairs = _prepare(out_dir, unique)
    if on_plan is not None:
        on_plan(RunPlan(total=len(unique), finished=finished, to_run=len(pending), repairs=repairs))
    pending_ids = {job.job_id for job in pending}
    outcomes: list[JobOutcome] = []

    def report(outcome: JobOutcome) -> None:
        outcomes.append(outcome)
        if outcome.ok and not outcome.skipped:
            store.clear_failure(out_dir, outcome.job_id)  # a failure record never outlives the job's success
        if on_outcome is not None:
            on_outcome(outcome)

    for job in unique:
        if job.job_id not in pending_ids:
            report(JobOutcome(job.job_id, ok=True, error=None, traceback=None, wall_time_s=0.0, skipped=True))
    retried = 0
    if pending:
        pool = _open_pool(backend, scheduler, min(n_workers, len(pending)), out_dir, episode_fn, wall_budget_s)
        attempts = {job.job_id: 1 for job in pending}
        try:
            for job in pending:
                pool.submit(job)
            remaining = len(pending)
            while remaining:
                job, outcome = pool.next_outcome()
                if not outcome.ok and attempts[job.job_id] <= retries:
                    attempts[job.job_id] += 1
                    retried += 1
                    pool.submit(job)
                    continue
                remaining -= 1
                # A job unfinished at the start that a worker found finished was completed in this run:
                # by an earlier attempt whose result was lost with its worker (Dask recomputes those).
                report(replace(outcome, attempts=attempts[job.job_id], skipped=False))
        except BaseException:
            restore = _ignore_sigint()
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
    "EPISODE_FN_ENV", "JobOutcome", "JobStatus", "Repair", "RunPlan", "RunSummary", "SchedulerError",
    "execute_job", "execute_job_exclusive", "job_status",
    "failed_jobs", "resolve_episode_fn", "run_jobs",
)
