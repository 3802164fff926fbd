"""One process per run folder: an exclusive ``flock`` on ``DIR/.peridax.lock``, which records its holder.

The kernel releases a ``flock`` when its holder dies, however it dies (SIGKILL included), so a lock
left by a killed process is stale by construction: the next ``run`` or ``resume`` takes it over in
the same atomic ``flock`` call that a live holder would make fail. Two takeovers cannot both win:
``flock`` grants ``LOCK_EX`` to one open file at a time. The lock file is never deleted (deleting it
would let two processes lock two different files); a holder that finds the path re-created under it
starts again.
"""

from __future__ import annotations

import fcntl
import os
import socket
import time
from pathlib import Path

from ._errors import ResultsError

LOCK = ".peridax.lock"


class FolderLock:
    """A held lock on a run folder; ``previous`` is what the lock file said before (a stale holder), or ''."""

    def __init__(self, fd: int, path: Path, previous: str):
        self.fd, self.path, self.previous = fd, path, previous

    def release(self) -> None:
        """Give the folder back (also done by the kernel when the process ends)."""
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


def acquire(directory: str | os.PathLike) -> FolderLock:
    """Lock ``directory`` for this process, or raise :class:`ResultsError` naming the live holder (pid, host)."""
    path = Path(directory) / LOCK
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise ResultsError(
                f"{directory} is in use by another peridax process ({_holder(path)}); "
                "wait for it to end or stop it, then try again"
            ) from None
        if _same_file(fd, path):
            break
        os.close(fd)  # the file was replaced between open and flock: lock the new one
    previous = os.pread(fd, 4096, 0).decode("utf-8", "replace").strip()
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"pid {os.getpid()} on host {socket.gethostname()}\n".encode(), 0)
    return FolderLock(fd, path, previous)


def _same_file(fd: int, path: Path) -> bool:
    try:
        return os.fstat(fd).st_ino == os.stat(path).st_ino
    except FileNotFoundError:
        return False


def _holder(path: Path) -> str:
    """The holder's record; a holder that has just taken the lock may not have written it yet."""
    for _ in range(20):
        try:
            text = path.read_text(encoding="utf-8", errors="replace").strip()
        except OSError:
            text = ""
        if text:
            return text
        time.sleep(0.01)
    return "pid not recorded yet"
