"""The learned methods' proposals are bounded to what a CAV can realise over one decision interval
(docs/decisions/learning.md, 'Realisable proposals' and 'The safety bound'): never above its car-following bound
(the collision-avoidance bound by default, its own IDM acceleration under `learned_accel_bound: idm`), never past
its speed cap, never below standstill.

Pure functions first, then on SUMO: the gate sends no full-throttle proposal beyond the cap, replay stores
each row's range, and SUMO realises the bounded proposal of a CAV at its cap.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_replay_executed import RecordingEnv, _tiny_job

from trustmarl_cli.control.learned import realisable_accel_bounds, realisable_accel_range, speed_caps
from trustmarl_cli.learn.algos import build_learner
from trustmarl_cli.learn.config import LearnerConfig
from trustmarl_cli.learn.observation import OBSERVATION_LAYOUT
from trustmarl_cli.spec.models import GeometrySpec
from trustmarl_cli.traffic.human_driver import ACCEL_LANE, RoadState
from trustmarl_cli.train.curriculum import run_training_episode


def test_bounds_stop_at_standstill_at_the_idm_acceleration_and_at_the_cap():
    speed = np.array([0.0, 10.0, 30.0, 33.3, 35.0, 5.0])
    cap = np.full(6, 33.3)
    idm_accel = np.array([1.0, 0.5, 1.0, 1.0, -0.5, -9.0])  # what SUMO's IDM safe speed lets each reach
    lo, hi = realisable_accel_bounds(speed, cap, idm_accel, interval_s=1.0)
    np.testing.assert_allclose(lo, [0.0, -10.0, -30.0, -33.3, -35.0, -5.0])
    # IDM binds (0.5, -0.5), the cap binds (3.3 -> 1.0 is IDM's; 0.0 at the cap), a stop bounds IDM's -9
    np.testing.assert_allclose(hi, [1.0, 0.5, 1.0, 0.0, -0.5, -5.0])
    assert np.all(lo <= hi)
    lo_half, hi_half = realisable_accel_bounds(speed, cap, np.full(6, np.inf), interval_s=0.5)
    np.testing.assert_allclose(lo_half, 2 * lo)
    np.testing.assert_allclose(hi_half, [66.6, 46.6, 6.6, 0.0, 0.0, 56.6])  # above the cap: hold, never brake


def test_the_range_names_the_cap_acceleration_and_hi_meets_it_only_where_the_cap_binds():
    speed = np.array([0.0, 30.0, 33.3, 35.0])
    cap = np.full(4, 33.3)
    lo, hi, to_cap = realisable_accel_range(speed, cap, np.array([1.0, 5.0, 1.0, 1.0]), interval_s=1.0)
    np.testing.assert_allclose(to_cap, [33.3, 3.3, 0.0, 0.0])  # above the cap: 0, never a brake
    assert (hi == to_cap).tolist() == [False, True, True, True]  # IDM's 1.0 binds the first
    assert all(np.array_equal(a, b) for a, b in zip((lo, hi), realisable_accel_bounds(speed, cap, [1.0, 5.0, 1.0, 1.0], 1.0)))


def test_the_cap_is_the_drivers_desired_speed_or_the_edges_limit_whichever_is_lower():
    geometry = GeometrySpec()
    merge = geometry.merge_position_m
    road = RoadState.build([ACCEL_LANE, ACCEL_LANE, 1, 2], [merge - 10.0, merge + 10.0, merge - 10.0, merge],
                           np.zeros(4), np.full(4, 5.0), merge_start_x=merge,
                           accel_lane_end_x=merge + geometry.accel_lane_length_m)
    caps = speed_caps(road, np.array([30.0, 30.0, 40.0, 25.0]), geometry)
    # ramp edge: its limit; acceleration lane and mainline: the mainline limit, or v_d below it
    np.testing.assert_allclose(caps, [geometry.ramp_speed_mps, 30.0, geometry.mainline_speed_mps, 25.0])


def test_full_throttle_is_sent_only_up_to_the_cap_and_replay_keeps_each_rows_range():
    config = LearnerConfig(replay_capacity=50_000, batch_size=16, warmup_steps=10**9)
    learner = build_learner("masac", OBSERVATION_LAYOUT, config, seed=0)

    class FullThrottle(RecordingEnv):
        def step(self, lateral_idx, accel):
            self.bounds.append((self._state.road.speed[self._cav_index].copy(), self._last.accel_hi))
            return super().step(lateral_idx, np.full(len(accel), config.accel_range[1]))

        def _next_decision(self):
            self._last = super()._next_decision()
            return self._last

    env = FullThrottle(_tiny_job(interval=1.0), config.max_neighbours, config.accel_range)
    env.bounds = []
    run_training_episode(env, learner)
    rows = learner.buffer.total
    hi = np.concatenate([b[1] for b in env.bounds])
    speed = np.concatenate([b[0] for b in env.bounds])
    assert rows == hi.size > 200
    np.testing.assert_array_equal(learner.buffer.accel_hi[:rows], hi.astype(np.float32))
    assert np.all(learner.buffer.accel_lo[:rows] <= 0.0)
    at_cap = hi < 0.05
    assert at_cap.sum() > 20  # the tiny episode has CAVs cruising at their cap
    # SUMO realised what was sent: at the cap a CAV asked for full throttle holds its speed
    stored = learner.buffer.accel[:rows].astype(float)
    assert np.abs(stored[at_cap]).mean() < 0.1
    assert np.all(speed[at_cap] > 5.0)


@pytest.mark.parametrize("interval", [1.0, 0.1])
def test_the_gate_never_sends_a_proposal_beyond_the_bounds(interval):
    env = RecordingEnv(_tiny_job(interval=interval))
    decision = env.reset()
    execute, seen = env.gate.execute, []

    def spy(state, cav_index, proposed, accel):
        actions = execute(state, cav_index, proposed, accel)
        seen.append((actions.proposed_accel, actions.accel, decision.accel_lo, decision.accel_hi))
        return actions

    env.gate.execute = spy
    while decision.slots.size:
        decision = env.step(np.zeros(decision.slots.size, dtype=np.int64), np.full(decision.slots.size, 1.0))
    env.close()
    proposed, sent, lo, hi = (np.concatenate(column) for column in zip(*seen))
    assert proposed.size > 100
    assert np.all(proposed <= hi + 1e-12) and np.all(proposed >= lo - 1e-12)
    assert np.all(np.fmin(proposed, sent) == sent)  # a game cap only lowers the bounded proposal
    assert (proposed < 0.5).mean() > 0.2  # full throttle (a = 1 m/s^2) is rarely what the cap and the bound allow
