"""`game-theory`: lane changes decided by the games of Section 4.3, without trust or learning.

The Table 3 ablation row "Game Theory" (MARL ✗, trust ✗, game theory ✓), after
the game-theoretic ramp merging of Liao et al. (paper ref [57]):

1. Every CAV that wants to change lanes is the ego of one two-player game with
   its would-be new follower in the target lane (Table 1). A CAV wants to change
   when it is on the acceleration lane or in the control zone before it
   (mandatory) or when MOBIL proposes a change (discretionary); the game then
   confirms or vetoes it (control/lane_change_games.py).
2. The game type is fixed by the partner: cooperative (Eqs 20-21) with a CAV,
   non-cooperative (Eqs 22-23) with a human (`game.solve_without_trust`), typed
   as a driver at the scenario's initial trust T_ij(0) (Table 2).
3. The ego changes when the game says so and the gaps keep the conflict
   metric's margins (time gap and TTC, from the scenario) at the planned
   accelerations, plus MOBIL's safety test (Eq 4); otherwise it keeps its lane
   this step. Its planned acceleration is sent where it binds.
4. A CAV follower carries out its game response (`apply_follower_responses`):
   accelerate = IDM, keep = hold speed, decelerate = open a gap behind the ego,
   change lane = move away if safe. That is the yielding and gap creation the
   game prescribes. Without a game, a CAV drives IDM and yields to merging
   humans like the nominal ('normal') human model.

The game only counts as played when a partner is within the scan range.
"""

from __future__ import annotations

import numpy as np

from trustmarl_cli.control.base import Actions, TrafficState
from trustmarl_cli.control.games_kernel import play_games_fused
from trustmarl_cli.control.params import EpisodeParams


class GameTheoryController:
    """Games decide lane changes; IDM plus the game's yielding drives longitudinally (Table 3, ref [57])."""

    def __init__(self) -> None:
        self.params: EpisodeParams | None = None  # the episode's, from `reset`

    def reset(self, seed: int, params: EpisodeParams) -> None:
        self.params = params

    def act(self, state: TrafficState, cav_index: np.ndarray) -> Actions:
        accel = state.human.accel_override.copy()  # IDM, and nominal yielding to merging humans
        lateral = np.zeros(state.road.x.size, dtype=np.int8)  # every CAV lane change goes through a game
        # typed by the partner, no trust; = lane_change_games.play_games, batched for speed
        follower_plan = np.full(accel.size, np.nan)
        played = play_games_fused(state, cav_index, self.params, accel, lateral, follower_plan=follower_plan)
        return Actions(accel=accel[cav_index], lateral=lateral[cav_index], n_games=played.n_games,
                       n_cooperative_games=played.n_cooperative, follower_plan=follower_plan[cav_index])
