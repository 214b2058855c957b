"""The same jobs on a loopback Dask cluster: results, a killed worker, retries, the CLI."""

from __future__ import annotations

import distributed  # noqa: E402,F401  (the dask extra, installed by `make test`: fail loudly if missing)
import fakes
from typer.testing import CliRunner

from trustmarl_cli import control
from trustmarl_cli.cli import app
from trustmarl_cli.plan import expand_matrix
from trustmarl_cli.run import executor, store
from trustmarl_cli.run.executor import EpisodeJobs, RunOptions, run_jobs


def _jobs(seeds=(0, 1), densities=(300, 600)):
    matrix = fakes.tiny_matrix(seeds=list(seeds), densities=list(densities))
    return expand_matrix(matrix, "test", known_methods=fakes.KNOWN_METHODS)


def test_jobs_run_on_the_cluster_and_a_rerun_skips_them(tmp_path, dask_cluster):
    jobs = _jobs()
    summary = run_jobs(jobs, tmp_path, EpisodeJobs(fakes.ok_episode),
                       RunOptions(backend="dask", scheduler=dask_cluster.scheduler_address))
    assert (summary.total, summary.done, summary.failed) == (len(jobs), len(jobs), 0)
    assert all(store.is_complete(tmp_path, job) for job in jobs)
    again = run_jobs(jobs, tmp_path, EpisodeJobs(fakes.must_not_run),
                     RunOptions(backend="dask", scheduler=dask_cluster.scheduler_address))
    assert (again.done, again.skipped) == (0, len(jobs))


def test_a_killed_worker_fails_only_its_job(tmp_path, dask_cluster):
    jobs = [fakes.make_job(seed=seed) for seed in (0, fakes.FAILING_SEED, 2, 3, 4)]
    killer = {job.job_id for job in jobs if job.seed == fakes.FAILING_SEED}
    summary = run_jobs(jobs, tmp_path, EpisodeJobs(fakes.killer_episode),
                       RunOptions(backend="dask", scheduler=dask_cluster.scheduler_address))
    assert {o.job_id for o in summary.failures} == killer
    assert summary.done == len(jobs) - len(killer)
    assert all(executor.WORKER_DIED in o.error and "KilledWorker" in o.error for o in summary.failures)
    for job_id in killer:
        assert store.failure_path(tmp_path, job_id).is_file()
    assert not list(tmp_path.rglob("*.tmp"))
    dask_cluster.wait_for_workers(2, timeout=180)  # the nannies restart the killed workers (slow on a loaded machine)


def test_retries_cover_failures_and_dead_workers(tmp_path, dask_cluster):
    jobs = _jobs(seeds=(10, 11), densities=(900,))
    summary = run_jobs(jobs, tmp_path, EpisodeJobs(fakes.fails_once_episode),
                       RunOptions(backend="dask", scheduler=dask_cluster.scheduler_address, retries=1))
    assert (summary.done, summary.failed, summary.retried) == (len(jobs), 0, len(jobs))
    assert store.read_failures(tmp_path) == []


def test_the_cli_runs_on_the_scheduler_from_the_environment(tmp_path, dask_cluster, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(control, "available_methods", lambda: list(fakes.KNOWN_METHODS))
    monkeypatch.setenv("TRUSTMARL_SCHEDULER", dask_cluster.scheduler_address)
    monkeypatch.setenv(executor.EPISODE_FN_ENV, "fakes:flaky_episode")
    (tmp_path / "m.yaml").write_text(
        "name: d\nmethods: [human]\npenetrations: [0]\ndensities: [300]\nseeds: [0, 1, 2]\n"
        "scenario: {warmup_s: 10, duration_s: 20}\n"
    )
    result = CliRunner().invoke(app, ["run", "m.yaml"])
    assert result.exit_code == 1
    assert "3 jobs: 2 done, 0 already finished, 1 failed" in result.output
    assert "UnpicklableError: simulated SUMO crash" in result.stderr
