"""The executor skips finished jobs, isolates failures and records them, on real loky workers."""

from __future__ import annotations

import json
import pickle

import fakes
import pyarrow.parquet as pq

from trustmarl_cli.plan import expand_matrix
from trustmarl_cli.run import store
from trustmarl_cli.run.executor import EpisodeJobs, RunHooks, RunOptions, execute_job, run_jobs


def _jobs():
    return expand_matrix(fakes.tiny_matrix(), "test", known_methods=fakes.KNOWN_METHODS)


def test_rerun_skips_finished_jobs(tmp_path):
    jobs = _jobs()
    seen = []
    first = run_jobs(jobs, tmp_path, EpisodeJobs(fakes.ok_episode), RunOptions(n_workers=2), RunHooks(on_outcome=seen.append))
    assert (first.total, first.done, first.skipped, first.failed) == (len(jobs), len(jobs), 0, 0)
    assert sorted(o.job_id for o in seen) == sorted(j.job_id for j in jobs)
    assert all(store.is_complete(tmp_path, job) for job in jobs)
    assert all(store.job_spec_path(tmp_path, job.job_id).is_file() for job in jobs)

    second = run_jobs(jobs, tmp_path, EpisodeJobs(fakes.must_not_run), RunOptions(n_workers=2))
    assert (second.done, second.skipped, second.failed) == (0, len(jobs), 0)


def test_a_failing_job_leaves_the_others_complete(tmp_path):
    jobs = _jobs()
    failing = {job.job_id for job in jobs if job.seed == fakes.FAILING_SEED}
    summary = run_jobs(jobs, tmp_path, EpisodeJobs(fakes.flaky_episode), RunOptions(n_workers=2))

    assert (summary.done, summary.failed) == (len(jobs) - len(failing), len(failing))
    assert {o.job_id for o in summary.failures} == failing
    assert all("UnpicklableError: simulated SUMO crash" in o.error for o in summary.failures)
    for job in jobs:
        assert store.is_complete(tmp_path, job) == (job.job_id not in failing)
        if job.job_id in failing:
            assert not list(store.partition_dir(tmp_path, "episodes", job).glob("*.parquet"))
            record = json.loads(store.failure_path(tmp_path, job.job_id).read_text())
            assert record["error_type"] == "UnpicklableError"
            assert "flaky_episode" in record["traceback"]
            assert store.read_job_spec(store.job_spec_path(tmp_path, job.job_id)) == job

    # The failures are re-run from their saved specs; success clears the records.
    retry = [store.read_job_spec(store.job_spec_path(tmp_path, job_id)) for job_id in sorted(failing)]
    again = run_jobs(retry, tmp_path, EpisodeJobs(fakes.ok_episode), RunOptions(n_workers=2))
    assert (again.done, again.failed) == (len(failing), 0)
    assert store.read_failures(tmp_path) == []


def test_execute_job_returns_plain_picklable_data(tmp_path):
    job = fakes.make_job(seed=fakes.FAILING_SEED)
    outcome = execute_job(job, tmp_path, EpisodeJobs(fakes.flaky_episode))
    assert pickle.loads(pickle.dumps(outcome)) == outcome
    assert (outcome.ok, outcome.skipped) == (False, False)
    assert isinstance(outcome.error, str) and isinstance(outcome.traceback, str)


def test_an_episode_off_the_schema_is_a_recorded_failure(tmp_path):
    def bad_episode(job, wall_budget_s=None):
        tables = fakes.fake_tables(job)
        tables["vehicles"] = tables["vehicles"].append_column("method", tables["vehicles"]["vtype"])
        return tables

    job = fakes.make_job()
    outcome = execute_job(job, tmp_path, EpisodeJobs(bad_episode))
    assert not outcome.ok and "partition keys" in outcome.error
    assert store.failure_path(tmp_path, job.job_id).is_file()
    assert not list(tmp_path.rglob("*.parquet"))


def test_execute_job_writes_readable_tables(tmp_path):
    job = fakes.make_job()
    outcome = execute_job(job, tmp_path, EpisodeJobs(fakes.ok_episode))
    assert outcome.ok and not outcome.skipped and outcome.wall_time_s >= 0
    assert pq.read_table(store.table_path(tmp_path, "vehicles", job)).num_rows == 3
    assert execute_job(job, tmp_path, EpisodeJobs(fakes.must_not_run)).skipped
