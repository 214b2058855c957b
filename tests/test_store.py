"""The store publishes whole files or nothing, and never touches a finished job."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pq
import pytest
from fakes import fake_tables, make_job

from trustmarl_cli.errors import OutputError
from trustmarl_cli.metrics.schema import PARTITION_SCHEMA, REQUIRED_TABLES, TABLE_SCHEMAS
from trustmarl_cli.run import store

FAKES = Path(__file__).with_name("fakes.py")


def test_table_path_is_hive_layout(tmp_path):
    job = make_job(seed=3, method="rule-based", penetration=30.0, density=600.0)
    path = store.table_path(tmp_path, "vehicles", job)
    assert path == (
        tmp_path / "vehicles" / "method=rule-based" / "penetration=30" / "density=600" / "seed=3"
        / f"{job.job_id}.parquet"
    )


def test_written_tables_read_back_as_a_hive_dataset(tmp_path):
    jobs = [make_job(seed=s) for s in (0, 1)]
    for job in jobs:
        store.write_job_tables(tmp_path, job, fake_tables(job))
    (tmp_path / "episodes" / ".junk.tmp").write_bytes(b"not parquet")  # hidden files are ignored
    table = ds.dataset(tmp_path / "episodes", format="parquet", partitioning="hive").to_table()
    assert table.num_rows == 2
    assert sorted(table["seed"].to_pylist()) == [0, 1]
    inside = pq.read_schema(store.table_path(tmp_path, "episodes", jobs[0]))
    assert inside.equals(TABLE_SCHEMAS["episodes"])
    assert not set(inside.names) & set(PARTITION_SCHEMA.names)
    assert store.is_complete(tmp_path, jobs[0])


def test_finished_files_are_not_overwritten(tmp_path):
    job = make_job()
    store.write_job_tables(tmp_path, job, fake_tables(job, value=1.0))
    before = {t: store.table_path(tmp_path, t, job).read_bytes() for t in REQUIRED_TABLES}
    with pytest.raises(OutputError, match="not overwritten"):
        store.write_job_tables(tmp_path, job, fake_tables(job, value=2.0, n_vehicles=7))
    assert {t: store.table_path(tmp_path, t, job).read_bytes() for t in REQUIRED_TABLES} == before


def test_a_table_off_the_schema_writes_nothing(tmp_path):
    job = make_job()
    tables = fake_tables(job)
    tables["flows"] = tables["flows"].drop_columns(["occupancy_pct"])
    with pytest.raises(ValueError, match="occupancy_pct"):
        store.write_job_tables(tmp_path, job, tables)
    assert not list(tmp_path.rglob("*.parquet"))


@pytest.mark.parametrize("target", ["vehicles", "episodes"])
def test_writer_killed_mid_write_leaves_no_partial_file(tmp_path, target):
    out_dir, signal_file = tmp_path / "out", tmp_path / "holding"
    child = subprocess.Popen([sys.executable, str(FAKES), str(out_dir), target, str(signal_file)])
    try:
        deadline = time.monotonic() + 30
        while not signal_file.exists():
            assert child.poll() is None, "writer exited before reaching the write"
            assert time.monotonic() < deadline, "writer never reached the write"
            time.sleep(0.02)
        child.send_signal(signal.SIGKILL)
        assert child.wait(timeout=10) == -signal.SIGKILL
    finally:
        if child.poll() is None:
            child.kill()

    job = make_job()
    partial = list(store.partition_dir(out_dir, target, job).glob(".*.tmp"))
    assert partial, "the kill should have caught a temporary file"
    assert not store.table_path(out_dir, target, job).exists()
    assert not store.is_complete(out_dir, job)
    for path in out_dir.rglob("*.parquet"):  # whatever was published is whole
        pq.read_table(path)

    store.write_job_tables(out_dir, job, fake_tables(job, n_vehicles=2_000))
    assert store.is_complete(out_dir, job)
    assert not list(out_dir.rglob("*.tmp")), "stale temporary files of the job are cleaned up"
    assert pq.read_table(store.table_path(out_dir, "vehicles", job)).num_rows == 2_000


def test_unwritable_output_dir_names_the_path(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    with pytest.raises(OutputError, match="a-file"):
        store.ensure_writable(blocker / "results")


def test_job_spec_and_failure_records_round_trip(tmp_path):
    job = make_job(seed=5)
    spec_path = store.write_job_spec(tmp_path, job)
    assert spec_path == tmp_path / "_jobs" / f"{job.job_id}.json"
    assert store.read_job_spec(spec_path) == job

    record_path = store.write_failure(tmp_path, job, "RuntimeError", "boom", "Traceback ...")
    record = json.loads(record_path.read_text())
    assert record["job"] == job.model_dump(mode="json")
    assert (record["error_type"], record["message"]) == ("RuntimeError", "boom")
    assert {"traceback", "time", "job_id"} <= set(record)
    assert [r["job_id"] for r in store.read_failures(tmp_path)] == [job.job_id]
    store.clear_failure(tmp_path, job.job_id)
    assert store.read_failures(tmp_path) == []


def test_a_finished_job_is_checked_from_its_footers(tmp_path):
    job, other = make_job(seed=0), make_job(seed=1)
    for each in (job, other):
        store.write_job_tables(tmp_path, each, fake_tables(each, n_vehicles=3))
    check = store.check_job(tmp_path, job)
    assert (check.state, check.problems, len(check.files)) == ("finished", (), len(REQUIRED_TABLES))
    counts = json.loads(pq.read_metadata(store.table_path(tmp_path, "episodes", job)).metadata[store.ROW_COUNTS_KEY])
    assert counts == {"episodes": 1, "flows": 2, "trust": 2, "vehicles": 3}
    assert store.check_job(tmp_path, make_job(seed=9)).state == "absent"

    # Another job's vehicles file: the right schema and row count, but not this job's rows.
    vehicles = store.table_path(tmp_path, "vehicles", job)
    vehicles.write_bytes(store.table_path(tmp_path, "vehicles", other).read_bytes())
    (problem,) = store.check_job(tmp_path, job).problems
    assert problem.path == vehicles and f"holds rows of job {other.job_id}" in problem.detail

    # This job's own trust file with a row more than the episodes file recorded.
    store.write_job_tables(tmp_path / "b", job, fake_tables(job))
    trust = store.table_path(tmp_path / "b", "trust", job)
    longer = fake_tables(job)["trust"]
    pq.write_table(pa.concat_tables([longer, longer.slice(0, 1)]), trust)
    (problem,) = store.check_job(tmp_path / "b", job).problems
    assert problem.path == trust and "3 rows, the count recorded in the episodes file is 2" in problem.detail


def test_an_episode_row_that_disagrees_with_its_vehicles_is_not_written(tmp_path):
    job = make_job()
    tables = fake_tables(job, n_vehicles=3)
    tables["vehicles"] = tables["vehicles"].slice(0, 2)
    with pytest.raises(ValueError, match="n_vehicles is 3 but vehicles has 2 rows"):
        store.write_job_tables(tmp_path, job, tables)
    assert not list(tmp_path.rglob("*.parquet"))


def test_quarantine_moves_files_keeping_their_layout_and_never_overwrites(tmp_path):
    job = make_job()
    store.write_job_tables(tmp_path, job, fake_tables(job))
    paths = [store.table_path(tmp_path, table, job) for table in REQUIRED_TABLES]
    contents = {path.relative_to(tmp_path): path.read_bytes() for path in paths}
    first = store.quarantine(tmp_path, job.job_id, paths, stamp="T1")
    assert first == tmp_path / "_quarantine" / job.job_id / "T1"
    assert {path.relative_to(first): path.read_bytes() for path in first.rglob("*.parquet")} == contents
    assert not any(path.exists() for path in paths)

    store.write_job_tables(tmp_path, job, fake_tables(job))
    second = store.quarantine(tmp_path, job.job_id, paths, stamp="T1")  # same stamp: a new folder
    assert second == first.with_name("T1-2")
    assert len(list(first.rglob("*.parquet"))) == len(list(second.rglob("*.parquet"))) == len(REQUIRED_TABLES)


def test_each_job_records_the_machine_it_ran_on_in_its_episodes_footer_not_in_its_rows(tmp_path):
    import numpy as np

    from trustmarl_cli.environment import job_environment

    job = make_job(seed=0)
    store.write_job_tables(tmp_path, job, fake_tables(job, n_vehicles=3))
    path = store.table_path(tmp_path, "episodes", job)
    environment = job_environment(path)
    assert environment["packages"]["numpy"] == np.__version__ and environment["blas"]
    assert "environment" not in pq.read_table(path).column_names  # the job's content stays machine-free
    bare = tmp_path / "bare.parquet"  # a file written before the footer held it
    pq.write_table(pq.read_table(path).replace_schema_metadata({}), bare)
    assert job_environment(bare) is None
