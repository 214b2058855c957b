"""Bad input through the CLI: one line naming the field or file, a non-zero exit, nothing written.

A checkpoint from another observation layout is not covered yet: no method
loads a checkpoint. The MARL issue adds that check to run/inputs.py
(CheckpointError, exit code 6) and its case here.
"""

from __future__ import annotations

import fakes
import pytest
from typer.testing import CliRunner

from trustmarl_cli import control
from trustmarl_cli.cli import app
from trustmarl_cli.errors import OutputError, SimulationError, SpecError
from trustmarl_cli.run import executor, store

MATRIX = """\
name: bad
methods: [human, rule-based]
penetrations: [0, 50]
densities: [300, 600]
seeds: [0, 1]
scenario: {warmup_s: 10, duration_s: 20}
"""


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(control, "available_methods", lambda: list(fakes.KNOWN_METHODS))
    monkeypatch.setenv(executor.EPISODE_FN_ENV, "fakes:must_not_run")
    return tmp_path


def _run(workdir, text, *args):
    (workdir / "matrix.yaml").write_text(text)
    return CliRunner().invoke(app, ["run", "matrix.yaml", *args])


def _one_line(result) -> str:
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr
    return lines[0]


@pytest.mark.parametrize(
    ("old", "new", "named"),
    [
        ("seeds: [0, 1]", "seeds: [0, 1", "malformed YAML (line"),
        ("name: bad", "name: bad\ncolour: red", "colour: Extra inputs are not permitted"),
        ("{warmup_s: 10,", "{warmup_s: 10, step: 1,", "scenario.step: Extra inputs"),
        ("densities: [300, 600]", "densities: [300, lots]", "densities[1]: Input should be a valid number"),
        ("seeds: [0, 1]", "seeds: zero", "seeds: Input should be a valid list"),
        ("penetrations: [0, 50]", "penetrations: [0, 130]", "penetrations[1]: Input should be less than or equal"),
        ("densities: [300, 600]", "densities: [-5]", "densities[0]: Input should be greater than 0"),
        ("seeds: [0, 1]", "seeds: []", "seeds: List should have at least 1 item"),
        ("methods: [human, rule-based]", "methods: [human, trust-marl]", "methods[1]: unknown method 'trust-marl'"),
    ],
)
def test_a_bad_matrix_is_one_line_naming_the_field_and_writes_nothing(workdir, old, new, named):
    assert old in MATRIX
    result = _run(workdir, MATRIX.replace(old, new))
    assert result.exit_code == SpecError.exit_code
    line = _one_line(result)
    assert "matrix.yaml" in line and named in line
    assert sorted(p.name for p in workdir.iterdir()) == ["matrix.yaml"]


def test_a_missing_network_source_is_named_before_any_job_runs(workdir, monkeypatch):
    (workdir / "nets").mkdir()
    monkeypatch.setenv("TRUSTMARL_NETWORKS_DIR", str(workdir / "nets"))
    result = _run(workdir, MATRIX)
    assert result.exit_code == SimulationError.exit_code
    assert "onramp.nod.xml: network source file not found" in _one_line(result)
    assert not (workdir / "results").exists()


def test_an_unwritable_output_dir_is_named(workdir):
    (workdir / "blocker").write_text("")
    result = _run(workdir, MATRIX, "--out", "blocker/out")
    assert result.exit_code == OutputError.exit_code
    assert "blocker/out: output directory is not writable" in _one_line(result)


def test_an_unreadable_failure_record_is_named(workdir):
    out_dir = workdir / "results" / "bad"
    store.failures_dir(out_dir).mkdir(parents=True)
    (store.failures_dir(out_dir) / "0123.json").write_text("{not json")
    result = _run(workdir, MATRIX, "--retry-failed")
    assert result.exit_code == OutputError.exit_code
    assert "0123.json: unreadable failure record" in _one_line(result)


def test_a_corrupted_or_foreign_parquet_file_is_skipped_with_a_warning_naming_it(workdir, monkeypatch):
    """The documented choice (report/load.py): skip bad files with a warning, report the rest."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    out_dir = workdir / "results" / "bad"
    for seed in (0, 1):
        job = fakes.make_job(seed=seed)
        store.write_job_tables(out_dir, job, fakes.fake_tables(job))
    corrupted = store.partition_dir(out_dir, "episodes", fakes.make_job(seed=2)) / "cafe.parquet"
    corrupted.parent.mkdir(parents=True)
    corrupted.write_bytes(b"PAR1 this is not a parquet file")
    foreign = store.partition_dir(out_dir, "episodes", fakes.make_job(seed=3)) / "beef.parquet"
    foreign.parent.mkdir(parents=True)
    pq.write_table(pa.table({"something": [1, 2]}), foreign)

    result = CliRunner().invoke(app, ["report", str(out_dir)])
    assert result.exit_code == 0, result.output
    report_md = (out_dir / "report" / "report.md").read_text()
    assert "cafe.parquet" in report_md and "beef.parquet" in report_md
