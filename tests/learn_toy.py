"""A toy multi-agent environment for the learners' tests: agents come and go, act with hybrid
actions (lateral keep/left/right under a mask, acceleration in the config's [lo, hi]).

Three lanes; lane 0 is an entry lane that costs 0.5 per step and can only be left (left from
0 and 1, right only from 2: the corridor's mask). Reward per step: -|v - 20| / 10 - 0.5 [lane 0].
An agent lives 15-29 steps, then its task ends (terminal); agents alive when the 60-step episode
ends are truncated. A masked action raises, so the tests also check that the mask is obeyed.
"""

from __future__ import annotations

import numpy as np

from trustmarl_cli.learn.config import LearnerConfig, ObservationLayout
from trustmarl_cli.learn.observation import critic_neighbours
from trustmarl_cli.learn.replay import AgentSteps
from trustmarl_cli.learn.window import ObservationWindows

TOY_LAYOUT = ObservationLayout(blocks=(("speed", 1), ("lane", 3), ("age", 1)), version="toy")
TOY_CONFIG = LearnerConfig(hidden=32, history_k=4, batch_size=64, warmup_steps=60, updates_per_step=1.0,
                           lr=1e-3, rollout_steps=60, max_neighbours=4, replay_capacity=20_000)
EPISODE_STEPS = 60
TARGET_SPEED = 20.0  # [m/s]
DT = 2.0  # speed change per unit acceleration and step [s]
MAX_AGENTS = 10


class ToyEnv:
    def __init__(self, seed: int):
        self.rng = np.random.default_rng(seed)
        self.t = 0
        self.next_key = 0
        self.key = np.empty(0, dtype=np.int64)
        self.v = np.empty(0)
        self.x = np.empty(0)
        self.lane = np.empty(0, dtype=np.int64)
        self.age = np.empty(0, dtype=np.int64)
        self.life = np.empty(0, dtype=np.int64)
        self._spawn()

    def _spawn(self) -> None:
        n = min(int(self.rng.poisson(1.0)) + (self.key.size == 0), MAX_AGENTS - self.key.size)
        if n <= 0:
            return
        self.key = np.concatenate([self.key, self.next_key + np.arange(n)])
        self.next_key += n
        self.v = np.concatenate([self.v, self.rng.uniform(5.0, 35.0, n)])
        self.x = np.concatenate([self.x, self.rng.uniform(0.0, 300.0, n)])
        self.lane = np.concatenate([self.lane, self.rng.integers(0, 2, n)])
        self.age = np.concatenate([self.age, np.zeros(n, dtype=np.int64)])
        self.life = np.concatenate([self.life, self.rng.integers(15, 30, n)])

    def observe(self):
        obs = np.zeros((self.key.size, TOY_LAYOUT.dim), dtype=np.float32)
        obs[:, 0] = (self.v - TARGET_SPEED) / 10.0
        obs[np.arange(self.key.size), 1 + self.lane] = 1.0
        obs[:, 4] = self.age / 30.0
        mask = np.stack([np.ones(self.key.size, bool), self.lane < 2, self.lane == 2], axis=1)
        return obs, mask, critic_neighbours(self.x, 100.0, TOY_CONFIG.max_neighbours)

    def step(self, lateral: np.ndarray, accel: np.ndarray):
        """Returns (reward, done, episode_over); afterwards the agent set has changed."""
        _, mask, _ = self.observe()
        if not mask[np.arange(lateral.size), lateral].all():
            raise AssertionError("a masked lateral action was taken")
        self.lane = self.lane + np.where(lateral == 1, 1, np.where(lateral == 2, -1, 0))
        self.v = np.clip(self.v + DT * accel, 0.0, 40.0)
        self.x = self.x + 0.1 * self.v
        reward = -np.abs(self.v - TARGET_SPEED) / 10.0 - 0.5 * (self.lane == 0)
        self.age += 1
        done = self.age >= self.life
        self.t += 1
        keep = ~done
        for name in ("key", "v", "x", "lane", "age", "life"):
            setattr(self, name, getattr(self, name)[keep])
        self._spawn()
        return reward, done, self.t >= EPISODE_STEPS


def run_episode(learner, env_seed: int, *, train: bool, deterministic: bool = False) -> float:
    """One toy episode; returns the mean reward per agent-step. Agents act on their k-step windows,
    as the trainer's agents do (`learn.window.ObservationWindows`)."""
    env = ToyEnv(env_seed)
    windows = ObservationWindows(learner.config.history_k, TOY_LAYOUT.dim)
    total, count = 0.0, 0
    while True:
        obs, mask, neighbours = env.observe()
        keys = env.key.tolist()
        window, valid = windows.push(keys, obs)
        lateral, accel, extras = learner.act(window, mask, valid, deterministic=deterministic)
        reward, done, over = env.step(lateral, accel)
        total += float(reward.sum())
        count += reward.size
        if train:
            learner.store(AgentSteps(keys=keys, obs=obs, mask=mask, lateral=lateral, accel=accel,
                                     raw_accel=extras["raw_accel"], reward=reward, done=done, neighbours=neighbours))
            while learner.ready():
                stats = learner.update()
                learner.last_stats = stats
        if over:
            if train:
                learner.end_episode()
            return total / max(count, 1)


def evaluate(learner, seeds=(1000, 1001, 1002)) -> float:
    return float(np.mean([run_episode(learner, s, train=False, deterministic=True) for s in seeds]))
