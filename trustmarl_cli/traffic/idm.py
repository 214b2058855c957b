"""Intelligent Driver Model (paper Eqs 1-2, Table 2; Treiber et al. [47]).

All functions take numpy arrays (or scalars) that broadcast together.
"""

from __future__ import annotations

import numpy as np

MAX_ACCEL = 1.0  # a, maximum acceleration [m/s^2] (Table 2)
COMFORT_DECEL = 1.5  # b, comfortable deceleration [m/s^2] (Table 2)
TIME_HEADWAY = 1.2  # T, desired time headway [s] (Table 2)
MIN_GAP = 2.0  # s0, minimum standstill gap [m] (Table 2)
DESIRED_SPEED = 30.0  # v_d, desired speed [m/s] (Table 2)
DELTA = 4.0  # acceleration exponent [-] (Eq 1)
MIN_SPACING = 0.01  # floor on the gap so the interaction term stays finite [m]


def desired_gap(speed, approach_rate, *, time_headway=TIME_HEADWAY, max_accel=MAX_ACCEL,
                comfort_decel=COMFORT_DECEL, min_gap=MIN_GAP):
    """Eq 2: s* = s0 + max(0, v T + v dv / (2 sqrt(a b))), with dv = v - v_leader [m]."""
    dynamic = speed * time_headway + speed * approach_rate / (2.0 * np.sqrt(max_accel * comfort_decel))
    return min_gap + np.maximum(dynamic, 0.0)


def idm_acceleration(speed, gap, leader_speed, *, desired_speed=DESIRED_SPEED, time_headway=TIME_HEADWAY,
                     max_accel=MAX_ACCEL, comfort_decel=COMFORT_DECEL, min_gap=MIN_GAP, delta=DELTA):
    """Eq 1: a [1 - (v/v_d)^delta - (s*/s)^2] [m/s^2].

    `gap` is bumper to bumper [m]; an infinite gap means no leader (free road),
    for which s*/s is 0. With the defaults this is the nominal Table 2 driver:
    how a CAV predicts any vehicle, never from its true traits.
    """
    speed = np.asarray(speed, dtype=float)
    free_term = (speed / desired_speed) ** delta
    s_star = desired_gap(speed, speed - leader_speed, time_headway=time_headway, max_accel=max_accel,
                         comfort_decel=comfort_decel, min_gap=min_gap)
    interaction = (s_star / np.maximum(gap, MIN_SPACING)) ** 2
    return max_accel * (1.0 - free_term - interaction)
