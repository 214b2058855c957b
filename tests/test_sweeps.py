"""Sweeps in the matrix (issue 29, item 1): `variants:` and `sweep:` as an axis of labelled scenario variants.

The variant axis: each point a whole, validated scenario with a readable label; its jobs differ in id, sit under a
`variant=` folder of every table, show in --dry-run and --list, and the report groups by them. A matrix without
variants keeps its job ids and folder layout (the ids below were taken before variants existed). Bad input is one
line naming the variant and the field, and nothing is written.
"""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

import fakes
import pandas as pd
import pytest
from typer.testing import CliRunner

from trustmarl_cli import control
from trustmarl_cli.cli import app
from trustmarl_cli.control import available_methods
from trustmarl_cli.errors import SpecError
from trustmarl_cli.metrics.schema import TABLE_SCHEMAS
from trustmarl_cli.plan import expand_matrix
from trustmarl_cli.plan.training import expand_training
from trustmarl_cli.report.load import load_table
from trustmarl_cli.report.stats import paired_differences, summarize_cells
from trustmarl_cli.run import executor, store
from trustmarl_cli.run.executor import EpisodeJobs, RunOptions, run_jobs
from trustmarl_cli.run.verify import verify_folder
from trustmarl_cli.spec.load import load_matrix, load_training_matrix
from trustmarl_cli.spec.models import MatrixSpec, ScenarioSpec
from trustmarl_cli.spec.training import TrainMatrixSpec
from trustmarl_cli.train.jobs import job_dir

ROOT = Path(__file__).resolve().parents[1]

# (jobs, sha256 of their ids joined by ",") of every matrix in experiments/ and experiments/train/, expanded with
# code_version "golden" and no policies, taken from the tree before variants existed (066eb19). The run matrices'
# digests were taken again at 0.6.0, whose `trust.evidence.cav_followers` changed the default judging and so every
# scenario's dump (test_deceptive.py, 'a default scenario dumps exactly as before'); at 0.5.0 this test held
# with 066eb19's values, so the variants axis itself changed no id. learned-2400(-idm).yaml grew from 5 to 10 seeds
# at 0.6.0; their seeds 0-4 alone still give the 5-seed digests, (20, "4830ff2757975d12") and (10, "e898d6267bf14a95").
IDS_BEFORE_VARIANTS = {
    "ablation-ci.yaml": (10, "ccc08fe529fa2f38"),
    "ablation.yaml": (150, "d806148d6c6f593d"),
    "capacity-ci.yaml": (16, "660eba00a87e99a4"),
    "capacity.yaml": (960, "1d87100f0d3c3d78"),
    "dynamic-ci.yaml": (4, "8970edae720d6188"),
    "dynamic.yaml": (40, "e13dc9f8f4ecfa15"),
    "games-margins.yaml": (30, "c94bd28d68142578"),
    "learned-2400-idm.yaml": (20, "79746f5e345986e6"),
    "learned-2400.yaml": (40, "47c55b2bbcd84d6d"),
    "learned-900-idm.yaml": (100, "89e166549d027368"),
    "learned-900.yaml": (140, "b3456bde8d6b97a8"),
    "learned-eval.yaml": (60, "884e1ff99a5ccfcd"),
    "paper-ci.yaml": (16, "2ee39e94c424c498"),
    "paper.yaml": (480, "8f9aae1fe21c4128"),
    "quick.yaml": (120, "c4c389017059ee2c"),
    "recovery-ci.yaml": (8, "2f6c07ed7b06b707"),
    "recovery.yaml": (120, "8a21f706bc3cbe60"),
    "trust-mixed.yaml": (6, "c2976d49b770db6c"),
    "trust-single-aggressive.yaml": (5, "86f1ae73eb9697d1"),
    "trust-single-cooperative.yaml": (5, "84e80d34c11b6803"),
    "trust-single-normal.yaml": (5, "ec2da0c2cb6771e7"),
    "trust.yaml": (24, "cb1e4cb3ebac6c9b"),
}
TRAINING_IDS_BEFORE_VARIANTS = {
    "figure4-ci.yaml": (5, "092774a03742423b"),
    "figure4.yaml": (50, "bb80ea39621d15fc"),
    "shipped-ci.yaml": (4, "24f46e2ead0fd83b"),
    "shipped.yaml": (4, "a6e9abb2cf9cabc7"),
}


def _digest(ids: list[str]) -> tuple[int, str]:
    return len(ids), hashlib.sha256(",".join(ids).encode()).hexdigest()[:16]


def _matrix(**fields) -> MatrixSpec:
    base = {"name": "v", "methods": ["human"], "penetrations": [50], "densities": [600], "seeds": [0],
            "scenario": {"warmup_s": 10, "duration_s": 20}}
    return MatrixSpec.model_validate({**base, **fields})


def _jobs(matrix: MatrixSpec):
    return expand_matrix(matrix, "test", known_methods=fakes.KNOWN_METHODS)


# ---------------------------------------------------------------- a matrix without variants is unchanged


@pytest.mark.parametrize("name", sorted(IDS_BEFORE_VARIANTS))
def test_the_job_ids_of_every_experiment_matrix_are_those_before_variants(name):
    jobs = expand_matrix(load_matrix(ROOT / "experiments" / name), "golden", known_methods=available_methods())
    assert _digest([job.job_id for job in jobs]) == IDS_BEFORE_VARIANTS[name]
    assert all(job.variant is None and "variant" not in job.model_dump(mode="json", exclude_none=True)
               for job in jobs)


@pytest.mark.parametrize("name", sorted(TRAINING_IDS_BEFORE_VARIANTS))
def test_the_job_ids_of_every_training_matrix_are_those_before_variants(name):
    jobs = expand_training(load_training_matrix(ROOT / "experiments" / "train" / name), "golden")
    assert _digest([job.job_id for job in jobs]) == TRAINING_IDS_BEFORE_VARIANTS[name]
    assert all(job.variant is None and job.scenario is None for job in jobs)


def test_a_job_without_a_variant_keeps_its_folder_layout(tmp_path):
    job = fakes.make_job(seed=3, penetration=30.0, density=600.0)
    assert store.table_path(tmp_path, "episodes", job) == (
        tmp_path / "episodes" / "method=human" / "penetration=30" / "density=600" / "seed=3" / f"{job.job_id}.parquet")


# ---------------------------------------------------------------- the variant axis


def test_a_sweep_is_the_cartesian_product_of_its_paths_with_readable_labels():
    matrix = _matrix(sweep={"trust.alpha_hat": [0.3, 0.6, 0.9], "trust.tau": [0.3, 0.5]})
    points = matrix.scenario_points()
    assert [p.label for p in points] == [f"alpha_hat={a},tau={t}" for a in (0.3, 0.6, 0.9) for t in (0.3, 0.5)]
    assert [(p.scenario.trust.alpha_hat, p.scenario.trust.tau) for p in points] == [
        (a, t) for a in (0.3, 0.6, 0.9) for t in (0.3, 0.5)]
    assert all(p.scenario.warmup_s == 10 for p in points), "the rest of the matrix's scenario is kept"
    jobs = _jobs(matrix)
    assert len(jobs) == 6 and len({job.job_id for job in jobs}) == 6
    assert [job.variant for job in jobs] == [p.label for p in points]


def test_a_variants_jobs_differ_in_id_from_the_same_cell_without_variants():
    plain = _jobs(_matrix())[0]
    as_is, = _jobs(_matrix(variants=[{"name": "as-is"}]))
    assert as_is.scenario == plain.scenario, "a variant without an override is the matrix's scenario"
    assert as_is.job_id != plain.job_id, "the label is part of the id: the variant axis has its own results"
    swept, = _jobs(_matrix(sweep={"trust.alpha_hat": [0.6]}))  # the default value, under a label
    assert swept.scenario == plain.scenario and swept.job_id not in {plain.job_id, as_is.job_id}


def test_an_override_merges_into_the_scenario_and_its_defaults():
    matrix = _matrix(
        scenario={"warmup_s": 10, "duration_s": 20, "decision_interval_s": 0.5},
        variants={"aggressive-heavy": {"drivers": {"styles": {"aggressive": {"share": 0.6},
                                                              "normal": {"share": 0.1}}}},
                  "slow-decisions": {"decision_interval_s": 1.0}})
    heavy, slow = (p.scenario for p in matrix.scenario_points())
    default = ScenarioSpec().drivers.styles
    assert {k: s.share for k, s in heavy.drivers.styles.items()} == {"cooperative": 0.3, "normal": 0.1,
                                                                     "aggressive": 0.6}
    # only the share moved: the other traits of the style are the defaults
    assert heavy.drivers.styles["aggressive"].model_copy(update={"share": 0.2}) == default["aggressive"]
    assert heavy.decision_interval_s == 0.5 and heavy.policy_decision_interval_s == 0.5
    # policy_decision_interval_s was unset in the matrix, so it still follows decision_interval_s
    assert slow.decision_interval_s == 1.0 and slow.policy_decision_interval_s == 1.0


def test_whole_objects_are_swept_by_name_and_validated_whole():
    mixes = {"default-mix": {}, "aggressive-heavy": {"styles": {"aggressive": {"share": 0.6},
                                                                "normal": {"share": 0.1}}}}
    points = _matrix(sweep={"drivers": mixes}).scenario_points()
    assert [p.label for p in points] == ["drivers=default-mix", "drivers=aggressive-heavy"]
    assert points[1].scenario.drivers.styles["aggressive"].share == 0.6


def test_variants_and_a_sweep_combine_every_variant_with_every_sweep_point():
    matrix = _matrix(variants=["default", {"name": "short-lane", "geometry": {"accel_lane_length_m": 150}}],
                     sweep={"trust.tau": [0.3, 0.5]})
    points = matrix.scenario_points()
    assert [p.label for p in points] == ["default,tau=0.3", "default,tau=0.5", "short-lane,tau=0.3",
                                         "short-lane,tau=0.5"]
    assert [p.scenario.geometry.accel_lane_length_m for p in points] == [250, 250, 150, 150]
    assert [p.scenario.trust.tau for p in points] == [0.3, 0.5, 0.3, 0.5]


def test_a_training_matrix_trains_on_its_variants(tmp_path):
    text = (ROOT / "experiments" / "train" / "figure4-ci.yaml").read_text()
    plain = load_training_matrix(ROOT / "experiments" / "train" / "figure4-ci.yaml")
    (tmp_path / "m.yaml").write_text(text + "variants:\n  - name: aggressive-heavy\n    drivers: {styles: "
                                     "{aggressive: {share: 0.6}, normal: {share: 0.1}}}\n")
    matrix = load_training_matrix(tmp_path / "m.yaml")
    jobs, before = expand_training(matrix, "test"), expand_training(plain, "test")
    assert len(jobs) == len(before) and not {j.job_id for j in jobs} & {j.job_id for j in before}
    for job, old in zip(jobs, before, strict=True):
        assert job.variant == "aggressive-heavy"
        scenario = job.episode_scenario()
        assert scenario.drivers.styles["aggressive"].share == 0.6
        # the rest is the training scenario its episode spec builds
        assert scenario.model_copy(update={"drivers": old.episode_scenario().drivers}) == old.episode_scenario()
        assert job_dir(tmp_path, job).parent.name == "variant=aggressive-heavy"
        assert job_dir(tmp_path, old) == tmp_path / "runs" / old.method / old.algorithm / f"seed0-{old.job_id}"


def test_the_training_runs_its_variants_scenario(tmp_path, monkeypatch):
    """The curriculum hands the variant's scenario to every training episode (stopped at the first one)."""
    from trustmarl_cli.train import curriculum, env

    class Reached(Exception):
        pass

    def first_episode(job, *args, **kwargs):
        raise Reached(job)

    monkeypatch.setattr(env, "ArrayEnv", first_episode)
    matrix = TrainMatrixSpec.model_validate({
        "name": "t", "lines": [{"method": "trust-marl"}], "seeds": [0], "stage": "1", "steps": 10,
        "episode": {"mainline_length_m": 1500, "merge_position_m": 600, "warmup_s": 20, "duration_s": 40},
        "sweep": {"trust.tau": [0.25]}})
    job, = expand_training(matrix, "test")
    with pytest.raises(Reached) as reached:
        curriculum.train(curriculum.TrainingRun(job, tmp_path))
    assert reached.value.args[0].scenario == job.episode_scenario()
    assert reached.value.args[0].scenario.trust.tau == 0.25


def test_publish_to_refuses_several_variants():
    with pytest.raises(ValueError, match="at most one variant"):
        TrainMatrixSpec.model_validate({"name": "t", "lines": [{"method": "trust-marl"}], "seeds": [0],
                                        "publish_to": "policies", "sweep": {"trust.tau": [0.3, 0.5]}})


# ---------------------------------------------------------------- bad input: one line, the variant and the field

MATRIX = """\
name: bad
methods: [human]
penetrations: [50]
densities: [600]
seeds: [0]
scenario: {warmup_s: 10, duration_s: 20}
"""


@pytest.mark.parametrize(("extra", "named"), [
    ("sweep: {trust.alpha_hatt: [0.3]}", "sweep.trust.alpha_hatt: variant alpha_hatt=0.3: unknown field"),
    ("sweep: {trust.alpha_hat: [0.3, fast]}", "sweep.trust.alpha_hat: variant alpha_hat=fast: Input should be a "
                                              "valid number"),
    ("sweep: {trust.alpha_hat: [0.3, 2]}", "sweep.trust.alpha_hat: variant alpha_hat=2: Input should be less than 1"),
    ("sweep: {geometry.accel_lane_length_m: [250, 9000]}", "variant accel_lane_length_m=9000"),
    ("sweep: {ramp_share.x: [1]}", "sweep.ramp_share.x: variant x=1: scenario.ramp_share: Input should be a valid "
                                   "number"),
    ("variants: [{name: heavy, drivers: {styles: {aggressive: {share: 0.6}}}}]",
     "variants.heavy.drivers: Value error, style shares must sum to 1"),
    ("variants: [{name: wide, geometry: {lane_width_m: wide}}]", "variants.wide.geometry.lane_width_m: Input should "
                                                                 "be a valid number"),
    ("variants: [{name: typo, warmup: 10}]", "variants.typo.warmup: unknown field"),
    ("variants: [{name: a}, {name: a}]", "variants[1].name: duplicate variant name a"),
    ("sweep: {trust.tau: [0.3, 0.30]}", "sweep.trust.tau: duplicate value label tau=0.3"),
    ("sweep: {drivers: [{styles: {}}]}", "sweep.drivers[0]: a whole object needs a name"),
    ("sweep: {trust.tau: 0.3}", "sweep.trust.tau: give a list of values"),
    ("sweep: {trust.tau: []}", "sweep.trust.tau: needs at least one value"),
    ("sweep: {warmup_s: [a/b]}", "sweep.warmup_s: 'warmup_s=a/b' cannot name a variant"),
    ("variants: [{name: a/b}]", "variants[0].name: String should match pattern"),
    ("variants: []", "variants: List should have at least 1 item"),
])
def test_a_bad_variant_is_one_line_naming_the_variant_and_the_field(tmp_path, extra, named):
    (tmp_path / "m.yaml").write_text(MATRIX + extra + "\n")
    with pytest.raises(SpecError) as info:
        load_matrix(tmp_path / "m.yaml")
    message = str(info.value)
    assert "\n" not in message and message.startswith(f"{tmp_path / 'm.yaml'}: ")
    assert named in message, message


def test_a_bad_variant_exits_with_the_spec_code_and_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "m.yaml").write_text(MATRIX + "sweep: {trust.tau: [0.3, 1.5]}\n")
    result = CliRunner().invoke(app, ["run", "m.yaml"])
    assert result.exit_code == SpecError.exit_code
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "sweep.trust.tau: variant tau=1.5" in lines[0], result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.yaml"]


def test_a_bad_training_variant_is_one_line_naming_it(tmp_path):
    (tmp_path / "t.yaml").write_text("name: t\nlines: [{method: marl}]\nseeds: [0]\n"
                                     "variants: {odd: {trust: {tau: 2}}}\n")
    with pytest.raises(SpecError, match=r"variants\.odd\.trust\.tau: Input should be less than 1"):
        load_training_matrix(tmp_path / "t.yaml")


# ---------------------------------------------------------------- store, verify, resume, Dask (stand-in episodes)


def _variant_jobs():
    matrix = fakes.tiny_matrix(seeds=[0], densities=[300], sweep={"ramp_share": [0.2, 0.3]})
    return expand_matrix(matrix, "test", known_methods=fakes.KNOWN_METHODS)


def test_variant_jobs_write_a_variant_folder_in_every_table_beside_old_results(tmp_path):
    old = fakes.make_job(seed=5)  # written as before variants, in the same folder
    jobs = [*_variant_jobs(), old]
    for job in jobs:
        store.write_job_tables(tmp_path, job, fakes.fake_tables(job))
        store.write_job_spec(tmp_path, job)
    for job in jobs[:-1]:
        for table in fakes.fake_tables(job):
            folder = store.table_path(tmp_path, table, job).relative_to(tmp_path).parts[1]
            assert folder == "variant=" + job.variant.replace("=", "%3D")  # duckdb drops a raw "=" value
    check = verify_folder(tmp_path)
    assert check.problems == () and check.finished == len(jobs)
    for table in ("episodes", "vehicles", "flows", "trust"):
        frame = load_table(tmp_path, table)
        variants = frame.drop_duplicates("job_id").set_index("job_id")["variant"]
        assert pd.isna(variants[old.job_id]), "a job without a variant reads it as null"
        assert {variants[job.job_id] for job in jobs[:-1]} == {"ramp_share=0.2", "ramp_share=0.3"}
        assert {job.job_id for job in jobs} == set(variants.index)
    assert set(TABLE_SCHEMAS) >= {"episodes", "vehicles", "flows", "trust"}


def test_duckdb_and_pandas_read_a_sweeps_labels_back_from_the_folders(tmp_path):
    import duckdb

    jobs = _variant_jobs()
    for job in jobs:
        store.write_job_tables(tmp_path, job, fakes.fake_tables(job))
    pattern = (tmp_path / "episodes" / "**" / "*.parquet").as_posix()
    read = duckdb.sql(f"select job_id, variant from read_parquet('{pattern}', hive_partitioning=1)").fetchall()
    assert dict(read) == {job.job_id: job.variant for job in jobs}  # "ramp_share=0.2", decoded
    assert set(pd.read_parquet(tmp_path / "episodes")["variant"]) == {job.variant for job in jobs}


def test_a_run_renames_variant_folders_written_with_a_raw_equals_sign_and_skips_their_jobs(tmp_path):
    jobs = _variant_jobs()
    run_jobs(jobs, tmp_path, EpisodeJobs(fakes.ok_episode), RunOptions())
    for table in TABLE_SCHEMAS:  # as 0.5.0 wrote them before the encoding
        for folder in (tmp_path / table).glob("variant=*"):
            folder.rename(folder.with_name(folder.name.replace("%3D", "=")))
    assert store.migrate_variant_folders(tmp_path) != []
    assert store.migrate_variant_folders(tmp_path) == []  # idempotent
    for table in TABLE_SCHEMAS:
        for folder in (tmp_path / table).glob("variant=*"):
            folder.rename(folder.with_name(folder.name.replace("%3D", "=")))
    again = run_jobs(jobs, tmp_path, EpisodeJobs(fakes.must_not_run), RunOptions())
    assert (again.done, again.skipped) == (0, len(jobs))
    assert verify_folder(tmp_path).problems == ()


def test_verify_names_a_file_outside_the_variant_layout(tmp_path):
    job = _variant_jobs()[0]
    store.write_job_tables(tmp_path, job, fakes.fake_tables(job))
    store.write_job_spec(tmp_path, job)
    stray = tmp_path / "episodes" / "variant=x" / "method=human" / "seed=0" / "abc.parquet"
    stray.parent.mkdir(parents=True)
    stray.write_bytes(store.table_path(tmp_path, "episodes", job).read_bytes())
    problems = verify_folder(tmp_path).problems
    assert [p.path for p in problems] == [stray] and "layout" in problems[0].detail


def test_variant_jobs_resume_and_run_on_dask(tmp_path, dask_cluster):
    jobs = _variant_jobs()
    options = RunOptions(backend="dask", scheduler=dask_cluster.scheduler_address)
    summary = run_jobs(jobs, tmp_path, EpisodeJobs(fakes.ok_episode), options)
    assert (summary.done, summary.failed) == (len(jobs), 0)
    again = run_jobs(jobs, tmp_path, EpisodeJobs(fakes.must_not_run), RunOptions())
    assert (again.done, again.skipped) == (0, len(jobs))
    assert verify_folder(tmp_path).finished == len(jobs)


def test_dry_run_and_list_show_the_variant_axis(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(control, "available_methods", lambda: list(fakes.KNOWN_METHODS))
    (tmp_path / "m.yaml").write_text(MATRIX.replace("methods: [human]", "methods: [human, rule-based]")
                                     + "sweep: {trust.tau: [0.3, 0.5]}\n")
    dry = CliRunner().invoke(app, ["run", "m.yaml", "--dry-run"])
    assert dry.exit_code == 0, dry.output
    cells = [[c.strip() for c in line.split("│")[1:-1]] for line in dry.output.splitlines() if "│" in line]
    assert {("variant", "tau=0.3", "2"), ("", "tau=0.5", "2")} <= {tuple(row[:3]) for row in cells}
    assert "4 jobs" in dry.output
    listed = CliRunner().invoke(app, ["run", "m.yaml", "--list"])
    assert listed.exit_code == 0, listed.output
    rows = [line for line in listed.output.splitlines() if re.match(r"│ [0-9a-f]{16} │", line)]
    assert len(rows) == 4 and sum("│ tau=0.3 " in row for row in rows) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.yaml"]


# ---------------------------------------------------------------- the report groups by variant


def _episodes(rows):
    return pd.DataFrame([{"variant": v, "method": m, "penetration": 50.0, "density": 600.0, "seed": s,
                          "mean_travel_time_s": t} for v, m, s, t in rows])


def test_cells_and_paired_differences_never_pool_two_variants():
    episodes = _episodes([("a", "rule-based", 0, 100.0), ("a", "human", 0, 110.0),
                          ("a", "rule-based", 1, 102.0), ("a", "human", 1, 111.0),
                          ("b", "rule-based", 0, 200.0), ("b", "human", 0, 150.0),
                          ("b", "rule-based", 1, 204.0), ("b", "human", 1, 152.0)])
    cells = summarize_cells(episodes, metrics=["mean_travel_time_s"]).set_index(["variant", "method"])
    assert cells.loc[("a", "human"), "mean_travel_time_s_mean"] == 110.5
    assert cells.loc[("b", "human"), "mean_travel_time_s_mean"] == 151.0
    diffs = paired_differences(episodes, baseline="rule-based", metrics=["mean_travel_time_s"]).set_index("variant")
    assert diffs.loc["a", "mean_diff"] == pytest.approx(9.5) and diffs.loc["b", "mean_diff"] == pytest.approx(-51.0)
    assert (diffs["n_pairs"] == 2).all()
    # results without variants: one cell, as before
    plain = summarize_cells(episodes[episodes.variant == "a"].drop(columns="variant"), metrics=["mean_travel_time_s"])
    assert len(plain) == 2 and set(plain["variant"]) == {""}


VARIANT_MATRIX = """\
name: two-variants
methods: [human, rule-based]
penetrations: [50]
densities: [600]
seeds: [0]
scenario:
  geometry: {mainline_length_m: 1500, merge_position_m: 600, ramp_length_m: 300}
  warmup_s: 60
  duration_s: 120
  max_drain_s: 60
variants:
  - name: paper-lane
  - name: short-lane
    geometry: {accel_lane_length_m: 150}
"""


def test_a_two_variant_matrix_runs_end_to_end_and_the_report_groups_by_variant(tmp_path, monkeypatch):
    """Real SUMO on the 1.5 km test corridor: four short episodes, two per variant."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv(executor.EPISODE_FN_ENV, raising=False)
    (tmp_path / "m.yaml").write_text(VARIANT_MATRIX)
    result = CliRunner().invoke(app, ["run", "m.yaml", "--out", "out", "--jobs", "2"])
    assert result.exit_code == 0, result.output
    assert "4 jobs: 4 done" in " ".join(result.output.split())
    out = tmp_path / "out"
    for table in ("episodes", "vehicles", "flows", "trust"):
        assert sorted(p.name for p in (out / table).iterdir()) == ["variant=paper-lane", "variant=short-lane"]
    assert verify_folder(out).problems == ()
    again = CliRunner().invoke(app, ["run", "m.yaml", "--out", "out"])
    assert "4 already finished" in " ".join(again.output.split()), again.output

    episodes = load_table(out, "episodes")
    assert sorted(episodes["variant"]) == ["paper-lane", "paper-lane", "short-lane", "short-lane"]
    specs = {job.job_id: job for job in map(store.read_job_spec, sorted((out / "_jobs").glob("*.json")))}
    assert {specs[i].variant: specs[i].scenario.geometry.accel_lane_length_m for i in episodes["job_id"]} == {
        "paper-lane": 250.0, "short-lane": 150.0}

    report = CliRunner().invoke(app, ["report", "out"])
    assert report.exit_code == 0, report.output
    cells = pd.read_csv(out / "report" / "cells.csv", keep_default_na=False)
    assert sorted(zip(cells["variant"], cells["method"])) == [
        ("paper-lane", "human"), ("paper-lane", "rule-based"), ("short-lane", "human"), ("short-lane", "rule-based")]
    paired = pd.read_csv(out / "report" / "paired_vs_rule_based.csv", keep_default_na=False)
    assert sorted(set(paired["variant"])) == ["paper-lane", "short-lane"]
    text = (out / "report" / "report.md").read_text()
    assert "Variants: paper-lane, short-lane" in text
    assert "| Variant | Method | CAV penetration (%) |" in text
    assert re.search(r"\| short-lane \| human \| 50 \| 600 \|", text)
