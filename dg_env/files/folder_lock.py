"""One process at a time in a folder: ``fcntl.flock`` on ``<folder>/.lock``, non-blocking, with
the holder's pid, host and start time written in the file, so that a second process refuses at
once, naming the holder. The kernel releases the lock when the process ends, however it ends
(SIGKILL included), so a folder is never left locked.

>>> import tempfile, pathlib
>>> folder = pathlib.Path(tempfile.mkdtemp())
>>> lock = FolderLock(folder)
>>> FolderLock(folder)  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
dg_env.files.folder_lock.FolderInUseError: ... is in use by pid ... on host ...
>>> lock.release()
>>> FolderLock(folder).release()
"""

from __future__ import annotations

import errno
import fcntl
import os
import socket
import time
from pathlib import Path

LOCK_FILE = ".lock"
"""The lock file of a folder (holds the holder's pid and host)."""


class FolderInUseError(RuntimeError):
    """Another process holds the folder's lock; the message names it."""


class FolderLock:
    """The exclusive lock on ``folder`` (``<folder>/.lock``), held until :meth:`release` or the
    process's end.

    Raises
    ------
    FolderInUseError
        At once, if another process holds it: naming its pid and host.
    OSError
        If the lock file cannot be created or locked for another reason.
    """

    def __init__(self, folder: Path, why: str = "one process at a time writes here") -> None:
        self.path = folder / LOCK_FILE
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN):
                os.close(fd)
                raise
            holder = _holder(fd)
            os.close(fd)
            raise FolderInUseError(
                f"{folder} is in use by {holder} (lock {self.path}): {why}; wait for it to end, "
                "or stop it"
            ) from exc
        self.fd: int | None = fd
        info = (
            f"pid {os.getpid()} on host {socket.gethostname()} "
            f"since {time.strftime('%Y-%m-%dT%H:%M:%S')}\n"
        )
        os.ftruncate(fd, 0)
        os.pwrite(fd, info.encode(), 0)
        os.fsync(fd)

    def release(self) -> None:
        """Clear the holder and unlock (nothing if already released)."""
        if self.fd is None:
            return
        try:
            os.ftruncate(self.fd, 0)
            fcntl.flock(self.fd, fcntl.LOCK_UN)
        finally:
            os.close(self.fd)
            self.fd = None


def _holder(fd: int) -> str:
    """The holder written in the lock file (it writes it right after locking: wait a little
    for it)."""
    text = ""
    for _ in range(20):
        text = os.pread(fd, 4096, 0).decode(errors="replace").strip()
        if text:
            return text
        time.sleep(0.05)
    return "another process (its pid not yet written)"
