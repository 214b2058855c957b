"""The results folder on disk: hive-partitioned Parquet, job specs and failure records.

Layout under the output directory DIR:

    DIR/<table>/method=<m>/penetration=<p>/density=<d>/seed=<s>/<job_id>.parquet
    DIR/_jobs/<job_id>.json        the job spec, so any job can be re-run on its own
    DIR/_failures/<job_id>.json    the last failure of a job; removed when it succeeds

Every file is published atomically (hidden temporary file in the same folder,
fsync, rename), so a reader or a rerun never sees a half-written file. The
`episodes` file of a job is published last and is its completion marker.
Names starting with "." or "_" are skipped by pyarrow.dataset, so temporary
files and the bookkeeping folders never leak into the tables.
"""

from __future__ import annotations

import json
import os
import tempfile
import uuid
from collections.abc import Callable, Mapping
from datetime import datetime, timezone
from pathlib import Path
from typing import BinaryIO

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from trustmarl_cli.errors import OutputError
from trustmarl_cli.metrics.schema import PARTITION_SCHEMA, TABLE_SCHEMAS
from trustmarl_cli.spec.models import JobSpec

MARKER_TABLE = "episodes"
JOBS_DIR = "_jobs"
FAILURES_DIR = "_failures"


# ---------------------------------------------------------------- paths


def partition_dir(out_dir: Path, table: str, job: JobSpec) -> Path:
    """Hive partition folder of one job in one table (numbers written with format(x, 'g'))."""
    return (
        Path(out_dir)
        / table
        / f"method={job.method}"
        / f"penetration={format(job.penetration, 'g')}"
        / f"density={format(job.density, 'g')}"
        / f"seed={job.seed}"
    )


def table_path(out_dir: Path, table: str, job: JobSpec) -> Path:
    """Where one job's file of one table lives."""
    if table not in TABLE_SCHEMAS:
        raise ValueError(f"unknown table {table!r}; known: {', '.join(TABLE_SCHEMAS)}")
    return partition_dir(out_dir, table, job) / f"{job.job_id}.parquet"


def job_spec_path(out_dir: Path, job_id: str) -> Path:
    return Path(out_dir) / JOBS_DIR / f"{job_id}.json"


def failures_dir(out_dir: Path) -> Path:
    return Path(out_dir) / FAILURES_DIR


def failure_path(out_dir: Path, job_id: str) -> Path:
    return failures_dir(out_dir) / f"{job_id}.json"


# ---------------------------------------------------------------- checks


def ensure_writable(out_dir: Path) -> None:
    """Create the output folder and prove it is writable, before any job starts.

    Failing here, with the path named, beats discovering it inside every worker.
    """
    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out_dir, prefix=".write-check-"):
            pass
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise OutputError(f"{out_dir}: output directory is not writable ({reason})") from None


def is_complete(out_dir: Path, job: JobSpec) -> bool:
    """A job is finished once its `episodes` file (published last) exists."""
    return table_path(out_dir, MARKER_TABLE, job).is_file()


# ---------------------------------------------------------------- atomic files


def _fsync_dir(directory: Path) -> None:
    """Make a rename durable; some filesystems cannot fsync a folder, which is harmless."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _temp_prefix(path: Path) -> str:
    return f".{path.name}."


def _publish_atomic(path: Path, write: Callable[[BinaryIO], None], *, exclusive: bool = False) -> None:
    """Write through a hidden temporary file in the same folder, fsync, then rename into place.

    With `exclusive`, an existing file is never replaced (a hard link fails if the
    name exists), so a finished job's marker cannot be overwritten even by a
    concurrent writer; filesystems without hard links fall back to a checked rename.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{_temp_prefix(path)}{uuid.uuid4().hex}.tmp")
    try:
        with open(tmp, "wb") as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        if exclusive:
            _link_or_rename(tmp, path)
        else:
            os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    _fsync_dir(path.parent)


def _link_or_rename(tmp: Path, path: Path) -> None:
    try:
        os.link(tmp, path)
    except FileExistsError:
        raise OutputError(f"{path}: already exists; a finished job is never overwritten") from None
    except OSError:
        if path.exists():
            raise OutputError(f"{path}: already exists; a finished job is never overwritten") from None
        os.replace(tmp, path)


def _remove_stale_temps(directory: Path, path: Path) -> None:
    """Drop temporary files an earlier, killed attempt of the same job left behind."""
    if directory.is_dir():
        for stale in directory.glob(f"{_temp_prefix(path)}*.tmp"):
            stale.unlink(missing_ok=True)


def remove_partial_files(out_dir: Path, job: JobSpec) -> None:
    """Remove every temporary file a killed or interrupted attempt of `job` may have left.

    Call it only when no worker is writing the job any more; published files are never touched.
    """
    for table in TABLE_SCHEMAS:
        path = table_path(out_dir, table, job)
        _remove_stale_temps(path.parent, path)
    for path in (job_spec_path(out_dir, job.job_id), failure_path(out_dir, job.job_id)):
        _remove_stale_temps(path.parent, path)


def _write_json(path: Path, payload: Mapping[str, object], *, exclusive: bool = False) -> None:
    data = (json.dumps(payload, indent=2, sort_keys=True) + "\n").encode()
    _publish_atomic(path, lambda handle: handle.write(data), exclusive=exclusive)


# ---------------------------------------------------------------- tables


def _conform(table_name: str, table: pa.Table, job_id: str) -> pa.Table:
    """Check one table against metrics/schema.py and return it in schema column order."""
    schema = TABLE_SCHEMAS[table_name]
    in_path = sorted(set(table.column_names) & set(PARTITION_SCHEMA.names))
    if in_path:
        raise ValueError(f"{table_name}: partition keys {in_path} belong in the path, not in the file")
    missing = sorted(set(schema.names) - set(table.column_names))
    extra = sorted(set(table.column_names) - set(schema.names))
    if missing or extra:
        raise ValueError(f"{table_name}: columns differ from the schema (missing {missing}, unexpected {extra})")
    conformed = table.select(schema.names).cast(schema)
    if conformed.num_rows and not pc.all(pc.equal(conformed["job_id"], job_id)).as_py():
        raise ValueError(f"{table_name}: job_id column does not match job {job_id}")
    return conformed


def write_job_tables(out_dir: Path, job: JobSpec, tables: Mapping[str, pa.Table]) -> dict[str, Path]:
    """Publish one job's tables, `episodes` last; return the path of each file.

    Every table is checked before the first byte is written, so a bad episode
    leaves nothing behind. A finished job raises OutputError and stays untouched.
    """
    if set(tables) != set(TABLE_SCHEMAS):
        raise ValueError(
            f"a job writes exactly the tables {sorted(TABLE_SCHEMAS)}, got {sorted(tables)}"
        )
    if is_complete(out_dir, job):
        raise OutputError(
            f"{table_path(out_dir, MARKER_TABLE, job)}: job {job.job_id} is finished; not overwritten"
        )
    conformed = {name: _conform(name, table, job.job_id) for name, table in tables.items()}
    order = [name for name in conformed if name != MARKER_TABLE] + [MARKER_TABLE]
    written: dict[str, Path] = {}
    for name in order:
        path = table_path(out_dir, name, job)
        _remove_stale_temps(path.parent, path)
        table = conformed[name]
        _publish_atomic(
            path, lambda handle, table=table: pq.write_table(table, handle), exclusive=name == MARKER_TABLE
        )
        written[name] = path
    return written


# ---------------------------------------------------------------- job specs


def write_job_spec(out_dir: Path, job: JobSpec) -> Path:
    """Save the spec under its content hash; an existing file already holds the same spec."""
    path = job_spec_path(out_dir, job.job_id)
    if not path.is_file():
        _write_json(path, job.model_dump(mode="json"))
    return path


def read_job_spec(path: Path) -> JobSpec:
    """Load a saved spec, so one job can be re-run on its own."""
    return JobSpec.model_validate_json(Path(path).read_text())


# ---------------------------------------------------------------- failures


def write_failure(
    out_dir: Path, job: JobSpec, error_type: str, message: str, traceback: str
) -> Path:
    """Record why a job failed; a later failure of the same job replaces the record."""
    path = failure_path(out_dir, job.job_id)
    _write_json(
        path,
        {
            "job_id": job.job_id,
            "job": job.model_dump(mode="json"),
            "error_type": error_type,
            "message": message,
            "traceback": traceback,
            "time": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        },
    )
    return path


def clear_failure(out_dir: Path, job_id: str) -> None:
    failure_path(out_dir, job_id).unlink(missing_ok=True)


def failed_job_specs(out_dir: Path) -> list[JobSpec]:
    """The spec of every job with a failure record, read from `_jobs/<id>.json` (oldest failure first).

    The record's own copy of the spec is the fallback when `_jobs/` lacks it.
    Raises OutputError naming the file when a record or spec cannot be read.
    """
    specs: list[tuple[str, JobSpec]] = []
    directory = failures_dir(out_dir)
    if not directory.is_dir():
        return []
    for path in sorted(directory.glob("*.json")):
        try:
            record = json.loads(path.read_text())
            spec_path = job_spec_path(out_dir, str(record["job_id"]))
            if spec_path.is_file():
                specs.append((str(record.get("time", "")), read_job_spec(spec_path)))
            else:
                specs.append((str(record.get("time", "")), JobSpec.model_validate(record["job"])))
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise OutputError(f"{path}: unreadable failure record ({type(exc).__name__})") from None
    return [spec for _, spec in sorted(specs, key=lambda item: item[0])]


def read_failures(out_dir: Path) -> list[dict[str, object]]:
    """Every failure record in the folder, oldest first."""
    directory = failures_dir(out_dir)
    if not directory.is_dir():
        return []
    records = [json.loads(path.read_text()) for path in sorted(directory.glob("*.json"))]
    return sorted(records, key=lambda record: str(record.get("time", "")))
