"""Benchmark: learner updates per second on synthetic data, and PolicyRunner inference per step.

Defaults (LearnerConfig): batch 64, window k = 10, hidden 64, M = 8 neighbours; 30 agents per
decision step, one torch thread. Off-policy: seconds per gradient update. On-policy: one
rollout (rollout_length x 30 agent transitions: 128 steps for MAPPO, 16 for MAA2C) per update, all its epochs and minibatches.

    PYTHONPATH=. .venv/bin/python bench/train.py
    PYTHONPATH=. .venv/bin/python bench/train.py --updates 20 --threads 2
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from trustmarl_cli.spec.training import TrainingEpisodeSpec

from trustmarl_cli.learn.algos import ALGORITHMS, build_learner
from trustmarl_cli.learn.checkpoint import save_checkpoint
from trustmarl_cli.learn.config import LearnerConfig
from trustmarl_cli.learn.observation import OBSERVATION_LAYOUT, critic_neighbours
from trustmarl_cli.learn.policy import PolicyRunner
from trustmarl_cli.learn.replay import AgentSteps
from trustmarl_cli.spec.models import POLICY_ARITHMETIC

N_AGENTS = 30


def fill(learner, steps: int, rng: np.random.Generator) -> None:
    """Synthetic decision steps of N_AGENTS agents on a 3 km road (no update is run)."""
    dim, x = OBSERVATION_LAYOUT.dim, rng.uniform(0, 3000, N_AGENTS)
    for _ in range(steps):
        obs = rng.normal(size=(N_AGENTS, dim)).astype(np.float32)
        mask = np.ones((N_AGENTS, 3), bool)
        mask[:, 2] = rng.random(N_AGENTS) < 0.5
        learner.buffer.add(AgentSteps(
            keys=list(range(N_AGENTS)), obs=obs, mask=mask, lateral=np.zeros(N_AGENTS, np.int64),
            accel=rng.uniform(-1, 1, N_AGENTS).astype(np.float32), raw_accel=rng.normal(size=N_AGENTS).astype(np.float32),
            reward=rng.normal(size=N_AGENTS).astype(np.float32), done=rng.random(N_AGENTS) < 0.01,
            neighbours=critic_neighbours(x, 100.0, learner.config.max_neighbours)))


def bench_updates(algo: str, updates: int) -> float:
    learner = build_learner(algo, OBSERVATION_LAYOUT, LearnerConfig(), seed=0)
    rng = np.random.default_rng(0)
    if learner.off_policy:
        fill(learner, 300, rng)
        learner.update_on(learner.buffer.sample(64, 10, learner.rng))  # warm
        start = time.perf_counter()
        for _ in range(updates):
            learner.update_on(learner.buffer.sample(64, 10, learner.rng))
        return (time.perf_counter() - start) / updates
    fill(learner, learner.rollout_length, rng)
    start = time.perf_counter()
    learner.update_on(learner.buffer)
    return time.perf_counter() - start


def bench_inference(steps: int, arithmetic: str = "blas") -> float:
    learner = build_learner("masac", OBSERVATION_LAYOUT, LearnerConfig(), seed=0)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "p.pt"
        save_checkpoint(path, learner, method="bench")
        runner = PolicyRunner.from_checkpoint(path, threads=1, arithmetic=arithmetic)
    runner.reset(1000)
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(N_AGENTS, OBSERVATION_LAYOUT.dim)).astype(np.float32)
    mask = np.ones((N_AGENTS, 3), bool)
    slots = np.arange(N_AGENTS)
    for _ in range(50):
        runner.act(slots, obs, mask)
    start = time.perf_counter()
    for _ in range(steps):
        runner.act(slots, obs, mask)
    return (time.perf_counter() - start) / steps


def bench_environment(episodes: int, with_updates: bool) -> tuple[float, int, int, float]:
    """Decision steps per second of SUMO training episodes (trust-marl, stage 4 cells, TrainingEpisodeSpec's
    1 s decisions), acting with MASAC, with or without its gradient updates; returns
    (steps/s, steps, updates, wall seconds)."""
    from trustmarl_cli.learn.config import LearnerConfig
    from trustmarl_cli.spec.training import TrainingEpisodeSpec
    from trustmarl_cli.train.curriculum import run_training_episode, episode_cell, _scenario
    from trustmarl_cli.spec.models import JobSpec
    from trustmarl_cli.train.env import ArrayEnv
    import trustmarl_cli

    learner = build_learner("masac", OBSERVATION_LAYOUT, LearnerConfig(warmup_steps=0 if with_updates else 10**9))
    steps = updates = 0
    started = time.perf_counter()
    for episode in range(episodes):
        density, penetration, seed = episode_cell("4", 0, episode)
        job = JobSpec(method="trust-marl", penetration=penetration, density=density, seed=seed,
                      scenario=_scenario(TrainingEpisodeSpec()), code_version=trustmarl_cli.__version__)
        before = learner.env_steps
        stats = run_training_episode(ArrayEnv(job), learner)
        steps += learner.env_steps - before
        updates += int(stats["updates_in_episode"])
    wall = time.perf_counter() - started
    return steps / wall, steps, updates, wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=30, help="off-policy updates timed per algorithm")
    parser.add_argument("--inference-steps", type=int, default=2000)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--env-episodes", type=int, default=1, help="SUMO training episodes per environment run")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    cfg = LearnerConfig()
    print(f"batch {cfg.batch_size}, window {cfg.history_k}, hidden {cfg.hidden}, D {OBSERVATION_LAYOUT.dim}, "
          f"M {cfg.max_neighbours}, {N_AGENTS} agents, {args.threads} thread(s)")
    for algo in ALGORITHMS:
        seconds = bench_updates(algo, args.updates)
        if ALGORITHMS[algo].off_policy:
            print(f"{algo:7s} {seconds * 1e3:7.1f} ms/update   {1 / seconds:6.1f} updates/s")
        else:
            rows = build_learner(algo, OBSERVATION_LAYOUT, cfg, seed=0).rollout_length * N_AGENTS
            print(f"{algo:7s} {seconds * 1e3:7.1f} ms/rollout ({rows} transitions)   {1 / seconds:6.2f} rollouts/s")
    for arithmetic in POLICY_ARITHMETIC:  # scenario.policy_arithmetic
        us = bench_inference(args.inference_steps, arithmetic) * 1e6
        print(f"PolicyRunner, {arithmetic}: {us:.0f} µs per decision step for {N_AGENTS} agents (k-decision window)")
    for with_updates in (False, True):
        rate, steps, updates, wall = bench_environment(args.env_episodes, with_updates)
        label = f"with updates (UTD {LearnerConfig().updates_per_step:g}, {updates} updates)" if with_updates \
            else "acting only"
        simulated_s = steps * TrainingEpisodeSpec().decision_interval_s
        print(f"environment, {label}: {rate:.0f} decision steps/s over {steps} steps (SUMO, 1 s decisions, 3 km, "
              f"stage 4): {simulated_s / wall:.1f} simulated s per wall s, {updates / wall:.1f} gradient updates/s")


if __name__ == "__main__":
    main()
