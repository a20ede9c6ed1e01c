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

from pathlib import Path

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecNormalize

from dg_env.agents.vecnormalize_stats import vecnormalize_json
from dg_env.files.atomic import (
    TEMP_MARK,
    Writer,
    atomic_write_many,
)
from dg_env.files.folder_lock import LOCK_FILE, FolderInUseError, FolderLock
from dg_env.training.errors import TrainingError

__all__ = [
    "LOCK_FILE",
    "RunLock",
    "model_writer",
    "remove_temporaries",
    "save_pair",
    "statistics_writer",
]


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


class RunLock(FolderLock):
    """The exclusive lock on a run folder (``<run>/.lock``, :class:`FolderLock`), held until
    :meth:`release` or the process's end.

    Raises
    ------
    TrainingError
        At once, if another process holds it: naming its pid and host.
    """

    def __init__(self, run: Path) -> None:
        try:
            super().__init__(run, "one process at a time trains in a run folder")
        except FolderInUseError as exc:
            raise TrainingError(str(exc)) from exc
        except OSError as exc:
            raise TrainingError(f"cannot lock {run / LOCK_FILE}: {exc}") from exc
