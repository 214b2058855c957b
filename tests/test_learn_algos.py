"""Tiny training runs of every learner on the toy environment (tests/learn_toy.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from learn_toy import TOY_CONFIG, TOY_LAYOUT, evaluate, run_episode

from trustmarl_cli.learn.algos import ALGORITHMS, build_learner


@pytest.fixture(autouse=True)
def one_thread():
    torch.set_num_threads(1)


@pytest.mark.parametrize("algo", sorted(ALGORITHMS))
def test_tiny_training_run_keeps_losses_finite(algo):
    learner = build_learner(algo, TOY_LAYOUT, TOY_CONFIG, seed=0)
    learner.last_stats = {}
    for episode in range(5):  # 300 decision steps
        run_episode(learner, env_seed=episode, train=True)
    assert learner.env_steps == 300
    assert learner.updates > 0
    assert learner.last_stats, "no update produced statistics"
    assert all(math.isfinite(v) for v in learner.last_stats.values()), learner.last_stats


def test_masac_improves_the_return():
    learner = build_learner("masac", TOY_LAYOUT, TOY_CONFIG, seed=0)
    before = evaluate(learner)
    for episode in range(8):
        run_episode(learner, env_seed=episode, train=True)
    after = evaluate(learner)
    # Untrained: about -1.0 per agent-step; an agent that reaches 20 m/s and leaves lane 0 earns ~ -0.2.
    assert after > before + 0.25, (before, after)


def test_masac_alpha_tuning_moves_both_temperatures():
    learner = build_learner("masac", TOY_LAYOUT, TOY_CONFIG, seed=0)
    start = learner.log_alpha.detach().clone()
    for episode in range(3):
        run_episode(learner, env_seed=episode, train=True)
    assert np.all(np.abs((learner.log_alpha.detach() - start).numpy()) > 1e-3)


def test_on_policy_learners_update_once_per_their_own_rollout():
    # 300 decision steps: MAPPO updates once per rollout_steps (60), MAA2C once per a2c_rollout_steps,
    # its n-step horizon (Mnih 2016), so it gets several times MAPPO's rollouts.
    counts = {}
    for algo in ("mappo", "maa2c"):
        learner = build_learner(algo, TOY_LAYOUT, TOY_CONFIG, seed=0)
        for episode in range(5):
            run_episode(learner, env_seed=episode, train=True)
        counts[algo] = learner.updates
    assert counts["mappo"] == 300 // TOY_CONFIG.rollout_steps
    assert counts["maa2c"] == 300 // TOY_CONFIG.a2c_rollout_steps
