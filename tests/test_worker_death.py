"""Workers die with their run: a `trustmarl run` killed with SIGKILL leaves no loky worker behind (issue 15).

The parent gets no chance to clean up, so the workers must notice by themselves
(run/pools.py: the kernel's parent-death signal, docs/decisions/scaleout.md). A
worker killed that way leaves its partial files; the next run on the folder must
neither count them as results nor leave them behind.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import fakes
import pyarrow.dataset as ds

from trustmarl_cli.files import temp_prefix
from trustmarl_cli.metrics.schema import REQUIRED_TABLES
from trustmarl_cli.run import executor, store

TESTS = Path(__file__).parent
EXIT_WITHIN_S = 5.0  # how soon a worker must be gone after its run died [s]


def _proc_state(pid: int) -> tuple[str, int] | None:
    """(state letter, parent pid) from /proc; None once the process is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[-1].split()
    except (FileNotFoundError, ProcessLookupError):
        return None
    return fields[0], int(fields[1])


def _alive(pid: int) -> bool:
    state = _proc_state(pid)
    return state is not None and state[0] not in ("Z", "X")  # a zombie has already exited


def _descendants(pid: int) -> set[int]:
    """Every live process below `pid` (from the parent pids in /proc)."""
    parents: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            state = _proc_state(int(entry.name))
            if state is not None:
                parents[int(entry.name)] = state[1]
    found, frontier = set(), {pid}
    while frontier:
        frontier = {child for child, parent in parents.items() if parent in frontier} - found
        found |= frontier
    return {child for child in found if _alive(child)}


def _command(matrix: Path, out_dir: Path) -> list[str]:
    script = Path(sys.executable).parent / "trustmarl"
    entry = [str(script)] if script.is_file() else [sys.executable, "-c", "from trustmarl_cli.cli import app; app()"]
    return [*entry, "run", str(matrix), "--out", str(out_dir), "--jobs", "2"]


def test_workers_exit_soon_after_their_run_is_killed_and_the_next_run_ignores_their_files(tmp_path):
    # Seed 0 finishes; seeds 1 and 2 hold half a vehicles file (a hidden temporary) and sleep.
    matrix, out_dir, state, env = fakes.freezing_run(tmp_path, "die")
    child = subprocess.Popen(_command(matrix, out_dir), env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    workers: list[int] = []
    started: set[int] = set()
    try:
        fakes.wait_until_frozen(child, state, out_dir)
        workers = sorted(int(path.stem) for path in state.glob("*.holding"))
        # Not vacuous: two distinct worker processes of this run, alive and in the middle of a job.
        assert len(workers) == 2 and child.pid not in workers
        assert set(workers) <= _descendants(child.pid), "the holding processes are workers of this run"
        assert list(out_dir.rglob(".*.tmp")), "the frozen jobs hold temporary files"
        started = _descendants(child.pid)  # the workers and loky's helpers (resource trackers)

        child.send_signal(signal.SIGKILL)
        child.wait(timeout=10)
        killed, took = time.monotonic(), {}
        for name, pids in (("workers", workers), ("every process of the run", started)):
            while [pid for pid in pids if _alive(pid)] and time.monotonic() - killed < EXIT_WITHIN_S:
                time.sleep(0.01)
            survivors = sorted(pid for pid in pids if _alive(pid))
            assert not survivors, f"{name}: {survivors} alive {EXIT_WITHIN_S:g} s after their run was killed"
            took[name] = f"{(time.monotonic() - killed) * 1000:.0f} ms"
        print(f"gone after the run was killed: {took}")
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
        for pid in {*workers, *started}:  # a failed check must not leave the processes it started running
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
    assert child.returncode == -signal.SIGKILL

    # The dead workers' files: hidden temporaries, never read as results, and gone after the next run.
    assert len(list(out_dir.rglob("*.parquet"))) == len(REQUIRED_TABLES), "only the finished job's tables"
    frozen_job = (state / f"{workers[0]}.holding").read_text()
    record = store.failure_path(out_dir, frozen_job)  # as a run killed while recording a failure leaves it
    record.parent.mkdir(parents=True, exist_ok=True)
    (record.parent / f"{temp_prefix(record)}{uuid.uuid4().hex}.tmp").write_text('{"job_id": ')
    assert ds.dataset(out_dir / "episodes", format="parquet", partitioning="hive").count_rows() == 1
    env[executor.EPISODE_FN_ENV] = "fakes:ok_episode"
    done = subprocess.run(_command(matrix, out_dir), env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "3 jobs: 2 done, 1 already finished, 0 failed" in done.stdout
    assert not list(out_dir.rglob("*.tmp")), "the dead workers' temporary files are removed"
    assert ds.dataset(out_dir / "episodes", format="parquet", partitioning="hive").count_rows() == 3


# The fallback where the kernel's parent-death signal is missing, and the run that dies before it is armed.
# A stand-in worker: argv = [mode, parent pid or "mine"]; it prints "armed" once the initializer returned.
_WORKER = """
import os, sys, time
from trustmarl_cli.run import pools
mode, parent = sys.argv[1:3]
if mode == "watch":
    pools._arm_parent_death_signal = lambda: False  # as on a system without PR_SET_PDEATHSIG
pools._die_with_parent(os.getppid() if parent == "mine" else int(parent))
print("armed", flush=True)
time.sleep(120)
"""
# A stand-in run: starts the worker in argv[1] mode, prints its pid once it is armed, then waits to be killed.
_RUN = """
import subprocess, sys, time
worker = subprocess.Popen([sys.executable, "-c", sys.argv[2], sys.argv[1], "mine"], stdout=subprocess.PIPE, text=True)
assert worker.stdout.readline() == "armed\\n"
print(worker.pid, flush=True)
time.sleep(120)
"""


def test_without_the_parent_death_signal_a_watchdog_ends_the_worker():
    run = subprocess.Popen([sys.executable, "-c", _RUN, "watch", _WORKER], stdout=subprocess.PIPE, text=True)
    worker = 0
    try:
        worker = int(run.stdout.readline())
        assert _alive(worker) and _proc_state(worker)[1] == run.pid
        time.sleep(0.6)
        assert _alive(worker), "the watchdog leaves a worker of a live run alone"
        run.kill()
        run.wait(timeout=10)
        killed = time.monotonic()
        while _alive(worker) and time.monotonic() - killed < EXIT_WITHIN_S:
            time.sleep(0.02)
        assert not _alive(worker), f"worker {worker} outlived its run by {EXIT_WITHIN_S:g} s"
        print(f"watchdog: worker gone {(time.monotonic() - killed) * 1000:.0f} ms after its run was killed")
    finally:
        if run.poll() is None:
            run.kill()
        if worker and _alive(worker):
            os.kill(worker, signal.SIGKILL)


def test_a_worker_whose_run_died_before_it_started_exits_at_once():
    not_its_parent = os.getppid()  # the worker's parent is this process: as if the run that started it had died
    gone = subprocess.run([sys.executable, "-c", _WORKER, "signal", str(not_its_parent)],
                          capture_output=True, text=True, timeout=60)
    assert gone.returncode == 1 and "armed" not in gone.stdout, gone
