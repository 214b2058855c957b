"""The rewards of one decision step, `rewards.step_rewards` (N_i of Eq 12 and Eqs 7-13), fused.

Same equations, same results bit for bit (tests/test_trust_kernel.py), fewer numpy
calls (docs/decisions/speed.md, 'The fused trust kernels'):

- one trust look-up for the scan-range pairs and the partners of Eq 13 together;
- what two equations share computed once: R_j^self of the pairs (both Eq 12 sums), Z_i = Σ_j T_ij
  (Eq 12's normaliser is the sum the neighbour mean of Eq 13 divides);
- the neighbour mean computed with T(0) as its fallback, and λ's partner trust written over it,
  instead of the reference's NaN placeholders and two `np.where`;
- Eq 8's weights folded into the terms (w (-a) = (-w) a exactly), no `np.asarray` round trips.
"""

from __future__ import annotations

import numpy as np

from trustmarl_cli.trust.params import TrustParams
from trustmarl_cli.trust.rewards import AgentRewards
from trustmarl_cli.trust.update import TrustView, UniformTrust


def step_rewards_fused(x_m: np.ndarray, is_cav: np.ndarray, partner: np.ndarray, headway_m: np.ndarray,
                       jerk_mps3: np.ndarray, speed_mps: np.ndarray, trust: TrustView | UniformTrust,
                       params: TrustParams) -> AgentRewards:
    """`rewards.step_rewards` (Eqs 7-13 with N_i(t) of Eq 12), in one pass (same AgentRewards, bit for bit).

    `x_m` [m], `partner` (local index, -1: none), `headway_m` [m], `jerk_mps3` [m/s^3], `speed_mps` [m/s],
    all float arrays of one value per vehicle (partner and is_cav: int and bool).
    """
    n, p = x_m.size, params

    # N_i(t) of Eq 12 (`update.pairs_in_scan_range`): every (i, j), i a CAV, j != i, |x_i - x_j| <= d_s.
    order = np.argsort(x_m, kind="stable")
    x_sorted = x_m[order]
    owners = np.flatnonzero(is_cav)
    x_owner = x_m[owners]  # [m]
    lo = np.searchsorted(x_sorted, x_owner - p.scan_range_m, side="left")
    hi = np.searchsorted(x_sorted, x_owner + p.scan_range_m, side="right")
    counts = hi - lo
    pair_i = np.repeat(owners, counts)
    ranks = np.arange(pair_i.size) - np.repeat(np.cumsum(counts) - counts - lo, counts)  # integers: exact
    pair_j = order[ranks]
    not_self = pair_i != pair_j
    pair_i, pair_j = pair_i[not_self], pair_j[not_self]

    # T_ij of the pairs and of each vehicle's partner, in one look-up [-].
    k, has = pair_i.size, np.flatnonzero(partner >= 0)
    looked_up = trust.between(np.concatenate([pair_i, has]), np.concatenate([pair_j, partner[has]]))
    pair_trust, partner_trust = looked_up[:k], looked_up[k:]

    # Eq 8 (Eqs 9-11): w_s r_safety + w_c r_comfort + w_e r_efficiency, each term as (-w) |.|.
    r_self = ((headway_m < p.d_safe_m) * -p.w_safety + np.abs(jerk_mps3) * -p.w_comfort
              + np.abs(speed_mps - p.v_desired_mps) * -p.w_efficiency)

    # Eq 12 with the remembered T_ij, and with every T_ij = T(0); R_i^self where Z_i = 0.
    r_j = r_self[pair_j]
    z = np.bincount(pair_i, weights=pair_trust, minlength=n)
    r_coop = np.divide(np.bincount(pair_i, weights=pair_trust * r_j, minlength=n), z, out=r_self.copy(),
                       where=z > 0.0)
    z_uniform = np.bincount(pair_i, weights=np.full(k, p.initial_trust), minlength=n)
    uniform = np.divide(np.bincount(pair_i, weights=p.initial_trust * r_j, minlength=n), z_uniform,
                        out=r_self.copy(), where=z_uniform > 0.0)

    # Eq 13: λ from T towards the partner, else the mean T over N_i (Σ T_ij = Z_i), else T(0).
    count = np.bincount(pair_i, minlength=n).astype(float)
    trust_for_lambda = np.divide(z, count, out=np.full(n, p.initial_trust), where=count > 0)
    trust_for_lambda[has] = partner_trust
    lam = np.clip((trust_for_lambda - p.tau) / (1.0 - p.tau), 0.0, 1.0)

    # Eq 7: (1 - λ) R^self + λ R^coop.
    return AgentRewards(r_self, r_coop, lam, (1.0 - lam) * r_self + lam * r_coop, uniform)
