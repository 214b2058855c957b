"""The results folder on disk: hive-partitioned Parquet, job specs and failure records.

Layout under the output directory DIR:

    DIR/<table>/method=<m>/penetration=<p>/density=<d>/seed=<s>/<job_id>.parquet
    DIR/<table>/variant=<v>/method=<m>/...     the same, for a job of a matrix variant (spec/variants.py)
    DIR/_jobs/<job_id>.json        the job spec, so any job can be re-run on its own
    DIR/_failures/<job_id>.json    the last failure of a job; removed when it succeeds
    DIR/_quarantine/<job_id>/<timestamp>/...   damaged files a rerun moved aside (never deleted)

Every file is published atomically (files.atomic_write: hidden temporary file in
the same folder, fsync, rename, fsync of the folder), so a reader or a rerun
never sees a half-written file. The
`episodes` file of a job is published last; its footer records the row count
of every table of the job. A job is finished only when its four required files
(and each optional table its episodes footer records, metrics/schema.py
OPTIONAL_TABLES) are there and their footers agree with it (`check_job`):
footer reads only, about 0.2 ms a file. An optional table that the footer does
not record is absent by design, not damage. Names starting with "." or "_" are skipped by pyarrow.dataset,
so temporary files and the bookkeeping folders never leak into the tables.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Literal

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from trustmarl_cli.environment import ENVIRONMENT_KEY, run_environment
from trustmarl_cli.errors import OutputError, first_line, names_listed
from trustmarl_cli.files import atomic_write, fsync_dir, remove_temps
from trustmarl_cli.metrics.schema import (
    OPTIONAL_TABLES,
    PARTITION_SCHEMA,
    REQUIRED_TABLES,
    TABLE_SCHEMAS,
    VARIANT_PARTITION,
    written_before_added_columns,
)
from trustmarl_cli.spec.models import JobSpec

MARKER_TABLE = "episodes"
JOBS_DIR = "_jobs"
FAILURES_DIR = "_failures"
QUARANTINE_DIR = "_quarantine"
# Footer key of the episodes file: JSON {table: rows} of every table of the job, written with it.
ROW_COUNTS_KEY = b"trustmarl.row_counts"


# ---------------------------------------------------------------- paths


def variant_folder(label: str) -> str:
    """`variant=<label>`, each "=" of the label written %3D. pyarrow (pandas) and duckdb decode it back; duckdb's
    hive reader drops the whole `variant` column when a value holds a raw "=", as every sweep label does
    (`default-mix,alpha_hat=0.3,tau=0.4`)."""
    return f"{VARIANT_PARTITION.name}={label.replace('=', '%3D')}"


def migrate_variant_folders(out_dir: Path) -> list[Path]:
    """Rename the variant folders written with a raw "=" (0.5.0 before `variant_folder`) to their encoded name,
    so that their finished jobs are found; a folder whose encoded twin exists is left for `verify` to report.
    Returns the renamed folders' new paths."""
    moved = []
    for table in TABLE_SCHEMAS:
        for folder in sorted((Path(out_dir) / table).glob(f"{VARIANT_PARTITION.name}=*")):
            label = folder.name.split("=", 1)[1]
            target = folder.with_name(variant_folder(label))
            if "=" in label and folder.is_dir() and not target.exists():
                folder.rename(target)
                moved.append(target)
    return moved


def partition_dir(out_dir: Path, table: str, job: JobSpec) -> Path:
    """Hive partition folder of one job in one table (numbers written with format(x, 'g')).

    A job of a matrix variant sits under `variant=<label>/` first (`variant_folder`); a job without one has no
    such folder, so the results of a matrix without variants keep their layout.
    """
    variant = () if job.variant is None else (variant_folder(job.variant),)
    return (
        Path(out_dir)
        / table
        / Path(*variant)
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


def quarantine_dir(out_dir: Path) -> Path:
    return Path(out_dir) / QUARANTINE_DIR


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
    """A job is finished when all its files are there, readable and consistent (`check_job`)."""
    return check_job(out_dir, job).state == "finished"


def _has_marker(out_dir: Path, job: JobSpec) -> bool:
    return table_path(out_dir, MARKER_TABLE, job).is_file()


# ---------------------------------------------------------------- completeness (footer reads only)


@dataclass(frozen=True)
class Problem:
    """One thing wrong in a results folder: the file at fault (or the one missing) and why, in one line."""

    path: Path
    detail: str
    job_id: str | None = None


JobState = Literal["finished", "absent", "damaged"]


@dataclass(frozen=True)
class JobCheck:
    """What is on disk for one job.

    `absent`: none of its table files exists (never run, or failed before
    publishing). `finished`: the four required ones, and every optional one
    the episodes footer records, exist and agree. `damaged`: anything in
    between, e.g. a truncated or foreign file, a missing table, row counts that
    disagree, or table files without their `episodes` file (an attempt killed
    between two publishes, or a deleted marker).
    """

    job_id: str
    state: JobState
    problems: tuple[Problem, ...]
    files: tuple[Path, ...]  # the job's table files that exist, at the paths checked


def job_table_paths(out_dir: Path, job: JobSpec) -> dict[str, Path]:
    """`table_path` of every table, with the job id (a hash of the spec) computed once."""
    job_id, partition = job.job_id, partition_dir(Path(), "", job)
    return {table: Path(out_dir) / table / partition / f"{job_id}.parquet" for table in TABLE_SCHEMAS}


def check_job(out_dir: Path, job: JobSpec) -> JobCheck:
    """Check the table files of `job` where the layout puts them (the optional ones when recorded)."""
    paths = job_table_paths(out_dir, job)
    return check_table_files(paths[MARKER_TABLE].stem, paths)


def check_table_files(job_id: str, paths: Mapping[str, Path]) -> JobCheck:
    """Check one job's files, one per table, from their footers alone (the data is never read).

    Each file must exist, have a readable Parquet footer, hold exactly its
    table's schema (metrics/schema.py; or that schema without its ADDED_COLUMNS, a file written
    before they were added) and only rows of `job_id` (the job_id
    column's footer statistics). The row counts must agree with the episodes
    file: one episode row, `vehicles` rows = `n_vehicles` (from the footer
    statistics of that column), and every table's rows = the counts the store
    recorded in the episodes footer when it published the job. An optional
    table (OPTIONAL_TABLES) must exist exactly when those counts record it.
    """
    existing = {table: path for table, path in paths.items() if path.is_file()}
    files = tuple(existing.values())
    if not existing:
        return JobCheck(job_id, "absent", (), files)
    problems: list[Problem] = []
    footers: dict[str, pq.FileMetaData] = {}
    for table, path in paths.items():
        if table not in existing:
            if table in OPTIONAL_TABLES:  # required only when the episodes footer records it
                continue
            why = " (the other tables are there: an attempt stopped before publishing it, or it was removed)"
            problems.append(Problem(path, f"missing {table} file{why if table == MARKER_TABLE else ''}", job_id))
            continue
        footer, problem = _check_footer(path, table, job_id)
        if problem is not None:
            problems.append(problem)
        else:
            footers[table] = footer
    if MARKER_TABLE in footers:
        problems.extend(_check_row_counts(footers, paths, job_id, set(existing)))
    return JobCheck(job_id, "damaged" if problems else "finished", tuple(problems), files)


def _check_footer(path: Path, table: str, job_id: str) -> tuple[pq.FileMetaData | None, Problem | None]:
    try:
        footer = pq.read_metadata(path)
        found = footer.schema.to_arrow_schema()
    except (pa.ArrowException, OSError) as exc:
        return None, Problem(path, f"not a readable Parquet file ({first_line(exc)})", job_id)
    expected = TABLE_SCHEMAS[table]
    # A file written before a column was added (metrics/schema.py ADDED_COLUMNS) is a finished job all the same.
    if not found.equals(expected, check_metadata=False) and not written_before_added_columns(found, table):
        other = [name for name, schema in TABLE_SCHEMAS.items() if found.equals(schema, check_metadata=False)]
        if other:
            return None, Problem(path, f"holds a {other[0]} table, not {table}", job_id)
        missing = [name for name in expected.names if name not in found.names]
        extra = [name for name in found.names if name not in expected.names]
        wrong = [f"{field.name} is {found.field(field.name).type}" for field in expected
                 if field.name in found.names and not found.field(field.name).type.equals(field.type)]
        parts = [f"missing {names_listed(missing)}" if missing else "", f"unexpected {names_listed(extra)}" if extra else "",
                 names_listed(wrong) if wrong else ""]
        detail = "; ".join(part for part in parts if part) or "column order or nullability differs"
        return None, Problem(path, f"not the {table} schema ({detail})", job_id)
    others = _foreign_job_ids(footer, found.get_field_index("job_id"), job_id)
    if others:
        return None, Problem(path, f"holds rows of job {names_listed(others)}, not of {job_id}", job_id)
    return footer, None


def _column_stats(footer: pq.FileMetaData, column: int) -> list[tuple[object, object]]:
    """(min, max) of one column in every non-empty row group that has statistics."""
    found = []
    for group in range(footer.num_row_groups):
        row_group = footer.row_group(group)
        stats = row_group.column(column).statistics
        if row_group.num_rows and stats is not None and stats.has_min_max:
            found.append((stats.min, stats.max))
    return found


def _foreign_job_ids(footer: pq.FileMetaData, column: int, job_id: str) -> list[str]:
    return sorted({str(value) for pair in _column_stats(footer, column) for value in pair} - {job_id})


def _check_row_counts(footers: Mapping[str, pq.FileMetaData], paths: Mapping[str, Path],
                      job_id: str, existing: set[str]) -> list[Problem]:
    marker = footers[MARKER_TABLE]
    problems = []
    if marker.num_rows != 1:
        problems.append(Problem(paths[MARKER_TABLE], f"{marker.num_rows} episode rows, expected 1", job_id))
    expected: dict[str, tuple[int, str]] = {}
    recorded = (marker.metadata or {}).get(ROW_COUNTS_KEY)
    if recorded is not None:
        try:
            counts = json.loads(recorded)
            expected.update({table: (int(counts[table]), "the count recorded in the episodes file")
                             for table in TABLE_SCHEMAS if table in counts})
            for table in sorted(OPTIONAL_TABLES & set(paths)):
                if table in counts and table not in existing:
                    problems.append(Problem(paths[table], f"missing {table} file (its episodes file records "
                                                          f"{int(counts[table])} rows)", job_id))
                elif table not in counts and table in existing:
                    problems.append(Problem(paths[table], f"{table} file that its episodes file does not record",
                                            job_id))
        except (ValueError, TypeError, KeyError):
            problems.append(Problem(paths[MARKER_TABLE], "unreadable row counts in the footer", job_id))
    stats = _column_stats(marker, marker.schema.to_arrow_schema().get_field_index("n_vehicles"))
    if len(stats) == 1 and stats[0][0] == stats[0][1]:
        expected["vehicles"] = (int(stats[0][0]), "n_vehicles of the episode row")
    for table, (rows, source) in expected.items():
        if table in footers and footers[table].num_rows != rows:
            problems.append(Problem(paths[table], f"{footers[table].num_rows} rows, {source} is {rows}", job_id))
    return problems


def check_job_spec(out_dir: Path, job_id: str) -> tuple[JobSpec | None, Problem | None]:
    """Read `_jobs/<job_id>.json`; the problem, if any: missing, unreadable, or hashing to another id."""
    path = job_spec_path(out_dir, job_id)
    if not path.is_file():
        return None, Problem(path, "missing job spec", job_id)
    try:
        spec = read_job_spec(path)
    except (OSError, ValueError) as exc:  # pydantic's ValidationError is a ValueError
        return None, Problem(path, f"unreadable job spec ({first_line(exc)})", job_id)
    if spec.job_id != job_id:
        return spec, Problem(path, f"spec hashes to {spec.job_id}, not to its name {job_id}", job_id)
    return spec, None


# ---------------------------------------------------------------- quarantine


def quarantine(out_dir: Path, job_id: str, paths: Iterable[Path], *, stamp: str | None = None) -> Path:
    """Move files into `DIR/_quarantine/<job_id>/<stamp>/`, each at its path relative to DIR; return that folder.

    A rename inside the results folder: the bytes are kept, never copied or
    deleted, and the relative layout tells which file was which. `stamp`
    defaults to the current UTC time; a folder of the same name gets a suffix.
    """
    out_dir = Path(out_dir)
    stamp = stamp or datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    base = quarantine_dir(out_dir) / job_id
    base.mkdir(parents=True, exist_ok=True)
    target_dir, suffix = base / stamp, 1
    while True:
        try:
            target_dir.mkdir()
            break
        except FileExistsError:
            suffix += 1
            target_dir = base / f"{stamp}-{suffix}"
    for path in paths:
        target = target_dir / Path(path).relative_to(out_dir)
        target.parent.mkdir(parents=True, exist_ok=True)
        os.rename(path, target)
        fsync_dir(target.parent)
        fsync_dir(Path(path).parent)
    return target_dir


# ---------------------------------------------------------------- partial files (files.atomic_write's temporaries)


def remove_partial_files(out_dir: Path, job: JobSpec) -> None:
    """Remove every temporary file a killed or interrupted attempt of `job` may have left.

    Call it only when no worker is writing the job any more; published files are never touched.
    """
    for table in TABLE_SCHEMAS:
        remove_temps(table_path(out_dir, table, job))
    for path in (job_spec_path(out_dir, job.job_id), failure_path(out_dir, job.job_id)):
        remove_temps(path)


def _write_json(path: Path, payload: Mapping[str, object], *, exclusive: bool = False) -> None:
    data = (json.dumps(payload, indent=2, sort_keys=True) + "\n").encode()
    atomic_write(path, lambda handle: handle.write(data), exclusive=exclusive)


# ---------------------------------------------------------------- tables


def _conform(table_name: str, table: pa.Table, job_id: str) -> pa.Table:
    """Check one table against metrics/schema.py and return it in schema column order."""
    schema = TABLE_SCHEMAS[table_name]
    in_path = sorted(set(table.column_names) & {*PARTITION_SCHEMA.names, VARIANT_PARTITION.name})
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

    The required tables must all be given; an optional one (OPTIONAL_TABLES) only when the job
    recorded it, and the episodes footer's row counts then list it.

    Every table is checked before the first byte is written, so a bad episode
    leaves nothing behind. A finished job raises OutputError and stays untouched.
    The episodes file's footer records every table's row count (ROW_COUNTS_KEY) and the machine
    (ENVIRONMENT_KEY).
    """
    if not set(REQUIRED_TABLES) <= set(tables) <= set(TABLE_SCHEMAS):
        raise ValueError(
            f"a job writes the tables {sorted(REQUIRED_TABLES)} and optionally {sorted(OPTIONAL_TABLES)}, "
            f"got {sorted(tables)}"
        )
    if _has_marker(out_dir, job):
        raise OutputError(
            f"{table_path(out_dir, MARKER_TABLE, job)}: job {job.job_id} is finished; not overwritten"
        )
    conformed = {name: _conform(name, table, job.job_id) for name, table in tables.items()}
    conformed[MARKER_TABLE] = _with_footer(conformed)
    order = [name for name in conformed if name != MARKER_TABLE] + [MARKER_TABLE]
    written: dict[str, Path] = {}
    for name in order:
        path = table_path(out_dir, name, job)
        remove_temps(path)
        table = conformed[name]
        atomic_write(path, lambda handle, table=table: pq.write_table(table, handle), exclusive=name == MARKER_TABLE)
        written[name] = path
    return written


def _with_footer(conformed: Mapping[str, pa.Table]) -> pa.Table:
    """The episodes table, checked against the others and carrying in its schema metadata their row counts and the
    machine it ran on (`environment.run_environment`)."""
    episodes = conformed[MARKER_TABLE]
    if episodes.num_rows != 1:
        raise ValueError(f"{MARKER_TABLE}: {episodes.num_rows} rows; a job writes exactly one")
    n_vehicles = episodes["n_vehicles"][0].as_py()
    if n_vehicles != conformed["vehicles"].num_rows:
        raise ValueError(f"{MARKER_TABLE}: n_vehicles is {n_vehicles} but vehicles has "
                         f"{conformed['vehicles'].num_rows} rows")
    counts = {name: table.num_rows for name, table in sorted(conformed.items())}
    return episodes.replace_schema_metadata({ROW_COUNTS_KEY: json.dumps(counts, sort_keys=True),
                                             ENVIRONMENT_KEY: json.dumps(run_environment(), sort_keys=True)})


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
