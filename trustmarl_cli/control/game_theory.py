"""`game-theory`: lane changes decided by the games of Section 4.3, without trust or learning.

The Table 3 ablation row "Game Theory" (MARL ✗, trust ✗, game theory ✓), after
the game-theoretic ramp merging of Liao et al. (paper ref [57]):

1. Every CAV that wants to change lanes is the ego of one two-player game with
   its would-be new follower in the target lane (Table 1). A CAV wants to change
   when it is on the acceleration lane (mandatory) or when MOBIL proposes a
   change (discretionary); the game then confirms or vetoes it.
2. The game type is fixed by the partner: cooperative (Eqs 20-21) with a CAV,
   non-cooperative (Eqs 22-23) with a human (`game.solve_without_trust`).
3. The ego changes when the game says so and the gaps pass MOBIL's safety test
   (Eq 4) under nominal IDM; otherwise it keeps its lane this step.
4. A CAV follower carries out its game response (`apply_follower_responses`):
   accelerate = IDM, keep = hold speed, decelerate = open a gap behind the ego,
   change lane = move away if safe. That is the yielding and gap creation the
   game prescribes. Without a game, a CAV drives IDM and yields to merging
   humans like the nominal ('normal') human model.

The game only counts as played when a partner is within the scan range.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trustmarl_cli.control.base import Actions, TrafficState
from trustmarl_cli.game import (
    ACCELERATE,
    CHANGE_LANE,
    DECELERATE,
    KEEP,
    GameDecision,
    GameParams,
    LaneChangeSituation,
    solve_without_trust,
)
from trustmarl_cli.spec import ScenarioSpec
from trustmarl_cli.traffic import idm, mobil
from trustmarl_cli.traffic.human_driver import (
    ACCEL_LANE,
    LEFT,
    LEFT_LANE,
    RIGHT,
    RIGHT_LANE,
    lane_change_allowed,
    leader_speed,
)
from trustmarl_cli.traffic.neighbors import LaneNeighbors
from trustmarl_cli.trust.params import TrustParams

SCAN_RANGE_M = TrustParams().scan_range_m  # d_s: a follower farther back is no partner (Table 2) [m]
GAME_PARAMS = GameParams()
CAV_MAX_DECEL = 1.0  # strongest braking a CAV commands to open or keep a gap [m/s^2]
# Below the 1.5 m/s^2 that SUMO allows every vType (Table 2 b): a CAV braking at b to a stop beside a merger
# stuck at the lane end was rear-ended by IDM followers that could brake no harder. SUMO's safe speed
# (speedMode 31) still brakes harder where the real leader asks for it.


@dataclass(frozen=True)
class LaneChangeGames:
    """The games of one decision step: one row per ego (indices into the state arrays)."""

    ego: np.ndarray
    direction: np.ndarray  # LEFT or RIGHT
    follower: np.ndarray  # the partner, -1 when no follower within the scan range
    situation: LaneChangeSituation
    target: LaneNeighbors  # neighbours of every vehicle in its ego target lane (own lane for non-egos)

    @property
    def has_partner(self) -> np.ndarray:
        return self.follower >= 0


def find_lane_change_games(state: TrafficState, cav_index: np.ndarray) -> LaneChangeGames | None:
    """Egos (CAVs to merge, or CAVs MOBIL wants to move) and their target-lane followers; None if no ego."""
    road, n = state.road, state.road.x.size
    cav = np.zeros(n, dtype=bool)
    cav[cav_index] = True
    merging = cav & (road.lane == ACCEL_LANE) & lane_change_allowed(road, LEFT)
    direction = np.where(merging, LEFT, np.where(cav, state.human.lateral, 0)).astype(np.int64)
    ego = np.flatnonzero(direction != 0)
    if not ego.size:
        return None
    target = road.index.neighbors(road.lane + direction)
    own = state.human.own
    f = target.follower[ego]
    near = (f >= 0) & (target.follower_gap[ego] <= SCAN_RANGE_M)
    follower = np.where(near, f, -1)
    fs = np.maximum(follower, 0)
    tl, cl = target.leader[ego], own.leader[ego]
    speed = road.speed
    sit = LaneChangeSituation(
        ego_speed_mps=speed[ego],
        follower_speed_mps=np.where(near, speed[fs], speed[ego]),
        rear_gap_m=np.where(near, target.follower_gap[ego], np.inf),
        target_front_gap_m=target.leader_gap[ego],
        target_leader_speed_mps=leader_speed(road, tl),
        current_front_gap_m=own.leader_gap[ego],
        current_leader_speed_mps=leader_speed(road, cl),
        mandatory=merging[ego],
        distance_to_lane_end_m=np.where(merging[ego], road.accel_lane_end_x - road.x[ego], np.inf),
        follower_can_change=near,  # on the two-lane mainline the follower always has the other lane
    )
    return LaneChangeGames(ego, direction[ego], follower, sit, target)


def change_is_safe(state: TrafficState, games: LaneChangeGames) -> np.ndarray:
    """MOBIL's safety criterion (Eq 4) under nominal IDM, plus a standstill gap front and rear, per ego."""
    road, ego, target = state.road, games.ego, games.target
    f = target.follower[ego]
    fs = np.maximum(f, 0)
    new_follower = idm.idm_acceleration(road.speed[fs], target.follower_gap[ego], road.speed[ego])
    rear_ok = (f < 0) | ((target.follower_gap[ego] > idm.MIN_GAP) & mobil.is_safe(new_follower))
    return rear_ok & (target.leader_gap[ego] > idm.MIN_GAP)


def apply_ego_decisions(state: TrafficState, games: LaneChangeGames, decision: GameDecision,
                        lateral: np.ndarray) -> None:
    """Every ego changes when its game says so and the change is safe; otherwise it keeps its lane."""
    go = decision.ego_changes & change_is_safe(state, games)
    lateral[games.ego] = np.where(go, games.direction, 0)


def _gap_creation(state: TrafficState, follower: np.ndarray, ego: np.ndarray, max_decel: float) -> np.ndarray:
    """Follow the ego as a virtual leader (nominal IDM), braking at most `max_decel` [m/s^2] (CAV_MAX_DECEL).

    NaN where the real leader asks for more braking than the ego does: then SUMO's IDM, updated every
    step, stays in charge instead of a value held for a whole decision interval (and never capped).
    """
    road = state.road
    gap = np.maximum(road.x[ego] - road.length[ego] - road.x[follower], idm.MIN_SPACING)
    virtual = np.maximum(idm.idm_acceleration(road.speed[follower], gap, road.speed[ego]), -max_decel)
    return np.where(virtual < state.human.car_following_accel[follower], virtual, np.nan)


def apply_follower_responses(state: TrafficState, games: LaneChangeGames, decision: GameDecision,
                             is_cav: np.ndarray, accel: np.ndarray, lateral: np.ndarray,
                             max_decel: float = CAV_MAX_DECEL) -> None:
    """CAV followers carry out their game response (Table 1 rows); several games: the most cautious one."""
    mine = games.has_partner & is_cav[np.maximum(games.follower, 0)]
    if not mine.any():
        return
    road = state.road
    f, e, response = games.follower[mine], games.ego[mine], decision.follower_response[mine]
    want = np.full(f.size, np.nan)
    # KEEP holds the speed: it only suppresses acceleration; braking for the real leader stays SUMO's.
    keeps = response == KEEP
    want[keeps] = np.where(state.human.car_following_accel[f[keeps]] > 0.0, 0.0, np.nan)
    slows = (response == DECELERATE) | (response == CHANGE_LANE)
    want[slows] = _gap_creation(state, f[slows], e[slows], max_decel)
    moves = response == CHANGE_LANE
    if moves.any():
        away = np.where(road.lane[f[moves]] == RIGHT_LANE, LEFT, RIGHT)
        aside = road.index.neighbors(_lanes_with(road.lane, f[moves], road.lane[f[moves]] + away))
        fm = f[moves]
        nf = np.maximum(aside.follower[fm], 0)
        new_follower = idm.idm_acceleration(road.speed[nf], aside.follower_gap[fm], road.speed[fm])
        safe = (aside.leader_gap[fm] > idm.MIN_GAP) & (aside.follower_gap[fm] > idm.MIN_GAP) & (
            (aside.follower[fm] < 0) | mobil.is_safe(new_follower))
        safe &= np.isin(road.lane[fm] + away, (RIGHT_LANE, LEFT_LANE)) & (lateral[fm] == 0)
        lateral[fm[safe]] = away[safe]
    # ACCELERATE leaves SUMO's IDM in charge (NaN), overriding any yielding of the base behaviour
    accelerates = response == ACCELERATE
    accel[f[accelerates]] = np.nan
    cautious = ~np.isnan(want)
    if cautious.any():
        floor = np.full(road.x.size, np.inf)
        np.minimum.at(floor, f[cautious], want[cautious])
        hit = np.isfinite(floor)
        accel[hit] = np.fmin(accel[hit], floor[hit])


def _lanes_with(lanes: np.ndarray, who: np.ndarray, values: np.ndarray) -> np.ndarray:
    out = lanes.copy()
    out[who] = values
    return out


def game_counts(games: LaneChangeGames | None, decision: GameDecision | None) -> tuple[int, int]:
    """(games played, cooperative ones): only egos with a partner within the scan range play."""
    if games is None:
        return 0, 0
    played = games.has_partner
    return int(played.sum()), int((decision.cooperative & played).sum())


class GameTheoryController:
    """Games decide lane changes; IDM plus the game's yielding drives longitudinally (Table 3, ref [57])."""

    def reset(self, seed: int, scenario: ScenarioSpec) -> None:
        pass

    def act(self, state: TrafficState, cav_index: np.ndarray) -> Actions:
        accel = state.human.accel_override.copy()  # IDM, and nominal yielding to merging humans
        lateral = np.zeros(state.road.x.size, dtype=np.int8)  # every CAV lane change goes through a game
        games = find_lane_change_games(state, cav_index)
        decision = None
        if games is not None:
            decision = solve_without_trust(games.situation, games.has_partner & state.is_cav[
                np.maximum(games.follower, 0)], GAME_PARAMS)
            apply_ego_decisions(state, games, decision, lateral)
            apply_follower_responses(state, games, decision, state.is_cav, accel, lateral)
        n_games, n_coop = game_counts(games, decision)
        return Actions(accel=accel[cav_index], lateral=lateral[cav_index], n_games=n_games,
                       n_cooperative_games=n_coop)
