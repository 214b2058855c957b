"""What each Table 1 strategy pair physically implies for an ego and its new follower.

Strategy arrays have shape (N, 4, 2): pair, follower strategy n (Table 1 rows:
accelerate, keep, decelerate, change lane), ego strategy m (Table 1 columns:
change lane, keep lane). Every strategy holds a constant acceleration over the
horizon H; the leaders keep their speed. A merge is unsafe when the predicted
front or rear gap drops below s0 + t_gap * v at any time in [0, H]; then the ego
(and, for a rear conflict, the follower) must brake at b_safe instead.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from trustmarl_cli.game.params import GameParams
from trustmarl_cli.traffic import idm

EGO_CHANGE, EGO_KEEP = 0, 1  # Table 1 columns
ACCELERATE, KEEP, DECELERATE, CHANGE_LANE = 0, 1, 2, 3  # Table 1 rows
N_FOLLOWER, N_EGO = 4, 2


@dataclass(frozen=True)
class LaneChangeSituation:
    """One ego (a vehicle considering a change) and its would-be new follower per row; all arrays (N,)."""

    ego_speed_mps: np.ndarray
    """Ego speed [m/s]."""
    follower_speed_mps: np.ndarray
    """Speed of the new follower in the target lane [m/s]."""
    rear_gap_m: np.ndarray
    """Follower front bumper to ego rear bumper, projected on the target lane; +inf if no follower [m]."""
    target_front_gap_m: np.ndarray
    """Ego front bumper to the target-lane leader's rear; +inf if none [m]."""
    target_leader_speed_mps: np.ndarray
    """Target-lane leader speed; ignored where target_front_gap_m is +inf [m/s]."""
    current_front_gap_m: np.ndarray
    """Ego front bumper to its current leader's rear; +inf if none [m]."""
    current_leader_speed_mps: np.ndarray
    """Current-lane leader speed; ignored where current_front_gap_m is +inf [m/s]."""
    mandatory: np.ndarray
    """True when the ego's lane ends (acceleration lane): a mandatory change [-]."""
    distance_to_lane_end_m: np.ndarray
    """Ego front to the end of its lane; +inf when the lane does not end [m]."""
    follower_can_change: np.ndarray
    """True when the follower has a lane to move to (Table 1 row 'change lane' is feasible) [-]."""

    def __post_init__(self) -> None:
        for f in fields(self):
            dtype = bool if f.name in ("mandatory", "follower_can_change") else float
            object.__setattr__(self, f.name, np.asarray(getattr(self, f.name), dtype=dtype))
        shapes = {getattr(self, f.name).shape for f in fields(self)}
        if len(shapes) != 1 or len(next(iter(shapes))) != 1:
            raise ValueError(f"LaneChangeSituation: all fields must be 1-D arrays of one length, got {shapes}")

    @property
    def n_pairs(self) -> int:
        """Number of ego/follower pairs N [-]."""
        return self.ego_speed_mps.shape[0]


@dataclass(frozen=True)
class Outcomes:
    """Predicted result of every strategy pair; (N, 4, 2) arrays unless noted."""

    ego_accel_mps2: np.ndarray
    """Acceleration the ego realizes [m/s^2]."""
    follower_accel_mps2: np.ndarray
    """Acceleration the follower realizes [m/s^2]."""
    ego_speed_end_mps: np.ndarray
    """Ego speed after the horizon [m/s]."""
    follower_speed_end_mps: np.ndarray
    """Follower speed after the horizon [m/s]."""
    conflict: np.ndarray
    """The merge is unsafe (only in the 'change' column) [-]."""
    follower_leaves: np.ndarray
    """The follower leaves the target lane (row 'change lane' where it can) [-]."""
    target_lane_speed_mps: np.ndarray
    """(N,) speed the target lane allows the ego [m/s]."""
    current_lane_speed_mps: np.ndarray
    """(N,) speed the current lane allows the ego [m/s]."""
    planned_change_mps2: np.ndarray
    """(N,) acceleration the ego plans when it changes (before any conflict braking) [m/s^2]."""
    planned_keep_mps2: np.ndarray
    """(N,) acceleration the ego plans when it keeps its lane [m/s^2]."""


def lane_speed(front_gap_m, leader_speed_mps, params: GameParams) -> np.ndarray:
    """Speed a lane allows: the leader's (capped at v_desired) if within the scan range d_s, else v_desired [m/s]."""
    near = np.asarray(front_gap_m) < params.scan_range_m
    return np.where(near, np.minimum(leader_speed_mps, params.v_desired_mps), params.v_desired_mps)


def min_quadratic_on_horizon(c0, c1, c2, horizon_s: float) -> np.ndarray:
    """min over t in [0, H] of c0 + c1 t + c2 t^2, elementwise."""
    c0, c1, c2 = np.broadcast_arrays(*(np.asarray(c, dtype=float) for c in (c0, c1, c2)))
    with np.errstate(divide="ignore", invalid="ignore"):
        vertex = np.where(c2 > 0.0, np.clip(-c1 / (2.0 * c2), 0.0, horizon_s), 0.0)
        at_vertex = c0 + c1 * vertex + c2 * vertex**2
        at_end = c0 + c1 * horizon_s + c2 * horizon_s**2
    return np.minimum(np.minimum(c0, at_end), at_vertex)


def _hold_speed_nonnegative(accel, speed, horizon_s):
    """Cap braking so the speed reaches at most zero by the end of the horizon [m/s^2]."""
    return np.maximum(accel, -speed / horizon_s)


def planned_follower_accel(sit: LaneChangeSituation, params: GameParams) -> np.ndarray:
    """(N, 4) follower acceleration of each Table 1 row: +a, 0, -b, 0 (change lane) [m/s^2]."""
    v_f, h = sit.follower_speed_mps, params.horizon_s
    zero = np.zeros_like(v_f)
    decel = _hold_speed_nonnegative(np.full_like(v_f, -params.decel_mps2), v_f, h)
    return np.stack([zero + params.accel_mps2, zero, decel, zero], axis=1)


def planned_ego_accel(sit: LaneChangeSituation, params: GameParams, v_target_lane, v_current_lane):
    """(N,) ego acceleration when changing and when keeping: towards the lane's speed within H.

    When keeping a lane that ends, the end acts as a standing obstacle (nominal IDM, as in the human
    model, Kesting et al. [48]): the ego brakes for it as it nears, but a standing ego far from it may
    still move up. (Braking to stop exactly at the end pinned a standing ego at 0 m/s^2 wherever it
    stood: docs/decisions/trust_game.md, 'A standing merger keeps moving up'.) [m/s^2]
    """
    v_e, h = sit.ego_speed_mps, params.horizon_s
    change = np.clip((v_target_lane - v_e) / h, -params.decel_mps2, params.accel_mps2)
    keep = np.clip((v_current_lane - v_e) / h, -params.decel_mps2, params.accel_mps2)
    lane_end = idm.idm_acceleration(v_e, sit.distance_to_lane_end_m, 0.0, desired_speed=params.v_desired_mps,
                                    max_accel=params.accel_mps2, min_gap=params.min_gap_m)
    keep = np.where(sit.mandatory, np.minimum(keep, np.maximum(lane_end, -params.emergency_decel_mps2)), keep)
    return _hold_speed_nonnegative(change, v_e, h), _hold_speed_nonnegative(keep, v_e, h)


def front_is_safe(sit: LaneChangeSituation, params: GameParams, a_ego_change) -> np.ndarray:
    """(N,) whether, over [0, H], the target-lane leader stays at least s0 + t_gap v_ego ahead and the
    time to collision with it (bumper gap beyond s0 over the closing speed) stays >= min_ttc_s.

    These are the merge's time-gap (PET proxy) and TTC conflict tests of docs/metrics.md, at the
    planned acceleration: a change that passes cannot be counted as a conflict with this leader.
    """
    v_e, t_gap, ttc = sit.ego_speed_mps, params.accepted_time_gap_s, params.min_ttc_s
    no_leader = np.isinf(sit.target_front_gap_m)
    g = np.where(no_leader, 1.0e9, sit.target_front_gap_m)
    v_l = np.where(no_leader, v_e, sit.target_leader_speed_mps)
    a = a_ego_change
    h = params.horizon_s
    gap_margin = min_quadratic_on_horizon(g - params.min_gap_m - t_gap * v_e, v_l - v_e - t_gap * a, -0.5 * a, h)
    ttc_margin = min_quadratic_on_horizon(g - params.min_gap_m - ttc * (v_e - v_l), v_l - v_e - ttc * a, -0.5 * a, h)
    return no_leader | ((gap_margin >= 0.0) & (ttc_margin >= 0.0))


def rear_is_safe(sit: LaneChangeSituation, params: GameParams, a_ego_change, a_follower) -> np.ndarray:
    """(N, 4) whether, over [0, H], the follower stays at least s0 + t_gap v_follower behind the ego and
    its time to collision with the ego stays >= min_ttc_s (the metric's conflict tests, front_is_safe)."""
    v_e, v_f = sit.ego_speed_mps[:, None], sit.follower_speed_mps[:, None]
    t_gap, ttc = params.accepted_time_gap_s, params.min_ttc_s
    no_follower = np.isinf(sit.rear_gap_m)[:, None]
    g = np.where(no_follower, 1.0e9, sit.rear_gap_m[:, None])
    a_e = a_ego_change[:, None]
    h = params.horizon_s
    gap_margin = min_quadratic_on_horizon(
        g - params.min_gap_m - t_gap * v_f, v_e - v_f - t_gap * a_follower, 0.5 * (a_e - a_follower), h
    )
    ttc_margin = min_quadratic_on_horizon(
        g - params.min_gap_m - ttc * (v_f - v_e), v_e - v_f - ttc * (a_follower - a_e), 0.5 * (a_e - a_follower), h
    )
    return no_follower | ((gap_margin >= 0.0) & (ttc_margin >= 0.0))


def predict_outcomes(sit: LaneChangeSituation, params: GameParams) -> Outcomes:
    """Realized accelerations, end speeds and conflicts of all 8 Table 1 strategy pairs, for N pairs at once."""
    h = params.horizon_s
    v_target = lane_speed(sit.target_front_gap_m, sit.target_leader_speed_mps, params)
    v_current = lane_speed(sit.current_front_gap_m, sit.current_leader_speed_mps, params)
    a_change, a_keep = planned_ego_accel(sit, params, v_target, v_current)
    a_plan = planned_follower_accel(sit, params)
    leaves = np.zeros_like(a_plan, dtype=bool)
    leaves[:, CHANGE_LANE] = sit.follower_can_change

    rear_ok = leaves | rear_is_safe(sit, params, a_change, a_plan)
    conflict_change = ~front_is_safe(sit, params, a_change)[:, None] | ~rear_ok
    emergency = -params.emergency_decel_mps2
    ego_change = np.where(conflict_change, emergency, a_change[:, None])
    follower_change = np.where(~rear_ok, emergency, a_plan)

    ego_accel = np.stack([ego_change, np.broadcast_to(a_keep[:, None], a_plan.shape)], axis=2)
    follower_accel = np.stack([follower_change, a_plan], axis=2)
    conflict = np.stack([conflict_change, np.zeros_like(conflict_change)], axis=2)
    return Outcomes(
        ego_accel_mps2=ego_accel,
        follower_accel_mps2=follower_accel,
        ego_speed_end_mps=np.maximum(sit.ego_speed_mps[:, None, None] + ego_accel * h, 0.0),
        follower_speed_end_mps=np.maximum(sit.follower_speed_mps[:, None, None] + follower_accel * h, 0.0),
        conflict=conflict,
        follower_leaves=np.stack([leaves, leaves], axis=2),
        target_lane_speed_mps=v_target,
        current_lane_speed_mps=v_current,
        planned_change_mps2=a_change,
        planned_keep_mps2=a_keep,
    )
