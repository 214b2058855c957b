"""The learned methods end to end on the tiny network: environment, training, checkpoints, episodes (issue 8)."""

from __future__ import annotations

import hashlib
import warnings
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from pettingzoo.test import parallel_api_test
from test_episode import TINY, _job
from typer.testing import CliRunner

from trustmarl_cli.cli import app
from trustmarl_cli.control import LEARNED
from trustmarl_cli.learn.observation import OBSERVATION_LAYOUT
from trustmarl_cli.spec.training import LearnerOverrides, TrainingEpisodeSpec, TrainJobSpec
from trustmarl_cli.train.curriculum import TrainingRun, train
from trustmarl_cli.train.env import ArrayEnv, MergingParallelEnv

SMALL = LearnerOverrides(warmup_steps=20, batch_size=16, updates_per_step=0.5, rollout_steps=40, replay_capacity=5_000)
TINY_TRAINING = TrainingEpisodeSpec(mainline_length_m=TINY.mainline_length_m, merge_position_m=TINY.merge_position_m,
                                    warmup_s=20.0, duration_s=40.0, decision_interval_s=0.5)


def tiny_run(out: Path, method: str, *, algorithm: str = "masac", seed: int = 0, steps: int = 150) -> TrainingRun:
    """A stage-1 training of a few decisions on the tiny network, in `out`."""
    job = TrainJobSpec(method=method, algorithm=algorithm, seed=seed, stage="1", steps=steps, episode=TINY_TRAINING,
                       learner=SMALL, code_version="test")
    return TrainingRun(job, out)


def _env_job(method="trust-marl", penetration=70.0):
    return _job(method=method, penetration=penetration, density=1200, warmup_s=30, duration_s=40, max_drain_s=0,
                policy_decision_interval_s=0.5)


def test_env_passes_the_pettingzoo_parallel_api_test():
    env = MergingParallelEnv(_env_job())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # agents that enter mid-episode make the test warn, by design
        parallel_api_test(env, num_cycles=1000)
    env.close()


def test_env_observations_masks_rewards_and_agents_that_come_and_go():
    env = ArrayEnv(_env_job())
    decision = env.reset()
    seen, steps = set(), 0
    while decision.slots.size:
        assert decision.obs.shape == (decision.slots.size, OBSERVATION_LAYOUT.dim)
        assert decision.mask[:, 0].all() and np.isfinite(decision.obs).all()
        assert (decision.reward <= 0).all()  # Eqs 8-11 are penalties
        on_accel_lane = decision.obs[:, 7] == 1.0  # ego feature "still to merge"
        assert not decision.mask[on_accel_lane, 2].any()  # no right turn off the acceleration lane
        seen |= set(decision.slots.tolist())
        rng = np.random.default_rng(steps)
        lateral = np.where(decision.mask[:, 1] & (rng.random(decision.slots.size) < 0.1), 1, 0)
        decision = env.step(lateral, rng.uniform(-1.5, 1.5, decision.slots.size))
        steps += 1
    env.close()
    tables = env.tables()
    assert len(seen) > 5 and steps > 50
    vehicles = tables["vehicles"].to_pandas()
    assert (vehicles.vtype == "cav").sum() > 0  # the episode's ordinary metric tables, from the same stepper


@pytest.fixture(scope="module")
def tiny_policies(tmp_path_factory):
    """A policy per learned method, trained for a few hundred decision steps on the tiny network."""
    root = tmp_path_factory.mktemp("policies")
    out = {}
    for method in LEARNED:
        spec = tiny_run(root / method, method, seed=3)
        train(spec)
        out[method] = root / method / "policy.pt"
    return out


def test_training_writes_checkpoints_curves_and_finite_losses(tiny_policies):
    curves = pq.read_table(tiny_policies["trust-marl"].parent / "training.parquet").to_pandas()
    assert len(curves) >= 1 and (curves.env_steps > 0).all()
    losses = [c for c in curves.columns if c.endswith("_loss")]
    assert losses and np.isfinite(curves[losses].to_numpy()).all()
    assert curves.shield_share.between(0.0, 1.0).all()  # share of decisions SUMO or a game overrode (issue 16)
    safety = curves[["n_collisions", "n_teleports", "n_emergency_brakings"]]  # per episode (issue 16, item 6)
    assert (safety >= 0).all().all()
    assert (tiny_policies["trust-marl"].parent / "stage1.pt").is_file()
    # trust-marl's own reward is the common return every line is also scored by (Figure 4, issue 16 item 9)
    assert np.allclose(curves.common_return, curves.episode_reward)
    assert (curves.samples_per_transition > 0).all()  # gradient updates x batch / stored transitions


def test_every_line_is_also_scored_by_the_common_return(tiny_policies):
    curves = pq.read_table(tiny_policies["noncoop-marl"].parent / "training.parquet").to_pandas()
    assert np.isfinite(curves.common_return).all()
    assert not np.allclose(curves.common_return, curves.episode_reward)  # its own reward is R^self only


@pytest.mark.parametrize("algo", ["maddpg", "mappo", "maa2c"])
def test_every_learner_trains_on_sumo(tmp_path, algo):
    spec = tiny_run(tmp_path, "marl", algorithm=algo, seed=1)
    train(spec)
    curves = pq.read_table(tmp_path / "training.parquet").to_pandas()
    assert (curves.algorithm == algo).all() and np.isfinite(curves.episode_reward).all()


def test_same_seed_and_steps_give_the_same_checkpoint_even_after_an_interruption(tmp_path):
    def digest(path: Path) -> str:
        return hashlib.sha256(path.read_bytes()).hexdigest()

    whole = tiny_run(tmp_path / "whole", "marl", seed=5, steps=100)
    train(whole)
    # The same training stopped (as by Ctrl-C) after its first episode, then resumed by the same command.
    resumed = tiny_run(tmp_path / "parts", "marl", seed=5, steps=100)

    def stop(row):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(resumed, on_episode=stop)
    assert not (tmp_path / "parts" / "stage1.pt").exists()
    train(resumed)
    assert digest(tmp_path / "whole" / "policy.pt") == digest(tmp_path / "parts" / "policy.pt")


def _matrix(tmp_path: Path, methods, policies: dict | None = None) -> Path:
    lines = [f"name: m\nmethods: [{', '.join(methods)}]\npenetrations: [70]\ndensities: [900]\nseeds: [0]\n",
             "scenario: {warmup_s: 30, duration_s: 60, max_drain_s: 60, "
             "geometry: {mainline_length_m: 1500, merge_position_m: 600, ramp_length_m: 300}}\n"]
    if policies:
        lines.append("policies: {" + ", ".join(f"{m}: {p}" for m, p in policies.items()) + "}\n")
    path = tmp_path / "m.yaml"
    path.write_text("".join(lines))
    return path


def test_each_learned_method_runs_an_episode_from_its_checkpoint(tmp_path, tiny_policies):
    matrix = _matrix(tmp_path, LEARNED, {m: str(p) for m, p in tiny_policies.items()})
    result = CliRunner().invoke(app, ["run", str(matrix), "--out", str(tmp_path / "out"), "--jobs", "1"])
    assert result.exit_code == 0, result.output
    episodes = pq.read_table(tmp_path / "out" / "episodes").to_pandas()
    assert sorted(episodes.method.astype(str)) == sorted(LEARNED)
    assert (episodes.n_vehicles_cav > 0).all() and (episodes.n_teleports == 0).all()
    assert episodes.shield_share.between(0.0, 1.0).all()  # defined for every learned method (issue 16)


def test_the_checkpoint_hash_is_part_of_the_job_id(tmp_path, tiny_policies):
    from trustmarl_cli.plan import expand_matrix
    from trustmarl_cli.run.inputs import resolve_policies
    from trustmarl_cli.spec.load import load_matrix

    def job_for(policy: Path):
        spec = load_matrix(_matrix(tmp_path, ["marl"], {"marl": str(policy)}))
        return expand_matrix(spec, "t", known_methods=LEARNED, policies=resolve_policies(spec.methods, spec.policies))[0]

    original = job_for(tiny_policies["marl"])
    moved = tmp_path / "moved.pt"
    moved.write_bytes(tiny_policies["marl"].read_bytes())
    assert original.policy.sha256 == hashlib.sha256(moved.read_bytes()).hexdigest()
    assert job_for(moved).job_id == original.job_id  # the same policy elsewhere: the same job
    retrained = tmp_path / "retrained"
    train(tiny_run(retrained, "marl", seed=4, steps=40))
    assert job_for(retrained / "policy.pt").job_id != original.job_id  # another policy: another job


@pytest.mark.parametrize("damage", ["missing", "corrupted", "other method", "other layout"])
def test_bad_checkpoints_are_one_line_errors_before_any_job(tmp_path, tiny_policies, damage):
    bad = tmp_path / "bad.pt"
    if damage == "corrupted":
        bad.write_bytes(tiny_policies["marl"].read_bytes()[:200])
    elif damage == "other method":
        bad.write_bytes(tiny_policies["noncoop-marl"].read_bytes())
    elif damage == "other layout":
        from trustmarl_cli.learn.algos import build_learner
        from trustmarl_cli.learn.checkpoint import save_checkpoint
        from trustmarl_cli.learn.config import ObservationLayout

        save_checkpoint(bad, build_learner("masac", ObservationLayout(blocks=(("ego", 5),))), method="marl")
    matrix = _matrix(tmp_path, ["marl"], {"marl": str(bad)})
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["run", str(matrix), "--out", str(out)])
    assert result.exit_code == 6, result.output
    message = result.stderr.strip()
    assert len(message.splitlines()) == 1 and str(bad) in message
    assert not out.exists()
