"""Non-cooperative lane-change game (Section 4.3.3, Eqs 22-23, Table 1 'Non-Cooperative' columns).

A Stackelberg game with the ego as leader. The follower's unknown driving style
becomes, by the Harsanyi transformation, type probabilities p_n (ego changes)
and q_n (ego keeps) over the four follower strategies. The ego picks the lane
choice with the larger Eq 23 utility; the follower then plays its best
response to the ego's choice, which is what a CAV follower executes.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from trustmarl_cli.game.cooperative import FOLLOWER_PREFERENCE
from trustmarl_cli.game.params import GameParams
from trustmarl_cli.game.situation import EGO_CHANGE, EGO_KEEP, LaneChangeSituation, Outcomes, predict_outcomes

Reading = Literal["as_printed", "expected"]


def speed_gain(speed_mps, speed_end_mps, v_desired_mps: float) -> np.ndarray:
    """ΔV of Eq 22: how much closer to v_desired the speed gets over the horizon [m/s]."""
    return np.abs(speed_mps - v_desired_mps) - np.abs(speed_end_mps - v_desired_mps)


def ego_payoff(sit: LaneChangeSituation, out: Outcomes, params: GameParams) -> np.ndarray:
    """Eq 22, P_nm = α0_m + α1 Acc_ego + α2 ΔV_ego (ε = 0), (N, 4, 2) [-]."""
    dv = speed_gain(sit.ego_speed_mps[:, None, None], out.ego_speed_end_mps, params.v_desired_mps)
    alpha0 = np.asarray(params.alpha0)[None, None, :]
    return alpha0 + params.alpha1_s2pm * out.ego_accel_mps2 + params.alpha2_spm * dv


def follower_payoff(sit: LaneChangeSituation, out: Outcomes, params: GameParams) -> np.ndarray:
    """Eq 22, Q_nm = β0_n + β1 Acc_fol + β2 ΔV_fol (δ = 0), (N, 4, 2) [-]."""
    dv = speed_gain(sit.follower_speed_mps[:, None, None], out.follower_speed_end_mps, params.v_desired_mps)
    beta0 = np.asarray(params.beta0)[None, :, None]
    return beta0 + params.beta1_s2pm * out.follower_accel_mps2 + params.beta2_spm * dv


def noncooperative_payoffs(sit: LaneChangeSituation, params: GameParams,
                           out: Outcomes | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Eq 22 for all Table 1 cells: (P, Q), each (N, 4, 2)."""
    out = predict_outcomes(sit, params) if out is None else out
    return ego_payoff(sit, out, params), follower_payoff(sit, out, params)


def ego_utilities(P: np.ndarray, Q: np.ndarray, p: np.ndarray, q: np.ndarray,
                  reading: Reading = "as_printed") -> np.ndarray:
    """Eq 23, (N, 2) utilities of (change, keep).

    'as_printed': Σ_n (P_n1 + p_n Q_n1) and Σ_n (P_n2 + q_n Q_n2), exactly as the paper prints it.
    'expected': the textbook Harsanyi expectation Σ_n p_n P_n1 and Σ_n q_n P_n2.
    """
    w = np.stack([p, q], axis=2)  # (N, 4, 2): type probabilities per ego choice
    if reading == "as_printed":
        return P.sum(axis=1) + (w * Q).sum(axis=1)
    if reading == "expected":
        return (w * P).sum(axis=1)
    raise ValueError(f"ego_utilities: unknown reading {reading!r}")


def follower_best_response(Q: np.ndarray, ego_strategy: np.ndarray) -> np.ndarray:
    """Stackelberg follower: argmax_n Q_{n, m} given the ego's m, (N,); ties keep, decelerate, accelerate, change."""
    q_given = np.take_along_axis(Q, ego_strategy[:, None, None], axis=2)[:, :, 0]  # (N, 4)
    return FOLLOWER_PREFERENCE[np.argmax(q_given[:, FOLLOWER_PREFERENCE], axis=1)]


def solve_noncooperative(P: np.ndarray, Q: np.ndarray, p: np.ndarray, q: np.ndarray,
                         reading: Reading = "as_printed") -> tuple[np.ndarray, np.ndarray]:
    """Eqs 22-23: the ego's lane choice m (ties keep) and the follower's best response n, each (N,)."""
    u = ego_utilities(P, Q, p, q, reading)
    ego = np.where(u[:, EGO_CHANGE] > u[:, EGO_KEEP], EGO_CHANGE, EGO_KEEP)
    return ego, follower_best_response(Q, ego)


def style_probabilities(trust, params: GameParams) -> tuple[np.ndarray, np.ndarray]:
    """(p, q), each (N, 4), for human followers: the style inferred through trust, never the true traits.

    Linear blend w = T_ij in [0, 1]: T = 0 gives the aggressive anchors, T = 1 the yielding
    ones, and the initial T = 0.5 their midpoint, a 'normal' driver.
    """
    w = np.clip(np.asarray(trust, dtype=float), 0.0, 1.0)[:, None]
    p = (1.0 - w) * np.asarray(params.aggressive_p) + w * np.asarray(params.yielding_p)
    q = (1.0 - w) * np.asarray(params.aggressive_q) + w * np.asarray(params.yielding_q)
    return p, q

