"""Neighbour search, the vectorized human driver model, and the demand plan."""

import numpy as np
import pytest

from trustmarl_cli.spec import DriverPopulationSpec
from trustmarl_cli.traffic import idm
from trustmarl_cli.traffic.demand import plan_demand, poisson_arrivals
from trustmarl_cli.traffic.drivers import CAV_STYLE, sample_traits
from trustmarl_cli.traffic.human_driver import (
    KEEP,
    LEFT,
    RIGHT,
    DriverParams,
    RoadState,
    car_following,
    human_decisions,
    yielding_accel,
)
from trustmarl_cli.traffic.neighbors import NO_VEHICLE, LaneIndex

MERGE_START, ACCEL_END = 1000.0, 1250.0


def _road(lane, x, speed):
    return RoadState.build(lane, x, speed, np.full(len(x), 5.0), merge_start_x=MERGE_START,
                           accel_lane_end_x=ACCEL_END)


def _params(n, yield_from=np.nan, closes=False, politeness=0.2):
    return DriverParams(
        desired_speed=np.full(n, 30.0), time_headway=np.full(n, 1.2), max_accel=np.full(n, 1.0),
        politeness=np.full(n, politeness), yield_from_m=np.full(n, yield_from), closes_gaps=np.full(n, closes),
    )


def test_neighbors_in_own_and_adjacent_lane():
    lane = np.array([1, 1, 2, 1])
    x = np.array([100.0, 50.0, 80.0, 150.0])
    index = LaneIndex.build(lane, x, np.full(4, 5.0))
    own = index.neighbors(lane)
    assert own.leader.tolist() == [3, 0, NO_VEHICLE, NO_VEHICLE]
    assert own.follower.tolist() == [1, NO_VEHICLE, NO_VEHICLE, 0]
    assert own.leader_gap[0] == pytest.approx(150.0 - 5.0 - 100.0)
    left = index.neighbors(np.array([2, 2, 1, 2]))
    assert left.leader.tolist() == [NO_VEHICLE, 2, 0, NO_VEHICLE]
    assert left.follower.tolist() == [2, NO_VEHICLE, 1, 2]
    assert left.follower_gap[0] == pytest.approx(100.0 - 5.0 - 80.0)


def test_stuck_behind_slow_leader_changes_left_into_an_empty_lane():
    road = _road([1, 1], [100.0, 130.0], [30.0, 15.0])
    decisions = human_decisions(road, _params(2))
    assert decisions.lateral.tolist() == [LEFT, KEEP]


def test_left_lane_driver_returns_right_only_with_a_clear_gain():
    # slow leader ahead in lane 2, empty lane 1: move right
    road = _road([2, 2], [100.0, 130.0], [30.0, 15.0])
    assert human_decisions(road, _params(2)).lateral.tolist() == [RIGHT, KEEP]


def test_nobody_changes_into_the_acceleration_lane():
    road = _road([1, 1], [1100.0, 1130.0], [30.0, 10.0])
    lateral = human_decisions(road, _params(2)).lateral
    assert RIGHT not in lateral.tolist()


def test_ramp_vehicle_merges_into_a_free_right_lane():
    road = _road([0], [MERGE_START + 20.0], [22.0])
    assert human_decisions(road, _params(1)).lateral.tolist() == [LEFT]


def test_ramp_vehicle_waits_when_the_gap_is_unsafe():
    # a mainline car 8 m behind at 30 m/s would have to brake far harder than b_safe
    road = _road([0, 1], [MERGE_START + 20.0, MERGE_START + 7.0], [22.0, 30.0])
    assert human_decisions(road, _params(2)).lateral[0] == KEEP


def test_lane_end_acts_as_a_standing_obstacle():
    road = _road([0], [ACCEL_END - 30.0], [20.0])
    accel = car_following(road, _params(1), road.index.neighbors(road.lane))
    assert accel[0] == pytest.approx(float(idm.idm_acceleration(20.0, 30.0, 0.0)))
    assert accel[0] < -1.5


def test_cooperative_driver_yields_and_aggressive_driver_closes_the_gap():
    # merger on the acceleration lane 15 m ahead of a right-lane driver, a leader 60 m ahead
    road = _road([1, 0, 1], [1050.0, 1065.0, 1110.0], [28.0, 24.0, 28.0])
    own = road.index.neighbors(road.lane)
    cf = car_following(road, _params(3), own)
    yielding, yields, closes, encounter = yielding_accel(road, _params(3, yield_from=10.0), cf, own)
    assert encounter[0] and not encounter[2]
    assert yields[0] and not closes[0]
    assert yielding[0] < cf[0] - 0.5  # opens a gap for the merger
    aggressive, yields, closes, _ = yielding_accel(road, _params(3, closes=True), cf, own)
    assert closes[0] and not yields[0]
    assert aggressive[0] > yielding[0]


def test_poisson_arrivals_have_the_requested_rate():
    times = poisson_arrivals(np.random.default_rng(3), 900.0, 36_000.0)
    assert np.all(np.diff(times) > 0)
    assert times.size / 10.0 == pytest.approx(900.0, rel=0.05)


def test_demand_plan_splits_origins_and_cav_share_and_is_coupled_across_penetrations():
    population = DriverPopulationSpec()
    plans = {
        p: plan_demand(np.random.default_rng(7), density_vph=900, penetration_pct=p, ramp_share=0.2,
                       end_s=20_000, population=population)
        for p in (30.0, 70.0)
    }
    low, high = plans[30.0], plans[70.0]
    assert low.is_ramp.mean() == pytest.approx(0.2, abs=0.02)
    assert low.is_cav.mean() == pytest.approx(0.3, abs=0.03)
    np.testing.assert_array_equal(low.depart_s, high.depart_s)
    assert np.all(high.is_cav[low.is_cav])  # the CAVs at 30 % are CAVs at 70 % too
    humans = ~high.is_cav
    np.testing.assert_array_equal(low.traits.time_headway[humans], high.traits.time_headway[humans])
    assert np.all(low.traits.style[low.is_cav] == CAV_STYLE)


def test_driver_draws_do_not_depend_on_the_order_of_the_styles_mapping():
    """A spec read back from its _jobs/ JSON has its style keys sorted (aggressive, cooperative, normal); it must
    draw the same drivers as the matrix's (cooperative, normal, aggressive), deceptive included."""
    default = DriverPopulationSpec()
    styles = dict(default.styles)
    styles["deceptive"] = styles["cooperative"].model_copy(update={"share": 0.2})
    styles["normal"] = styles["normal"].model_copy(update={"share": 0.3})
    written = DriverPopulationSpec(styles=styles)
    resorted = DriverPopulationSpec.model_validate_json(written.model_dump_json())
    resorted = DriverPopulationSpec(styles=dict(sorted(resorted.styles.items())))
    assert list(resorted.styles) != list(written.styles)
    is_cav = np.random.default_rng(1).random(500) < 0.3
    a = sample_traits(np.random.default_rng(7), written, is_cav)
    b = sample_traits(np.random.default_rng(7), resorted, is_cav)
    for name in ("style", "desired_speed", "time_headway", "max_accel", "politeness"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert set(np.unique(a.style)) >= {0, 1, 2, 4}  # every style drawn, deceptive (code 4) too


def test_driver_traits_follow_their_style():
    traits = sample_traits(np.random.default_rng(0), DriverPopulationSpec(), np.zeros(20_000, dtype=bool))
    cooperative, aggressive = traits.style == 0, traits.style == 2
    assert traits.time_headway[cooperative].mean() > traits.time_headway[aggressive].mean() + 0.4
    assert traits.politeness[cooperative].mean() > traits.politeness[aggressive].mean() + 0.3
    assert (traits.style == 1).mean() == pytest.approx(0.5, abs=0.02)
