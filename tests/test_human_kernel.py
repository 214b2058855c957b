"""The fused human-model kernel equals the per-equation reference, bit for bit: on random road states, and in
every table of two short SUMO episodes."""

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from same_tables import assert_same_tables
from test_episode import _job

from trustmarl_cli.episode import stepper
from trustmarl_cli.episode.loop import run_episode
from trustmarl_cli.traffic.human_driver import (
    ACCEL_LANE,
    KEEP,
    DriverParams,
    HumanDecisions,
    RoadState,
    human_decisions,
    yielding_accel,
)
from trustmarl_cli.traffic.human_kernel import human_decisions_fused

MERGE_START = 1000.0  # [m]
GRID_M = 0.5  # positions on a grid, so that vehicles of different lanes can stand level [m]
# Offsets from another vehicle at which the model's thresholds sit (ENCOUNTER_BEHIND_M, GAP_CLOSING_HORIZON_M,
# YIELD_HORIZON_M, the sampled yield_from_m), so that both sides of every comparison come up [m].
THRESHOLDS_M = (0.0, 10.0, 40.0, 100.0)
OFFSETS_M = tuple(sign * (t + d) for t in THRESHOLDS_M for d in (-GRID_M, 0.0, GRID_M) for sign in (1, -1))


def _position(draw, lane: int, accel_lane_end: float) -> float:
    """Front bumper [m]: mostly around the merge; on lane 0 never past the lane end, often right at it."""
    if lane == ACCEL_LANE:
        top, near_top = accel_lane_end, accel_lane_end
        special = [top, top - GRID_M, MERGE_START, MERGE_START - 50.0, MERGE_START - 100.0]
    else:
        top, near_top = 2500.0, accel_lane_end + 50.0
        special = [MERGE_START - 100.0, accel_lane_end, 0.0]
    near = st.integers(int((MERGE_START - 150.0) / GRID_M), int(near_top / GRID_M)).map(lambda k: k * GRID_M)
    anywhere = st.integers(0, int(top / GRID_M)).map(lambda k: k * GRID_M)
    return draw(st.one_of(near, near, anywhere, st.sampled_from(special)))


@st.composite
def road_states(draw):
    """A RoadState and DriverParams of 0-40 vehicles: distinct positions within a lane, any lane may be empty."""
    accel_lane_end = MERGE_START + draw(st.sampled_from([30.0, 100.0, 250.0, 300.0]))
    n = draw(st.integers(0, 40))
    lanes = draw(st.lists(st.sampled_from([0, 1, 2]), min_size=n, max_size=n))
    taken, lane, x = set(), [], []
    for k in lanes:
        if x and draw(st.booleans()):  # level with, or at a threshold from, a vehicle already placed
            position = draw(st.sampled_from(x)) + draw(st.sampled_from(OFFSETS_M))
            position = min(position, accel_lane_end) if k == ACCEL_LANE else position
        else:
            position = _position(draw, k, accel_lane_end)
        if (k, position) not in taken:  # two vehicles of one lane never share a position
            taken.add((k, position))
            lane.append(k)
            x.append(position)
    n = len(x)

    def column(elements):
        return np.array(draw(st.lists(elements, min_size=n, max_size=n)), dtype=float)

    speed = column(st.one_of(st.just(0.0), st.floats(0.0, 40.0)))  # [m/s]
    length = column(st.one_of(st.just(5.0), st.floats(3.0, 20.0)))  # [m]
    road = RoadState.build(lane, x, speed, length, merge_start_x=MERGE_START, accel_lane_end_x=accel_lane_end)
    params = DriverParams(
        desired_speed=column(st.floats(15.0, 40.0)),  # [m/s]
        time_headway=column(st.floats(0.5, 2.5)),  # [s]
        max_accel=column(st.floats(0.3, 3.0)),  # [m/s^2]
        politeness=column(st.floats(0.0, 1.0)),
        yield_from_m=column(st.one_of(st.just(np.nan), st.sampled_from([10.0, -10.0]), st.floats(-40.0, 40.0))),
        closes_gaps=np.array(draw(st.lists(st.booleans(), min_size=n, max_size=n)), dtype=bool),
    )
    return road, params


def _assert_identical(fused: HumanDecisions, reference: HumanDecisions) -> None:
    for name, got, want in (
        ("lateral", fused.lateral, reference.lateral),
        ("accel_override", fused.accel_override, reference.accel_override),
        ("car_following_accel", fused.car_following_accel, reference.car_following_accel),
        ("merge_encounter", fused.merge_encounter, reference.merge_encounter),
        ("own.leader", fused.own.leader, reference.own.leader),
        ("own.leader_gap", fused.own.leader_gap, reference.own.leader_gap),
        ("own.follower", fused.own.follower, reference.own.follower),
        ("own.follower_gap", fused.own.follower_gap, reference.own.follower_gap),
    ):
        assert got.dtype == want.dtype and got.shape == want.shape, name
        # bit for bit: the same float operations on the same operands, NaN where the reference has NaN
        assert np.array_equal(got, want, equal_nan=got.dtype.kind == "f"), name


@settings(max_examples=500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(road_states())
def test_fused_kernel_equals_the_reference(state):
    road, params = state
    reference = human_decisions(road, params)
    _assert_identical(human_decisions_fused(road, params), reference)
    # what the examples exercise (pytest --hypothesis-show-statistics)
    _, yields, closes, _ = yielding_accel(road, params, reference.car_following_accel, reference.own)
    event(f"lane change: {bool((reference.lateral != KEEP).any())}")
    event(f"yields: {bool(yields.any())}")
    event(f"closes a gap: {bool(closes.any())}")
    event(f"merge encounter: {bool(reference.merge_encounter.any())}")


def test_fused_kernel_on_an_empty_road():
    road = RoadState.build([], [], [], [], merge_start_x=MERGE_START, accel_lane_end_x=MERGE_START + 250.0)
    empty = np.zeros(0)
    params = DriverParams(empty, empty, empty, empty, empty, np.zeros(0, dtype=bool))
    _assert_identical(human_decisions_fused(road, params), human_decisions(road, params))


@pytest.mark.parametrize("method, penetration", [("human", 0.0), ("game-theory", 50.0)])
def test_episode_tables_are_the_same_with_the_reference_model(monkeypatch, method, penetration):
    """The stepper runs the fused kernel; with the reference in its place every table is the same."""
    job = _job(method=method, penetration=penetration, density=1200)
    fused = run_episode(job)
    monkeypatch.setattr(stepper, "human_decisions_fused", human_decisions)
    reference = run_episode(job)
    assert_same_tables(fused, reference)
