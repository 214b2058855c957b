"""The same job gives the same Parquet content: twice, in this process, in a loky worker and on Dask.

A real (tiny) SUMO episode. `wall_time_s` is the one column that is not
deterministic, so it is dropped before hashing.
"""

from __future__ import annotations

import hashlib

import pyarrow as pa
import pyarrow.parquet as pq

from trustmarl_cli.metrics.schema import REQUIRED_TABLES
from trustmarl_cli.run import store
from trustmarl_cli.run.executor import RunOptions, execute_job, run_jobs
from trustmarl_cli.spec.models import GeometrySpec, JobSpec, ScenarioSpec

NONDETERMINISTIC = ("wall_time_s",)

TINY = ScenarioSpec(
    geometry=GeometrySpec(mainline_length_m=1500, merge_position_m=600, ramp_length_m=300),
    warmup_s=60, duration_s=240, max_drain_s=120,
)


def tiny_job(seed: int = 7) -> JobSpec:
    return JobSpec(method="rule-based", penetration=50, density=900, seed=seed, scenario=TINY, code_version="test")


def content_hash(out_dir, job: JobSpec, *, footer: bool = True) -> str:
    """sha256 of the job's tables without `wall_time_s`; `footer=False` also leaves out the schema metadata (the
    episodes footer names the machine: its BLAS kernel differs between machines, the rows need not)."""
    digest = hashlib.sha256()
    for table in sorted(REQUIRED_TABLES):
        data = pq.read_table(store.table_path(out_dir, table, job))
        data = data.drop_columns([c for c in NONDETERMINISTIC if c in data.column_names])
        if not footer:
            data = data.replace_schema_metadata(None)
        sink = pa.BufferOutputStream()
        with pa.ipc.new_stream(sink, data.schema) as writer:
            writer.write_table(data)
        digest.update(table.encode() + sink.getvalue().to_pybytes())
    return digest.hexdigest()


def test_same_job_same_content_on_every_worker(tmp_path, dask_cluster):
    job = tiny_job()
    assert execute_job(job, tmp_path / "here-1").ok
    assert execute_job(job, tmp_path / "here-2").ok
    loky = run_jobs([job], tmp_path / "loky")
    dask = run_jobs([job], tmp_path / "dask", options=RunOptions(backend="dask", scheduler=dask_cluster.scheduler_address))
    assert loky.done == dask.done == 1, (loky.failures, dask.failures)

    hashes = {name: content_hash(tmp_path / name, job) for name in ("here-1", "here-2", "loky", "dask")}
    assert len(set(hashes.values())) == 1, hashes
    vehicles = pq.read_table(store.table_path(tmp_path / "loky", "vehicles", job))
    assert vehicles.num_rows > 10  # the episode did something worth comparing


def test_another_seed_gives_other_content(tmp_path):
    a, b = tiny_job(seed=7), tiny_job(seed=8)
    assert execute_job(a, tmp_path).ok and execute_job(b, tmp_path).ok
    assert content_hash(tmp_path, a) != content_hash(tmp_path, b)




def test_a_job_rerun_from_its_saved_spec_gives_the_same_content(tmp_path):
    """What `--retry-failed` and a single rerun read back is `_jobs/<id>.json`, whose keys are sorted (the driver
    styles too); the episode must not depend on that order (traffic/drivers.py: sample_traits)."""
    job = tiny_job()
    assert execute_job(job, tmp_path / "first").ok
    saved = store.read_job_spec(store.job_spec_path(tmp_path / "first", job.job_id))
    assert saved.job_id == job.job_id and list(saved.scenario.drivers.styles) != list(job.scenario.drivers.styles)
    assert execute_job(saved, tmp_path / "again").ok
    assert content_hash(tmp_path / "first", job) == content_hash(tmp_path / "again", saved)
