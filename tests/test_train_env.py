"""The PettingZoo env keeps PettingZoo's seed conventions, one libsumo simulation per process (issue 15, item 6).

PettingZoo's `parallel_seed_test` steps two envs of one factory alternately; libsumo runs one simulation per
process, so here each env runs in its own spawned process (`ProcessEnv`) and the test itself runs unchanged.
Episodes are the tiny network's 70 s (30 s warm-up, 0.5 s decisions): well under a second each.
"""

from __future__ import annotations

import multiprocessing

import pytest
from gymnasium.utils.env_checker import data_equivalence
from pettingzoo.test import parallel_seed_test
from test_episode import _job

from trustmarl_cli.episode import loop
from trustmarl_cli.errors import SimulationError
from trustmarl_cli.train.env import ArrayEnv, MergingParallelEnv


def _env_job(seed=0):
    return _job(method="trust-marl", penetration=70.0, density=1200, seed=seed, warmup_s=30, duration_s=40,
                max_drain_s=0, policy_decision_interval_s=0.5)


def _serve(conn, job) -> None:
    """The child's side of `ProcessEnv`: one MergingParallelEnv, driven by (method, args) messages."""
    try:
        env = MergingParallelEnv(job)
    except Exception as exc:  # noqa: BLE001 - the parent raises it with the child's message
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
        return
    conn.send(("ok", (env.possible_agents, env.observation_space(None), env.action_space(None))))
    while True:
        name, args = conn.recv()
        try:
            if name == "reset":
                obs, infos = env.reset(seed=args[0])
                conn.send(("ok", (obs, infos, env.agents, env.possible_agents)))
            elif name == "step":
                conn.send(("ok", (env.step(args[0]), env.agents)))
            else:
                env.close()
                conn.send(("ok", None))
                return
        except Exception as exc:  # noqa: BLE001 - the parent raises it with the child's message
            conn.send(("error", f"{type(exc).__name__}: {exc}"))


class ProcessEnv:
    """A MergingParallelEnv in its own spawned process, so several can be live at once (one simulation each).

    The spaces are the parent's copies of the env's spaces, so seeding and sampling them works as in-process.
    """

    def __init__(self, job):
        context = multiprocessing.get_context("spawn")
        self._conn, child = context.Pipe()
        self._process = context.Process(target=_serve, args=(child, job), daemon=True)
        self._process.start()
        child.close()
        self.possible_agents, self._observation_space, self._action_space = self._reply()
        self.agents: list[str] = []

    def _reply(self):
        status, value = self._conn.recv()
        if status != "ok":
            raise RuntimeError(f"env process: {value}")
        return value

    def observation_space(self, agent):
        return self._observation_space

    def action_space(self, agent):
        return self._action_space

    def reset(self, seed=None, options=None):
        self._conn.send(("reset", (seed,)))
        obs, infos, self.agents, self.possible_agents = self._reply()
        return obs, infos

    def step(self, actions):
        self._conn.send(("step", (actions,)))
        result, self.agents = self._reply()
        return result

    def close(self):
        if self._process.is_alive():
            self._conn.send(("close", ()))
            self._reply()
        self._process.join(timeout=30)


def _lockstep(env1, env2, seed1: int, seed2: int) -> tuple[list, list]:
    """Both envs' whole episodes, stepped alternately with actions from identically seeded action spaces."""
    trajectories = ([env1.reset(seed=seed1)], [env2.reset(seed=seed2)])
    for env in (env1, env2):
        env.action_space(None).seed(42)
    while env1.agents or env2.agents:
        for env, trajectory in zip((env1, env2), trajectories):
            if env.agents:
                assert set(env.agents) <= set(env.possible_agents)
                actions = {agent: env.action_space(agent).sample() for agent in env.agents}
                trajectory.append((actions, env.step(actions)))
    return trajectories


def test_pettingzoo_seed_test_passes_with_each_env_in_its_own_process():
    parallel_seed_test(lambda: ProcessEnv(_env_job()), num_cycles=500)


def test_same_seed_same_whole_trajectory_another_seed_other_traffic():
    env1, env2 = ProcessEnv(_env_job()), ProcessEnv(_env_job())
    try:
        first, second = _lockstep(env1, env2, 42, 42)
        assert len(first) > 50  # decision steps of the episode
        assert data_equivalence(first, second)  # observations, rewards, ends and infos, bit for bit
        first_agents = env1.possible_agents
        first, other = _lockstep(env1, env2, 42, 43)
        assert not data_equivalence(first, other)
        assert env1.possible_agents == first_agents and env2.possible_agents != first_agents
    finally:
        env1.close()
        env2.close()


def test_reset_seed_replaces_the_job_seed_and_none_keeps_it():
    env = MergingParallelEnv(_env_job(seed=0))
    try:
        obs1 = env.reset(seed=1)
        assert env._env.job == _env_job(seed=1) and env._env.job.job_id == _env_job(seed=1).job_id
        assert env.possible_agents == MergingParallelEnv(_env_job(seed=1)).possible_agents
        obs2 = env.reset(seed=2)
        assert env.possible_agents == MergingParallelEnv(_env_job(seed=2)).possible_agents
        assert env.possible_agents != MergingParallelEnv(_env_job(seed=1)).possible_agents
        assert not data_equivalence(obs1, obs2)  # other traffic from the first observation on
        assert data_equivalence(env.reset(), obs2) and env._env.job.seed == 2  # None: no reseed
        assert data_equivalence(env.reset(seed=1), obs1)
        with pytest.raises(ValueError, match="seed"):
            env.reset(seed=-1)
    finally:
        env.close()


def test_array_env_reset_without_a_seed_runs_the_jobs_own_seed():
    """The trainer's way: one ArrayEnv per episode, the episode seed in its JobSpec, `reset()` with no seed."""
    job = _env_job(seed=5)
    env = ArrayEnv(job)
    own = vars(env.reset())  # the Decision's arrays, by field
    env.close()
    assert env.job is job
    reseeded = ArrayEnv(_env_job(seed=0))
    try:
        assert data_equivalence(vars(reseeded.reset(seed=5)), own)
        assert not data_equivalence(vars(reseeded.reset(seed=6)), own)
    finally:
        reseeded.close()


def _rollout(env, seed: int, between=None) -> list:
    """One whole episode with seeded sampled actions; `between()` runs once, after the fifth step."""
    trajectory = [env.reset(seed=seed)]
    env.action_space(None).seed(7)
    while env.agents:
        trajectory.append(env.step({agent: env.action_space(agent).sample() for agent in env.agents}))
        if between is not None and len(trajectory) == 6:
            between()
    return trajectory


def test_a_second_live_simulation_is_a_one_line_error_and_leaves_the_first_alone():
    env = MergingParallelEnv(_env_job())
    reference = _rollout(env, 3)
    env.close()
    second = MergingParallelEnv(_env_job())
    refused = []

    def start_second():
        with pytest.raises(SimulationError, match="one simulation per process") as error:
            second.reset(seed=3)
        refused.append(str(error.value))

    try:
        disturbed = _rollout(env, 3, between=start_second)
    finally:
        env.close()
    assert refused and "\n" not in refused[0] and "subprocess" in refused[0]
    assert data_equivalence(disturbed, reference)  # the first env's simulation was not taken over
    try:
        assert data_equivalence(second.reset(seed=3), reference[0])  # free again once the first closed
    finally:
        second.close()


def test_the_simulation_is_free_again_after_an_episode_fails(monkeypatch):
    job = _env_job()
    with pytest.raises(RuntimeError, match="mid-episode"):
        with loop.OpenEpisode(job):
            raise RuntimeError("mid-episode")
    with monkeypatch.context() as patched:
        def broken_stepper(*args, **kwargs):
            raise RuntimeError("stepper")

        patched.setattr(loop, "EpisodeStepper", broken_stepper)
        with pytest.raises(RuntimeError, match="stepper"):
            loop.OpenEpisode(job).__enter__()  # SUMO started, then the set-up failed
    with loop.OpenEpisode(job) as episode:  # a leaked simulation would refuse this start
        assert episode.stepper.advance()
