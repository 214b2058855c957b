"""Rewards shaped by trust (Section 3.2): self reward (Eqs 8-11), cooperative reward (Eq 12),
cooperation factor λ (Eq 13) and total reward (Eq 7).

Per-vehicle arrays are in slot order; per-pair arrays come with index arrays
`pair_i` (the CAV) and `pair_j` (its neighbour) into those slots.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trustmarl_cli.trust.params import TrustParams
from trustmarl_cli.trust.update import TrustView, UniformTrust, pairs_in_scan_range


def safety_reward(headway_m, d_safe_m: float) -> np.ndarray:
    """Eq 9: -1[d_headway < d_safe] (d_safe: Table 2); pass +inf (or NaN) as headway when there is no leader [-]."""
    return -(np.asarray(headway_m, dtype=float) < d_safe_m).astype(float)


SAFETY_WORST = -1.0  # Eq 9's minimum: -1[d_headway < d_safe] is -1 whenever the headway is below d_safe [-]


def crash_reward(params: TrustParams, gamma: float) -> float:
    """The reward that ends the trajectory of a CAV in a collision or a teleport (issue 16, item 6) [-].

    Eq 9 at its worst (SAFETY_WORST) for every decision the crash takes away, and Eq 11 at its worst with
    it (standing still: -v_desired; Eq 10 has no lower bound and counts 0), summed over the horizon with
    the learner's γ: w_s (-1) + w_e (-v_desired), over (1 - γ). That is the lowest return a continuation
    of Eqs 7-8 could bring (Eq 7 is a convex mix of R^self values), so a crash never pays: -620 at Table 2's
    weights, v_desired and γ. Eq 9's worst value alone (-w_s = -1) would end a trajectory whose critics
    read -27 to -47 (the shipped policies' Q): crashing would pay (docs/decisions/learning.md,
    'Collisions count').
    """
    if not 0.0 <= gamma < 1.0:
        raise ValueError(f"crash_reward: gamma {gamma} is not in [0, 1)")
    worst_step = params.w_safety * SAFETY_WORST - params.w_efficiency * params.v_desired_mps
    return float(worst_step / (1.0 - gamma))


def comfort_reward(jerk_mps3) -> np.ndarray:
    """Eq 10: -|da/dt| [m/s^3]."""
    return -np.abs(np.asarray(jerk_mps3, dtype=float))


def efficiency_reward(speed_mps, v_desired_mps: float) -> np.ndarray:
    """Eq 11: -|v - v_desired| (v_desired: Table 2) [m/s]."""
    return -np.abs(np.asarray(speed_mps, dtype=float) - v_desired_mps)


def self_reward(headway_m, jerk_mps3, speed_mps, params: TrustParams) -> np.ndarray:
    """Eq 8: w_s r_safety + w_c r_comfort + w_e r_efficiency (weights: Table 2), per vehicle."""
    return (
        params.w_safety * safety_reward(headway_m, params.d_safe_m)
        + params.w_comfort * comfort_reward(jerk_mps3)
        + params.w_efficiency * efficiency_reward(speed_mps, params.v_desired_mps)
    )


def cooperative_reward(pair_i, pair_j, pair_trust, r_self) -> np.ndarray:
    """Eq 12: Σ_j T_ij R_j^self / Z_i with Z_i = Σ_j T_ij, per slot i.

    `r_self` holds R^self of every slot; the result has the same shape. Where Z_i = 0
    (no neighbour, or all T_ij = 0) we return R_i^self itself, so Eq 7 reduces to the
    self reward instead of rewarding isolation (docs/decisions/trust_game.md).
    """
    r_self = np.asarray(r_self, dtype=float)
    pair_i, pair_j = np.asarray(pair_i, dtype=np.int64), np.asarray(pair_j, dtype=np.int64)
    pair_trust = np.asarray(pair_trust, dtype=float)
    weighted = np.bincount(pair_i, weights=pair_trust * r_self[pair_j], minlength=r_self.size)
    z = np.bincount(pair_i, weights=pair_trust, minlength=r_self.size)
    return np.divide(weighted, z, out=r_self.copy(), where=z > 0.0)


def cooperation_factor(trust_of_partner, tau: float) -> np.ndarray:
    """Eq 13: λ = min(1, max(0, (T_ij - τ) / (1 - τ))), τ of Table 2 (`TrustParams.tau`) [-].

    The paper leaves j open. Pass `trust_for_cooperation_factor(...)`: T towards the
    current interaction partner (leader or target-lane follower) when there is one,
    else the mean T over neighbours in scan range.
    """
    return np.clip((np.asarray(trust_of_partner, dtype=float) - tau) / (1.0 - tau), 0.0, 1.0)


def mean_neighbour_trust(pair_i, pair_trust, n_slots: int) -> np.ndarray:
    """Plain mean of T_ij over each i's neighbours in scan range; NaN where i has none [-]."""
    pair_i = np.asarray(pair_i, dtype=np.int64)
    total = np.bincount(pair_i, weights=np.asarray(pair_trust, dtype=float), minlength=n_slots)
    count = np.bincount(pair_i, minlength=n_slots).astype(float)
    return np.divide(total, count, out=np.full(n_slots, np.nan), where=count > 0)


def trust_for_cooperation_factor(partner_trust, neighbour_mean_trust, initial_trust: float) -> np.ndarray:
    """The T_ij entering Eq 13: the partner's (NaN = no partner), else the neighbour mean, else T(0) (Table 2) [-]."""
    partner_trust = np.asarray(partner_trust, dtype=float)
    neighbour_mean_trust = np.asarray(neighbour_mean_trust, dtype=float)
    fallback = np.where(np.isnan(neighbour_mean_trust), initial_trust, neighbour_mean_trust)
    return np.where(np.isnan(partner_trust), fallback, partner_trust)


def total_reward(r_self, r_coop, lam) -> np.ndarray:
    """Eq 7: (1 - λ) R^self + λ R^coop."""
    lam = np.asarray(lam, dtype=float)
    return (1.0 - lam) * np.asarray(r_self, dtype=float) + lam * np.asarray(r_coop, dtype=float)


@dataclass(frozen=True)
class AgentRewards:
    """Eqs 7-13 of every vehicle of one step (one row per vehicle; only CAV rows are rewards of agents)."""

    self_reward: np.ndarray  # R^self, Eq 8
    cooperative: np.ndarray  # R^coop, Eq 12
    cooperation_factor: np.ndarray  # λ, Eq 13
    total: np.ndarray  # R, Eq 7
    cooperative_uniform: np.ndarray  # Eq 12 with every T_ij = T(0): the cooperative reward without trust


def agent_rewards(headway_m, jerk_mps3, speed_mps, pair_i, pair_j, pair_trust, partner_trust,
                  params: TrustParams) -> AgentRewards:
    """Eqs 7-13 for every vehicle of a step, each one value per vehicle.

    `pair_i`/`pair_j`/`pair_trust` are the scan-range pairs of Eq 12 with their T_ij;
    `partner_trust` is T towards each vehicle's interaction partner (NaN: none), which
    Eq 13 uses before falling back to the neighbour mean (`trust_for_cooperation_factor`).
    """
    r_self = self_reward(headway_m, jerk_mps3, speed_mps, params)
    r_coop = cooperative_reward(pair_i, pair_j, pair_trust, r_self)
    neighbour_mean = mean_neighbour_trust(pair_i, pair_trust, r_self.size)
    lam = cooperation_factor(trust_for_cooperation_factor(partner_trust, neighbour_mean, params.initial_trust),
                             params.tau)
    uniform = cooperative_reward(pair_i, pair_j, np.full(pair_i.shape, params.initial_trust), r_self)
    return AgentRewards(r_self, r_coop, lam, total_reward(r_self, r_coop, lam), uniform)


def step_rewards(x_m, is_cav, partner, headway_m, jerk_mps3, speed_mps, trust: TrustView | UniformTrust,
                 params: TrustParams) -> AgentRewards:
    """Eqs 7-13 of one decision step from the vehicles' state: N_i(t) of Eq 12 (`pairs_in_scan_range`, d_s of
    Table 2), T_ij of those pairs and of each vehicle's partner (`trust`), then `agent_rewards`.

    `x_m` corridor positions [m], `partner` each vehicle's interaction partner for λ (Eq 13; local index,
    -1: none), `headway_m` [m] (+inf: no leader), `jerk_mps3` [m/s^3], `speed_mps` [m/s]. The per-equation
    reference of `rewards_kernel.step_rewards_fused` (tests/test_trust_kernel.py).
    """
    pair_i, pair_j = pairs_in_scan_range(x_m, is_cav, params.scan_range_m)
    pair_trust = trust.between(pair_i, pair_j)
    partner_trust = np.full(np.asarray(x_m).size, np.nan)
    has = np.flatnonzero(partner >= 0)
    partner_trust[has] = trust.between(has, partner[has])
    return agent_rewards(headway_m, jerk_mps3, speed_mps, pair_i, pair_j, pair_trust, partner_trust, params)
