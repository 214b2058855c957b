"""Eq 14 observations and lateral masks on a hand-built road."""

from __future__ import annotations

import numpy as np
import pytest

from trustmarl_cli.learn.observation import (
    OBSERVATION_LAYOUT,
    SLOT_FEATURES,
    SLOTS,
    build_observations,
    critic_neighbours,
    to_action_indices,
    to_lateral_codes,
)
from trustmarl_cli.traffic.human_driver import KEEP, LEFT, RIGHT, RoadState

MERGE_START, ACCEL_END = 5000.0, 5250.0


def _road():
    # 0: CAV on the acceleration lane; 1: HV ahead of it on lane 1; 2: CAV on lane 1 behind;
    # 3: CAV on lane 2; 4: HV on lane 2 far ahead (out of scan range of everybody).
    lane = [0, 1, 1, 2, 2]
    x = [5100.0, 5130.0, 5060.0, 5110.0, 5400.0]
    speed = [20.0, 25.0, 27.0, 30.0, 30.0]
    return RoadState.build(lane, x, speed, [5.0] * 5, MERGE_START, ACCEL_END)


def _slot(obs_row, slot, feature):
    start = OBSERVATION_LAYOUT.slice_of("local").start
    return obs_row[start + SLOTS.index(slot) * len(SLOT_FEATURES) + SLOT_FEATURES.index(feature)]


def _build(trust_value=0.7, rec=None):
    road = _road()
    cav = np.array([0, 2, 3])
    is_cav = np.array([True, False, True, True, False])
    accel = np.array([0.3, 0.0, -0.6, 0.0, 0.0])
    rec = np.zeros(3) if rec is None else rec
    return build_observations(road, accel, cav, is_cav, lambda i, j: np.full(np.size(i), trust_value), rec, 100.0)


def test_shapes_and_masks():
    obs, mask = _build()
    assert obs.shape == (3, OBSERVATION_LAYOUT.dim) and obs.dtype == np.float32
    # acceleration lane: keep or left only; lane 1: keep or left (never right into the entry-only lane);
    # lane 2: keep or right.
    assert mask.tolist() == [[True, True, False], [True, True, False], [True, False, True]]


def test_ego_features():
    obs, _ = _build()
    ego = obs[:, OBSERVATION_LAYOUT.slice_of("ego")]
    assert ego[0, 0] == pytest.approx(20.0 / 30.0)
    assert ego[0, 1] == pytest.approx(0.3 / 1.5)
    assert ego[:, 2:5].tolist() == [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    assert ego[0, 5] == pytest.approx((ACCEL_END - 5100.0) / 500.0)
    assert ego[:, 6].tolist() == [0, 0, 0]  # on the acceleration lane, past the ramp proper
    assert ego[:, 7].tolist() == [1, 0, 0]  # only the first CAV still has to merge


def test_slot_features_of_a_known_leader():
    obs, _ = _build(trust_value=0.7)
    row = obs[0]  # CAV on lane 0: its left lane (1) has HV 1 ahead (gap 30 - 5 = 25 m) and CAV 2 behind
    assert _slot(row, "left_leader", "present") == 1
    assert _slot(row, "left_leader", "dx") == pytest.approx(25.0 / 100.0)
    assert _slot(row, "left_leader", "dv") == pytest.approx((25.0 - 20.0) / 10.0)
    assert _slot(row, "left_leader", "trust") == pytest.approx(0.7)
    assert _slot(row, "left_leader", "is_cav") == 0
    assert _slot(row, "left_follower", "dx") == pytest.approx(-(40.0 - 5.0) / 100.0)
    assert _slot(row, "left_follower", "is_cav") == 1
    # nobody in its own lane and no lane to its right: empty slots read ±1 and no presence
    for slot, sign in (("own_leader", 1), ("own_follower", -1), ("right_leader", 1), ("right_follower", -1)):
        assert _slot(row, slot, "present") == 0
        assert _slot(row, slot, "dx") == sign
        assert _slot(row, slot, "trust") == 0


def test_out_of_scan_range_is_absent():
    obs, _ = _build()
    assert _slot(obs[2], "own_leader", "present") == 0  # vehicle 4 is 290 m ahead of CAV 3


def test_group_and_game_features():
    obs, _ = _build(rec=np.array([1, 0, -1]))
    group = obs[:, OBSERVATION_LAYOUT.slice_of("group")]
    # CAV 0 at 5100: upstream [5000, 5100) holds vehicle 2 (27 m/s); downstream (5100, 5200] vehicles 1 and 3
    assert group[0].tolist() == pytest.approx([10 / 100, 27 / 30, 20 / 100, 27.5 / 30])
    assert obs[:, OBSERVATION_LAYOUT.slice_of("game")].ravel().tolist() == [1, 0, -1]


def test_lateral_code_mapping_round_trips():
    assert to_lateral_codes([0, 1, 2]).tolist() == [KEEP, LEFT, RIGHT]
    assert to_action_indices([KEEP, LEFT, RIGHT]).tolist() == [0, 1, 2]


def test_critic_neighbours_nearest_first_within_range():
    nb = critic_neighbours(np.array([0.0, 50.0, 90.0, 300.0]), 100.0, 3)
    assert nb.tolist() == [[1, 2, -1], [2, 0, -1], [1, 0, -1], [-1, -1, -1]]
