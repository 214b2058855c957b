"""The package import rules, read from the source of every module (ast), so they stay true.

Data flows one way (STYLE.md): spec -> plan -> sim ... -> episode -> train -> run -> report.
An import inside a function counts as much as one at the top: a lazy import is still a dependency.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "trustmarl_cli"

# package -> packages of trustmarl_cli it must never import
FORBIDDEN = {
    "episode": {"run", "train", "report", "cli"},
    "train": {"run", "report", "cli"},
    "run": {"train", "report", "cli"},
    "report": {"run", "train", "episode", "cli"},
    "control": {"episode", "train", "run", "report", "cli"},
    "learn": {"control", "episode", "train", "run", "report", "cli"},
    "metrics": {"episode", "train", "run", "report", "cli"},
    "sim": {"control", "learn", "episode", "train", "run", "report", "cli"},
    "spec": {"plan", "sim", "control", "learn", "episode", "train", "run", "report", "cli"},
}
# third-party module -> the only places that may import it
ONLY_IN = {
    "typer": {"cli.py"},
    "rich": {"cli.py"},
    "libsumo": {"sim"},
    "traci": {"sim"},
    "numba": {"compiled.py"},  # every compiled loop goes through compiled.cached_jit (its cache guard)
}


def _modules() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def _imports(path: Path) -> set[str]:
    """Absolute names of every module `path` imports (relative imports resolved)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = parts[: len(parts) - node.level]
                names.add(".".join((*base, node.module)) if node.module else ".".join(base))
            elif node.module:
                names.add(node.module)
                names.update(f"{node.module}.{alias.name}" for alias in node.names)
    return names


def _package_of(path: Path) -> str:
    relative = path.relative_to(PACKAGE)
    return relative.parts[0] if len(relative.parts) > 1 else relative.name


def _own_packages(names: set[str]) -> set[str]:
    return {name.split(".")[1] for name in names if name.startswith("trustmarl_cli.") and name.count(".") >= 1}


@pytest.mark.parametrize("path", _modules(), ids=lambda p: p.relative_to(PACKAGE).as_posix())
def test_package_import_rules(path):
    package = _package_of(path)
    imported = _own_packages(_imports(path))
    broken = imported & FORBIDDEN.get(package, set())
    assert not broken, f"{path.relative_to(PACKAGE)} imports {sorted(broken)}, which {package}/ must not"


@pytest.mark.parametrize("path", _modules(), ids=lambda p: p.relative_to(PACKAGE).as_posix())
def test_third_party_imports_stay_in_their_package(path):
    place = _package_of(path)
    top = {name.split(".")[0] for name in _imports(path)}
    for module, allowed in ONLY_IN.items():
        assert module not in top or place in allowed, f"{path.relative_to(PACKAGE)} imports {module}"


def test_torch_is_imported_only_lazily_outside_learn():
    """torch loads only where a policy is trained or run, never at import time of another package."""
    for path in _modules():
        if _package_of(path) == "learn":
            continue
        tree = ast.parse(path.read_text())
        top_level = [node for node in tree.body if isinstance(node, (ast.Import, ast.ImportFrom))]
        names = set()
        for node in top_level:
            names.update(a.name for a in node.names) if isinstance(node, ast.Import) else names.add(node.module or "")
        assert not {n for n in names if n.split(".")[0] == "torch"}, f"{path.relative_to(PACKAGE)} imports torch"


def test_the_rules_see_real_imports():
    """The reader finds imports of every form, so an empty set cannot pass the rules by accident."""
    stepper = _imports(PACKAGE / "episode" / "stepper.py")
    assert "trustmarl_cli.episode.fleet" in stepper
    executor = _imports(PACKAGE / "run" / "executor.py")
    assert {"run", "spec"} <= _own_packages(executor)


def test_the_distribution_version_is_the_code_version():
    """pyproject.toml takes its version from trustmarl_cli.__version__ (the one job ids carry), so the two
    cannot drift apart."""
    import tomllib

    project = tomllib.loads((PACKAGE.parent / "pyproject.toml").read_text())
    assert "version" not in project["project"] and "version" in project["project"]["dynamic"]
    assert project["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "trustmarl_cli.__version__"}
