"""A merger standing at the very end of the acceleration lane still merges once a gap opens.

SUMO stops a merger that found no gap with its front bumper at the lane end (x = accel_lane_end_x).
The lane-change rules treated that point as past the acceleration lane, so no change was ever offered
or commanded: in learned-eval a learned CAV stood there, with gaps of hundreds of metres passing,
until SUMO teleported it 300 s later (docs/decisions/learning.md, 'A merger at the lane end').
"""

from __future__ import annotations

import numpy as np
import pytest

from trustmarl_cli.control import available_methods, build_controller
from trustmarl_cli.control.base import TrafficState
from trustmarl_cli.control.params import EpisodeParams
from trustmarl_cli.learn.observation import lateral_mask
from trustmarl_cli.spec import ScenarioSpec
from trustmarl_cli.traffic.human_driver import (
    KEEP,
    LEFT,
    DriverParams,
    RoadState,
    human_decisions,
    lane_change_direction,
)
from trustmarl_cli.trust.update import UniformTrust

MERGE_START, ACCEL_END = 1000.0, 1250.0


def _road(lane, x, speed) -> RoadState:
    return RoadState.build(lane, x, speed, np.full(len(x), 5.0), merge_start_x=MERGE_START,
                           accel_lane_end_x=ACCEL_END)


def _params(n: int) -> DriverParams:
    return DriverParams(
        desired_speed=np.full(n, 30.0), time_headway=np.full(n, 1.2), max_accel=np.full(n, 1.0),
        politeness=np.full(n, 0.2), yield_from_m=np.full(n, np.nan), closes_gaps=np.zeros(n, dtype=bool),
    )


def _stopped_at_lane_end(mainline_x: float) -> tuple[RoadState, DriverParams]:
    """Row 0 stands at the lane end; row 1 drives in the right lane at 25 m/s, its front at `mainline_x`."""
    return _road([0, 1], [ACCEL_END, mainline_x], [0.0, 25.0]), _params(2)


def test_the_lane_end_itself_is_still_on_the_acceleration_lane():
    road = _road([0, 0, 0], [MERGE_START, ACCEL_END - 0.1, ACCEL_END], [10.0, 0.0, 0.0])
    assert lane_change_direction(road).tolist() == [LEFT, LEFT, LEFT]
    assert lateral_mask(road, np.arange(3))[:, 1].all()  # the policy may propose the merge there too


def test_human_at_the_lane_end_waits_for_a_gap_then_merges():
    far_behind = _stopped_at_lane_end(ACCEL_END - 600.0)
    close_behind = _stopped_at_lane_end(ACCEL_END - 30.0)
    assert human_decisions(*far_behind).lateral[0] == LEFT
    assert human_decisions(*close_behind).lateral[0] == KEEP  # MOBIL's safety criterion for the follower


@pytest.mark.parametrize("method", available_methods())
def test_every_method_merges_a_cav_standing_at_the_lane_end_when_the_mainline_is_clear(method):
    scenario = ScenarioSpec()
    road, params = _stopped_at_lane_end(ACCEL_END - 600.0)
    episode = EpisodeParams.for_scenario(scenario)
    trust = episode.trust
    state = TrafficState(
        time_s=500.0, road=road, params=params, human=human_decisions(road, params),
        is_cav=np.array([True, False]), is_ramp=np.array([True, False]), has_merged=np.zeros(2, dtype=bool),
        slot=np.arange(2), trust=UniformTrust(trust.tau, trust.initial_trust), accel=np.zeros(2),
    )
    controller = build_controller(method)  # learned methods load their shipped policy
    controller.reset(0, episode)
    assert controller.act(state, np.array([0])).lateral.tolist() == [LEFT]
