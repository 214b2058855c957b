"""Atomic file writes, the one way results, checkpoints, training state and curves reach the disk.

`atomic_write(path, write)` hands `write` a handle on a uniquely named hidden
temporary file in the folder of `path` (`.<name>.<32 hex>.tmp`), fsyncs it,
renames it into place (or, with `exclusive`, links it, so an existing file is
never replaced) and fsyncs the folder, so the new name survives a power loss.
A reader sees the old file or the whole new one, never a part; two writers
never share a temporary file; a crash or kill leaves at most a hidden
temporary file, which `remove_temps` clears once no writer is left. Names
starting with "." are skipped by pyarrow.dataset, so a temporary file never
leaks into a table. Standard library only (and errors.py): every package may
import it.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Callable
from glob import escape
from pathlib import Path
from typing import BinaryIO

from trustmarl_cli.errors import OutputError

TEMP_SUFFIX = ".tmp"


def temp_prefix(path: Path) -> str:
    """How every temporary file of `path` starts: hidden, and named after the file it becomes."""
    return f".{Path(path).name}."


def fsync_dir(directory: Path) -> None:
    """Make a rename in `directory` durable; some filesystems cannot fsync a folder, which is harmless."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write(path: Path, write: Callable[[BinaryIO], object], *, exclusive: bool = False) -> None:
    """Write `path` through `write(handle)` on a hidden temporary file: all of it appears, or nothing changes.

    The folder is created if needed. If `write` raises (KeyboardInterrupt included),
    the temporary file is removed and `path` is left as it was. With `exclusive`, an
    existing `path` is never replaced (a hard link fails if the name exists; OutputError),
    even against a concurrent writer; filesystems without hard links fall back to a checked rename.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{temp_prefix(path)}{uuid.uuid4().hex}{TEMP_SUFFIX}")
    handle = open(tmp, "xb")  # "x": never share (or remove) another writer's file, even on a uuid collision
    try:
        with handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        if exclusive:
            _link_or_rename(tmp, path)
        else:
            os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)  # after a link, or when `write` or the rename failed
    fsync_dir(path.parent)


def _link_or_rename(tmp: Path, path: Path) -> None:
    try:
        os.link(tmp, path)
    except FileExistsError:
        raise OutputError(f"{path}: already exists; not overwritten") from None
    except OSError:
        if path.exists():
            raise OutputError(f"{path}: already exists; not overwritten") from None
        os.replace(tmp, path)


def remove_temps(path: Path) -> None:
    """Remove the temporary files that killed writers of `path` left; call it only when no writer is left."""
    path = Path(path)
    if path.parent.is_dir():
        for stale in path.parent.glob(f"{escape(temp_prefix(path))}*{TEMP_SUFFIX}"):
            stale.unlink(missing_ok=True)
