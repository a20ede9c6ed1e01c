"""Atomic file writes: a reader sees the old file or the new one, never a part.

Each file is written to a temporary file in the same folder (``.<name>.tmp-<pid>-<hex>``),
fsynced, and renamed over the target (``os.replace``, atomic on POSIX); a process killed
mid-write leaves only its temporary. The run folders (:mod:`dg_env.training.files`, which clears
such temporaries on ``--resume``) and the generated files (:mod:`dg_env.files.generated`) are
written this way.
"""

from __future__ import annotations

import errno
import os
import secrets
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import IO

TEMP_MARK = ".tmp-"
"""What names a temporary file: ``.<name>.tmp-<pid>-<hex>``."""

DISK_FULL = frozenset({errno.ENOSPC, errno.EFBIG, errno.EDQUOT})
"""The errnos of a write that found no room: no space on the device, a file over the size limit
(``ulimit -f``), a quota."""


def is_disk_full(exc: BaseException) -> bool:
    """Whether ``exc`` is an OSError of :data:`DISK_FULL`."""
    return isinstance(exc, OSError) and exc.errno in DISK_FULL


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
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        if exc.filename is None:  # a failed write names no file: name the one being written
            raise OSError(exc.errno, exc.strerror, str(path)) from exc
        raise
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
