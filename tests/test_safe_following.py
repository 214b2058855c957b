"""The collision-avoidance bound of the learned CAVs (traffic/safe_following.py; issue 28).

Reference values by hand, the bound against its own stopping margin, and two hypothesis properties: a follower
that holds the bound for its reaction time and then brakes at b never closes below s0 behind a leader that
brakes at b (after any delay); and one that re-decides at the bound every reaction time stays safe too.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from trustmarl_cli.traffic import idm
from trustmarl_cli.traffic.safe_following import safe_following_accel, stopping_margin

RHO, B, S0 = 1.0, 4.0, 2.0  # the spec's defaults: SUMO's tau, Table 2's b_safe and s0
BOUND = {"reaction_time_s": RHO, "max_decel": B, "min_gap": S0}


def test_reference_values():
    # v = v_l = 25 m/s, 30 m apart: D = 28 + 78.125; w_max = -2 + sqrt(4 + 8 D - 100) = 25.3863...
    d = 28.0 + 25.0**2 / 8.0
    w_max = -2.0 + math.sqrt(4.0 + 8.0 * d - 4.0 * 25.0)
    assert safe_following_accel(30.0, 25.0, 25.0, **BOUND) == np.float64(w_max - 25.0)
    # equal speeds need a gap of s0 + v ρ to hold the speed (a = 0)
    assert abs(float(safe_following_accel(S0 + 20.0 * RHO, 20.0, 20.0, **BOUND))) < 1e-12
    assert safe_following_accel(np.inf, 30.0, 0.0, **BOUND) == np.inf  # no leader
    assert safe_following_accel(1.0, 30.0, 0.0, **BOUND) == -np.inf  # too close to stop in time at all


def test_the_bound_leaves_exactly_s0_and_anything_above_it_less():
    rng = np.random.default_rng(0)
    gap, v, v_l = rng.uniform(0, 150, 2000), rng.uniform(0, 35, 2000), rng.uniform(0, 35, 2000)
    a = safe_following_accel(gap, v, v_l, **BOUND)
    usable = np.isfinite(a) & (v + a * RHO >= 0.0)
    assert usable.sum() > 1000
    np.testing.assert_allclose(stopping_margin(gap[usable], v[usable], v_l[usable], a[usable], reaction_time_s=RHO,
                                               max_decel=B, min_gap=S0), 0.0, atol=1e-8)
    above = stopping_margin(gap[usable], v[usable], v_l[usable], a[usable] + 0.05, reaction_time_s=RHO,
                            max_decel=B, min_gap=S0)
    assert np.all(above < 0.0)


def test_the_bound_allows_more_than_idm_where_idm_keeps_its_larger_headway():
    """At 25 m/s, 30 m behind a leader at the same speed, IDM (T = 1.2 s) brakes, the bound allows speeding up."""
    assert idm.idm_acceleration(25.0, 30.0, 25.0) < -0.5
    assert safe_following_accel(30.0, 25.0, 25.0, **BOUND) > 0.3


def _min_gap_over(gap, v, v_l, follower_accel, leader_delay, dt=0.005, horizon=60.0):
    """Exact piecewise kinematics on a fine grid: the follower's accel as a function of (t, state); the leader holds
    its speed for `leader_delay`, then brakes at B. Speeds never go below zero. The smallest gap seen."""
    x_f, x_l, smallest = 0.0, gap, gap
    t = 0.0
    while t < horizon and (v > 0.0 or v_l > 0.0):
        a_f = follower_accel(t, x_l - x_f, v, v_l)
        a_l = 0.0 if t < leader_delay else -B
        v_new, vl_new = max(v + a_f * dt, 0.0), max(v_l + a_l * dt, 0.0)
        x_f += 0.5 * (v + v_new) * dt
        x_l += 0.5 * (v_l + vl_new) * dt
        v, v_l = v_new, vl_new
        smallest = min(smallest, x_l - x_f)
        t += dt
    return smallest


def _recoverable(gap, v, v_l) -> bool:
    """Whether braking as hard as the caller may ([-b, a] and no slower than a stop within ρ) keeps the margin:
    from any other state no bound can help, and the caller brakes at its hardest."""
    hardest = max(-B, -v / RHO)
    return stopping_margin(gap, v, v_l, hardest, reaction_time_s=RHO, max_decel=B, min_gap=S0) >= 0.0


states = st.tuples(st.floats(S0, 120.0), st.floats(0.0, 35.0), st.floats(0.0, 35.0), st.floats(0.0, 3.0))


@settings(max_examples=150, deadline=None)
@given(states)
def test_a_follower_holding_the_bound_then_braking_never_closes_below_s0(state):
    gap, v, v_l, delay = state
    if not _recoverable(gap, v, v_l):
        return
    a = float(np.clip(safe_following_accel(gap, v, v_l, **BOUND), -B, idm.MAX_ACCEL))
    smallest = _min_gap_over(gap, v, v_l, lambda t, *_: a if t < RHO else -B, delay)
    assert smallest >= S0 - 1e-3  # 1 mm: the grid of 5 ms


@settings(max_examples=60, deadline=None)
@given(states)
def test_a_follower_that_re_decides_at_the_bound_every_reaction_time_stays_safe(state):
    gap, v, v_l, delay = state
    if not _recoverable(gap, v, v_l):
        return
    held = {"until": -1.0, "a": 0.0}

    def at_the_bound(t, g, speed, leader):
        if t >= held["until"]:  # a new decision, held for ρ: the bound on the state now, clipped to [-b, a]
            held["a"] = float(np.clip(safe_following_accel(g, speed, leader, **BOUND), -B, idm.MAX_ACCEL))
            held["until"] = t + RHO - 1e-9
        return held["a"]

    assert _min_gap_over(gap, v, v_l, at_the_bound, delay) >= S0 - 1e-3
