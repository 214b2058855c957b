"""Faults on the local (loky) backend: dead workers, retries, and Ctrl-C in a real CLI process."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import fakes
import pytest

from trustmarl_cli.metrics.schema import REQUIRED_TABLES
from trustmarl_cli.run import executor, store
from trustmarl_cli.run.executor import EpisodeJobs, RunOptions, run_jobs

TESTS = Path(__file__).parent


def _jobs(seeds=(0, 1, 2, 3)):
    return [fakes.make_job(seed=seed) for seed in seeds]


@pytest.mark.parametrize("episode", [fakes.killer_episode, fakes.segfault_episode], ids=["sigkill", "segfault"])
def test_a_dead_worker_fails_only_its_job(tmp_path, episode):
    jobs = _jobs()
    summary = run_jobs(jobs, tmp_path, EpisodeJobs(episode), RunOptions(n_workers=2))
    killer = [job for job in jobs if job.seed == fakes.FAILING_SEED]
    assert (summary.total, summary.done, summary.failed) == (len(jobs), len(jobs) - 1, 1)
    (failure,) = summary.failures
    assert failure.job_id == killer[0].job_id
    assert failure.error.startswith(f"{executor.WORKER_DIED}: the worker process running this job died")
    assert ("SIGKILL" if episode is fakes.killer_episode else "SIGSEGV") in failure.error
    assert store.failure_path(tmp_path, failure.job_id).is_file()
    for job in jobs:
        assert store.is_complete(tmp_path, job) == (job is not killer[0])


def test_retries_rerun_a_job_whose_worker_died(tmp_path, monkeypatch):
    monkeypatch.setenv(fakes.STATE_ENV, str(tmp_path / "state"))
    jobs = _jobs()
    summary = run_jobs(jobs, tmp_path / "out", EpisodeJobs(fakes.dies_once_episode), RunOptions(n_workers=2, retries=1))
    assert (summary.done, summary.failed, summary.retried) == (len(jobs), 0, 1)
    assert store.read_failures(tmp_path / "out") == []


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
    except FileNotFoundError:
        return False
    return state not in ("Z", "X")  # a zombie has already exited


def test_sigint_stops_cleanly_and_a_rerun_resumes(tmp_path):
    matrix, out_dir, state, env = fakes.freezing_run(tmp_path, "sig")
    command = [sys.executable, "-c", "from trustmarl_cli.cli import app; app()",
               "run", str(tmp_path / "m.yaml"), "--out", str(out_dir), "--jobs", "2"]
    child = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        fakes.wait_until_frozen(child, state, out_dir)  # seed 0 finishes; seeds 1 and 2 freeze mid-write
        assert list(out_dir.rglob(".*.tmp")), "the frozen jobs should hold temporary files"
        child.send_signal(signal.SIGINT)
        stdout, stderr = child.communicate(timeout=180)  # generous: a loaded CI machine stops workers slowly
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == 130, (stdout, stderr)
    assert "interrupted" in stderr and "rerun the same command to resume" in stderr
    assert not list(out_dir.rglob("*.tmp")), "no partial file is left"
    assert len(list(out_dir.rglob("*.parquet"))) == len(REQUIRED_TABLES)  # the finished job's tables
    worker_pids = [int(path.stem) for path in state.glob("*.holding")]
    assert not [pid for pid in worker_pids if _alive(pid)], "the workers are stopped"

    env[executor.EPISODE_FN_ENV] = "fakes:ok_episode"
    done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "3 jobs: 2 done, 1 already finished, 0 failed" in done.stdout
