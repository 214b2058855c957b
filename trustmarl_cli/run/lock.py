"""One `trustmarl run` per results folder: an advisory lock file, `DIR/_lock.json`.

Two runs on one folder would both run every job; the second would then find
each job finished and record it as failed. So a run takes the lock before it
looks at any job and refuses at once, naming the holder (pid, host, start
time, command), when another process has it.

The lock is `fcntl.flock` on the file, held for the whole run. The kernel
drops it when the holder exits in any way (SIGKILL and crashes included), so
a lock file left by a dead run is stale by construction: the next run takes
it over and says whose it was. The holder writes who it is into the file and
removes the file on exit. Over NFS, Linux emulates flock with POSIX locks, so
runs on two hosts exclude each other; on a filesystem without working
locks across hosts only runs on the same host are excluded
(docs/decisions/runner.md).
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from datetime import datetime, timezone
from pathlib import Path

from trustmarl_cli.errors import FolderInUseError, OutputError

LOCK_NAME = "_lock.json"  # "_" keeps it out of pyarrow datasets


@dataclass(frozen=True)
class LockHolder:
    """Who holds (or held) a results folder's lock."""

    pid: int
    host: str
    started: str  # UTC, ISO 8601
    command: str

    def describe(self) -> str:
        return f"pid {self.pid} on {self.host}, started {self.started}: {self.command}"


def lock_path(out_dir: Path) -> Path:
    return Path(out_dir) / LOCK_NAME


def _me() -> LockHolder:
    command = " ".join(["trustmarl", *sys.argv[1:]]) if sys.argv and sys.argv[0] else "trustmarl run"
    return LockHolder(os.getpid(), socket.gethostname(),
                      datetime.now(timezone.utc).isoformat(timespec="seconds"), command)


def _read_holder(fd: int) -> LockHolder | None:
    """The holder recorded in an open lock file; None when it is empty or unreadable."""
    try:
        data = os.pread(fd, 64 * 1024, 0)
        record = json.loads(data)
        return LockHolder(int(record["pid"]), str(record["host"]), str(record["started"]), str(record["command"]))
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _same_file(fd: int, path: Path) -> bool:
    try:
        on_disk = os.stat(path)
    except FileNotFoundError:
        return False
    mine = os.fstat(fd)
    return (mine.st_dev, mine.st_ino) == (on_disk.st_dev, on_disk.st_ino)


def _acquire(out_dir: Path, on_notice: Callable[[str], None] | None) -> int:
    path = lock_path(out_dir)
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise OutputError(f"{path}: cannot create the lock file ({exc.strerror})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _read_holder(fd)
            os.close(fd)
            who = holder.describe() if holder is not None else f"see {path}"
            raise FolderInUseError(
                f"{out_dir}: in use by another run ({who}); wait for it or stop it, nothing was started"
            ) from None
        except OSError as exc:
            os.close(fd)
            raise OutputError(f"{path}: cannot lock the results folder ({exc.strerror})") from None
        # The holder removes the file as it leaves: a lock taken on a removed file guards nothing.
        if _same_file(fd, path):
            break
        os.close(fd)
    previous = _read_holder(fd)
    me = _me()
    if previous is not None and on_notice is not None:
        on_notice(f"took over the lock of {path}, left by a run that is no longer running ({previous.describe()})")
    data = (json.dumps(asdict(me), sort_keys=True) + "\n").encode()
    os.ftruncate(fd, 0)
    os.pwrite(fd, data, 0)
    os.fsync(fd)
    return fd


@contextmanager
def output_lock(out_dir: Path, *, on_notice: Callable[[str], None] | None = None) -> Iterator[None]:
    """Hold the results folder's lock for the block; raise FolderInUseError naming the holder if it is taken.

    `on_notice` hears about a stale lock (its holder died) being taken over.
    """
    out_dir = Path(out_dir)
    fd = _acquire(out_dir, on_notice)
    try:
        yield
    finally:
        # Removed while still held, so a run that opened the old file sees it is gone and retries.
        lock_path(out_dir).unlink(missing_ok=True)
        os.close(fd)


def recorded_holder(out_dir: Path) -> LockHolder | None:
    """The run recorded in the lock file, if there is one; it may be stale. Takes no lock."""
    path = lock_path(out_dir)
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return None
    try:
        return _read_holder(fd)
    finally:
        os.close(fd)


def holder_is_running(holder: LockHolder) -> bool | None:
    """Whether the recorded holder's process is alive: None when it ran on another host (unknown)."""
    if holder.host != socket.gethostname():
        return None
    try:
        os.kill(holder.pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, another user's
        return True
    return True
