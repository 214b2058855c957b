"""`rule-based` gives up a first-come-first-served slot its predecessor has missed.

Sequenced by zone-entry time, a vehicle's predecessor could be hundreds of metres behind it (a ramp
vehicle that entered the zone first but queued on the ramp, or one that merged behind its successor).
The CAV kept braking at b for it, and a ramp CAV kept waiting at the lane end for it to pass: near
capacity the right lane came to a stop and ramp vehicles teleported (docs/decisions.md,
'Rule-based baseline').
"""

from __future__ import annotations

import numpy as np
from test_episode import _job

from trustmarl_cli.control.base import TrafficState
from trustmarl_cli.control.params import EpisodeParams
from trustmarl_cli.control.rule_based import MISSED_SLOT_M, RuleBasedController, slot_missed
from trustmarl_cli.episode.loop import run_episode
from trustmarl_cli.spec import ScenarioSpec
from trustmarl_cli.traffic.human_driver import LEFT, DriverParams, RoadState, human_decisions
from trustmarl_cli.trust.update import UniformTrust

MERGE_START, ACCEL_END = 1000.0, 1250.0


def test_slot_missed_behind_in_the_same_lane_or_beyond_the_bound_in_the_other():
    lane = np.array([1, 1, 0, 0, 1, 0])
    x = np.array([520.0, 500.0, 505.0, 498.0, 510.0, 500.0])
    predecessor = np.array([-1, 0, 1, 2, 3, 3])
    missed = slot_missed(lane, x, predecessor).tolist()
    assert missed[:4] == [False] * 4  # first; ahead in the own lane; 5 m behind in the other lane; ahead
    assert missed[4]  # 12 m behind in the other lane: beyond MISSED_SLOT_M
    assert missed[5]  # 2 m behind in the own lane: it can never pass
    assert not slot_missed(lane, np.where(np.arange(6) == 4, 498.0 + MISSED_SLOT_M, x), predecessor)[4]


def _state(time_s, lane, x, speed, is_cav, is_ramp) -> TrafficState:
    n = len(x)
    road = RoadState.build(lane, x, speed, np.full(n, 5.0), merge_start_x=MERGE_START, accel_lane_end_x=ACCEL_END)
    params = DriverParams(
        desired_speed=np.full(n, 30.0), time_headway=np.full(n, 1.2), max_accel=np.full(n, 1.0),
        politeness=np.full(n, 0.2), yield_from_m=np.full(n, np.nan), closes_gaps=np.zeros(n, dtype=bool),
    )
    trust = EpisodeParams.for_scenario(ScenarioSpec()).trust
    return TrafficState(
        time_s=time_s, road=road, params=params, human=human_decisions(road, params), is_cav=np.array(is_cav),
        is_ramp=np.array(is_ramp), has_merged=np.zeros(n, dtype=bool), slot=np.arange(n),
        trust=UniformTrust(trust.tau, trust.initial_trust), accel=np.zeros(n),
    )


def test_mainline_cav_does_not_brake_for_a_queued_ramp_predecessor_far_behind():
    controller = RuleBasedController()
    controller.reset(0, EpisodeParams.for_scenario(ScenarioSpec()))
    # t=0: a ramp vehicle queued 200 m before the acceleration lane enters the zone; the CAV is still upstream
    controller.act(_state(0.0, [0, 1], [800.0, 650.0], [0.0, 25.0], [False, True], [True, False]), np.array([1]))
    # t=1: the CAV entered after it and is now 50 m ahead of it: that slot is missed
    actions = controller.act(_state(1.0, [0, 1], [800.0, 850.0], [0.0, 25.0], [False, True], [True, False]),
                             np.array([1]))
    assert np.isnan(actions.accel[0])  # SUMO's IDM drives it; it does not brake at b


def test_ramp_cav_at_the_lane_end_does_not_wait_for_a_predecessor_far_behind():
    controller = RuleBasedController()
    controller.reset(0, EpisodeParams.for_scenario(ScenarioSpec()))
    # the mainline human entered the zone first; the ramp CAV stands at the lane end, 500 m ahead of it
    controller.act(_state(0.0, [1, 0], [710.0, 600.0], [25.0, 10.0], [False, True], [False, True]), np.array([1]))
    state = _state(1.0, [1, 0], [750.0, ACCEL_END - 1.0], [25.0, 0.0], [False, True], [False, True])
    assert controller.act(state, np.array([1])).lateral.tolist() == [LEFT]


def test_rule_based_carries_a_demand_near_capacity_without_stalling_the_ramp():
    # 2,000 veh/h on the 1.5 km network: before the fix 2 ramp vehicles teleported and the ramp delay
    # was 100 s (human method: 0 teleports, 6 s)
    episode = run_episode(_job(method="rule-based", penetration=70, density=2000))["episodes"].to_pylist()[0]
    assert episode["n_teleports"] == 0
    assert episode["mean_delay_ramp_s"] < 20.0
