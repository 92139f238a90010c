"""One run per output folder: an advisory lock on ``<out>/.lock`` that names the process holding it.

Two runs writing one folder would each skip or overwrite the other's trial files and
write summaries from a mixture. The lock is ``flock`` on ``<out>/.lock``: the kernel
releases it when the holder exits, however it exits (``kill -9`` included), so a
leftover file never blocks a later run. The file holds one line naming the holder (pid,
command line, start time) for the error the second run prints; it is emptied on a clean
exit and never deleted (deleting a lock file lets a third process lock a new file
while the second still waits on the old one).
"""

from __future__ import annotations

import os
import shlex
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from causalnav.errors import UserError

try:
    import fcntl
except ImportError:  # Windows: no flock; runs are not locked there (documented in the README)
    fcntl = None  # type: ignore[assignment]

LOCK_NAME = ".lock"


class FolderInUse(UserError):
    """Another process holds the output folder's lock."""


def describe_holder(path: Path) -> str:
    """The holder line written in a lock file, or a placeholder if it is empty or unreadable."""
    try:
        line = path.read_text(encoding="utf-8", errors="replace").strip()
    except OSError:
        line = ""
    return line or "a process that has not written its name yet"


@contextmanager
def run_lock(folder: str | Path) -> Iterator[Path]:
    """Hold ``<folder>/.lock`` for the duration of the block.

    Yields:
        the lock file's path.

    Raises:
        FolderInUse: another live process holds it (the message names its pid and command).
    """
    folder = Path(folder)
    path = folder / LOCK_NAME
    if fcntl is None:
        yield path
        return
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)  # not inherited by spawned workers (O_CLOEXEC)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise FolderInUse(f"--out {folder} is in use by another run ({describe_holder(path)}); wait for it to finish, "
                          "stop it, or give another --out") from None
    except BaseException:
        os.close(fd)
        raise
    try:
        command = shlex.join(["causalnav", *sys.argv[1:]]) if sys.argv and sys.argv[0] else "python"
        line = f"pid {os.getpid()}: {command}, started {time.strftime('%Y-%m-%d %H:%M:%S')}\n"
        os.ftruncate(fd, 0)
        os.pwrite(fd, line.encode("utf-8"), 0)
        yield path
    finally:
        try:
            os.ftruncate(fd, 0)
        finally:
            os.close(fd)  # releases the flock
