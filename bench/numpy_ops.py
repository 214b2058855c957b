"""The numpy operations one call of a function makes, for the kernel micro-benchmarks (bench/human_model.py,
bench/trust_kernel.py, bench/games.py).

Counted: ufunc calls (array operators included), array functions (np.where, np.concatenate, ...) and indexing
that reach numpy from Python, on every array argument, the arrays inside dataclass arguments (nested ones
too) and a PairMemory's table. Not counted: array methods without a ufunc (reshape, astype, copy) and arrays
made from scalars alone (np.full, np.arange).
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np

from trustmarl_cli.trust.update import PairMemory


def count_numpy_operations(fn, *args) -> tuple[int, int]:
    """Numpy operations one call of fn makes (module docstring: what is counted): (ufuncs and array
    functions, indexing). Arrays inside dataclasses and a PairMemory's table are counted too."""
    calls = [0, 0]

    def plain(value):
        if isinstance(value, Counted):
            return value.view(np.ndarray)
        if isinstance(value, (list, tuple)):
            return type(value)(plain(v) for v in value)
        return value

    def counted(value):
        if isinstance(value, np.ndarray) and not isinstance(value, Counted):
            return value.view(Counted)
        if isinstance(value, tuple):
            return tuple(counted(v) for v in value)
        return value

    class Counted(np.ndarray):
        def __array_ufunc__(self, ufunc, method, *inputs, **kwargs):
            calls[0] += 1
            kwargs = {k: plain(v) for k, v in kwargs.items()}
            return counted(getattr(ufunc, method)(*plain(inputs), **kwargs))

        def __array_function__(self, func, types, args, kwargs):
            calls[0] += 1
            return counted(func(*plain(args), **{k: plain(v) for k, v in kwargs.items()}))

        def __getitem__(self, key):
            calls[1] += 1
            return counted(self.view(np.ndarray)[plain(key)])

        def __setitem__(self, key, value):
            calls[1] += 1
            self.view(np.ndarray)[plain(key)] = plain(value)

    def wrap(obj):
        if isinstance(obj, np.ndarray):
            return counted(obj)
        if isinstance(obj, PairMemory):
            twin = copy.copy(obj)
            twin._table = counted(obj._table.copy())
            return twin
        if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
            fields = {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}
            return dataclasses.replace(obj, **{k: wrap(v) for k, v in fields.items()
                                               if isinstance(v, np.ndarray) or dataclasses.is_dataclass(v)
                                               or isinstance(v, PairMemory)})
        return obj

    wrapped = [wrap(copy.deepcopy(a) if isinstance(a, PairMemory) else a) for a in args]
    asarray = np.asarray
    np.asarray = np.asanyarray  # keep the counting arrays through the functions' np.asarray
    try:
        fn(*wrapped)
    finally:
        np.asarray = asarray
    return calls[0], calls[1]
