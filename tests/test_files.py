"""files.atomic_write: the one atomic writer of results, checkpoints, training state and curves (issue 15)."""

from __future__ import annotations

import ast
import sys
import uuid
from pathlib import Path

import pytest

from trustmarl_cli import files
from trustmarl_cli.errors import OutputError
from trustmarl_cli.files import atomic_write, remove_temps, temp_prefix


def _temps(folder: Path) -> list[Path]:
    return sorted(path for path in folder.iterdir() if path.name.startswith("."))


def test_writes_through_a_hidden_temporary_file_and_leaves_none(tmp_path):
    target, seen = tmp_path / "sub" / "a.parquet", []

    def write(handle):
        handle.write(b"new")
        seen.extend(_temps(target.parent))
        assert not target.exists(), "the file appears only once it is whole"

    atomic_write(target, write)
    assert target.read_bytes() == b"new"
    (temp,) = seen
    assert temp.name.startswith(".a.parquet.") and temp.name.endswith(".tmp")  # hidden: pyarrow skips it
    assert temp.name.startswith(temp_prefix(target))
    assert _temps(target.parent) == []


def test_two_writers_of_one_file_never_share_a_temporary_file(tmp_path):
    target, names = tmp_path / "state.pt", []

    def outer(handle):
        handle.write(b"outer")
        names.append(_temps(tmp_path)[0].name)

        def inner(other):  # a second writer of the same file, while the first is half-way
            other.write(b"inner")
            names.extend(path.name for path in _temps(tmp_path))

        atomic_write(target, inner)
        assert target.read_bytes() == b"inner"

    atomic_write(target, outer)
    assert len(set(names)) == 2, names  # the inner writer saw both temporaries, distinct
    assert target.read_bytes() == b"outer"  # the last rename wins, whole
    assert _temps(tmp_path) == []


def test_a_colliding_temporary_name_fails_instead_of_sharing_the_file(tmp_path, monkeypatch):
    fixed = uuid.UUID(int=7)
    monkeypatch.setattr(files.uuid, "uuid4", lambda: fixed)
    target = tmp_path / "p.json"

    def outer(handle):
        handle.write(b"outer")
        with pytest.raises(FileExistsError):
            atomic_write(target, lambda other: other.write(b"inner"))

    atomic_write(target, outer)
    assert target.read_bytes() == b"outer"
    assert _temps(tmp_path) == []


@pytest.mark.parametrize("error", [ValueError("bad table"), KeyboardInterrupt()], ids=["error", "ctrl-c"])
def test_a_failing_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path, error):
    target = tmp_path / "progress.json"
    target.write_bytes(b"old")

    def write(handle):
        handle.write(b"half of the n")
        raise error

    with pytest.raises(type(error)):
        atomic_write(target, write)
    assert target.read_bytes() == b"old"
    assert _temps(tmp_path) == []


def test_exclusive_never_replaces_an_existing_file(tmp_path):
    target = tmp_path / "episodes.parquet"
    atomic_write(target, lambda handle: handle.write(b"first"), exclusive=True)
    with pytest.raises(OutputError, match="not overwritten"):
        atomic_write(target, lambda handle: handle.write(b"second"), exclusive=True)
    assert target.read_bytes() == b"first"
    assert _temps(tmp_path) == []


def test_remove_temps_removes_only_the_temporaries_of_that_file(tmp_path):
    target, other = tmp_path / "a[1].pt", tmp_path / "b.pt"  # glob characters in the name are literal
    for path in (target, other):
        path.write_bytes(b"published")
        (tmp_path / f"{temp_prefix(path)}{uuid.uuid4().hex}.tmp").write_bytes(b"partial")
    remove_temps(target)
    (left,) = _temps(tmp_path)
    assert left.name.startswith(temp_prefix(other))
    assert target.read_bytes() == other.read_bytes() == b"published"
    remove_temps(tmp_path / "missing" / "x.pt")  # no folder: nothing to do


def test_files_imports_only_the_standard_library_and_errors():
    """Every package may import files.py, so it must import none of theirs."""
    tree = ast.parse(Path(files.__file__).read_text())
    imported = {alias.name for node in ast.walk(tree) if isinstance(node, ast.Import) for alias in node.names}
    imported |= {node.module or "" for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    allowed = set(sys.stdlib_module_names) | {"__future__"}
    outside = {name for name in imported if name.split(".")[0] not in allowed} - {"trustmarl_cli.errors"}
    assert "trustmarl_cli.errors" in imported and not outside, outside
