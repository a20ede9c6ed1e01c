"""What keeps a run folder valid whatever stops the process (SIGKILL included): atomic writes
and the run folder's lock.

Every file a run writes (models, statistics, ``learning_curve.json``, ``evaluation.json``,
``run.json``) is written to a temporary file in the same folder, fsynced, and renamed over the
target (``os.replace``, atomic on POSIX): a reader sees the old file or the new one, never a
part. A process killed mid-write leaves only its temporary (``.<name>.tmp-<pid>-<hex>``),
which :func:`remove_temporaries` clears on the next ``--resume``.

One process at a time trains in a run folder: it holds ``fcntl.flock`` on ``<run>/.lock``
(non-blocking; the kernel releases it when the process ends, however it ends), with its pid
and host written in the file, so a second ``--resume`` refuses at once, naming the holder.
"""

from __future__ import annotations

import errno
import fcntl
import os
import secrets
import socket
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import IO

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecNormalize

from dg_env.agents.model_files import vecnormalize_json
from dg_env.training.errors import TrainingError

LOCK_FILE = ".lock"
"""The run folder's lock file (holds the holder's pid and host)."""
TEMP_MARK = ".tmp-"
"""What names a temporary file: ``.<name>.tmp-<pid>-<hex>``."""

Writer = Callable[[IO[bytes]], object]
"""Writes a file's content to an open binary file."""


def _fsync_dir(folder: Path) -> None:
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_temp(path: Path, write: Writer) -> Path:
    tmp = path.with_name(f".{path.name}{TEMP_MARK}{os.getpid()}-{secrets.token_hex(4)}")
    try:
        with tmp.open("xb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return tmp


def atomic_write_many(files: Sequence[tuple[Path, Writer]]) -> None:
    """Write each ``(path, writer)`` to a temporary file first, then rename them over their
    targets in order (a pair such as model and statistics changes within microseconds; in a
    checkpoint, the last file's presence marks the pair complete)."""
    temps: list[tuple[Path, Path]] = []
    try:
        for path, write in files:
            temps.append((_write_temp(path, write), path))
        for tmp, path in temps:
            os.replace(tmp, path)
    finally:
        for tmp, _ in temps:
            tmp.unlink(missing_ok=True)  # those not renamed (an error or an interrupt)
    for folder in {path.parent for path, _ in files}:
        _fsync_dir(folder)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """``path`` holds ``data`` (written atomically)."""
    atomic_write_many([(path, lambda f: f.write(data))])


def atomic_write_text(path: Path, text: str) -> None:
    """``path`` holds ``text``, UTF-8 (written atomically)."""
    atomic_write_bytes(path, text.encode())


def model_writer(model: BaseAlgorithm) -> Writer:
    """Writes ``model``'s SB3 zip."""
    return lambda f: model.save(f)  # type: ignore[arg-type]


def statistics_writer(vecnorm: VecNormalize) -> Writer:
    """Writes ``vecnorm``'s statistics JSON
    (:func:`~dg_env.agents.model_files.vecnormalize_json`)."""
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
