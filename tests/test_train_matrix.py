"""Training matrices: validated like run matrices, run as jobs of the same farm (loky or Dask), resumable.

Real SUMO, real learners: a 1.5 km corridor and a couple of 60 s episodes per training.
"""

from __future__ import annotations

import hashlib
import itertools
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

import trustmarl_cli
from trustmarl_cli.cli import app
from trustmarl_cli.plan.training import expand_training
from trustmarl_cli.spec.load import load_training_matrix
from trustmarl_cli.train.jobs import TrainingJobs, job_dir

ROOT = Path(__file__).resolve().parents[1]
TRAIN_EXPERIMENTS = ROOT / "experiments" / "train"
TRAININGS = ("policy.pt", "stage1.pt", "training_state.pt", "progress.json", "training.parquet")

# Two trainings of two episodes each (150 decision steps at 0.5 s over 60 s episodes): an interruption can land
# between their checkpoints.
TWO_JOBS = """\
name: two
lines: [{method: marl, algorithm: masac}, {method: trust-marl, algorithm: mappo}]
seeds: [0]
stage: "1"
steps: 150
episode: {mainline_length_m: 1500, merge_position_m: 600, warmup_s: 20, duration_s: 40, decision_interval_s: 0.5}
learner: {warmup_steps: 20, batch_size: 16, updates_per_step: 0.5, rollout_steps: 20, replay_capacity: 5000}
"""


def _digests(out: Path) -> dict[str, str]:
    """sha256 of every checkpoint and curve file under a training folder, by path relative to it."""
    return {path.relative_to(out).as_posix(): hashlib.sha256(path.read_bytes()).hexdigest()
            for path in sorted(out.rglob("*")) if path.is_file() and path.suffix == ".pt"}


def _cli(*args: str, cwd: Path | None = None):
    if cwd is None:
        return CliRunner().invoke(app, list(args))
    previous = os.getcwd()
    os.chdir(cwd)
    try:
        return CliRunner().invoke(app, list(args))
    finally:
        os.chdir(previous)


@pytest.fixture(scope="module")
def two_jobs(tmp_path_factory):
    """The two-job matrix trained once without interruption, with --jobs 2: the reference checkpoints."""
    root = tmp_path_factory.mktemp("train")
    matrix = root / "two.yaml"
    matrix.write_text(TWO_JOBS)
    result = _cli("train", str(matrix), "--jobs", "2", "--out", str(root / "whole"))
    assert result.exit_code == 0, result.output
    return matrix, root / "whole"


def test_a_training_matrix_expands_into_content_addressed_jobs():
    matrix = load_training_matrix(TRAIN_EXPERIMENTS / "figure4.yaml")
    jobs = expand_training(matrix, trustmarl_cli.__version__)
    assert len(jobs) == 5 * 10  # five Figure 4 lines x ten seeds
    assert {(j.method, j.algorithm) for j in jobs} == {("trust-marl", "masac"), ("marl", "masac"), ("marl", "maddpg"),
                                                       ("marl", "mappo"), ("marl", "maa2c")}
    assert len({j.job_id for j in jobs}) == len(jobs)
    assert [j.seed for j in jobs[:5]] == [0] * 5 and jobs[5].seed == 1  # seed by seed: every line gets seed 0 first
    again = expand_training(load_training_matrix(TRAIN_EXPERIMENTS / "figure4.yaml"), trustmarl_cli.__version__)
    assert [j.job_id for j in again] == [j.job_id for j in jobs]
    longer = expand_training(matrix.model_copy(update={"steps": matrix.steps + 1}), trustmarl_cli.__version__)
    assert not {j.job_id for j in longer} & {j.job_id for j in jobs}  # another budget is another training


@pytest.mark.parametrize("name", ["figure4", "shipped"])
def test_each_shipped_training_matrix_has_a_ci_variant_with_the_same_lines(name):
    full = load_training_matrix(TRAIN_EXPERIMENTS / f"{name}.yaml")
    ci = load_training_matrix(TRAIN_EXPERIMENTS / f"{name}-ci.yaml")
    assert ci.expanded_lines() == full.expanded_lines()
    assert ci.steps < full.steps


def test_shipped_matrix_publishes_the_four_policies_where_the_controllers_load_them():
    from trustmarl_cli.control.learned import LEARNED_METHODS

    shipped = load_training_matrix(TRAIN_EXPERIMENTS / "shipped.yaml")
    assert sorted(line.method for line in shipped.expanded_lines()) == sorted(LEARNED_METHODS)
    assert shipped.publish_to == "policies"


def test_the_spec_names_agree_with_the_registries():
    import typing

    from trustmarl_cli.control.learned import LEARNED_METHODS
    from trustmarl_cli.learn.algos import ALGORITHMS
    from trustmarl_cli.learn.config import LearnerConfig
    from trustmarl_cli.spec.training import AlgorithmName, LearnedMethodName, LearnerOverrides
    from trustmarl_cli.train.curriculum import STAGES

    assert set(typing.get_args(LearnedMethodName)) == set(LEARNED_METHODS)
    assert set(typing.get_args(AlgorithmName)) == set(ALGORITHMS)
    assert set(LearnerOverrides.model_fields) == set(LearnerConfig.__dataclass_fields__)
    assert "curriculum" in set(typing.get_args(trustmarl_cli.spec.training.StageName)) - set(STAGES)


@pytest.mark.parametrize("text, named", [
    (TWO_JOBS.replace("seeds:", "seedz:"), "seedz"),
    (TWO_JOBS.replace("warmup_steps: 20", "warmup_stepz: 20"), "learner.warmup_stepz"),
    (TWO_JOBS.replace("algorithm: masac", "algorithm: sac"), "lines[0].algorithm"),
    (TWO_JOBS.replace("batch_size: 16", "batch_size: 0"), "batch_size"),
    (TWO_JOBS + "curves_to: figure4.csv\n", "curves_to"),
])
def test_a_bad_training_matrix_is_one_line_naming_the_key_and_writes_nothing(tmp_path, text, named):
    matrix = tmp_path / "bad.yaml"
    matrix.write_text(text)
    out = tmp_path / "out"
    result = _cli("train", str(matrix), "--out", str(out))
    assert result.exit_code == 2, result.output
    assert named in result.output and len(result.output.strip().splitlines()) == 1
    assert not out.exists()


def test_one_job_flags_and_a_matrix_do_not_mix(tmp_path):
    result = _cli("train", str(TRAIN_EXPERIMENTS / "figure4-ci.yaml"), "--seed", "3", "--out", str(tmp_path / "o"))
    assert result.exit_code == 2 and "--seed" in result.output
    result = _cli("train", "--algo", "sac", "--out", str(tmp_path / "o"))
    assert result.exit_code == 2 and "--algo" in result.output
    assert not (tmp_path / "o").exists()


def test_the_matrix_trains_every_job_and_a_rerun_skips_them(two_jobs):
    matrix, out = two_jobs
    jobs = expand_training(load_training_matrix(matrix), trustmarl_cli.__version__)
    kind = TrainingJobs()
    for job in jobs:
        folder = job_dir(out, job)
        assert all((folder / name).is_file() for name in TRAININGS), sorted(p.name for p in folder.iterdir())
        assert kind.is_finished(out, job)
        curves = pd.read_parquet(folder / "training.parquet")
        assert (curves.job_id == job.job_id).all() and (curves.algorithm == job.algorithm).all()
        assert len(curves) == 2 and curves.stage_steps.iloc[-1] >= job.steps
    before = _digests(out)
    result = _cli("train", str(matrix), "--jobs", "2", "--out", str(out))
    assert result.exit_code == 0, result.output
    assert "2 trainings: 0 done, 2 already finished, 0 failed" in result.output
    assert _digests(out) == before


def test_a_matrix_writes_its_finished_curves_as_one_parquet_file_in_job_order(two_jobs, tmp_path):
    matrix, out = two_jobs
    jobs = expand_training(load_training_matrix(matrix), trustmarl_cli.__version__)
    each = [pd.read_parquet(job_dir(out, job) / "training.parquet") for job in jobs]
    combined = pd.read_parquet(out / "curves.parquet")
    assert list(combined.job_id.unique()) == [job.job_id for job in jobs]
    assert len(combined) == sum(map(len, each))
    for job, frame in zip(jobs, each):
        mine = combined[combined.job_id == job.job_id].reset_index(drop=True)
        assert mine[frame.columns].equals(frame), job.job_id  # a column only the other has is null here
    # curves_to ships the same file elsewhere; it changes no job id, so the finished jobs are skipped
    shipped = tmp_path / "ship" / "figure.parquet"
    with_target = tmp_path / "two.yaml"
    with_target.write_text(matrix.read_text() + f"curves_to: {shipped}\n")
    result = _cli("train", str(with_target), "--out", str(out))
    assert result.exit_code == 0, result.output
    assert "0 done, 2 already finished" in result.output and "curves of 2 finished trainings" in result.output
    assert pd.read_parquet(shipped).equals(combined)


def test_a_fresh_folder_resumes_a_shipped_figure_and_trains_only_the_jobs_it_lacks(two_jobs, tmp_path):
    """curves_to is what a clone ships: a figure that spans sessions resumes from it, not from training/."""
    matrix, out = two_jobs
    jobs = expand_training(load_training_matrix(matrix), trustmarl_cli.__version__)
    shipped = tmp_path / "figure.parquet"
    with_target = tmp_path / "two.yaml"
    with_target.write_text(matrix.read_text() + f"curves_to: {shipped}\n")
    assert _cli("train", str(with_target), "--out", str(out)).exit_code == 0
    whole = pd.read_parquet(shipped)

    fresh = tmp_path / "fresh"  # a clone: the shipped file, no training folder
    result = _cli("train", str(with_target), "--out", str(fresh))
    assert result.exit_code == 0, result.output
    assert "0 done, 2 already finished" in result.output
    assert not list(fresh.rglob("policy.pt")) and pd.read_parquet(shipped).equals(whole)
    # the dry run shows both as "in curves_to", with the episodes the shipped file holds for each
    listing = CliRunner().invoke(app, ["train", str(with_target), "--out", str(fresh), "--dry-run"],
                                 env={"COLUMNS": "250"}).output
    for job in jobs:
        row = next(line for line in listing.splitlines() if job.job_id in line)
        cells = [cell.strip() for cell in row.split("│") if cell.strip()]
        assert "in curves_to" in cells and int(cells[-1]) == int((whole.job_id == job.job_id).sum()) > 0

    # a figure that lacks the second job trains that one only, and keeps the first job's rows as shipped
    whole[whole.job_id == jobs[0].job_id].to_parquet(shipped, index=False)
    result = _cli("train", str(with_target), "--out", str(fresh))
    assert result.exit_code == 0, result.output
    assert "1 done, 1 already finished" in result.output
    assert [p.parent.name for p in fresh.rglob("policy.pt")] == [job_dir(fresh, jobs[1]).name]
    again = pd.read_parquet(shipped)
    assert list(again.job_id.unique()) == [job.job_id for job in jobs]
    same = [c for c in whole.columns if c != "wall_s"]  # the retrained job reproduces its curves
    assert again[same].equals(whole[same])


def test_an_unreadable_curves_to_stops_the_run_before_training_and_is_left_as_it_is(two_jobs, tmp_path):
    matrix, _ = two_jobs
    shipped = tmp_path / "figure.parquet"
    shipped.write_bytes(b"not parquet at all")
    with_target = tmp_path / "two.yaml"
    with_target.write_text(matrix.read_text() + f"curves_to: {shipped}\n")
    result = _cli("train", str(with_target), "--out", str(tmp_path / "out"))
    assert result.exit_code == 4, result.output
    assert "curves_to" in result.output and len(result.output.strip().splitlines()) == 1
    assert shipped.read_bytes() == b"not parquet at all" and not (tmp_path / "out").exists()


def test_curves_of_another_code_version_stop_the_run_and_are_kept(two_jobs, tmp_path):
    """A version bump changes every job id: the shipped figure's rows are not jobs of the matrix any more, and a
    run would drop them at its first rewrite."""
    matrix, out = two_jobs
    shipped = tmp_path / "figure.parquet"
    older = pd.read_parquet(out / "curves.parquet")
    older["job_id"] = older["job_id"].str[::-1]  # as the same trainings under another code version
    older.to_parquet(shipped, index=False)
    before = shipped.read_bytes()
    with_target = tmp_path / "two.yaml"
    with_target.write_text(matrix.read_text() + f"curves_to: {shipped}\n")
    for extra in ((), ("--dry-run",)):
        result = _cli("train", str(with_target), "--out", str(tmp_path / "out"), *extra)
        assert result.exit_code == 4, result.output
        assert "curves_to" in result.output and "not jobs of this matrix" in result.output
        assert len(result.output.strip().splitlines()) == 1
    assert shipped.read_bytes() == before and not (tmp_path / "out").exists()


def test_the_report_of_a_training_folder_draws_figure4(two_jobs, tmp_path):
    _, out = two_jobs
    result = _cli("report", str(out), "--out", str(tmp_path / "report"))
    assert result.exit_code == 0, result.output
    text = (tmp_path / "report" / "report.md").read_text()
    assert "Figure 4" in text and "training.png" in text
    assert "the common return: trust-marl's Eq 7" in text  # every line scored by one reward (issue 16)
    curves = pd.read_csv(tmp_path / "report" / "training_curves.csv")
    assert set(zip(curves.algorithm, curves.method)) == {("masac", "marl"), ("mappo", "trust-marl")}
    assert (tmp_path / "report" / "training.png").stat().st_size > 10_000
    # The table: each line at its last common step, the line that ends highest first.
    header = text.index("| Algorithm | Method | Seeds | Last common step | Episodic reward there |")
    rows = [line.split("|")[1:-1] for line in itertools.takewhile(lambda line: line.startswith("|"),
                                                                    text[header:].splitlines()[2:])]
    finals = [float(cells[4].split("±")[0].replace("−", "-")) for cells in rows]
    assert len(rows) == 2 and finals == sorted(finals, reverse=True)
    last = curves.sort_values("env_steps").groupby(["algorithm", "method"]).tail(1)
    assert sorted(finals, reverse=True) == pytest.approx(sorted(last["mean"], reverse=True), abs=0.006)


def test_the_report_leaves_out_a_training_still_in_progress_and_says_so(two_jobs, tmp_path):
    """A figure that spans sessions: a run not yet through its stages would cut every line to its steps."""
    import json
    import shutil

    _, out = two_jobs
    copy = tmp_path / "figure"
    shutil.copytree(out, copy)
    running = next((copy / "runs" / "trust-marl").rglob("progress.json"))
    progress = json.loads(running.read_text())
    running.write_text(json.dumps({**progress, "done_stages": []}))  # as between two checkpoints of stage 1
    result = _cli("report", str(copy), "--out", str(tmp_path / "report"))
    assert result.exit_code == 0, result.output
    text = (tmp_path / "report" / "report.md").read_text()
    assert "left out 1 training(s) still in progress" in text and running.parent.name in text
    curves = pd.read_csv(tmp_path / "report" / "training_curves.csv")
    assert set(zip(curves.algorithm, curves.method)) == {("masac", "marl")}


def test_dask_gives_the_same_checkpoints_as_local_workers(two_jobs, tmp_path, dask_cluster):
    matrix, whole = two_jobs
    result = _cli("train", str(matrix), "--scheduler", dask_cluster.scheduler_address, "--out", str(tmp_path / "d"))
    assert result.exit_code == 0, result.output
    assert _digests(tmp_path / "d") == _digests(whole) and _digests(whole)


def test_ctrl_c_in_the_middle_then_the_same_command_continues(two_jobs, tmp_path):
    matrix, whole = two_jobs
    out = tmp_path / "parts"
    command = [sys.executable, "-c", "from trustmarl_cli.cli import app; app()", "train", str(matrix), "--jobs", "2",
               "--out", str(out)]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    deadline = time.monotonic() + 240
    while not list(out.rglob("progress.json")):  # a first episode is checkpointed: stop in the middle
        assert process.poll() is None, process.stdout.read().decode()
        assert time.monotonic() < deadline, "no checkpoint within 240 s"
        time.sleep(0.2)
    os.killpg(process.pid, signal.SIGINT)  # Ctrl-C reaches the whole foreground group, as in a terminal
    output = process.communicate(timeout=120)[0].decode()
    assert process.returncode == 130, output
    assert "rerun the same command to resume" in output
    jobs = expand_training(load_training_matrix(matrix), trustmarl_cli.__version__)
    assert not all(TrainingJobs().is_finished(out, job) for job in jobs)  # it really stopped half-way
    resumed = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    assert _digests(out) == _digests(whole)


def test_a_failing_training_is_recorded_and_the_others_finish(tmp_path):
    matrix = tmp_path / "two.yaml"
    matrix.write_text(TWO_JOBS.replace("steps: 150", "steps: 40"))
    jobs = expand_training(load_training_matrix(matrix), trustmarl_cli.__version__)
    out = tmp_path / "out"
    broken = job_dir(out, jobs[0])
    broken.mkdir(parents=True)
    (broken / "progress.json").write_text("{not json")
    result = _cli("train", str(matrix), "--jobs", "2", "--out", str(out))
    assert result.exit_code == 1, result.output
    assert "1 done" in result.output and "1 failed" in result.output and jobs[0].job_id in result.output
    assert (out / "_failures" / f"{jobs[0].job_id}.json").is_file()
    assert TrainingJobs().is_finished(out, jobs[1]) and not TrainingJobs().is_finished(out, jobs[0])


def test_the_one_job_shortcut_trains_into_its_folder(tmp_path):
    out = tmp_path / "marl"
    args = ["train", "--stage", "1", "--method", "marl", "--algo", "maa2c", "--seed", "2", "--steps", "30",
            "--episode-s", "20", "--warmup-s", "10", "--out", str(out)]
    result = _cli(*args)
    assert result.exit_code == 0, result.output
    assert (out / "policy.pt").is_file() and (out / "stage1.pt").is_file()
    curves = pd.read_parquet(out / "training.parquet")
    assert set(curves.algorithm) == {"maa2c"} and set(curves.seed) == {2}
    again = _cli(*args)
    assert again.exit_code == 0 and "1 already finished" in again.output


def test_the_ci_shipped_matrix_publishes_each_policy(tmp_path):
    result = _cli("train", str(TRAIN_EXPERIMENTS / "shipped-ci.yaml"), "--jobs", "2", "--out", str(tmp_path / "t"),
                  cwd=tmp_path)
    assert result.exit_code == 0, result.output
    published = tmp_path / "training" / "shipped-ci-policies"
    jobs = expand_training(load_training_matrix(TRAIN_EXPERIMENTS / "shipped-ci.yaml"), trustmarl_cli.__version__)
    for job in jobs:
        source = job_dir(tmp_path / "t", job) / "policy.pt"
        assert (published / job.method / "policy.pt").read_bytes() == source.read_bytes()


def test_the_ci_figure4_matrix_trains_five_lines_that_the_report_draws(tmp_path):
    out = tmp_path / "figure4-ci"
    result = _cli("train", str(TRAIN_EXPERIMENTS / "figure4-ci.yaml"), "--jobs", "2", "--out", str(out))
    assert result.exit_code == 0, result.output
    assert "5 trainings: 5 done" in result.output
    report = _cli("report", str(out), "--out", str(tmp_path / "report"))
    assert report.exit_code == 0, report.output
    curves = pd.read_csv(tmp_path / "report" / "training_curves.csv")
    assert set(zip(curves.method, curves.algorithm)) == {(line.method, line.algorithm) for line in
                                                         load_training_matrix(TRAIN_EXPERIMENTS / "figure4-ci.yaml")
                                                         .expanded_lines()}


def test_figure4_falls_back_to_each_line_s_own_reward_for_curves_without_a_common_return():
    from trustmarl_cli.report.stats import training_reward_column

    frame = pd.DataFrame({"episode_reward": [-1.0, -2.0], "common_return": [-1.5, float("nan")]})
    assert training_reward_column(frame) == "episode_reward"  # one row without it: not comparable
    assert training_reward_column(frame.fillna(-3.0)) == "common_return"
    assert training_reward_column(frame.drop(columns="common_return")) == "episode_reward"


def test_a_killed_training_s_temporaries_go_and_nothing_else_in_its_folder(tmp_path):
    from trustmarl_cli.files import temp_prefix

    job = expand_training(load_training_matrix(TRAIN_EXPERIMENTS / "shipped-ci.yaml"), trustmarl_cli.__version__)[0]
    kind = TrainingJobs(single_folder=True)  # trains into e.g. policies/<method>/, which holds other files
    temps = [tmp_path / f"{temp_prefix(tmp_path / name)}{'0' * 32}.tmp" for name in ("policy.pt", "stage3.pt",
                                                                                     "job.json")]
    for path in [*temps, tmp_path / ".gitkeep", tmp_path / "README.md"]:
        path.write_text("x")
    kind.remove_partial_files(tmp_path, job)
    assert not any(path.exists() for path in temps)
    assert (tmp_path / ".gitkeep").exists() and (tmp_path / "README.md").exists()
