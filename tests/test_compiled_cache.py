"""numba's cache and the values the compiled loops read from other modules (trustmarl_cli.compiled).

numba checks only a cached function's own file, so each loop module states the digest of the values it
freezes; these tests keep those digests current and show that an edited constant reaches the loop.
"""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

import trustmarl_cli
from trustmarl_cli.compiled import frozen_values, values_digest

LOOP_MODULES = (
    "trustmarl_cli.compiled_ops",
    "trustmarl_cli.traffic.human_loop",
    "trustmarl_cli.control.games_loop",
    "trustmarl_cli.episode.trust_loop",
    "trustmarl_cli.game.kernel_loop",
    "trustmarl_cli.trust.rewards_loop",
    "trustmarl_cli.metrics.recorder_loop",
    "trustmarl_cli.learn.fixed_order_loop",
)


@pytest.mark.parametrize("name", LOOP_MODULES)
def test_each_loop_module_states_the_digest_of_the_values_it_reads(name):
    module = importlib.import_module(name)
    jit = module._jit
    assert jit.digest == module.FROZEN_VALUES_DIGEST, (
        f"{name}: set FROZEN_VALUES_DIGEST = \"{jit.digest}\" (the values its loops read changed; where a module "
        f"is listed below another, update the upper one first)")
    assert jit.cached
    # Every value the loops could read is covered: none is defined after the `_jit = cached_jit(...)` line.
    assert set(frozen_values(vars(module))) == set(jit.names)


def test_every_compiled_loop_of_the_project_goes_through_cached_jit():
    # (numba itself is imported only by compiled.py: tests/test_imports.py)
    root = Path(trustmarl_cli.__file__).parent
    sources = {str(path.relative_to(root)): path.read_text() for path in root.rglob("*.py")
               if path.name != "compiled.py"}  # its docstring shows the line; it compiles nothing itself
    expected = {name.removeprefix("trustmarl_cli.").replace(".", "/") + ".py" for name in LOOP_MODULES}
    assert {name for name, text in sources.items() if "_jit = cached_jit(globals()" in text} == expected


LOOP_SOURCE = '''
import numba

from table2 import K
from trustmarl_cli.compiled import cached_jit

FROZEN_VALUES_DIGEST = "{digest}"
_jit = cached_jit(globals(), FROZEN_VALUES_DIGEST)


@_jit
def guarded():
    return K


@numba.njit(cache=True)
def plain():
    return K
'''


def _run(src: Path, cache: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(src), str(Path(trustmarl_cli.__file__).parents[1])]),
               NUMBA_CACHE_DIR=str(cache))
    return subprocess.run([sys.executable, "-W", "always", "-c",
                           "import loop; print(loop.guarded(), loop.plain(), loop._jit.cached)"],
                          env=env, capture_output=True, text=True, timeout=300, check=True)


def test_an_edited_constant_reaches_the_guarded_loop_where_numba_alone_keeps_the_stale_one(tmp_path):
    src, cache = tmp_path / "src", tmp_path / "cache"
    src.mkdir()
    (src / "table2.py").write_text("K = 1.5\n")
    digest = values_digest({"__name__": "loop", "K": 1.5})
    (src / "loop.py").write_text(LOOP_SOURCE.format(digest=digest))

    first = _run(src, cache)
    assert first.stdout.split() == ["1.5", "1.5", "True"]
    assert list(cache.rglob("loop.guarded-*.nbi")), "the guarded loop was cached"

    (src / "table2.py").write_text("K = 2.5\n")  # the constant's module edited, the loop module untouched
    second = _run(src, cache)
    guarded, plain, cached = second.stdout.split()
    assert plain == "1.5"  # numba's own cache: the stale value (its documented limitation)
    assert (guarded, cached) == ("2.5", "False")
    assert "compiling without numba's cache" in second.stderr and "loop:" in second.stderr
