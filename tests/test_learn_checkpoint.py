"""Checkpoints: round trip, one-line errors for bad files, identical checkpoints from one seed,
and an interrupted training that resumes bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from learn_toy import TOY_CONFIG, TOY_LAYOUT, run_episode

from trustmarl_cli.errors import CheckpointError
from trustmarl_cli.learn.algos import build_learner
from trustmarl_cli.learn.checkpoint import (
    TRAINING,
    checkpoint_hash,
    learner_from_checkpoint,
    load_checkpoint,
    save_checkpoint,
    save_training_state,
)
from trustmarl_cli.learn.config import ObservationLayout
from trustmarl_cli.learn.policy import PolicyRunner
from trustmarl_cli.learn.window import ObservationWindows


@pytest.fixture(autouse=True)
def one_thread():
    torch.set_num_threads(1)


def _trained(algo="masac", episodes=2, seed=0):
    learner = build_learner(algo, TOY_LAYOUT, TOY_CONFIG, seed=seed)
    for episode in range(episodes):
        run_episode(learner, env_seed=episode, train=True)
    return learner


def test_round_trip_and_policy_runner(tmp_path):
    learner = _trained()
    path = tmp_path / "p.pt"
    digest = save_checkpoint(path, learner, method="marl", stage="2")
    assert digest == checkpoint_hash(path) and len(digest) == 64
    ckpt = load_checkpoint(path, expect_method="marl", expect_layout=TOY_LAYOUT)
    assert (ckpt.spec.algorithm, ckpt.spec.stage, ckpt.spec.env_steps) == ("masac", "2", 120)
    assert ckpt.spec.updates == learner.updates and ckpt.spec.config == TOY_CONFIG
    again = learner_from_checkpoint(ckpt)
    for a, b in zip(learner.actor.state_dict().values(), again.actor.state_dict().values()):
        assert torch.equal(a, b)

    # The runner (numpy) equals the learner's deterministic act on the same sliding windows, also once
    # the windows are full and slide (k = 4 here), and for a slot that left and came back (a fresh window).
    runner = PolicyRunner.from_checkpoint(path, expect_method="marl", expect_layout=TOY_LAYOUT)
    assert runner.history_k == TOY_CONFIG.history_k
    runner.reset()
    windows = ObservationWindows(TOY_CONFIG.history_k, TOY_LAYOUT.dim)
    rng = np.random.default_rng(0)
    calls = [[4, 1, 7]] * 6 + [[1]] + [[4, 1]] * 2
    for slots in calls:
        obs = rng.normal(size=(len(slots), TOY_LAYOUT.dim)).astype(np.float32)
        mask = np.ones((len(slots), 3), bool)
        lat, acc = runner.act(slots, obs, mask)
        window, valid = windows.push(slots, obs)
        lat2, acc2, _ = learner.act(window, mask, valid, deterministic=True)
        assert np.array_equal(lat, lat2) and np.allclose(acc, acc2, atol=1e-5)
    assert valid.sum(1).tolist() == [2, 4]  # slot 4's window restarted when it came back


@pytest.mark.parametrize("algo", ["masac", "mappo"])
def test_same_seed_same_steps_same_checkpoint(tmp_path, algo):
    digests = [save_checkpoint(tmp_path / f"{algo}{i}.pt", _trained(algo), method="m") for i in range(2)]
    assert digests[0] == digests[1]
    assert digests[0] != save_checkpoint(tmp_path / "other.pt", _trained(algo, seed=1), method="m")


@pytest.mark.parametrize("algo", ["masac", "maddpg", "mappo"])
def test_interrupted_training_resumes_bit_for_bit(tmp_path, algo):
    straight = _trained(algo, episodes=3)
    first = _trained(algo, episodes=2)
    save_training_state(tmp_path / "train.pt", first, method="m")
    resumed = learner_from_checkpoint(load_checkpoint(tmp_path / "train.pt", kind=TRAINING))
    run_episode(resumed, env_seed=2, train=True)
    assert save_checkpoint(tmp_path / "a.pt", straight, method="m") == save_checkpoint(
        tmp_path / "b.pt", resumed, method="m")


def test_bad_checkpoints_get_one_line_errors(tmp_path):
    good = tmp_path / "good.pt"
    save_checkpoint(good, build_learner("maddpg", TOY_LAYOUT, TOY_CONFIG, seed=0), method="marl")
    corrupted = tmp_path / "corrupted.pt"
    corrupted.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    garbage = tmp_path / "garbage.pt"
    garbage.write_text("not a checkpoint\n")
    other_layout = ObservationLayout(blocks=(("speed", 1), ("lane", 3), ("age", 1)), version="toy2")
    cases = [
        (lambda: load_checkpoint(tmp_path / "missing.pt"), "missing.pt", "no such file"),
        (lambda: load_checkpoint(corrupted), "corrupted.pt", "unreadable or corrupted"),
        (lambda: load_checkpoint(garbage), "garbage.pt", "unreadable or corrupted"),
        (lambda: load_checkpoint(good, expect_layout=other_layout), "good.pt", "observation layout"),
        (lambda: load_checkpoint(good, expect_method="trust-marl"), "good.pt", "method 'marl', not 'trust-marl'"),
        (lambda: load_checkpoint(good, expect_algorithm="masac"), "good.pt", "algorithm 'maddpg', not 'masac'"),
        (lambda: load_checkpoint(good, kind=TRAINING), "good.pt", "policy checkpoint"),
        (lambda: PolicyRunner.from_checkpoint(good, expect_method="noncoop-marl"), "good.pt", "noncoop-marl"),
    ]
    for call, name, words in cases:
        with pytest.raises(CheckpointError) as info:
            call()
        message = str(info.value)
        assert name in message and words in message and "\n" not in message, message
