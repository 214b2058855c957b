"""Damaged results on a short real SUMO run: `verify` names each problem, a rerun repairs exactly that job.

One real run (three tiny episodes) is made once; each test damages a copy of
it, as a full disk, a bad sync or a careless copy would, and checks that:
`trustmarl verify` exits non-zero naming the file; `trustmarl run` again moves
the damaged files into `_quarantine/` (bytes intact), reruns only that job and
leaves every other job's files untouched; `verify` is then clean.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from trustmarl_cli.cli import app
from trustmarl_cli.metrics.schema import REQUIRED_TABLES
from trustmarl_cli.run import store

MATRIX = """\
name: damage
methods: [human, rule-based]
penetrations: [50]
densities: [900]
seeds: [0, 1]
scenario:
  warmup_s: 30
  duration_s: 120
  max_drain_s: 60
  geometry: {mainline_length_m: 1500, merge_position_m: 600, ramp_length_m: 300}
"""


def _run(matrix: Path, out: Path):
    return CliRunner().invoke(app, ["run", str(matrix), "--out", str(out), "--jobs", "2"])


@pytest.fixture(scope="module")
def pristine(tmp_path_factory):
    """A finished real run of four tiny episodes, never modified."""
    root = tmp_path_factory.mktemp("pristine")
    (root / "m.yaml").write_text(MATRIX)
    result = _run(root / "m.yaml", root / "out")
    assert result.exit_code == 0, result.output
    assert "4 jobs: 4 done" in result.output
    return root


@pytest.fixture
def results(pristine, tmp_path):
    """A copy of the pristine run (modification times kept) and the id of the job to damage."""
    shutil.copytree(pristine, tmp_path / "run", copy_function=shutil.copy2)
    out = tmp_path / "run" / "out"
    victim = sorted(path.stem for path in (out / "_jobs").glob("*.json"))[1]
    return tmp_path / "run" / "m.yaml", out, victim


def _table_file(out: Path, table: str, job_id: str) -> Path:
    (path,) = (out / table).rglob(f"{job_id}.parquet")
    return path


def _stamps(out: Path) -> dict[Path, int]:
    return {path: path.stat().st_mtime_ns for path in out.rglob("*") if path.is_file()}


def _truncate_episodes(out: Path, job_id: str) -> tuple[Path, bytes]:
    path = _table_file(out, "episodes", job_id)
    path.write_bytes(path.read_bytes()[:100])
    return path, path.read_bytes()


def _delete_vehicles(out: Path, job_id: str) -> tuple[Path, bytes]:
    _table_file(out, "vehicles", job_id).unlink()
    kept = _table_file(out, "episodes", job_id)  # the job's remaining files must be kept, not deleted
    return kept, kept.read_bytes()


def _flows_over_vehicles(out: Path, job_id: str) -> tuple[Path, bytes]:
    vehicles = _table_file(out, "vehicles", job_id)
    shutil.copyfile(_table_file(out, "flows", job_id), vehicles)
    return vehicles, vehicles.read_bytes()


def _spec_of_another_job(out: Path, job_id: str) -> tuple[Path, bytes]:
    path = store.job_spec_path(out, job_id)
    spec = json.loads(path.read_text())
    spec["seed"] += 40
    path.write_text(json.dumps(spec, indent=2, sort_keys=True) + "\n")
    return path, path.read_bytes()


CASES = {
    "truncated-episodes": (_truncate_episodes, "episodes", "not a readable Parquet file"),
    "deleted-vehicles": (_delete_vehicles, "vehicles", "missing vehicles file"),
    "flows-schema-in-vehicles": (_flows_over_vehicles, "vehicles", "holds a flows table, not vehicles"),
    "spec-hash-mismatch": (_spec_of_another_job, "_jobs", "spec hashes to"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_verify_names_the_damage_and_a_rerun_repairs_exactly_that_job(results, case):
    matrix, out, victim = results
    damage, area, detail = CASES[case]
    damaged_path, damaged_bytes = damage(out, victim)
    before = _stamps(out)

    found = CliRunner().invoke(app, ["verify", str(out)])
    assert found.exit_code == 1, found.output
    problems = [line for line in found.stderr.splitlines() if line.startswith("problem ")]
    assert len(problems) == 1, found.stderr
    assert problems[0].startswith(f"problem {area}/") and victim in problems[0] and detail in problems[0]
    assert "4 jobs: 3 finished, 1 damaged" in found.stdout
    assert _stamps(out) == before, "verify changes nothing"

    rerun = _run(matrix, out)
    assert rerun.exit_code == 0, rerun.output
    tables_damaged = case != "spec-hash-mismatch"  # a wrong spec copy does not make sound tables suspect
    assert f"4 jobs: {int(tables_damaged)} done, {4 - tables_damaged} already finished, 0 failed, 1 repaired" \
        in rerun.stdout
    assert f"repaired {victim} ({'rerun' if tables_damaged else 'fixed in place'})" in rerun.stdout

    (moved_to,) = (out / "_quarantine" / victim).iterdir()
    assert str(moved_to.relative_to(out.parent)) in rerun.stdout.replace("\n", "")
    kept = moved_to / damaged_path.relative_to(out)
    assert kept.read_bytes() == damaged_bytes, "the damaged bytes are kept, at their relative path"
    if tables_damaged:
        moved = sorted(path.relative_to(moved_to).parts[0] for path in moved_to.rglob("*.parquet"))
        assert moved == sorted(t for t in REQUIRED_TABLES if not (case == "deleted-vehicles" and t == "vehicles"))

    after = _stamps(out)
    for path, stamp in before.items():
        if victim not in path.name:
            assert after.get(path) == stamp, f"{path} of another job was touched"
    assert store.read_job_spec(store.job_spec_path(out, victim)).job_id == victim
    clean = CliRunner().invoke(app, ["verify", str(out)])
    assert clean.exit_code == 0, clean.output
    assert "4 jobs: 4 finished, 0 damaged" in clean.stdout and "1 job(s) with files in _quarantine/" in clean.stdout
