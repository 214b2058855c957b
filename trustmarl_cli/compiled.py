"""numba's cache, made safe for compiled loops that read values from other modules.

numba's cache checks only the source file of a cached function. The globals a compiled function reads
(constants, arrays, other compiled functions) are frozen into the cached machine code, so an edit to the
module they come from goes unnoticed and the cached loop keeps the old value (numba's documentation,
'Cache limitations'; docs/decisions/speed.md, 'The compiled kernels', shows it for `traffic.human_loop`).

Each loop module therefore carries, in its own source, the digest of the values it reads:

    FROZEN_VALUES_DIGEST = "..."
    _jit = cached_jit(globals(), FROZEN_VALUES_DIGEST)   # after the imports and constants, before the loops

    @_jit
    def loop(...): ...

Where the values imported now give that digest, the loops are cached as before. Where they do not, the
loops compile without the cache (the same results, about 18 s more per process) and a warning names the
module. tests/test_compiled_cache.py fails until the digest in the file is brought up to date, and that
edit changes the loop module's own source, which numba's cache does check.

numba is imported by `cached_jit`, i.e. when a loop module is imported, never by this module.
"""

from __future__ import annotations

import hashlib
import inspect
import types
import warnings
from pathlib import Path

import numpy as np

PROJECT_PACKAGE = "trustmarl_cli"


def _constant_text(value) -> str | None:
    """A canonical text of a value numba freezes as a constant; None for anything else."""
    if isinstance(value, (bool, np.bool_)):
        return f"bool:{bool(value)}"
    if isinstance(value, (int, np.integer)):
        return f"int:{int(value)}"
    if isinstance(value, (float, np.floating)):
        return f"float:{float(value).hex()}"
    if isinstance(value, np.ndarray):
        return f"array:{value.dtype.str}:{value.shape}:{hashlib.sha256(np.ascontiguousarray(value).tobytes()).hexdigest()}"
    if isinstance(value, tuple):
        parts = [_constant_text(item) for item in value]
        return None if any(part is None for part in parts) else "tuple:(" + ",".join(parts) + ")"
    return None


def _source_digest(path: str) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _foreign_dispatcher_text(value, own_module: str) -> str | None:
    """A compiled function of another module (numba inlines its code, frozen globals and all, into the caller's
    cached code): that module's source digest, which covers its own FROZEN_VALUES_DIGEST. None otherwise."""
    py_func = getattr(value, "py_func", None)
    if not isinstance(py_func, types.FunctionType) or py_func.__module__ == own_module:
        return None
    return f"compiled:{py_func.__module__}.{py_func.__qualname__}:{_source_digest(inspect.getfile(py_func))}"


def frozen_values(namespace: dict) -> dict[str, str]:
    """What a compiled loop of a module with globals `namespace` could freeze, by name: every constant global,
    every constant attribute of a project module bound as a global (`idm.MIN_GAP` read inside a loop), and every
    compiled function of another module."""
    own = namespace.get("__name__", "")
    out: dict[str, str] = {}
    for name, value in namespace.items():
        if name.startswith("__"):
            continue
        if isinstance(value, types.ModuleType):
            if value.__name__.split(".")[0] == PROJECT_PACKAGE:
                for attr, member in vars(value).items():
                    text = None if attr.startswith("__") else (_constant_text(member)
                                                               or _foreign_dispatcher_text(member, own))
                    if text is not None:
                        out[f"{name}.{attr}"] = text
            continue
        text = _constant_text(value) or _foreign_dispatcher_text(value, own)
        if text is not None:
            out[name] = text
    return out


def _digest_of(values: dict[str, str]) -> str:
    return hashlib.sha256(repr(sorted(values.items())).encode()).hexdigest()[:16]


def values_digest(namespace: dict) -> str:
    """sha256 (hex, first 16 characters) of `frozen_values(namespace)`."""
    return _digest_of(frozen_values(namespace))


class CachedJit:
    """numba.njit (no fast-math, nogil), cached where the module's frozen values match its stated digest.

    `digest` is what the values give now, `names` the values it covers and `cached` whether numba's cache is on;
    `@_jit` or `@_jit(inline="always")` decorate a loop.
    """

    def __init__(self, namespace: dict, stated_digest: str):
        import numba  # lazily: only loop modules, imported where a kernel first runs, pay numba's import

        self._njit = numba.njit
        self.module = namespace.get("__name__", "?")
        values = frozen_values(namespace)  # once: it reads the source of every foreign compiled function
        self.names = frozenset(values)
        self.digest = _digest_of(values)
        self.cached = self.digest == stated_digest
        if not self.cached:
            warnings.warn(f"{self.module}: the values its compiled loops read changed since FROZEN_VALUES_DIGEST "
                          f"was written ({stated_digest} -> {self.digest}); compiling without numba's cache, so "
                          f"no stale machine code runs (update the digest: tests/test_compiled_cache.py)",
                          RuntimeWarning, stacklevel=3)

    def __call__(self, func=None, **options):
        decorate = self._njit(cache=self.cached, nogil=True, **options)
        return decorate if func is None else decorate(func)


def cached_jit(namespace: dict, stated_digest: str) -> CachedJit:
    """The decorator of a loop module's compiled loops (module docstring); call it with `globals()` after the
    module's imports and constants."""
    return CachedJit(namespace, stated_digest)
