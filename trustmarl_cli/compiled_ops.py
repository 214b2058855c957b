"""Compiled float operations the loop modules share, each rounding and propagating NaN as its numpy twin.

Imported only by loop modules (numba, lazily); numba caches the machine code beside this file.
"""

from __future__ import annotations

from trustmarl_cli.compiled import cached_jit

# numba freezes the values above into its cached code but checks only this file: the digest of those values
# keeps the cache honest (trustmarl_cli.compiled; tests/test_compiled_cache.py names the new one after an edit).
FROZEN_VALUES_DIGEST = "4f53cda18c2baa0c"
_jit = cached_jit(globals(), FROZEN_VALUES_DIGEST)


@_jit(inline="always")
def nan_min(a, b):
    """np.minimum of two floats: NaN if either is NaN."""
    if a != a or b != b:
        return a + b
    return a if a < b else b


@_jit(inline="always")
def nan_max(a, b):
    """np.maximum of two floats: NaN if either is NaN."""
    if a != a or b != b:
        return a + b
    return a if a > b else b
