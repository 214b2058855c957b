"""The four learned methods: one policy (MASAC by default) plus, per method, trust and the games or not.

| method | trust inputs and reward weights | game gates lane changes | reward |
|---|---|---|---|
| `trust-marl` | T_ij (Eq 17) | trust-typed game (Eq 19) | Eq 7 with trust (λ of Eq 13, Eq 12 trust-weighted) |
| `marl` | constant T(0) | no | Eq 7 with uniform weights and λ = λ(T(0)) |
| `marl-gt` | constant T(0) | game typed by the partner (CAV: cooperative) | as `marl` |
| `noncoop-marl` | constant T(0) | no | R^self only (λ = 0), independent critic (ref [58]) |

All four see the same observation layout (Eq 14) and act with the same hybrid action
(Section 3.1.2); only the training paradigm differs, as in the paper. Coupling with the game
(docs/decisions/learning.md): the policy proposes the lateral action; where a method has a game,
every proposed change goes ahead only if the game approves it and its margins hold, and the game's
planned accelerations run only where `game-theory` would play one (the mandatory merge, the control zone,
the direction MOBIL wants: `scenario.learned_games`); every change of a method without a game is checked
against the margins alone (MOBIL's safety criterion and s0 front and rear). The mandatory merge
is always proposed for a CAV on the acceleration lane, so the policy's lateral choice there is
only when, never whether. The policy decides acceleration and lane change together every
`scenario.policy_decision_interval_s`, by default the human-model (game) step `decision_interval_s`
(1 s), so every decision is a game step; at a shorter interval (0.5 or 0.1 s) a lateral decision is
executed only at the game steps. Between decisions the policy's acceleration ramps from the CAV's
realised acceleration to the command (`Actions.ramp`, episode/stepper.py); a binding game plan holds.
The policy acts on its k-decision sliding window (learn/window.py, learn/policy.py), as it is trained.

A game's planned acceleration for its ego and for its CAV follower caps the policy's acceleration from that
game step until the next one (`LateralGate.execute`), at every policy step in between, in training and
evaluation alike; `Actions.proposed_accel` carries the policy's own value so that the stepper can measure how
often what ran differs from it (`shield_share`, metrics/shield.py).

torch is imported only when a policy is loaded (`learn.policy`), never at import time.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace
from pathlib import Path
from typing import NamedTuple

import numpy as np

from trustmarl_cli.control.base import Actions, DecisionAuthority, TrafficState
from trustmarl_cli.control.games_kernel import (apply_games_fused, count_trust_changes, play_games_fused,
                                                solve_games_fused)
from trustmarl_cli.control.lane_change_games import GameCounts, approaching_merge, keeps_gaps
from trustmarl_cli.control.params import EpisodeParams
from trustmarl_cli.learn.action import RANGE_END_TOLERANCE_MPS2, at_range_end, onto_range
from trustmarl_cli.learn.observation import build_observations, to_lateral_codes
from trustmarl_cli.metrics.shield import shielded
from trustmarl_cli.spec import ScenarioSpec
from trustmarl_cli.spec.models import PolicyRef, SafeBoundSpec
from trustmarl_cli.traffic.human_driver import (ACCEL_LANE, LEFT, car_following, lane_change_allowed, leader_speed,
                                                with_lane_end_obstacle)
from trustmarl_cli.traffic.safe_following import safe_following_accel
from trustmarl_cli.trust.params import TrustParams
from trustmarl_cli.trust.rewards import AgentRewards
from trustmarl_cli.trust.update import UniformTrust

POLICIES_ENV = "TRUSTMARL_POLICIES_DIR"  # where the shipped policies are when the code is installed elsewhere


@dataclass(frozen=True)
class LearnedMethod:
    """What distinguishes the learned methods (Table 3 rows and ref [58])."""

    name: str
    uses_trust: bool  # trust values as inputs and in the reward weights
    uses_game: bool  # the game gates proposed lane changes
    cooperative: bool  # the reward has a cooperative part; False: self reward only, independent critic
    algorithm: str = "masac"


LEARNED_METHODS = {
    "trust-marl": LearnedMethod("trust-marl", uses_trust=True, uses_game=True, cooperative=True),
    "marl": LearnedMethod("marl", uses_trust=False, uses_game=False, cooperative=True),
    "marl-gt": LearnedMethod("marl-gt", uses_trust=False, uses_game=True, cooperative=True),
    "noncoop-marl": LearnedMethod("noncoop-marl", uses_trust=False, uses_game=False, cooperative=False),
}


def default_policy_path(method: str) -> Path:
    """The shipped checkpoint of a learned method (trained by `trustmarl train`, policies/README.md):
    `policies/<method>/policy.pt` beside the code, or under $TRUSTMARL_POLICIES_DIR (the Docker image)."""
    root = os.environ.get(POLICIES_ENV)
    base = Path(root) if root else Path(__file__).resolve().parents[2] / "policies"
    return base / method / "policy.pt"


def method_rewards(method: LearnedMethod, rewards: AgentRewards, rows: np.ndarray, params: TrustParams) -> np.ndarray:
    """Each agent's reward under its method (table above), for vehicle rows `rows` [-].

    `params` is the episode's trust model (`EpisodeParams.trust`). Without trust, Eq 12's weights are uniform
    and λ is `params.uniform_cooperation_factor`, the mean λ `trust-marl` has (a fair ablation: Table 3's rows
    then differ only in where trust comes from, not in how cooperative the reward is).
    """
    if not method.cooperative:
        return rewards.self_reward[rows]
    if method.uses_trust:
        return rewards.total[rows]
    lam = params.uniform_cooperation_factor
    return (1.0 - lam) * rewards.self_reward[rows] + lam * rewards.cooperative_uniform[rows]


def speed_caps(road, desired_speed: np.ndarray, geometry) -> np.ndarray:
    """The speed SUMO lets each vehicle reach [m/s]: min(v_d, the limit of the edge it is on) (speedFactor 1,
    sim/scenario.py); the ramp edge (corridor lane 0 before the acceleration lane) has `ramp_speed_mps`, every
    other edge `mainline_speed_mps` (networks/onramp.edg.xml)."""
    on_ramp_edge = (road.lane == ACCEL_LANE) & (road.x < road.merge_start_x)
    limit = np.where(on_ramp_edge, geometry.ramp_speed_mps, geometry.mainline_speed_mps)
    return np.minimum(np.asarray(desired_speed, dtype=float), limit)


class AccelRange(NamedTuple):
    """The accelerations a CAV can realise over one decision interval [m/s^2] (`realisable_accel_range`)."""

    lo: np.ndarray
    hi: np.ndarray
    to_cap: np.ndarray  # max((v_cap − v)/Δ, 0): hi where the speed cap sets it


def realisable_accel_range(speed: np.ndarray, speed_cap: np.ndarray, car_following_accel: np.ndarray,
                           interval_s: float) -> AccelRange:
    """[lo, hi] of the accelerations a CAV can realise over one decision interval Δ [m/s^2]
    (docs/decisions/learning.md, 'Realisable proposals' and 'The safety bound').

    - Not below standstill: lo = min(−v/Δ, 0).
    - Not above its car-following bound `car_following_accel`: under `scenario.learned_accel_bound` "idm" its
      own IDM acceleration (Eqs 1-2; SUMO's IDM safe speed carries the free-road term a(1 − (v/v_d)^δ), so no
      command above it runs); under "safe" the collision-avoidance bound (`traffic.safe_following`), which SUMO's
      Krauss safe speed of the learned CAVs' vType backs at every step.
    - Not past its speed cap: hi <= to_cap = max((v_cap − v)/Δ, 0) (a CAV above its cap is not made to brake by it).

    hi >= lo always: where the bound brakes harder than a stop within Δ needs, the bound is the stop.
    """
    speed = np.asarray(speed, dtype=float)
    lo = np.minimum(-speed / interval_s, 0.0)
    to_cap = np.maximum((np.asarray(speed_cap, dtype=float) - speed) / interval_s, 0.0)
    hi = np.maximum(np.minimum(to_cap, np.asarray(car_following_accel, dtype=float)), lo)
    return AccelRange(lo, hi, to_cap)


def realisable_accel_bounds(speed: np.ndarray, speed_cap: np.ndarray, car_following_accel: np.ndarray,
                            interval_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) of `realisable_accel_range` [m/s^2]."""
    lo, hi, _ = realisable_accel_range(speed, speed_cap, car_following_accel, interval_s)
    return lo, hi


def own_idm_accel(state: TrafficState, cav_index: np.ndarray) -> np.ndarray:
    """Each CAV's own IDM acceleration towards its leader or the lane end on this state (Eqs 1-2) [m/s^2]: the
    human model's at its steps, the same IDM for the CAVs in between (a policy interval below 1 s)."""
    if state.human is not None:
        return state.human.car_following_accel[cav_index]
    road = state.road
    return car_following(road, state.params, road.index.neighbors(road.lane))[cav_index]


def collision_free_accel(state: TrafficState, cav_index: np.ndarray, bound: SafeBoundSpec) -> np.ndarray:
    """`traffic.safe_following.safe_following_accel` of the CAVs `cav_index` towards their own-lane leader, or
    the end of the acceleration lane as a standing obstacle (so a merger never passes it) [m/s^2]."""
    road = state.road
    own = (state.human.own if state.human is not None else road.index.neighbors(road.lane))
    gap, ahead = with_lane_end_obstacle(road, own.leader_gap, leader_speed(road, own.leader))
    return safe_following_accel(gap[cav_index], road.speed[cav_index], ahead[cav_index],
                                reaction_time_s=bound.reaction_time_s, max_decel=bound.max_decel_mps2,
                                min_gap=bound.min_gap_m)


def state_accel_range(state: TrafficState, cav_index: np.ndarray, params: EpisodeParams) -> AccelRange:
    """`realisable_accel_range` of the CAVs `cav_index` over the episode's policy decision interval, under the
    scenario's `learned_accel_bound`."""
    road, scenario = state.road, params.scenario
    if scenario.learned_accel_bound == "safe":
        limit = collision_free_accel(state, cav_index, scenario.safe_bound)
    else:
        limit = own_idm_accel(state, cav_index)
    caps = speed_caps(road, state.params.desired_speed, scenario.geometry)
    return realisable_accel_range(road.speed[cav_index], caps[cav_index], limit, scenario.policy_decision_interval_s)


def state_accel_bounds(state: TrafficState, cav_index: np.ndarray, params: EpisodeParams) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) of `state_accel_range` [m/s^2]."""
    lo, hi, _ = state_accel_range(state, cav_index, params)
    return lo, hi


@dataclass(frozen=True)
class ActionMapping:
    """How the gate turns a policy's acceleration into the one sent (`LearnerConfig.accel_mapping`, learn/action.py):
    "range" maps `accel_range` onto the state's realisable range, "clip" bounds it into that range."""

    kind: str = "clip"
    accel_range: tuple[float, float] = (-4.0, 1.0)

    def send(self, accel: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(the acceleration sent, whether it lies at its bound) per CAV; [lo, hi] the realisable range.

        At the bound: "range", within 0.1 m/s^2 of either end of [lo, hi] (so that a policy that always saturates
        reads near 1); "clip", the clip moved the proposal by more than 0.1 m/s^2 (0.4.4's `bound_share`)."""
        accel = np.asarray(accel, dtype=float)
        if self.kind == "range":
            lo, hi = np.clip(lo, *self.accel_range), np.clip(hi, *self.accel_range)
            sent = onto_range(np.clip(accel, *self.accel_range), lo, hi, self.accel_range)
            return sent, at_range_end(sent, lo, hi)
        sent = np.clip(accel, lo, hi)
        return sent, shielded(sent, accel)


def agent_observations(state: TrafficState, cav_index: np.ndarray, method: LearnedMethod, game_hint: np.ndarray,
                       params: TrustParams) -> tuple[np.ndarray, np.ndarray]:
    """Eq 14 observations and lateral masks of the CAVs under a method's trust inputs.

    `params` is the episode's trust model (`EpisodeParams.trust`): T_ij(0) for methods without trust, d_s.
    """
    trust = state.trust if (method.uses_trust and state.trust is not None) else UniformTrust(params.tau, params.initial_trust)
    accel = state.accel if state.accel is not None else np.zeros(state.road.x.size)
    return build_observations(state.road, accel, cav_index, state.is_cav, trust.between, game_hint,
                              params.scan_range_m)


class LateralGate:
    """Turns proposed lateral actions into executed ones: mandatory merges, the game, the margins.

    `params` is the episode's (`EpisodeParams`, the object the stepper runs on).
    """

    def __init__(self, method: LearnedMethod, params: EpisodeParams, mapping: ActionMapping | None = None):
        self.method = method
        self.params = params
        self.mapping = ActionMapping() if mapping is None else mapping  # the policy's (`LearnerConfig.accel_mapping`)
        # The last game step's planned accelerations, by fleet slot (sorted), that cap the policy's until the
        # next game step (docs/decisions/learning.md, 'Game plans hold for their step').
        self._cap_slots = np.zeros(0, dtype=np.int64)
        self._cap = np.zeros(0)
        # `recommend`'s solved games, (state, cav_index, SolvedGames or None), which `execute` applies to its egos
        # on the same state instead of solving them again (under 'game-theory-egos' a subset of the same games: `_games_of`).
        self._recommended: tuple | None = None

    def recommend(self, state: TrafficState, cav_index: np.ndarray) -> np.ndarray:
        """Per CAV, the lateral code the game approves now (-1, 0, +1): the observation's game input.

        The games run at the human-model steps only, every decision at the default policy interval; at a
        shorter one the input reads 0 (no recommendation) in between, and the window holds the last one.
        Training (`train/env.py`) and the controller both call this, so a policy is evaluated on the input
        it was trained on.
        """
        hint = np.zeros(cav_index.size)
        if not self.method.uses_game or state.human is None:
            return hint
        lateral = np.zeros(state.road.x.size, dtype=np.int8)
        accel = np.full(state.road.x.size, np.nan)  # scratch: only the egos' lateral codes are read
        # = lane_change_games.play_games, batched for speed
        solved = solve_games_fused(state, cav_index, self.params, self._trust(state))
        self._recommended = (state, cav_index, solved)
        if solved is not None:
            apply_games_fused(state, solved, self.params, accel, lateral, followers_respond=False)
        return lateral[cav_index].astype(float)

    def _trust(self, state: TrafficState):
        """The trust the method's games are typed by; None: typed by the partner alone (no trust)."""
        return state.trust if self.method.uses_trust else None

    def execute(self, state: TrafficState, cav_index: np.ndarray, proposed: np.ndarray,
                accel: np.ndarray) -> Actions:
        """Lateral codes and accelerations (CAV order) after gating; `accel` is the policy's [m/s^2].

        The policy's acceleration is first turned into one the CAV can realise before the next decision
        (`state_accel_range`: not above its car-following bound or its speed cap, not below standstill), as the
        policy's `ActionMapping` says: mapped onto that range, or clipped into it. At a game step the game's planned
        accelerations of its egos and CAV followers (NaN: no plan) become the cap of those CAVs, by fleet slot;
        every policy acceleration is min(policy, cap) from then until the next game step replaces the cap, so a
        plan holds for its whole step at any policy interval. `Actions.proposed_accel` hands the mapped policy value
        to the stepper (shield_share), `Actions.authority` what the authority metrics need (metrics/authority.py).
        """
        n = state.road.x.size
        if not np.isfinite(accel).all():  # NaN would defer the CAV to SUMO's car following without a word
            bad = int(np.flatnonzero(~np.isfinite(accel))[0])
            raise FloatingPointError(f"the policy proposed a non-finite acceleration ({accel[bad]}) for CAV "
                                     f"{bad} of {accel.size}: its weights are broken (NaN or inf)")
        # The policy's acceleration in what SUMO lets the CAV realise over the interval: the proposal that is
        # sent, compared with what ran (shield_share).
        lo, hi, to_cap = state_accel_range(state, cav_index, self.params)
        accel, at_bound = self.mapping.send(accel, lo, hi)
        at_cap = (hi >= to_cap) & (hi - accel <= RANGE_END_TOLERANCE_MPS2)
        # the IDM reference as a command could run: not beyond the action range (IDM near a zero gap asks -1e6)
        own_idm = np.clip(own_idm_accel(state, cav_index), *self.mapping.accel_range)
        lateral = np.zeros(n, dtype=np.int8)
        slots = state.slot[cav_index]
        if state.human is None:  # lane changes only at the human-model (game) steps; the last plan still caps
            return Actions(accel=np.fmin(accel, self.cap_of(slots)), lateral=lateral[cav_index], proposed_accel=accel,
                           ramp=True, authority=DecisionAuthority(at_bound, at_cap, own_idm))
        road = state.road
        want = np.zeros(n, dtype=np.int8)
        want[cav_index] = proposed
        merging = (road.lane == ACCEL_LANE) & lane_change_allowed(road, LEFT)
        want[cav_index] = np.where(merging[cav_index], LEFT, want[cav_index])
        plan = np.full(n, np.nan)  # the games' planned accelerations; NaN: no plan, the policy's runs
        follower_plan = None
        counts = GameCounts(0, 0)
        if self.method.uses_game:
            in_game, with_plans = self._games_of(state, cav_index, want, merging)
            egos, free = cav_index[in_game], cav_index[~in_game]
            # Margins first: a CAV follower's game response (move away) then never overrides its own change.
            lateral[free] = np.where(self._margins_hold(state, free, want[free]), want[free], 0)
            follower_plan = np.full(n, np.nan)
            counts = self._play(state, cav_index, egos, cav_index[with_plans], want, plan, lateral, follower_plan)
            follower_plan = follower_plan[cav_index]
        else:
            lateral[cav_index] = np.where(self._margins_hold(state, cav_index, want[cav_index]), want[cav_index], 0)
        cap = plan[cav_index]
        self._hold_cap(slots, cap)
        sent = lateral[cav_index]
        # The policy's own change: it proposed the change that ran, where it is no forced merge and MOBIL
        # (nominal, the human model's wish for the CAV) wanted none.
        own_change = (sent != 0) & (sent == proposed) & ~merging[cav_index] & (state.human.lateral[cav_index] == 0)
        authority = DecisionAuthority(at_bound, at_cap, own_idm, sent != 0, own_change)
        return Actions(accel=np.fmin(accel, cap), lateral=sent, n_games=counts.n_games,
                       n_cooperative_games=counts.n_cooperative, n_trust_typed_games=counts.n_trust_typed,
                       n_trust_changed_games=counts.n_trust_changed, proposed_accel=accel, ramp=True,
                       follower_plan=follower_plan, authority=authority)

    def _play(self, state: TrafficState, cav_index: np.ndarray, egos: np.ndarray, planners: np.ndarray,
              want: np.ndarray, plan: np.ndarray, lateral: np.ndarray,
              follower_plan: np.ndarray | None = None) -> GameCounts:
        """The games of `egos` with their proposals `want`, into `plan`, `lateral` and `follower_plan` (what the
        planners' games asked of their CAV followers, `Actions.follower_plan`): the games, cooperative ones, and
        of those typed by trust the ones trust changed (`count_trust_changes`).
        Only the games of `planners` (a subset of `egos`) send their planned accelerations (the ego's plan and
        its CAV follower's response); the others only approve or refuse the change.

        Under 'game-theory-egos' every ego is one of `recommend`'s on this same state, in the same direction
        (the merge, or the change MOBIL wants), so its game is `recommend`'s, applied here (bit for bit the
        games played afresh: tests/test_learned_game_egos.py); otherwise they are played with the proposals.
        """
        recommended, self._recommended = self._recommended, None
        if (self.params.scenario.learned_games == "game-theory-egos" and recommended is not None
                and recommended[0] is state and np.array_equal(recommended[1], cav_index)):
            solved = recommended[2]
        else:
            solved = solve_games_fused(replace(state, human=replace(state.human, lateral=want)), egos, self.params,
                                       self._trust(state))
        if solved is None:
            return GameCounts(0, 0)
        n = plan.size
        playing = _member(solved.ego, egos, n)
        counts = apply_games_fused(state, solved, self.params, plan, lateral, egos=playing,
                                   plans=_member(solved.ego, planners, n), follower_plan=follower_plan)
        return counts._replace(**count_trust_changes(solved, self.params, playing))

    def _games_of(self, state: TrafficState, cav_index: np.ndarray, want: np.ndarray,
                  merging: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per CAV (cav_index order): does a game gate its lane change, and does that game's plan run?

        `game-theory`'s egos (lane_change_games.find_lane_change_games) are the mandatory merge, a ramp CAV in the
        control zone before the acceleration lane (its follower starts opening the gap), and a proposal in the
        direction MOBIL (nominal) wants, `state.human.lateral`. `scenario.learned_games`
        (docs/decisions/learning.md, 'Which proposals play a game'):

        - 'gate-every-proposal' (default, 0.4.3): every proposed change and every `game-theory` ego plays; the
          planned accelerations (the ego's plan, its CAV follower's gap creation) run for `game-theory`'s egos only.
        - 'game-theory-egos' (0.4.2): `game-theory`'s egos play, with their plans; any other proposal is gated
          by the margins alone, as `marl`'s.
        - 'every-proposal' (0.4.1): every proposed change and the merge play, with their plans.
        """
        road, proposal = state.road, want[cav_index]
        rule = self.params.scenario.learned_games
        if rule == "every-proposal":
            return proposal != 0, proposal != 0
        approaching = approaching_merge(road, self.params.game.control_zone_m)
        mobil_agrees = (proposal != 0) & (proposal == state.human.lateral[cav_index])
        game_theory_egos = merging[cav_index] | approaching[cav_index] | mobil_agrees
        if rule == "game-theory-egos":
            return game_theory_egos, game_theory_egos
        return game_theory_egos | (proposal != 0), game_theory_egos

    def _hold_cap(self, slots: np.ndarray, cap: np.ndarray) -> None:
        """Keep this game step's plans (finite entries) as the caps until the next game step."""
        planned = ~np.isnan(cap)
        order = np.argsort(slots[planned], kind="stable")
        self._cap_slots, self._cap = slots[planned][order], cap[planned][order]

    def cap_of(self, slots: np.ndarray) -> np.ndarray:
        """The held cap of each fleet slot [m/s^2]; NaN where the last game step planned nothing for it."""
        out = np.full(slots.size, np.nan)
        if self._cap_slots.size:
            at = np.minimum(np.searchsorted(self._cap_slots, slots), self._cap_slots.size - 1)
            hit = self._cap_slots[at] == slots
            out[hit] = self._cap[at[hit]]
        return out

    @staticmethod
    def _margins_hold(state: TrafficState, cav_index: np.ndarray, direction: np.ndarray) -> np.ndarray:
        """A proposed change goes ahead only where `lane_change_games.keeps_gaps` holds in the target lane."""
        road = state.road
        lanes = road.lane.copy()
        lanes[cav_index] = road.lane[cav_index] + direction
        return (direction != 0) & keeps_gaps(road, cav_index, road.index.neighbors(lanes))


def _member(values: np.ndarray, of: np.ndarray, n: int) -> np.ndarray:
    """np.isin(values, of) for vehicle indices below n, by one mask instead of a sort."""
    mask = np.zeros(n, dtype=bool)
    mask[of] = True
    return mask[values]


class LearnedController:
    """A registered learned method: a trained policy (checkpoint) plus its method's trust and game."""

    def __init__(self, method: str, policy: PolicyRef | None = None):
        self.method = LEARNED_METHODS[method]
        self.policy = policy
        self.runner = None
        self.params: EpisodeParams | None = None  # the episode's, from `reset`
        self.decision_interval_s = ScenarioSpec().policy_decision_interval_s

    def reset(self, seed: int, params: EpisodeParams) -> None:
        from trustmarl_cli.learn.observation import OBSERVATION_LAYOUT
        from trustmarl_cli.learn.policy import PolicyRunner  # torch, lazily

        path = Path(self.policy.path) if self.policy is not None else default_policy_path(self.method.name)
        self.runner = PolicyRunner.from_checkpoint(path, expect_method=self.method.name,
                                                   expect_layout=OBSERVATION_LAYOUT,
                                                   arithmetic=params.scenario.policy_arithmetic)
        self.runner.reset(0)
        self.params = params
        self.gate = LateralGate(self.method, params, ActionMapping(self.runner.accel_mapping, self.runner.accel_range))
        self.decision_interval_s = params.scenario.policy_decision_interval_s

    def act(self, state: TrafficState, cav_index: np.ndarray) -> Actions:
        slots = state.slot[cav_index]
        hint = self.gate.recommend(state, cav_index)
        obs, mask = agent_observations(state, cav_index, self.method, hint, self.params.trust)
        lateral_idx, accel = self.runner.act(slots, obs, mask)
        return self.gate.execute(state, cav_index, to_lateral_codes(lateral_idx), accel.astype(float))


__all__ = ["LEARNED_METHODS", "AccelRange", "ActionMapping", "LearnedController", "LateralGate", "agent_observations",
           "collision_free_accel", "method_rewards", "own_idm_accel", "realisable_accel_bounds",
           "realisable_accel_range", "speed_caps", "state_accel_bounds", "state_accel_range"]
