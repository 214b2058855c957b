"""The CLI end to end with CliRunner: exit codes, what is printed, and what is (not) written."""

from __future__ import annotations

from pathlib import Path

import fakes
import pytest
from typer.testing import CliRunner

from trustmarl_cli import control
from trustmarl_cli.cli import app
from trustmarl_cli.run import executor, store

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
    monkeypatch.setattr(executor, "CONNECT_TIMEOUT_S", 1.0)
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

    calls = []

    def fake_build_report(results_dir, out_dir):
        calls.append((results_dir, out_dir))
        return out_dir / "report.md"

    monkeypatch.setattr(trustmarl_cli.report, "build_report", fake_build_report)
    result = CliRunner().invoke(app, ["report", "results/tiny"])
    assert result.exit_code == 0, result.output
    assert calls == [(Path("results/tiny"), Path("results/tiny/report"))]
    assert "results/tiny/report/report.md" in result.output


def test_report_errors_exit_with_their_code(workdir, monkeypatch):
    import trustmarl_cli.report
    from trustmarl_cli.errors import ResultsError

    def broken(results_dir, out_dir):
        raise ResultsError(f"{results_dir}: no episodes found")

    monkeypatch.setattr(trustmarl_cli.report, "build_report", broken)
    result = CliRunner().invoke(app, ["report", "nowhere"])
    assert result.exit_code == ResultsError.exit_code
    assert "nowhere: no episodes found" in result.stderr
