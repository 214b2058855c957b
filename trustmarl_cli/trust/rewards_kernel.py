"""The rewards of one decision step, `rewards.step_rewards` (N_i of Eq 12 and Eqs 7-13), compiled.

Same equations, same results bit for bit (tests/test_trust_kernel.py), one numba loop instead of the
reference's numpy calls (docs/decisions/speed.md, 'The compiled kernels'):

- N_i(t) of Eq 12 by the reference's sort and window search (`update.pairs_in_scan_range`), in its pair order;
- T_ij of the pairs and of each vehicle's partner read from the trust table by `PairMemory.lookup`'s rule;
- every sum (Z_i, Σ T_ij R_j^self, Eq 12 with T(0), the neighbour count) added in the pairs' order from 0,
  as numpy's bincount adds them; Eq 8's weights folded into the terms (w (-a) = (-w) a exactly).

The loop (`trust.rewards_loop.reward_pass`) is imported, and numba with it, at the first call; numba caches
the machine code on disk.
"""

from __future__ import annotations

import numpy as np

from trustmarl_cli.trust.params import TrustParams
from trustmarl_cli.trust.rewards import AgentRewards
from trustmarl_cli.trust.update import TrustView, UniformTrust

_NO_TABLE = np.full((0, 0), np.nan)  # UniformTrust: every pair reads T(0)


def step_rewards_fused(x_m: np.ndarray, is_cav: np.ndarray, partner: np.ndarray, headway_m: np.ndarray,
                       jerk_mps3: np.ndarray, speed_mps: np.ndarray, trust: TrustView | UniformTrust,
                       params: TrustParams) -> AgentRewards:
    """`rewards.step_rewards` (Eqs 7-13 with N_i(t) of Eq 12), in one pass (same AgentRewards, bit for bit).

    `x_m` [m], `partner` (local index, -1: none), `headway_m` [m], `jerk_mps3` [m/s^3], `speed_mps` [m/s],
    all float arrays of one value per vehicle (partner and is_cav: int and bool).
    """
    from trustmarl_cli.trust.rewards_loop import reward_pass  # numba, lazily: compiled once, cached on disk

    n, p = x_m.size, params
    if isinstance(trust, UniformTrust):
        table, rows, unmet = _NO_TABLE, np.zeros(n, dtype=np.int64), trust.initial_trust
        trusters = rows
    else:
        table, rows, unmet = trust.memory.table, np.asarray(trust.rows, dtype=np.int64), trust.memory.initial_trust
        trusters = np.asarray(trust.trusting_rows, dtype=np.int64)
    out = np.empty((5, n))  # R^self, R^coop, λ, R, R^coop with T(0)
    reward_pass(np.asarray(x_m, dtype=float), np.asarray(is_cav, dtype=np.bool_), np.asarray(partner, dtype=np.int64),
                np.asarray(headway_m, dtype=float), np.asarray(jerk_mps3, dtype=float),
                np.asarray(speed_mps, dtype=float), table, trusters, rows, float(unmet),
                np.array([p.scan_range_m, p.d_safe_m, p.w_safety, p.w_comfort, p.w_efficiency, p.v_desired_mps,
                          p.initial_trust, p.tau]), out)
    return AgentRewards(out[0], out[1], out[2], out[3], out[4])
