"""A merger the game tells to keep its lane still moves up while the lane end is far (decisions/trust_game.md).

The keep plan of a lane that ends used to brake at exactly the constant rate that stops the ego at the end,
v^2 / (2 room): zero for a standing ego, so a merger that stopped anywhere on the acceleration lane (or in
the control zone before it) and whose game said 'keep' was commanded 0 m/s^2 for good. Near capacity in
`trust-sensitive-hv` and `game-theory` such CAVs stood 170-260 m before the lane end until the ramp queue
behind them was teleported.
"""

from __future__ import annotations

import numpy as np

from trustmarl_cli.game import GameParams, LaneChangeSituation, predict_outcomes


def _merger(speed: float, to_end: float) -> LaneChangeSituation:
    """A mandatory ego with a free lane ahead until its end and a slow follower beside it (the keep case)."""
    values = dict(ego_speed_mps=speed, follower_speed_mps=2.0, rear_gap_m=1.0, target_front_gap_m=np.inf,
                  target_leader_speed_mps=30.0, current_front_gap_m=np.inf, current_leader_speed_mps=0.0,
                  mandatory=True, distance_to_lane_end_m=to_end, follower_can_change=False)
    return LaneChangeSituation(**{k: np.array([v]) for k, v in values.items()})


def test_a_standing_merger_far_from_the_lane_end_plans_to_move_up_when_keeping():
    keep = predict_outcomes(_merger(0.0, 170.0), GameParams()).planned_keep_mps2[0]
    assert keep > 0.5  # close to the free-road a = 1 m/s^2; it was exactly 0


def test_a_merger_still_brakes_for_the_lane_end_when_keeping():
    near = predict_outcomes(_merger(15.0, 40.0), GameParams()).planned_keep_mps2[0]
    standing_at_end = predict_outcomes(_merger(0.0, 0.0), GameParams()).planned_keep_mps2[0]
    assert near < -1.0  # it must stop within 40 m
    assert standing_at_end <= 0.0  # never moves past the end
