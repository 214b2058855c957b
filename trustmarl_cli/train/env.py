"""A PettingZoo Parallel environment over the SUMO episode stepper (issue 8, section 1).

One agent per CAV in the network; agents appear as CAVs depart and leave as they
arrive (terminated). It wraps `episode.stepper.EpisodeStepper` through
`episode.loop.OpenEpisode`: the same scenario, demand, drivers, recorder and metric
tables as `trustmarl run`, never a second episode loop.

- Observation: Eq 14 (`learn.observation.build_observations`), trust inputs and
  game recommendation as the method defines them (`control.learned`).
- Action: (lateral index 0 keep / 1 left / 2 right, [acceleration]) within
  [-a_max, a_max] m/s^2; impossible lane changes are masked (`infos[agent]["action_mask"]`)
  and the game or the margins gate the rest (`control.learned.LateralGate`).
- Reward: the stepper's per-CAV rewards of Eqs 7-13, as the method weighs them.
- Decisions every `scenario.policy_decision_interval_s` (10 Hz by default). SUMO's
  safe-speed check stays on (speedMode 31) and collisions are recorded by SUMO
  (`--collision.action warn`): the tables count every one honestly.

`ArrayEnv` is the same episode as arrays for the trainer (no per-agent dicts);
`MergingParallelEnv` is the PettingZoo API on top of it.

`reset(seed)` replaces the job's seed (None keeps it), so one seed is one trajectory. libsumo runs one
simulation per process: while one env's episode is live, another env's reset raises SimulationError
(`sim.session`); run several envs in their own processes, e.g. a subprocess vector env.
"""

from __future__ import annotations

import operator
from contextlib import ExitStack
from dataclasses import dataclass

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv

from trustmarl_cli.control.learned import LEARNED_METHODS, LateralGate, agent_observations, method_rewards
from trustmarl_cli.control.params import EpisodeParams
from trustmarl_cli.learn.config import LearnerConfig
from trustmarl_cli.learn.observation import OBSERVATION_LAYOUT, critic_neighbours, to_lateral_codes
from trustmarl_cli.episode.loop import OpenEpisode, plan_job_demand
from trustmarl_cli.episode.stepper import EpisodeClock
from trustmarl_cli.spec import JobSpec


@dataclass(frozen=True)
class Decision:
    """The agents of one decision step, as arrays in one order (CAVs of the step)."""

    slots: np.ndarray  # fleet slot of each agent (its identity in the episode)
    obs: np.ndarray  # [n, D] float32
    mask: np.ndarray  # [n, 3] bool
    neighbours: np.ndarray  # [n, M] critic neighbours (positions in this order), -1 padding
    reward: np.ndarray  # [n] reward of the step that led here (Eq 7 as the method weighs it)
    game_hint: np.ndarray  # [n] the game's recommended lateral code


class ArrayEnv:
    """The SUMO episode of one job, stepped decision by decision with array actions."""

    def __init__(self, job: JobSpec, max_neighbours: int = 8):
        if job.method not in LEARNED_METHODS:
            raise ValueError(f"method {job.method!r} is not a learned method ({', '.join(LEARNED_METHODS)})")
        self.job = job
        self.method = LEARNED_METHODS[job.method]
        self.max_neighbours = max_neighbours
        self.params: EpisodeParams | None = None  # the episode's, built in `reset`
        self.gate: LateralGate | None = None
        self._stack: ExitStack | None = None
        self.episode: OpenEpisode | None = None
        self._state = None
        self._cav_index = np.zeros(0, dtype=np.int64)
        self.collisions_seen = 0

    # ------------------------------------------------------------------ lifecycle
    def reset(self, seed: int | None = None) -> Decision:
        """Start the job's episode afresh, closing the last one; return its first decision.

        `seed` replaces the job's seed (so its demand, drivers, SUMO's own draws and job_id follow it);
        None keeps the current one (PettingZoo's convention), so a reset without a seed repeats the episode.
        """
        if seed is not None:  # validated as any job's seed (0 to 2**31 - 1); the nested specs are reused as they are
            self.job = JobSpec.model_validate({**dict(self.job), "seed": operator.index(seed)})
        self.close()
        self.params = EpisodeParams.for_scenario(self.job.scenario)  # once per episode: gate and stepper share it
        self.gate = LateralGate(self.method, self.params)
        self._stack = ExitStack()
        self.episode = self._stack.enter_context(
            OpenEpisode(self.job, controller_interval_s=self.job.scenario.policy_decision_interval_s,
                        rewards_every_step=True, params=self.params))
        return self._next_decision()

    def close(self) -> None:
        if self._stack is not None:
            stack, self._stack = self._stack, None
            stack.close()

    def tables(self):
        """The metric tables of the finished episode (after `close`)."""
        return self.episode.tables()

    @property
    def over(self) -> bool:
        return self.episode is None or self.episode.stepper.finished

    # ------------------------------------------------------------------ one decision
    def _next_decision(self) -> Decision:
        stepper = self.episode.stepper
        while stepper.advance():
            state = stepper.observe()
            if state is None:
                continue
            cav_index = np.flatnonzero(state.is_cav)
            if not cav_index.size:
                stepper.apply(None)
                continue
            self._state, self._cav_index = state, cav_index
            return self._decision(state, cav_index)
        self._state, self._cav_index = None, np.zeros(0, dtype=np.int64)
        empty = np.zeros(0, dtype=np.int64)
        return Decision(empty, np.zeros((0, OBSERVATION_LAYOUT.dim), np.float32), np.zeros((0, 3), bool),
                        np.zeros((0, self.max_neighbours), np.int64), np.zeros(0), np.zeros(0))

    def _decision(self, state, cav_index: np.ndarray) -> Decision:
        hint = self.gate.recommend(state, cav_index)
        obs, mask = agent_observations(state, cav_index, self.method, hint, self.params.trust)
        if self.method.cooperative:
            neighbours = critic_neighbours(state.road.x[cav_index], self.params.scan_range_m, self.max_neighbours)
        else:  # independent learners (ref [58]): no neighbour enters the critic
            neighbours = np.full((cav_index.size, self.max_neighbours), -1, dtype=np.int64)
        reward = method_rewards(self.method, state.rewards, cav_index, self.params.trust)
        return Decision(state.slot[cav_index], obs, mask, neighbours, reward, hint)

    def step(self, lateral_idx: np.ndarray, accel: np.ndarray) -> Decision:
        """Apply the agents' actions (in the last Decision's order) and advance to the next decision."""
        state, cav_index = self._state, self._cav_index
        if state is None:
            raise RuntimeError("step() after the episode ended; call reset()")
        actions = self.gate.execute(state, cav_index, to_lateral_codes(np.asarray(lateral_idx)),
                                    np.asarray(accel, dtype=float))
        self.episode.stepper.apply(actions)
        return self._next_decision()


def _cav_names(plan) -> list[str]:
    """The agent of every CAV a demand plan holds, named by its fleet slot."""
    return [f"cav_{slot}" for slot in np.flatnonzero(plan.is_cav)]


class MergingParallelEnv(ParallelEnv):
    """PettingZoo Parallel API over `ArrayEnv`: agents are 'cav_<slot>' and come and go with the CAVs."""

    metadata = {"name": "trustmarl_onramp_v0", "render_modes": []}

    def __init__(self, job: JobSpec):
        self._env = ArrayEnv(job)
        a_max = LearnerConfig().a_max_mps2  # the learners' action bound (docs/decisions/learning.md)
        self._observation_space = gymnasium.spaces.Box(-np.inf, np.inf, (OBSERVATION_LAYOUT.dim,), np.float32)
        self._action_space = gymnasium.spaces.Tuple((
            gymnasium.spaces.Discrete(3), gymnasium.spaces.Box(-a_max, a_max, (1,), np.float32)))
        self.a_max = a_max
        self.render_mode = None
        self.agents: list[str] = []
        self._decision: Decision | None = None
        plan = plan_job_demand(job, EpisodeClock.for_scenario(job.scenario, None).hard_end_s)  # the episode's own plan
        self.possible_agents = _cav_names(plan)

    def observation_space(self, agent):
        return self._observation_space

    def action_space(self, agent):
        return self._action_space

    def _dicts(self, decision: Decision):
        names = [f"cav_{slot}" for slot in decision.slots]
        obs = {a: decision.obs[k] for k, a in enumerate(names)}
        infos = {a: {"action_mask": decision.mask[k], "game_recommendation": float(decision.game_hint[k])}
                 for k, a in enumerate(names)}
        return names, obs, infos

    def reset(self, seed=None, options=None):
        """Start an episode with the job's seed replaced by `seed` (None: keep the current one)."""
        decision = self._env.reset(seed)
        self.possible_agents = _cav_names(self._env.episode.plan)  # the CAVs of this seed's demand
        self._decision = decision
        self.agents, obs, infos = self._dicts(decision)
        return obs, infos

    def step(self, actions: dict):
        previous = self.agents
        lateral = np.array([int(actions[a][0]) if a in actions else 0 for a in previous], dtype=np.int64)
        mask = self._decision.mask
        lateral = np.where(mask[np.arange(lateral.size), lateral], lateral, 0)  # masked choices keep the lane
        accel = np.array([float(np.asarray(actions[a][1]).reshape(-1)[0]) if a in actions else 0.0 for a in previous])
        accel = np.clip(accel, -self.a_max, self.a_max)
        decision = self._env.step(lateral, accel)
        self._decision = decision
        names, obs, infos = self._dicts(decision)
        reward_of = dict(zip(names, decision.reward.tolist()))
        present = set(names)
        over = self._env.over
        rewards = {a: reward_of.get(a, 0.0) for a in previous}
        terminations = {a: a not in present for a in previous}  # the CAV reached its destination
        truncations = {a: over for a in previous}
        for a in names:
            rewards.setdefault(a, 0.0)
            terminations.setdefault(a, False)
            truncations.setdefault(a, over)
        infos_out = {a: infos.get(a, {"action_mask": np.array([True, False, False])}) for a in rewards}
        obs_out = {a: obs.get(a, np.zeros(OBSERVATION_LAYOUT.dim, np.float32)) for a in rewards}
        self.agents = [] if over else names
        return obs_out, rewards, terminations, truncations, infos_out

    def close(self):
        self._env.close()
