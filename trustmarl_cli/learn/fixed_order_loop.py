"""Matrix products summed in one fixed order, for a learned policy whose bits must not depend on the machine.

numpy's `a @ w` runs on its BLAS (OpenBLAS), which picks a kernel by CPU at load: `SkylakeX` (AVX-512) on one
machine, `Haswell` (AVX2) on another. The kernels block and fuse the sums differently, so a product differs in its
last bits, and near capacity one bit grows into a different run (docs/decisions/scaleout.md, 'Determinism: what
seeds what'). Here every output element is the sum over k of a[i, k] * w[k, j] in index order, as separate IEEE
multiplies and adds (numba without fast-math: LLVM neither reassociates nor contracts them into FMAs). LLVM
vectorises over the independent outputs j, whatever vector width the CPU has, so each element is the same
sequence of roundings on every x86-64 machine. `tests/test_fixed_order.py` runs it under several OpenBLAS
kernels and numba CPU targets.

Imported only by `learn.policy` (numba, lazily); numba caches the machine code beside this file.
"""

from __future__ import annotations

import numpy as np

from trustmarl_cli.compiled import cached_jit

# numba freezes the values above into its cached code but checks only this file: the digest of those values
# keeps the cache honest (trustmarl_cli.compiled; tests/test_compiled_cache.py names the new one after an edit).
FROZEN_VALUES_DIGEST = "4f53cda18c2baa0c"
_jit = cached_jit(globals(), FROZEN_VALUES_DIGEST)


@_jit
def _product_into(a, w, out):
    """out[i, j] = sum_k a[i, k] w[k, j], added in k order from 0.0. Two rows share each load of w, and four terms
    go into one load and store of out (s += ... four times, still in k order), which brings it to BLAS's speed on
    these shapes (bench/train.py); the inner loop runs over the independent outputs j, so vectorising it keeps each
    output's order."""
    n, depth = a.shape
    width = w.shape[1]
    whole_k = depth - depth % 4
    out[:] = 0.0
    for i in range(0, n - n % 2, 2):
        for k in range(0, whole_k, 4):
            x0, x1, x2, x3 = a[i, k], a[i, k + 1], a[i, k + 2], a[i, k + 3]
            y0, y1, y2, y3 = a[i + 1, k], a[i + 1, k + 1], a[i + 1, k + 2], a[i + 1, k + 3]
            for j in range(width):
                w0, w1, w2, w3 = w[k, j], w[k + 1, j], w[k + 2, j], w[k + 3, j]
                s = out[i, j]
                s += x0 * w0
                s += x1 * w1
                s += x2 * w2
                s += x3 * w3
                out[i, j] = s
                s = out[i + 1, j]
                s += y0 * w0
                s += y1 * w1
                s += y2 * w2
                s += y3 * w3
                out[i + 1, j] = s
        for k in range(whole_k, depth):
            x, y = a[i, k], a[i + 1, k]
            for j in range(width):
                out[i, j] += x * w[k, j]
                out[i + 1, j] += y * w[k, j]
    for i in range(n - n % 2, n):
        for k in range(depth):
            x = a[i, k]
            for j in range(width):
                out[i, j] += x * w[k, j]
    return out


def product(a: np.ndarray, w: np.ndarray) -> np.ndarray:
    """`a @ w` for a [n, K] and w [K, N] of one float dtype, summed in fixed order: [n, N]."""
    out = np.empty((a.shape[0], w.shape[1]), dtype=np.result_type(a, w))
    return _product_into(a, w, out)
