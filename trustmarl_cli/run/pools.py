"""Where jobs run: a local pool (loky) or a Dask cluster, and Ctrl-C handling around them.

Either pool reports one outcome per submitted job, so a worker that dies
(segfault, SIGKILL, out of memory) fails only the job it was running. A local
worker dies with the run that started it, however that run ends (SIGKILL
included): `_die_with_parent`. The choices are argued in docs/decisions/scaleout.md.
"""

from __future__ import annotations

import ctypes
import os
import re
import signal
import sys
import threading
import time
import traceback as traceback_module
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, wait
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal, Protocol

from trustmarl_cli.errors import TrustmarlError
from trustmarl_cli.run.job import (
    JOB_TIMEOUT,
    Job,
    JobKind,
    JobOutcome,
    describe,
    execute_job,
    execute_job_exclusive,
    failed,
    worker_died,
)

if TYPE_CHECKING:
    from distributed import Client

Backend = Literal["loky", "dask"]

POLL_S = 0.5  # how often the local pool looks at its deadlines [s]
CONNECT_TIMEOUT_S = 20.0  # how long to try reaching a Dask scheduler [s]
WORKER_WAIT_S = 60.0  # how long to wait for the first Dask worker to join [s]
PARENT_POLL_S = 0.5  # how often a worker without the parent-death signal looks for its run [s]
PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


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
class PoolSetup:
    """What every pool needs: where results go, what kind of job, and each job's wall budget."""

    out_dir: Path
    kind: JobKind
    wall_budget_s: float | None


class Pool(Protocol):
    def submit(self, job: Job) -> None: ...

    def next_outcome(self) -> tuple[Job, JobOutcome]: ...

    def close(self, *, interrupted: bool) -> None: ...


_EXIT_CODES = re.compile(r"exit codes of the workers are \{([^}]*)\}")


def _die_with_parent(parent_pid: int) -> None:
    """loky worker initializer: the worker is killed as soon as the run that started it dies.

    A killed run (SIGKILL, OOM killer) cannot stop its workers, and loky workers
    notice only between jobs, so they would finish their episodes, each holding
    its memory, beside the next run on the folder. On Linux the kernel sends the
    worker SIGKILL when its parent exits (PR_SET_PDEATHSIG; loky workers are
    direct children of the run). The signal follows the parent *thread*: workers
    are started by the thread that submits (or by loky's manager thread after a
    worker restart), which lives as long as the pool. Elsewhere a daemon thread
    polls `os.getppid()`, which changes when the parent dies (docs/decisions/scaleout.md).
    A run that died before the signal was armed is caught by the check of the parent pid.
    """
    if not _arm_parent_death_signal():
        _watch_parent(parent_pid)
    if os.getppid() != parent_pid:  # the run died before the worker got here
        os._exit(1)


def _arm_parent_death_signal() -> bool:
    """Ask Linux to SIGKILL this process when its parent exits; False where that is not available."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        zero = ctypes.c_ulong(0)
        return libc.prctl(PR_SET_PDEATHSIG, ctypes.c_ulong(signal.SIGKILL), zero, zero, zero) == 0
    except (OSError, AttributeError):
        return False


def _watch_parent(parent_pid: int) -> None:
    """Exit once the parent is gone (the fallback: a thread that polls every PARENT_POLL_S)."""
    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(PARENT_POLL_S)
        os._exit(1)

    threading.Thread(target=watch, name="trustmarl-parent-watch", daemon=True).start()


class LokyPool:
    """One single-process loky executor per slot, so a broken executor names exactly one job.

    A loky (or concurrent.futures) pool whose worker dies marks every pending
    future broken; with one process per executor the only pending future is
    the job that killed it. A broken slot is replaced by a fresh executor and
    the run goes on. Workers are reused from job to job, and die with the run
    that started them (`_die_with_parent`).
    """

    def __init__(self, n_workers: int, setup: PoolSetup) -> None:
        self._setup = setup
        self._executors: list[object | None] = [None] * n_workers
        self._running: dict[Future, tuple[int, Job, float]] = {}
        self._queue: deque[Job] = deque()
        budget = setup.wall_budget_s
        # A job stuck where it cannot check its own budget (inside a C call) is killed here.
        self._hard_limit_s = None if budget is None else budget + max(30.0, 0.1 * budget)

    def _executor(self, slot: int):
        if self._executors[slot] is None:
            from joblib.externals.loky import ProcessPoolExecutor

            self._executors[slot] = ProcessPoolExecutor(max_workers=1, initializer=_die_with_parent,
                                                        initargs=(os.getpid(),))
        return self._executors[slot]

    def _discard(self, slot: int) -> None:
        executor, self._executors[slot] = self._executors[slot], None
        if executor is not None:
            executor.shutdown(wait=True, kill_workers=True)

    def _fill(self) -> None:
        busy = {slot for slot, _, _ in self._running.values()}
        setup = self._setup
        for slot in range(len(self._executors)):
            if not self._queue:
                return
            if slot in busy:
                continue
            job = self._queue.popleft()
            future = self._executor(slot).submit(execute_job, job, setup.out_dir, setup.kind,
                                                 wall_budget_s=setup.wall_budget_s)
            self._running[future] = (slot, job, time.monotonic())

    def submit(self, job: Job) -> None:
        self._queue.append(job)
        self._fill()

    def _overdue(self) -> tuple[Future, int, Job, float] | None:
        if self._hard_limit_s is None:
            return None
        now = time.monotonic()
        for future, (slot, job, started) in self._running.items():
            if now - started > self._hard_limit_s:
                return future, slot, job, now - started
        return None

    def next_outcome(self) -> tuple[Job, JobOutcome]:
        setup = self._setup
        while True:
            with sigint_deferred():
                done, _ = wait(list(self._running), timeout=POLL_S, return_when=FIRST_COMPLETED)
            if done:
                break
            overdue = self._overdue()
            if overdue is not None:
                future, slot, job, elapsed = overdue
                del self._running[future]
                self._discard(slot)
                setup.kind.remove_partial_files(setup.out_dir, job)
                message = f"still running {elapsed:.0f} s after its {setup.wall_budget_s:g} s budget; worker killed"
                outcome = failed(job, setup.out_dir, JOB_TIMEOUT, message, f"{JOB_TIMEOUT}: {message}\n", elapsed)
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
                detail = f"exit code {codes.group(1)}" if codes else describe(exc)[0]
                outcome = worker_died(job, setup.out_dir, setup.kind, detail, elapsed)
            else:
                error_type, message = describe(exc)
                trace = "".join(traceback_module.format_exception(exc))
                outcome = failed(job, setup.out_dir, error_type, message, trace, elapsed)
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
                self._setup.kind.remove_partial_files(self._setup.out_dir, job)
        self._running.clear()


class DaskPool:
    """Dask futures with `as_completed`: a dead worker errs only the tasks Dask gives up on.

    The scheduler reschedules the tasks of a dead worker; a task that was on
    `distributed.scheduler.allowed-failures` + 1 dying workers (default 3 + 1)
    ends in KilledWorker, which fails that job alone.
    """

    def __init__(self, scheduler: str | Client, setup: PoolSetup) -> None:
        from distributed import Client

        self._setup = setup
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
        self._jobs: dict[object, tuple[Job, float]] = {}
        self._queue: deque[Job] = deque()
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

    def submit(self, job: Job) -> None:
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
        setup = self._setup
        capacity = max(1, sum(self._client.nthreads().values()))
        while self._queue and len(self._jobs) < capacity:
            job = self._queue.popleft()
            self._attempt += 1
            future = self._client.submit(
                execute_job_exclusive, job, setup.out_dir, setup.kind, wall_budget_s=setup.wall_budget_s,
                key=f"trustmarl-{job.job_id}-{self._attempt}", pure=False, retries=0,
            )
            self._jobs[future] = (job, time.monotonic())
            self._completed.add(future)

    def next_outcome(self) -> tuple[Job, JobOutcome]:
        from distributed import KilledWorker

        setup = self._setup
        future = next(self._completed)
        job, started = self._jobs.pop(future)
        elapsed = time.monotonic() - started
        try:
            outcome = future.result()
        except KilledWorker as exc:
            outcome = worker_died(job, setup.out_dir, setup.kind, f"Dask KilledWorker: {describe(exc)[1]}", elapsed)
        except Exception as exc:  # noqa: BLE001 - e.g. a cancelled task or one that did not deserialize
            error_type, message = describe(exc)
            outcome = failed(job, setup.out_dir, error_type, message,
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


def open_pool(backend: Backend, scheduler: str | Client | None, n_workers: int, setup: PoolSetup) -> Pool:
    match backend:
        case "loky":
            return LokyPool(n_workers, setup)
        case "dask":
            if scheduler is None:
                raise ValueError("the dask backend needs a scheduler address or a Client")
            return DaskPool(scheduler, setup)
        case _:
            raise ValueError(f"unknown backend {backend!r}; known: loky, dask")


@contextmanager
def sigint_deferred() -> Iterator[None]:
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


def ignore_sigint() -> Callable[[], None]:
    """Keep a second Ctrl-C from interrupting the clean-up; return the restorer."""
    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    return lambda: signal.signal(signal.SIGINT, previous)
