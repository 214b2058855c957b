"""IDM (Eqs 1-2) and MOBIL (Eqs 3-4) against hand-computed values."""

import numpy as np
import pytest

from trustmarl_cli.traffic import idm, mobil


def test_free_road_acceleration_is_a_times_one_minus_speed_ratio_to_the_fourth():
    # v = 15, v_d = 30: a [1 - 0.5^4] = 1.0 * 0.9375
    assert idm.idm_acceleration(15.0, np.inf, 0.0) == pytest.approx(0.9375)


def test_desired_gap_by_hand():
    # s* = 2 + max(0, 20*1.2 + 20*5 / (2 sqrt(1.0*1.5))) = 2 + 24 + 100/2.449490 = 66.8248
    assert idm.desired_gap(20.0, 5.0) == pytest.approx(2.0 + 24.0 + 100.0 / (2.0 * np.sqrt(1.5)), rel=1e-9)


def test_interaction_term_by_hand():
    # v = 20, leader 20 (dv = 0), gap 40: s* = 2 + 24 = 26; a = 1 - (2/3)^4 - (26/40)^2
    expected = 1.0 - (20.0 / 30.0) ** 4 - (26.0 / 40.0) ** 2
    assert idm.idm_acceleration(20.0, 40.0, 20.0) == pytest.approx(expected)


def test_desired_gap_never_below_standstill_gap_when_leader_pulls_away():
    assert idm.desired_gap(0.0, -10.0) == pytest.approx(idm.MIN_GAP)
    assert idm.desired_gap(5.0, -50.0) == pytest.approx(idm.MIN_GAP)


def test_vehicle_settles_at_the_standstill_gap_behind_a_stopped_leader():
    """HighwayEnv-style physics test: approach a standing obstacle and stop at s0."""
    dt, speed, gap = 0.1, 25.0, 300.0
    for _ in range(3000):
        accel = float(idm.idm_acceleration(speed, gap, 0.0))
        new_speed = max(speed + accel * dt, 0.0)
        gap -= 0.5 * (speed + new_speed) * dt
        speed = new_speed
    assert gap > 0.0
    assert speed == pytest.approx(0.0, abs=1e-3)
    assert gap == pytest.approx(idm.MIN_GAP, abs=0.15)


def test_mobil_incentive_by_hand():
    # 1.0 + 0.2 * (-0.5 + 0.25) = 0.95
    assert mobil.incentive(1.0, -0.5, 0.25, politeness=0.2) == pytest.approx(0.95)


def _decision(politeness=0.2, **overrides):
    values = dict(ego_accel_now=-0.5, ego_accel_after=0.5, new_follower_now=0.0, new_follower_after=-0.2,
                  old_follower_now=0.0, old_follower_after=0.1)
    values.update(overrides)
    gain = mobil.incentive(values["ego_accel_after"] - values["ego_accel_now"],
                           values["new_follower_after"] - values["new_follower_now"],
                           values["old_follower_after"] - values["old_follower_now"], politeness=politeness)
    return bool(mobil.wants_change(gain, values["new_follower_after"]))


def test_mobil_changes_when_gain_beats_threshold_and_change_is_safe():
    # gain 1.0 + 0.2 * (-0.2 + 0.1) = 0.98 > 0.3, new follower at -0.2 > -4
    assert _decision()


def test_mobil_incentive_criterion_blocks_small_gains():
    # gain 0.2 + 0.2 * (-0.2 + 0.1) = 0.18 < 0.3
    assert not _decision(ego_accel_after=-0.3)


def test_mobil_politeness_weighs_the_followers():
    # ego gains 0.5 but the new follower loses 3: 0.5 + 0.2 * (-3.0) = -0.1; impolite p=0 would change
    assert not _decision(ego_accel_now=0.0, ego_accel_after=0.5, new_follower_after=-3.0, old_follower_after=0.0)
    assert _decision(ego_accel_now=0.0, ego_accel_after=0.5, new_follower_after=-3.0, old_follower_after=0.0,
                     politeness=0.0)


def test_mobil_safety_criterion_blocks_changes_that_make_the_follower_brake_hard():
    # huge gain, but the new follower would brake at 4.5 > b_safe = 4
    assert not _decision(ego_accel_now=-3.0, ego_accel_after=1.0, new_follower_after=-4.5, politeness=0.0)
    assert _decision(ego_accel_now=-3.0, ego_accel_after=1.0, new_follower_after=-3.9, politeness=0.0)


def test_mobil_is_vectorized():
    gain = mobil.incentive(np.array([1.0, 0.1]), np.zeros(2), np.zeros(2))
    assert mobil.wants_change(gain, np.zeros(2)).tolist() == [True, False]
