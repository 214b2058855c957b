"""A CAV merger standing at the lane end whose game refuses the gap falls back to gap acceptance.

Near capacity the games' margins (time gap >= pet_conflict_s, TTC >= ttc_conflict_s at the planned
accelerations) are rarely met beside a slow queue, and CAVs stood at the lane end for minutes while
MOBIL's safety criterion would have let them in (docs/decisions/trust_game.md, section 10).
"""

from __future__ import annotations

import numpy as np
from test_rule_based_missed_slot import ACCEL_END, _state

from trustmarl_cli.control.game_theory import GameTheoryController
from trustmarl_cli.control.lane_change_games import (
    change_is_safe,
    find_lane_change_games,
    keeps_gaps,
    solve_games,
)
from trustmarl_cli.control.params import EpisodeParams
from trustmarl_cli.control.trust_sensitive import TrustSensitiveController
from trustmarl_cli.spec import ScenarioSpec
from trustmarl_cli.traffic.human_driver import LEFT


def _merger_beside_a_queue(ego_x: float, follower_speed: float, rear_gap: float):
    """A standing ramp CAV at `ego_x` and a slow human queue in the right lane, its first car `rear_gap` behind."""
    follower_x = ego_x - 5.0 - rear_gap
    return _state(0.0, [0, 1, 1], [ego_x, follower_x, follower_x + 40.0], [0.0, follower_speed, follower_speed],
                  [True, False, False], [True, False, False])


def _lateral(controller, state, fallback: bool) -> int:
    controller.reset(0, EpisodeParams.for_scenario(ScenarioSpec(lane_end_gap_acceptance=fallback)))
    return int(controller.act(state, np.array([0])).lateral[0])


def test_the_game_refuses_a_gap_that_gap_acceptance_allows():
    state = _merger_beside_a_queue(ACCEL_END, follower_speed=2.0, rear_gap=4.0)
    params = EpisodeParams.for_scenario(ScenarioSpec())
    games = find_lane_change_games(state, np.array([0]), params.game)
    decision = solve_games(state, games, params)
    assert not (decision.ego_changes & change_is_safe(state, games, decision))[0]
    assert keeps_gaps(state.road, games.ego, games.target)[0]


def test_a_merger_at_the_lane_end_merges_by_gap_acceptance_in_both_game_methods():
    state = _merger_beside_a_queue(ACCEL_END, follower_speed=2.0, rear_gap=4.0)
    for controller in (GameTheoryController(), TrustSensitiveController()):
        assert _lateral(controller, state, fallback=False) == 0  # the game alone: it waits
        assert _lateral(controller, state, fallback=True) == LEFT
    controller = GameTheoryController()
    controller.reset(0, EpisodeParams.for_scenario(ScenarioSpec(lane_end_gap_acceptance=True)))
    assert np.isnan(controller.act(state, np.array([0])).accel[0])  # no keep plan holds it while it changes


def test_the_fallback_is_off_by_default_and_leaves_the_job_id_alone():
    assert not ScenarioSpec().lane_end_gap_acceptance
    assert "lane_end_gap_acceptance" not in ScenarioSpec().model_dump()
    assert ScenarioSpec(lane_end_gap_acceptance=True).model_dump()["lane_end_gap_acceptance"]


def test_the_fallback_still_needs_a_safe_gap_and_the_lane_end():
    unsafe = _merger_beside_a_queue(ACCEL_END, follower_speed=3.0, rear_gap=4.0)  # follower would brake > b_safe
    assert _lateral(GameTheoryController(), unsafe, fallback=True) == 0
    upstream = _merger_beside_a_queue(ACCEL_END - 50.0, follower_speed=2.0, rear_gap=4.0)  # the game decides there
    assert _lateral(GameTheoryController(), upstream, fallback=True) == 0
