"""Cooperative lane-change game (Section 4.3.2, Eqs 20-21, Table 1 'Cooperative' columns).

Both players maximize one joint payoff R(S_i, S_j) over the 4 x 2 strategy
pairs; the joint maximum is a Nash equilibrium of this common-payoff game
(Eq 21 holds for S_i given S_j, and for S_j given S_i). Unsafe pairs are
excluded: a binding agreement never picks a collision.
"""

from __future__ import annotations

import numpy as np

from trustmarl_cli.game.params import GameParams
from trustmarl_cli.game.situation import (
    ACCELERATE,
    CHANGE_LANE,
    DECELERATE,
    EGO_CHANGE,
    EGO_KEEP,
    KEEP,
    N_FOLLOWER,
    LaneChangeSituation,
    Outcomes,
    predict_outcomes,
)

FOLLOWER_PREFERENCE = np.array([KEEP, DECELERATE, ACCELERATE, CHANGE_LANE])  # tie order among follower strategies
EGO_PREFERENCE = np.array([EGO_KEEP, EGO_CHANGE])  # tie order: keep the lane (conservative)


def efficiency_payoff(out: Outcomes, params: GameParams) -> np.ndarray:
    """R_eff of Eq 20: -(|v_ego' - v_d| + |v_fol' - v_d|) / v_d after the horizon [-]."""
    v_d = params.v_desired_mps
    return -(np.abs(out.ego_speed_end_mps - v_d) + np.abs(out.follower_speed_end_mps - v_d)) / v_d


def comfort_payoff(out: Outcomes, params: GameParams) -> np.ndarray:
    """R_comf of Eq 20: -(|a_ego| + |a_fol|) / b_safe [-]."""
    return -(np.abs(out.ego_accel_mps2) + np.abs(out.follower_accel_mps2)) / params.emergency_decel_mps2


def discretionary_payoff(sit: LaneChangeSituation, out: Outcomes, params: GameParams) -> np.ndarray:
    """R_lc of Eq 20: speed gain of a discretionary ego change minus a cost per lane change of either player [-]."""
    gain = (out.target_lane_speed_mps - out.current_lane_speed_mps) / params.v_desired_mps
    ego = np.where(sit.mandatory, 0.0, gain - params.lane_change_cost)
    r = np.zeros(out.ego_accel_mps2.shape)
    r[:, :, EGO_CHANGE] += ego[:, None]
    return r - params.lane_change_cost * out.follower_leaves


def mandatory_urgency(sit: LaneChangeSituation, params: GameParams) -> np.ndarray:
    """(N,) urgency of a mandatory change: 0.5 far from the lane end, rising to 1 at it; 0 if discretionary [-]."""
    closeness = np.clip(1.0 - sit.distance_to_lane_end_m / params.urgency_range_m, 0.0, 1.0)
    return np.where(sit.mandatory, 0.5 + 0.5 * closeness, 0.0)


def mandatory_payoff(sit: LaneChangeSituation, params: GameParams) -> np.ndarray:
    """R_mlc of Eq 20: +urgency for changing, -urgency for keeping a lane that ends; (N, 4, 2) [-]."""
    u = mandatory_urgency(sit, params)
    r = np.zeros((sit.n_pairs, N_FOLLOWER, 2))
    r[:, :, EGO_CHANGE] = u[:, None]
    r[:, :, EGO_KEEP] = -u[:, None]
    return r


def cooperative_payoffs(sit: LaneChangeSituation, params: GameParams,
                        out: Outcomes | None = None) -> np.ndarray:
    """Eq 20: R = γ_eff R_eff + γ_comf R_comf + γ_lc R_lc + γ_mlc R_mlc, (N, 4, 2); -inf where unsafe or infeasible."""
    out = predict_outcomes(sit, params) if out is None else out
    r = (
        params.gamma_eff * efficiency_payoff(out, params)
        + params.gamma_comf * comfort_payoff(out, params)
        + params.gamma_lc * discretionary_payoff(sit, out, params)
        + params.gamma_mlc * mandatory_payoff(sit, params)
    )
    infeasible = out.conflict.copy()
    infeasible[:, CHANGE_LANE, :] |= ~sit.follower_can_change[:, None]
    return np.where(infeasible, -np.inf, r)


def solve_cooperative(joint_payoff: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eq 21: the strategy pair maximizing the joint payoff, (N, 4, 2) -> (ego m, follower n), each (N,).

    Ties go to keeping the lane, then to the follower's keep, decelerate, accelerate, change lane.
    """
    ordered = joint_payoff[:, FOLLOWER_PREFERENCE][:, :, EGO_PREFERENCE]  # (N, 4, 2) in preference order
    flat = ordered.transpose(0, 2, 1).reshape(joint_payoff.shape[0], 2 * N_FOLLOWER)  # ego-major: 2 x 4
    best = np.argmax(flat, axis=1)
    return EGO_PREFERENCE[best // N_FOLLOWER], FOLLOWER_PREFERENCE[best % N_FOLLOWER]

