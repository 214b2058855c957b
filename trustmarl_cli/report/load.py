"""Read one results table (hive-partitioned Parquet) into a pandas DataFrame.

The layout is `RESULTS/<table>/method=<m>/penetration=<p>/density=<d>/seed=<s>/<job_id>.parquet`,
with a `variant=<label>/` folder first for a job of a matrix variant
(see `trustmarl_cli.metrics.schema`). Partition keys come only from the path,
parsed with the explicit `PARTITION_SCHEMA` so that `penetration=30` is always
a float and `seed=1` always an int, whatever the folder holds; `variant` is null
for a job without one (a matrix without variants, or results written before them).

Bad files are skipped with a warning, not fatal. A results folder is written
by many jobs over hours, possibly by several machines. One truncated or foreign
file (a copy from another project, a file from a killed writer on a filesystem
without atomic rename) must not hide hundreds of good episodes, and the report is
read-only, so it can safely leave the bad file for a person to look at. So every
candidate file is checked with `pq.read_schema` first:

- a file whose footer cannot be read (corrupted, truncated, not Parquet) is skipped;
- a file that lacks a column of the table's schema, holds one with another type,
  or holds a partition key inside the file (keys belong in the path) is skipped
  as foreign; a column added after results were first written
  (`metrics.schema.ADDED_COLUMNS`, e.g. `episodes.shield_share`) may be missing:
  an older file reads it as the column's default (NaN);
- a `.parquet` file outside the `[variant=/]method=/penetration=/density=/seed=` layout, or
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

import json
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pq

from trustmarl_cli.environment import job_environment
from trustmarl_cli.errors import ResultsError
from trustmarl_cli.metrics.schema import (
    ADDED_COLUMNS,
    PARTITION_LAYOUTS,
    PARTITION_SCHEMA,
    TABLE_SCHEMAS,
    VARIANT_PARTITION,
)
from trustmarl_cli.errors import first_line, names_listed
from trustmarl_cli.spec.training import stages_to_train

_PARSERS = {"variant": str, "method": str, "penetration": float, "density": float, "seed": int}
# Every partition key a file may sit under; a file of a job without a variant reads `variant` as null.
_ALL_PARTITIONS = pa.schema([VARIANT_PARTITION, *PARTITION_SCHEMA])
_REPAIR_HINT = "; to repair, run `trustmarl run <matrix> --out {dir}` again (`trustmarl verify {dir}` lists every problem)"


def load_table(results_dir: Path, table: str, *, warnings_out: list[str] | None = None) -> pd.DataFrame:
    """All readable rows of `table`, with variant, method, penetration, density and seed columns.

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
        problem = _check_file(path, table_dir, schema, ADDED_COLUMNS.get(table, {}))
        if problem is None:
            good.append(path)
        else:
            problems.append(f"skipped {path.relative_to(results_dir).as_posix()}: {problem}")
    frame = _read(good, table_dir, schema, results_dir, problems) if good else None
    if frame is not None:  # files written before a column was added read as its default (NaN)
        for name, default in ADDED_COLUMNS.get(table, {}).items():
            if default == default:  # noqa: PLR0124 - a NaN default needs no filling: pyarrow reads nulls as NaN
                frame[name] = frame[name].fillna(default)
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


def _check_file(path: Path, table_dir: Path, schema: pa.Schema, added=()) -> str | None:
    """Why `path` cannot be read as a file of `schema` in the hive layout, or None if it can.

    `added`: the table's columns that files written before they were added lack (metrics/schema.py ADDED_COLUMNS).
    """
    layout_problem = _check_layout(path.relative_to(table_dir).parts[:-1])
    if layout_problem is not None:
        return layout_problem
    try:
        found = pq.read_schema(path)
    except (pa.ArrowException, OSError) as exc:
        return f"not a readable Parquet file ({first_line(exc)})"
    missing = [field.name for field in schema if field.name not in found.names and field.name not in added]
    if missing:
        return f"foreign file, lacks column(s) {names_listed(missing)} of this table"
    wrong = [
        f"{field.name} is {found.field(field.name).type}, expected {field.type}"
        for field in schema
        if field.name in found.names and not found.field(field.name).type.equals(field.type)
    ]
    if wrong:
        return f"foreign file, {names_listed(wrong)}"
    inside = [name for name in _ALL_PARTITIONS.names if name in found.names]
    if inside:
        return f"foreign file, holds partition key column(s) {names_listed(inside)} that belong in the path"
    return None


def _check_layout(folders: tuple[str, ...]) -> str | None:
    """Why the folders above a file are not `[variant=/]method=/penetration=/density=/seed=`, or None."""
    if tuple(folder.split("=", 1)[0] for folder in folders) not in PARTITION_LAYOUTS:
        return f"outside the [variant=<..>/]{'=<..>/'.join(PARTITION_SCHEMA.names)}=<..>/ layout"
    for folder in folders:
        key, value = folder.split("=", 1)
        try:
            parsed = _PARSERS[key](value)
        except ValueError:
            return f"partition {folder!r} does not parse as {_ALL_PARTITIONS.field(key).type}"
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
    full_schema = pa.schema(list(schema) + list(_ALL_PARTITIONS))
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
        partitioning=ds.partitioning(_ALL_PARTITIONS, flavor="hive"),
        partition_base_dir=str(table_dir),
    )


def _report(problems: list[str], warnings_out: list[str] | None) -> None:
    if warnings_out is not None:
        warnings_out.extend(problems)
        return
    for problem in problems:
        warnings.warn(problem, stacklevel=3)


OPTIONAL_REPORT_TABLES = ("flows", "trust", "timespace", "trust_since_switch")
"""Tables the report reads when present; a folder without them still reports its episodes."""


@dataclass
class Results:
    """Every table of one or more results folders, merged: a job present twice counts once (by job_id)."""

    sources: list[Path]
    episodes: pd.DataFrame
    tables: dict[str, pd.DataFrame | None]  # the optional tables, None when no folder has one
    n_failures: int
    n_duplicate_jobs: int  # episodes dropped because an earlier folder had the same job id
    geometry: dict[str, dict] = field(default_factory=dict)  # job_id -> scenario.geometry of its _jobs/ spec


def load_results(results_dirs: Sequence[Path], *, warnings_out: list[str]) -> Results:
    """Read every folder's tables and merge them; the first folder wins for a job id found in several.

    A missing folder raises `ResultsError`; a folder without readable episodes is a warning, unless
    no folder has any (then `ResultsError`). Rows of the other tables are kept only for jobs whose
    episode row was taken from the same folder, so a merged job never mixes two copies.
    """
    dirs = [Path(d) for d in results_dirs]
    if not dirs:
        raise ResultsError("no results folder given")
    for d in dirs:
        if not d.is_dir():
            raise ResultsError(f"results folder {d} does not exist or is not a folder")
    seen: set[str] = set()
    parts: dict[str, list[pd.DataFrame]] = {name: [] for name in ("episodes", *OPTIONAL_REPORT_TABLES)}
    n_failures = n_duplicates = 0
    for d in dirs:
        failures = d / "_failures"
        n_failures += len(list(failures.glob("*.json"))) if failures.is_dir() else 0
        try:
            episodes = load_table(d, "episodes", warnings_out=warnings_out)
        except ResultsError as exc:
            if len(dirs) == 1:
                raise
            warnings_out.append(f"{exc}; folder skipped")
            continue
        fresh = ~episodes["job_id"].isin(seen) & ~episodes["job_id"].duplicated()
        n_duplicates += int((~fresh).sum())
        taken = set(episodes.loc[fresh, "job_id"])
        seen |= taken
        parts["episodes"].append(episodes[fresh])
        for name in OPTIONAL_REPORT_TABLES:
            try:
                frame = load_table(d, name, warnings_out=warnings_out)
            except ResultsError:
                continue
            parts[name].append(frame[frame["job_id"].isin(taken)])
    if not parts["episodes"]:
        raise ResultsError(f"no episodes in {', '.join(str(d) for d in dirs)}")
    episodes = pd.concat(parts["episodes"], ignore_index=True)
    tables = {name: pd.concat(frames, ignore_index=True) if frames else None for name, frames in parts.items()
              if name != "episodes"}
    tables = {name: None if frame is None or frame.empty else frame for name, frame in tables.items()}
    return Results(dirs, episodes, tables, n_failures, n_duplicates)


def blas_kernels_of_jobs(results_dirs: Sequence[Path], job_ids) -> dict[str, int]:
    """How many of `job_ids` ran on each BLAS kernel, as their episodes files' footers record it ('not recorded'
    for files written before the footer held it). A learned method's numbers follow the kernel
    (docs/decisions/scaleout.md, 'Determinism'); a job found in several folders counts once, from the first."""
    wanted, seen, counts = set(job_ids), set(), {}
    for folder in results_dirs:
        for path in _candidate_files(Path(folder) / "episodes"):
            if path.stem not in wanted or path.stem in seen:
                continue
            seen.add(path.stem)
            environment = job_environment(path)
            kernel = ", ".join(environment.get("blas") or ["none"]) if environment else "not recorded"
            counts[kernel] = counts.get(kernel, 0) + 1
    return dict(sorted(counts.items()))


def job_geometry(results_dirs: Sequence[Path], job_id: str) -> dict | None:
    """`scenario.geometry` of a job's `_jobs/<job_id>.json` in the first folder that has it, or None."""
    for d in results_dirs:
        path = Path(d) / "_jobs" / f"{job_id}.json"
        try:
            return dict(json.loads(path.read_text())["scenario"]["geometry"])
        except (OSError, ValueError, KeyError, TypeError):
            continue
    return None


def job_specs(results_dirs: Sequence[Path], job_ids) -> dict[str, dict]:
    """Each job's `_jobs/<job_id>.json` as read (method, controller, policy, scenario, ...), from the first folder
    that has it; a job without a readable spec holding a `scenario` is left out (the sections that need a spec's
    values say how many they lack)."""
    found: dict[str, dict] = {}
    for job_id in dict.fromkeys(map(str, job_ids)):
        for d in results_dirs:
            try:
                spec = json.loads((Path(d) / "_jobs" / f"{job_id}.json").read_text())
            except (OSError, ValueError):
                continue
            if isinstance(spec, dict) and isinstance(spec.get("scenario"), dict):
                found[job_id] = spec
                break
    return found


TRAINING_DIR = "training"


TRAINING_RUNS_DIR = "runs"  # a training matrix's folder: runs/<method>/<algorithm>/seed<s>-<job_id>/ (train/jobs.py)
TRAINING_CURVES = "training.parquet"  # the curve file of one training


def is_training_folder(path: Path) -> bool:
    """A folder written by `trustmarl train`: a matrix's (runs/) or one training's (progress.json)."""
    path = Path(path)
    return (path / TRAINING_RUNS_DIR).is_dir() or (path / TRAINING_CURVES).is_file()


def training_in_progress(run_dir: Path) -> bool:
    """A training matrix's run folder whose curriculum (or stage) is not done yet (its job.json and
    progress.json, by the rule `train.jobs.TrainingJobs.is_finished` applies; unreadable ones count as done,
    so that their curves still reach the report and its warnings)."""
    try:
        stage = json.loads((run_dir / "job.json").read_text())["job"]["stage"]
        done = json.loads((run_dir / "progress.json").read_text())["done_stages"]
    except (OSError, ValueError, KeyError, TypeError):
        return False
    return not set(stages_to_train(stage)) <= set(map(str, done))


def training_files(paths: Sequence[Path], *, warnings_out: list[str] | None = None) -> list[Path]:
    """Training-curve files: each training folder's curves, `*.parquet` under each results folder's
    `training/`, plus files given directly.

    Of a training matrix's folder (runs/) only the finished trainings count: one still running would cut
    every line's common step range to where it stands (a figure that spans sessions is drawn from the
    trainings done so far); each one left out is named in `warnings_out`."""
    found: list[Path] = []
    for path in map(Path, paths):
        if path.is_file():
            found.append(path)
        elif (path / TRAINING_RUNS_DIR).is_dir():
            curves = sorted(p for p in (path / TRAINING_RUNS_DIR).rglob(TRAINING_CURVES)
                            if not any(part.startswith((".", "_")) for part in p.relative_to(path).parts))
            running = [p for p in curves if training_in_progress(p.parent)]
            if running and warnings_out is not None:
                warnings_out.append(f"left out {len(running)} training(s) still in progress in {path}: "
                                    + ", ".join(str(p.parent.relative_to(path / TRAINING_RUNS_DIR)) for p in running))
            found += [p for p in curves if p not in running]
        elif (path / TRAINING_CURVES).is_file():
            found.append(path / TRAINING_CURVES)
        elif (path / TRAINING_DIR).is_dir():
            found += sorted(p for p in (path / TRAINING_DIR).rglob("*.parquet")
                            if not any(part.startswith((".", "_")) for part in p.relative_to(path).parts))
    return found


def load_training(files: Sequence[Path], *, warnings_out: list[str]) -> pd.DataFrame | None:
    """All rows of the training files with the columns of `stats.TRAINING_COLUMNS` (extra columns dropped).

    A file that cannot be read or lacks a column is skipped with a warning. None when no row is left.
    """
    from trustmarl_cli.report.stats import COMMON_RETURN, TRAINING_COLUMNS

    frames = []
    for path in files:
        try:
            names = pq.read_schema(path).names
        except (pa.ArrowException, OSError) as exc:
            warnings_out.append(f"skipped training file {path}: not a readable Parquet file ({first_line(exc)})")
            continue
        missing = [c for c in TRAINING_COLUMNS if c not in names]
        if missing:
            warnings_out.append(f"skipped training file {path}: lacks column(s) {names_listed(missing)}")
            continue
        try:
            optional = [COMMON_RETURN] if COMMON_RETURN in names else []
            frame = pq.read_table(path, columns=[*TRAINING_COLUMNS, *optional]).to_pandas()
            frame = frame.astype(TRAINING_COLUMNS)
            frame[COMMON_RETURN] = frame[COMMON_RETURN].astype(float) if optional else float("nan")
            frames.append(frame)
        except (pa.ArrowException, OSError, ValueError, TypeError) as exc:
            warnings_out.append(f"skipped training file {path}: data unreadable ({first_line(exc)})")
    if not frames:
        return None
    training = pd.concat(frames, ignore_index=True)
    return None if training.empty else training
