"""A collision-avoidance bound on a follower's acceleration (issue 28; docs/decisions/learning.md, 'The safety bound').

The learned methods' CAVs may take any acceleration in [-b_safe, a] (Table 2: -4, 1 m/s^2) that keeps them
collision-free. "Collision-free" is the worst case of the responsibility-sensitive-safety distance (Shalev-Shwartz,
Shammah and Shashua 2017, 'On a formal model of safe and scalable self-driving cars', Definition 1) with the
follower's commanded acceleration in place of RSS's worst-case a_max:

- the leader brakes at b from now on, to a stop;
- the follower holds the acceleration `a` for its reaction time ρ, then brakes at b, to a stop;
- both stop at least s0 apart.

With D = g − s0 + v_l²/(2b) and w = v + a ρ (the follower's speed when it starts braking), the condition is

    (v + w) ρ / 2 + w² / (2b) <= D        <=>        w² + b ρ w + b ρ v − 2 b D <= 0,

so w <= w_max = −bρ/2 + sqrt((bρ/2)² + 2bD − bρv) and a <= (w_max − v)/ρ. Braking at b is feasible whenever the
condition held one reaction time earlier (the state then is the one 'brake now' was checked against), so a
follower kept at the bound stays safe as long as its leader brakes no harder than b.

Pure functions of numpy arrays; every parameter comes from the caller (the spec's `scenario.safe_bound`).
"""

from __future__ import annotations

import numpy as np


def stopping_margin(gap, speed, leader_speed, accel, *, reaction_time_s: float, max_decel: float, min_gap: float):
    """What is left of the gap when both have stopped, minus s0 [m]: >= 0 is safe (module docstring).

    `gap` bumper to bumper [m], speeds [m/s], `accel` the follower's held acceleration [m/s^2]. Reference for
    `safe_following_accel` and its tests; a follower speed below zero at the end of ρ is not physical, so
    `accel` must keep v + a ρ >= 0.
    """
    b, rho = max_decel, reaction_time_s
    w = np.asarray(speed, dtype=float) + np.asarray(accel, dtype=float) * rho
    follower = (np.asarray(speed, dtype=float) + w) * rho / 2.0 + w * w / (2.0 * b)
    leader = np.asarray(leader_speed, dtype=float) ** 2 / (2.0 * b)
    return np.asarray(gap, dtype=float) + leader - follower - min_gap


def safe_following_accel(gap, speed, leader_speed, *, reaction_time_s: float, max_decel: float, min_gap: float):
    """The largest acceleration a follower may hold for its reaction time and still stop s0 behind a leader that
    brakes at b from now (module docstring) [m/s^2].

    +inf where there is no leader (gap +inf); −inf where even a speed of zero at the end of ρ is not enough (the
    caller then brakes as hard as it may). A standing obstacle (a lane end) is a leader at speed 0.
    """
    b, rho = max_decel, reaction_time_s
    gap = np.asarray(gap, dtype=float)
    speed = np.asarray(speed, dtype=float)
    budget = gap - min_gap + np.asarray(leader_speed, dtype=float) ** 2 / (2.0 * b)
    half = 0.5 * b * rho
    with np.errstate(invalid="ignore"):
        radicand = half * half + 2.0 * b * budget - b * rho * speed
        w_max = -half + np.sqrt(radicand)
    accel = (w_max - speed) / rho
    accel = np.where((radicand >= 0.0) & (w_max >= 0.0), accel, -np.inf)
    return np.where(np.isposinf(gap), np.inf, accel)


__all__ = ["safe_following_accel", "stopping_margin"]
