"""Read one results table (hive-partitioned Parquet) into a pandas DataFrame.

The layout is `RESULTS/<table>/method=<m>/penetration=<p>/density=<d>/seed=<s>/<job_id>.parquet`
(see `trustmarl_cli.metrics.schema`). Partition keys come only from the path,
parsed with the explicit `PARTITION_SCHEMA` so that `penetration=30` is always
a float and `seed=1` always an int, whatever the folder holds.

Bad files are skipped with a warning, not fatal. A results folder is written
by many jobs over hours, possibly by several machines. One truncated or foreign
file (a copy from another project, a file from a killed writer on a filesystem
without atomic rename) must not hide hundreds of good episodes, and the report is
read-only, so it can safely leave the bad file for a person to look at. So every
candidate file is checked with `pq.read_schema` first:

- a file whose footer cannot be read (corrupted, truncated, not Parquet) is skipped;
- a file that lacks a column of the table's schema, holds one with another type,
  or holds a partition key inside the file (keys belong in the path) is skipped
  as foreign;
- a `.parquet` file outside the `method=/penetration=/density=/seed=` layout, or
  with a key that does not parse (`seed=x`), is skipped.

Each skip appends one line naming the file, and the commands that find and
repair it (`trustmarl verify`, a rerun of `trustmarl run`), to the caller's `warnings_out` list.
Without a list they go through `warnings.warn`, so no skip is silent. Names that
start with `.` or `_` (hidden files, `_failures`, `_jobs`, temporary files of the
atomic writer) and files not ending in `.parquet` are not results and are ignored
without a warning. Only `RESULTS/<table>/` is searched, so `report/` next to the
tables is never read.

A table with no readable file at all raises `ResultsError`: for `episodes` that
means there is nothing to report.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pq

from trustmarl_cli.errors import ResultsError
from trustmarl_cli.metrics.schema import PARTITION_SCHEMA, TABLE_SCHEMAS
from trustmarl_cli.run.store import first_line, names_listed

_PARSERS = {"method": str, "penetration": float, "density": float, "seed": int}
_REPAIR_HINT = "; to repair, run `trustmarl run <matrix> --out {dir}` again (`trustmarl verify {dir}` lists every problem)"


def load_table(results_dir: Path, table: str, *, warnings_out: list[str] | None = None) -> pd.DataFrame:
    """All readable rows of `table`, with method, penetration, density and seed columns.

    Skipped files are reported in `warnings_out` (one line each, naming the file
    relative to `results_dir`), or through `warnings.warn` when no list is given.
    Raises `ResultsError` when the folder is missing or holds no readable file
    of this table.
    """
    if table not in TABLE_SCHEMAS:
        raise ValueError(f"unknown table {table!r}; known: {', '.join(sorted(TABLE_SCHEMAS))}")
    results_dir = Path(results_dir)
    if not results_dir.is_dir():
        raise ResultsError(f"results folder {results_dir} does not exist or is not a folder")
    schema = TABLE_SCHEMAS[table]
    table_dir = results_dir / table
    problems: list[str] = []
    good: list[Path] = []
    for path in _candidate_files(table_dir):
        problem = _check_file(path, table_dir, schema)
        if problem is None:
            good.append(path)
        else:
            problems.append(f"skipped {path.relative_to(results_dir).as_posix()}: {problem}")
    frame = _read(good, table_dir, schema, results_dir, problems) if good else None
    hint = _REPAIR_HINT.format(dir=results_dir.as_posix())
    _report([problem + hint for problem in problems], warnings_out)
    if frame is None or frame.empty:
        skipped = f" ({len(problems)} file(s) skipped as unreadable or foreign)" if problems else ""
        raise ResultsError(
            f"no {table} in {results_dir}: expected {table}/method=<m>/penetration=<p>/density=<d>/seed=<s>/"
            f"<job_id>.parquet{skipped}"
        )
    return frame


def _candidate_files(table_dir: Path) -> list[Path]:
    """Every `.parquet` file under `table_dir` whose path has no hidden or `_` part, sorted."""
    if not table_dir.is_dir():
        return []
    found = []
    for path in table_dir.rglob("*.parquet"):
        parts = path.relative_to(table_dir).parts
        if any(part.startswith((".", "_")) for part in parts) or not path.is_file():
            continue
        found.append(path)
    return sorted(found)


def _check_file(path: Path, table_dir: Path, schema: pa.Schema) -> str | None:
    """Why `path` cannot be read as a file of `schema` in the hive layout, or None if it can."""
    layout_problem = _check_layout(path.relative_to(table_dir).parts[:-1])
    if layout_problem is not None:
        return layout_problem
    try:
        found = pq.read_schema(path)
    except (pa.ArrowException, OSError) as exc:
        return f"not a readable Parquet file ({first_line(exc)})"
    missing = [field.name for field in schema if field.name not in found.names]
    if missing:
        return f"foreign file, lacks column(s) {names_listed(missing)} of this table"
    wrong = [
        f"{field.name} is {found.field(field.name).type}, expected {field.type}"
        for field in schema
        if not found.field(field.name).type.equals(field.type)
    ]
    if wrong:
        return f"foreign file, {names_listed(wrong)}"
    inside = [name for name in PARTITION_SCHEMA.names if name in found.names]
    if inside:
        return f"foreign file, holds partition key column(s) {names_listed(inside)} that belong in the path"
    return None


def _check_layout(folders: tuple[str, ...]) -> str | None:
    """Why the folders above a file are not `method=/penetration=/density=/seed=`, or None."""
    expected = PARTITION_SCHEMA.names
    if [folder.split("=", 1)[0] for folder in folders] != expected:
        return f"outside the {'=<..>/'.join(expected)}=<..>/ layout"
    for folder in folders:
        key, value = folder.split("=", 1)
        try:
            parsed = _PARSERS[key](value)
        except ValueError:
            return f"partition {folder!r} does not parse as {PARTITION_SCHEMA.field(key).type}"
        if parsed == "":
            return f"partition {folder!r} is empty"
    return None


def _read(
    files: list[Path], table_dir: Path, schema: pa.Schema, results_dir: Path, problems: list[str]
) -> pd.DataFrame:
    """Read `files` as one hive dataset; if that fails, file by file, skipping the failures.

    A footer can be intact while a data page is not, so the schema check alone
    cannot promise a clean read. The per-file fallback keeps the skip-with-warning
    rule for those files too, at the cost of a second pass only when needed.
    """
    full_schema = pa.schema(list(schema) + list(PARTITION_SCHEMA))
    try:
        return _dataset(files, table_dir, full_schema).to_table().to_pandas()
    except (pa.ArrowException, OSError):
        pass
    parts = []
    for path in files:
        try:
            parts.append(_dataset([path], table_dir, full_schema).to_table())
        except (pa.ArrowException, OSError) as exc:
            problems.append(
                f"skipped {path.relative_to(results_dir).as_posix()}: data unreadable ({first_line(exc)})"
            )
    if not parts:
        return full_schema.empty_table().to_pandas()
    return pa.concat_tables(parts).to_pandas()


def _dataset(files: list[Path], table_dir: Path, full_schema: pa.Schema) -> ds.Dataset:
    return ds.dataset(
        [str(path) for path in files],
        schema=full_schema,
        format="parquet",
        partitioning=ds.partitioning(PARTITION_SCHEMA, flavor="hive"),
        partition_base_dir=str(table_dir),
    )


def _report(problems: list[str], warnings_out: list[str] | None) -> None:
    if warnings_out is not None:
        warnings_out.extend(problems)
        return
    for problem in problems:
        warnings.warn(problem, stacklevel=3)
