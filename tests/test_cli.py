"""The CLI end to end with CliRunner: exit codes, what is printed, and what is (not) written."""

from __future__ import annotations

import re
import subprocess
import sys
import time
from pathlib import Path

import fakes
import pytest
from typer.testing import CliRunner

from trustmarl_cli import control
from trustmarl_cli.cli import app
from trustmarl_cli.run import executor, pools, store

MATRIX = """\
name: tiny
methods: [human, rule-based]
penetrations: [0, 50]
densities: [300, 600, 900]
seeds: [0, 1]
scenario: {warmup_s: 10, duration_s: 20}
"""


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    """A scratch cwd holding matrix.yaml; the registry is pinned so no controller is imported."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(control, "available_methods", lambda: list(fakes.KNOWN_METHODS))
    (tmp_path / "matrix.yaml").write_text(MATRIX)
    return tmp_path


def _files(root):
    return sorted(p.relative_to(root) for p in root.rglob("*"))


def test_dry_run_prints_the_jobs_and_writes_nothing(workdir):
    result = CliRunner().invoke(app, ["run", "matrix.yaml", "--dry-run"])
    assert result.exit_code == 0, result.output
    assert "24 jobs" in result.output
    assert "rule-based" in result.output
    assert _files(workdir) == [workdir.joinpath("matrix.yaml").relative_to(workdir)]


# A bad matrix through the CLI (one line naming the field, exit 2, nothing written): tests/test_bad_input.py.


def test_an_unwritable_output_dir_is_named(workdir):
    (workdir / "blocker").write_text("")
    result = CliRunner().invoke(app, ["run", "matrix.yaml", "--out", "blocker/out"])
    assert result.exit_code == 3
    assert "blocker/out" in result.stderr


def test_run_reports_failures_and_a_rerun_finishes_the_rest(workdir, monkeypatch):
    # The testing hook picks the episode function; loky workers inherit the environment.
    monkeypatch.setenv(executor.EPISODE_FN_ENV, "fakes:flaky_episode")
    result = CliRunner().invoke(app, ["run", "matrix.yaml", "--jobs", "2"])
    assert result.exit_code == 1
    assert "24 jobs: 12 done, 0 already finished, 12 failed" in result.output
    assert str(store.failures_dir(workdir / "results" / "tiny").relative_to(workdir)) in result.stderr
    assert "--retry-failed" in result.stderr

    monkeypatch.setenv(executor.EPISODE_FN_ENV, "fakes:ok_episode")
    result = CliRunner().invoke(app, ["run", "matrix.yaml", "--jobs", "2"])
    assert result.exit_code == 0, result.output
    assert "24 jobs: 12 done, 12 already finished, 0 failed" in result.output
    assert store.read_failures(workdir / "results" / "tiny") == []


def test_retries_resubmit_a_failed_job(workdir, monkeypatch):
    monkeypatch.setenv(executor.EPISODE_FN_ENV, "fakes:fails_once_episode")
    monkeypatch.setenv(fakes.STATE_ENV, str(workdir / "state"))
    result = CliRunner().invoke(app, ["run", "matrix.yaml", "--jobs", "2", "--retries", "1"])
    assert result.exit_code == 0, result.output
    assert "24 jobs: 24 done, 0 already finished, 0 failed, 24 retries" in result.output
    assert store.read_failures(workdir / "results" / "tiny") == []


def test_retry_failed_reruns_only_the_recorded_failures(workdir, monkeypatch):
    monkeypatch.setenv(executor.EPISODE_FN_ENV, "fakes:flaky_episode")
    assert CliRunner().invoke(app, ["run", "matrix.yaml", "--jobs", "2"]).exit_code == 1
    out_dir = workdir / "results" / "tiny"
    failed = {record["job_id"] for record in store.read_failures(out_dir)}
    assert len(failed) == 12

    monkeypatch.setenv(executor.EPISODE_FN_ENV, "fakes:ok_episode")
    result = CliRunner().invoke(app, ["run", "matrix.yaml", "--jobs", "2", "--retry-failed"])
    assert result.exit_code == 0, result.output
    assert "12 jobs: 12 done, 0 already finished, 0 failed" in result.output
    assert store.read_failures(out_dir) == []
    result = CliRunner().invoke(app, ["run", "matrix.yaml", "--retry-failed"])
    assert result.exit_code == 0 and "nothing to retry" in result.output


def test_job_timeout_reaches_the_episode(workdir, monkeypatch):
    monkeypatch.setenv(executor.EPISODE_FN_ENV, "fakes:budget_episode")
    result = CliRunner().invoke(app, ["run", "matrix.yaml", "--jobs", "2", "--job-timeout", "0.5"])
    assert result.exit_code == 1
    assert "24 failed" in result.output
    assert "wall-clock budget of 0.5 s exceeded" in result.stderr


def test_an_unknown_scheduler_is_a_one_line_error(workdir, monkeypatch):
    monkeypatch.setenv("TRUSTMARL_SCHEDULER", "tcp://127.0.0.1:9")
    monkeypatch.setattr(pools, "CONNECT_TIMEOUT_S", 1.0)
    result = CliRunner().invoke(app, ["run", "matrix.yaml"])
    assert result.exit_code == executor.SchedulerError.exit_code
    assert "tcp://127.0.0.1:9: cannot connect to the Dask scheduler" in result.stderr
    assert not list((workdir / "results").rglob("*.parquet"))


def test_methods_lists_the_registry(workdir):
    result = CliRunner().invoke(app, ["methods"])
    assert result.exit_code == 0
    assert result.output.split() == fakes.KNOWN_METHODS


def test_report_builds_into_results_dir_report_by_default(workdir, monkeypatch):
    import trustmarl_cli.report

    calls, baselines = [], []

    def fake_build_report(results_dirs, out_dir, training=(), paired_baselines=()):
        calls.append((results_dirs, out_dir, list(training)))
        baselines.append(None if paired_baselines is None else tuple(paired_baselines))
        return out_dir / "report.md"

    monkeypatch.setattr(trustmarl_cli.report, "build_report", fake_build_report)
    result = CliRunner().invoke(app, ["report", "results/tiny"])
    assert result.exit_code == 0, result.output
    assert calls == [([Path("results/tiny")], Path("results/tiny/report"), [])]
    assert "results/tiny/report/report.md" in result.output
    (workdir / "training_a.parquet").write_bytes(b"")  # a file is a training-curve input, not a folder
    result = CliRunner().invoke(app, ["report", "results/tiny", "results/other", "training_a.parquet"])
    assert result.exit_code == 0, result.output
    assert calls[-1] == ([Path("results/tiny"), Path("results/other")], Path("results/tiny/report"),
                         [Path("training_a.parquet")])
    assert baselines[-1] is None  # build_report's default: rule-based, and human where the results hold it
    result = CliRunner().invoke(app, ["report", "results/tiny", "--paired-against", "game-theory",
                                      "--paired-against", "human"])
    assert result.exit_code == 0, result.output
    assert baselines[-1] == ("game-theory", "human")
    result = CliRunner().invoke(app, ["report", "results/tiny", "--paired-against", "human, rule-based,",
                                      "--paired-against", "marl-gt,human"])  # comma lists, a repeat counted once
    assert result.exit_code == 0, result.output
    assert baselines[-1] == ("human", "rule-based", "marl-gt")


def test_report_errors_exit_with_their_code(workdir, monkeypatch):
    import trustmarl_cli.report
    from trustmarl_cli.errors import ResultsError

    def broken(results_dirs, out_dir, training=(), paired_baselines=()):
        raise ResultsError(f"{results_dirs[0]}: no episodes found")

    monkeypatch.setattr(trustmarl_cli.report, "build_report", broken)
    result = CliRunner().invoke(app, ["report", "nowhere"])
    assert result.exit_code == ResultsError.exit_code
    assert "nowhere: no episodes found" in result.stderr


def test_dry_run_summary_counts_the_axes_what_is_finished_and_the_cost(workdir, monkeypatch):
    monkeypatch.setenv(executor.EPISODE_FN_ENV, "fakes:ok_episode")
    (workdir / "half.yaml").write_text(MATRIX.replace("seeds: [0, 1]", "seeds: [0]"))
    assert CliRunner().invoke(app, ["run", "half.yaml", "--out", "results/tiny"]).exit_code == 0
    out_dir = workdir / "results" / "tiny"
    store.table_path(out_dir, "flows", next(iter(_jobs_of(out_dir)))).unlink()  # one damaged job
    before = _files(workdir)

    result = CliRunner().invoke(app, ["run", "matrix.yaml", "--dry-run", "--jobs", "2"])
    assert result.exit_code == 0, result.output
    text = " ".join(result.output.split())
    assert "24 jobs: 11 finished, 1 damaged (the next run repairs them; 1 rerun), 13 to run" in text
    cells = [[cell.strip() for cell in line.split("│")[1:-1]] for line in result.output.splitlines() if "│" in line]
    counts = {(row[1], row[2]) for row in cells}
    assert {("human", "12"), ("rule-based", "12"), ("0 %", "12"), ("50 %", "12"),
            ("300 veh/h", "8"), ("600 veh/h", "8"), ("900 veh/h", "8")} <= counts
    assert "estimated CPU time" in text and "on 2 worker(s)" in text
    assert "job_id" not in result.output, "the full job table only with --list"
    assert _files(workdir) == before, "a dry run writes and repairs nothing"

    listed = CliRunner().invoke(app, ["run", "matrix.yaml", "--list"])
    assert listed.exit_code == 0, listed.output
    job_lines = [line for line in listed.output.splitlines() if re.match(r"│ [0-9a-f]{16} │", line)]
    assert len(job_lines) == 24
    assert sum("│ damaged " in line for line in job_lines) == 1
    assert sum("│ finished " in line for line in job_lines) == 11
    assert _files(workdir) == before


def _jobs_of(out_dir):
    return [store.read_job_spec(path) for path in sorted((out_dir / "_jobs").glob("*.json"))]


def _lock_holder(out_dir, ready):
    """A separate process that takes the results folder's lock and holds it until killed."""
    code = ("import sys, time; from pathlib import Path; from trustmarl_cli.run.lock import output_lock\n"
            "with output_lock(Path(sys.argv[1])):\n"
            "    Path(sys.argv[2]).write_text('held')\n"
            "    time.sleep(600)\n")
    out_dir.mkdir(parents=True, exist_ok=True)
    child = subprocess.Popen([sys.executable, "-c", code, str(out_dir), str(ready)])
    deadline = time.monotonic() + 30
    while not ready.exists():
        assert child.poll() is None and time.monotonic() < deadline, "the lock holder never took the lock"
        time.sleep(0.02)
    return child


def test_a_second_run_on_a_folder_in_use_refuses_at_once(workdir, monkeypatch):
    from trustmarl_cli.errors import FolderInUseError

    monkeypatch.setenv(executor.EPISODE_FN_ENV, "fakes:must_not_run")
    out_dir = workdir / "results" / "tiny"
    holder = _lock_holder(out_dir, workdir / "ready")
    try:
        result = CliRunner().invoke(app, ["run", "matrix.yaml", "--jobs", "2"])
    finally:
        holder.kill()
        holder.wait()
    assert result.exit_code == FolderInUseError.exit_code, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert f"pid {holder.pid} on " in lines[0] and "in use by another run" in lines[0]
    assert not list(out_dir.rglob("*.parquet")) and not (out_dir / "_failures").exists()


def test_a_stale_lock_of_a_dead_run_is_taken_over_with_a_notice(workdir, monkeypatch):
    from trustmarl_cli.run.lock import lock_path

    monkeypatch.setenv(executor.EPISODE_FN_ENV, "fakes:ok_episode")
    out_dir = workdir / "results" / "tiny"
    holder = _lock_holder(out_dir, workdir / "ready")
    holder.kill()  # SIGKILL: no clean-up, the lock file stays behind
    holder.wait()
    assert str(holder.pid) in lock_path(out_dir).read_text()

    result = CliRunner().invoke(app, ["run", "matrix.yaml", "--jobs", "2"])
    assert result.exit_code == 0, result.output
    text = " ".join(result.output.split())
    assert f"notice: took over the lock of {lock_path(out_dir).relative_to(workdir)}" in text
    assert f"pid {holder.pid} on " in text
    assert "24 jobs: 24 done" in text
    assert not lock_path(out_dir).exists(), "the lock file is removed when the run ends"


def test_a_failure_record_does_not_outlive_the_jobs_success(workdir, monkeypatch):
    monkeypatch.setenv(executor.EPISODE_FN_ENV, "fakes:ok_episode")
    assert CliRunner().invoke(app, ["run", "matrix.yaml", "--jobs", "2"]).exit_code == 0
    out_dir = workdir / "results" / "tiny"
    job = _jobs_of(out_dir)[0]
    # What two runs racing on one folder left before the lock: a failure record of a finished job.
    store.write_failure(out_dir, job, "OutputError", "finished; not overwritten", "")
    found = CliRunner().invoke(app, ["verify", str(out_dir)])
    assert found.exit_code == 1
    assert f"_failures/{job.job_id}.json: failure record of a finished job" in found.stderr

    monkeypatch.setenv(executor.EPISODE_FN_ENV, "fakes:must_not_run")
    result = CliRunner().invoke(app, ["run", "matrix.yaml"])
    assert result.exit_code == 0, result.output
    assert "24 jobs: 0 done, 24 already finished, 0 failed, 1 repaired" in result.output
    assert store.read_failures(out_dir) == []
    assert CliRunner().invoke(app, ["verify", str(out_dir)]).exit_code == 0


def test_verify_of_a_missing_folder_is_a_one_line_error(workdir):
    from trustmarl_cli.errors import ResultsError

    result = CliRunner().invoke(app, ["verify", "nowhere"])
    assert result.exit_code == ResultsError.exit_code
    assert "nowhere" in result.stderr and len(result.stderr.strip().splitlines()) == 1


def test_version_prints_the_package_version_and_exits_zero():
    import trustmarl_cli

    result = CliRunner().invoke(app, ["--version"])
    assert result.exit_code == 0
    assert result.output.strip() == f"trustmarl {trustmarl_cli.__version__}"
    # no subcommand and no --version: the help, as before
    assert "Usage" in CliRunner().invoke(app, []).output
