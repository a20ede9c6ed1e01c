"""What keeps a run folder valid whatever stops the process (SIGKILL included): atomic writes
and the run folder's lock.

Every file a run writes (models, statistics, ``learning_curve.json``, ``evaluation.json``,
``run.json``) is written to a temporary file in the same folder, fsynced, and renamed over the
target (``os.replace``, atomic on POSIX; :mod:`dg_env.files.atomic`): a reader sees the old
file or the new one, never a part. A process killed mid-write leaves only its temporary
(``.<name>.tmp-<pid>-<hex>``), which :func:`remove_temporaries` clears on the next ``--resume``.

One process at a time trains in a run folder: it holds ``fcntl.flock`` on ``<run>/.lock``
(non-blocking; the kernel releases it when the process ends, however it ends), with its pid
and host written in the file, so a second ``--resume`` refuses at once, naming the holder.
"""

from __future__ import annotations

import errno
import fcntl
import os
import socket
import time
from pathlib import Path

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecNormalize

from dg_env.agents.vecnormalize_stats import vecnormalize_json
from dg_env.files.atomic import (
    TEMP_MARK,
    Writer,
    atomic_write_many,
)
from dg_env.training.errors import TrainingError

__all__ = [
    "LOCK_FILE",
    "RunLock",
    "model_writer",
    "remove_temporaries",
    "save_pair",
    "statistics_writer",
]

LOCK_FILE = ".lock"
"""The run folder's lock file (holds the holder's pid and host)."""


def model_writer(model: BaseAlgorithm) -> Writer:
    """Writes ``model``'s SB3 zip."""
    return lambda f: model.save(f)  # type: ignore[arg-type]


def statistics_writer(vecnorm: VecNormalize) -> Writer:
    """Writes ``vecnorm``'s statistics JSON
    (:func:`~dg_env.agents.vecnormalize_stats.vecnormalize_json`)."""
    text = vecnormalize_json(vecnorm).encode()
    return lambda f: f.write(text)


def save_pair(model: BaseAlgorithm, path: Path, vecnorm: VecNormalize | None, stats: Path) -> None:
    """The model zip at ``path`` and, if ``vecnorm``, its statistics at ``stats``, atomically,
    the statistics renamed last."""
    files: list[tuple[Path, Writer]] = [(path, model_writer(model))]
    if vecnorm is not None:
        files.append((stats, statistics_writer(vecnorm)))
    atomic_write_many(files)


def remove_temporaries(folder: Path) -> list[Path]:
    """Delete the temporaries a killed process left in ``folder``; returns them. Call it only
    while holding the run's lock (no other writer is alive then)."""
    found = [p for p in folder.glob(f".*{TEMP_MARK}*") if p.is_file()]
    for p in found:
        p.unlink(missing_ok=True)
    return found


class RunLock:
    """The exclusive lock on a run folder (``<run>/.lock``), held until :meth:`release` or the
    process's end.

    Raises
    ------
    TrainingError
        At once, if another process holds it: naming its pid and host.
    """

    def __init__(self, run: Path) -> None:
        self.path = run / LOCK_FILE
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            holder = _holder(fd) if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN) else None
            os.close(fd)
            if holder is None:
                raise TrainingError(f"cannot lock {self.path}: {exc}") from exc
            raise TrainingError(
                f"{run} is in use by {holder} (lock {self.path}): one process at a time "
                f"trains in a run folder; wait for it to end, or stop it"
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
