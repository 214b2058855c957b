"""The loop of `trust.rewards_kernel.step_rewards_fused` (N_i of Eq 12, Eqs 7-13), compiled by numba.

Imported only where rewards are computed; numba caches the machine code beside this file. No fast-math:
every operation rounds as numpy's does, in the reference's order.
"""

from __future__ import annotations

import numpy as np

from trustmarl_cli.compiled import cached_jit

# numba freezes the values above into its cached code but checks only this file: the digest of those values
# keeps the cache honest (trustmarl_cli.compiled; tests/test_compiled_cache.py names the new one after an edit).
FROZEN_VALUES_DIGEST = "4f53cda18c2baa0c"
_jit = cached_jit(globals(), FROZEN_VALUES_DIGEST)


@_jit
def reward_pass(x, is_cav, partner, headway, jerk, speed, table, truster_rows, rows, unmet, constants, out):
    """Eqs 7-13 of every vehicle into `out` rows (R^self, R^coop, λ, R, R^coop with T(0)); `table`, `truster_rows`,
    `rows` and `unmet` are the trust memory, each vehicle's row in it as truster (the fleet's row under fleet
    sharing) and as trusted, and T(0) of a pair never met (`PairMemory.lookup`, `TrustView.between`)."""
    scan, d_safe, w_safety, w_comfort, w_eff = constants[0], constants[1], constants[2], constants[3], constants[4]
    v_d, t0, tau = constants[5], constants[6], constants[7]
    n = x.shape[0]
    capacity = table.shape[0]
    r_self, r_coop, lam, total, uniform = out[0], out[1], out[2], out[3], out[4]
    # Eq 8 (Eqs 9-11): w_s r_safety + w_c r_comfort + w_e r_efficiency, each term as (-w) |.|
    for v in range(n):
        r_self[v] = ((1.0 if headway[v] < d_safe else 0.0) * -w_safety + abs(jerk[v]) * -w_comfort
                     + abs(speed[v] - v_d) * -w_eff)
    order = np.argsort(x, kind="mergesort")  # stable, as the reference's
    x_sorted = x[order]
    for i in range(n):
        # Eq 12 with the remembered T_ij and with every T_ij = T(0), over N_i(t): j != i, |x_i - x_j| <= d_s
        z = 0.0
        weighted = 0.0
        z_uniform = 0.0
        weighted_uniform = 0.0
        count = 0
        if is_cav[i]:
            lo = np.searchsorted(x_sorted, x[i] - scan, side="left")
            hi = np.searchsorted(x_sorted, x[i] + scan, side="right")
            for rank in range(lo, hi):
                j = order[rank]
                if j == i:
                    continue
                t = _lookup(table, capacity, truster_rows[i], rows[j], unmet)
                z += t
                weighted += t * r_self[j]
                z_uniform += t0
                weighted_uniform += t0 * r_self[j]
                count += 1
        r_coop[i] = weighted / z if z > 0.0 else r_self[i]
        uniform[i] = weighted_uniform / z_uniform if z_uniform > 0.0 else r_self[i]
        # Eq 13: λ from T towards the partner, else the mean T over N_i (Σ T_ij = Z_i), else T(0)
        trust_for_lambda = z / float(count) if count > 0 else t0
        if partner[i] >= 0:
            trust_for_lambda = _lookup(table, capacity, truster_rows[i], rows[partner[i]], unmet)
        factor = (trust_for_lambda - tau) / (1.0 - tau)
        factor = 0.0 if factor < 0.0 else (1.0 if factor > 1.0 else factor)
        lam[i] = factor
        # Eq 7: (1 - λ) R^self + λ R^coop
        total[i] = (1.0 - factor) * r_self[i] + factor * r_coop[i]


@_jit(inline="always")
def _lookup(table, capacity, a, b, unmet):
    """`PairMemory.lookup` of one pair: the remembered T_ab, or T(0) for a pair never met or outside the table."""
    if a < capacity and b < capacity:
        stored = table[a, b]
        if stored == stored:
            return stored
    return unmet
