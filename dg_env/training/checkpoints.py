"""Checkpoints: saved periodically and on Ctrl-C (SIGINT) or SIGTERM, and the newest complete
one resumed with the run's own arguments.

A checkpoint is the pair ``checkpoints/model_<steps>_steps.zip`` and its statistics
``checkpoints/model_vecnormalize_<steps>_steps.json`` (JSON: reading it runs no code); an
interrupted run adds ``model_interrupted_<steps>_steps.zip`` (and its statistics). Both are
written atomically, the statistics last (:func:`dg_env.training.files.save_pair`), so a pair
whose statistics exist is complete. ``--resume`` takes the newest complete pair that loads and
prints which one, and each newer one it skipped and why (a model without its statistics, an
unreadable file); a ``.pkl`` (VecNormalize's pickle, as SB3's CheckpointCallback writes it) is
read only with ``--allow-pickle``.
"""

from __future__ import annotations

import io
import re
import signal
import threading
import zipfile
from pathlib import Path
from typing import Any, NamedTuple

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.vec_env import VecEnv, VecNormalize, unwrap_vec_normalize

from dg_env.agents.model_files import OPT_IN, UnsafeModelFileError, pickle_refusal
from dg_env.agents.sb3_zip import load_sb3, read_zip
from dg_env.agents.vecnormalize_stats import (
    read_vecnormalize_json,
    stats_files,
    vecnormalize_from_state,
)
from dg_env.training.args import TrainArgs
from dg_env.training.callbacks import ProgressCallback
from dg_env.training.errors import TrainingError
from dg_env.training.files import save_pair
from dg_env.training.run_folder import read_run_json

CHECKPOINT_RE = re.compile(r"model_(?:interrupted_)?(\d+)_steps\.zip$")
"""A checkpoint's model zip; the group is its env steps."""
FIXED_ON_RESUME = ("scenario", "seed", "n_envs")
"""Arguments the model depends on: a resumed run always keeps its own."""
NEVER_RESTORED = ("resume", "hyperparameters", "allow_pickle")
"""Arguments never taken from run.json (``allow_pickle``: only the command line opts in)."""


class Checkpoint(NamedTuple):
    """A complete checkpoint of a run folder."""

    model: Path
    """The model zip."""
    vecnormalize: Path | None
    """Its statistics (``.json``, or ``.pkl`` with ``--allow-pickle``), or None if the run does
    not normalize."""
    steps: int
    """Env steps trained when it was saved."""


def check_run_folder(run: Path) -> None:
    """A run folder of train/: it exists and holds run.json.

    Raises
    ------
    TrainingError
        Naming what is missing.
    """
    if not run.is_dir():
        raise TrainingError(f"--resume: run folder {run} does not exist")
    if not (run / "run.json").is_file():
        raise TrainingError(f"--resume: {run} has no run.json: not a run folder of train/")


def _unreadable_zip(path: Path) -> str | None:
    """Why the model zip is unreadable (truncated, a bad CRC, no data JSON), or None."""
    try:
        raw, _ = read_zip(path)
        with zipfile.ZipFile(io.BytesIO(raw)) as archive:
            bad = archive.testzip()
    except (ValueError, OSError, zipfile.BadZipFile) as exc:
        return str(exc).removeprefix(f"{path}: ")
    return None if bad is None else f"entry {bad} is corrupt"


def checkpoint_candidates(
    run: Path, normalized: bool = True, allow_pickle: bool = False
) -> tuple[list[Checkpoint], list[str]]:
    """The complete checkpoints of a run folder, newest first, and a note for each one skipped
    (newer than the newest complete one, or any that is incomplete).

    Raises
    ------
    TrainingError
        If the folder or its run.json is missing, it holds no checkpoint at all, or the
        newest readable pair's statistics are a pickle and ``allow_pickle`` is False (naming
        the file and the flag; an older such pair is skipped with a note).
    """
    check_run_folder(run)
    found = []
    for p in (run / "checkpoints").glob("*.zip"):
        m = CHECKPOINT_RE.search(p.name)
        if m and p.is_file():
            found.append((int(m.group(1)), p.stat().st_mtime, p))
    if not found:
        raise TrainingError(f"--resume: {run}/checkpoints holds no checkpoint to resume from")
    complete: list[Checkpoint] = []
    notes: list[str] = []
    for steps, _, model in sorted(found, reverse=True):
        why = _unreadable_zip(model)
        if why is not None:
            notes.append(f"{model} is unreadable ({why})")
            continue
        stats: Path | None = None
        if normalized:
            stats_json, stats_pickle = stats_files(model)
            if stats_json.is_file():
                try:
                    read_vecnormalize_json(stats_json)
                except ValueError as exc:
                    notes.append(f"{model}: its statistics are unreadable ({exc})")
                    continue
                stats = stats_json
            elif stats_pickle.is_file():
                if not allow_pickle:
                    refusal = pickle_refusal(
                        f"{stats_pickle} (VecNormalize statistics)", "--allow-pickle"
                    )
                    if not complete:  # the newest pair: an error, not a silent fallback
                        raise TrainingError(f"--resume: {refusal}")
                    notes.append(f"{model}: {refusal}")
                    continue
                stats = stats_pickle
            else:
                notes.append(f"{model} has no statistics ({stats_json.name}): incomplete")
                continue
        complete.append(Checkpoint(model, stats, steps))
    return complete, notes


def latest_checkpoint(run: Path, normalized: bool = True, allow_pickle: bool = False) -> Checkpoint:
    """The newest complete checkpoint of a run folder (see :func:`checkpoint_candidates`).

    Raises
    ------
    TrainingError
        If the folder, its run.json or any complete checkpoint is missing.
    """
    complete, notes = checkpoint_candidates(run, normalized, allow_pickle)
    if not complete:
        raise TrainingError(_none_complete(run, notes))
    return complete[0]


def _none_complete(run: Path, notes: list[str]) -> str:
    return (
        f"--resume: {run}/checkpoints holds no complete checkpoint to resume from; skipped: "
        + "; ".join(notes)
    )


def restore_args(args: TrainArgs, run: Path) -> None:
    """Overwrite ``args`` with the arguments saved in ``run``'s run.json.

    The hyperparameter file and :data:`FIXED_ON_RESUME` are always the run's own; any other
    argument is the command line's where it was given (differs from its default);
    ``allow_pickle`` is always the command line's.
    """
    saved = read_run_json(run)["args"]
    if saved.get("hyperparameters"):
        args.hyperparameters = Path(saved["hyperparameters"])
    defaults = type(args)()
    for key, value in saved.items():
        if key in NEVER_RESTORED or not hasattr(args, key):
            continue
        if key in FIXED_ON_RESUME or getattr(args, key) == getattr(defaults, key):
            setattr(args, key, type(getattr(defaults, key))(value))


def _load_one(
    algo: type[BaseAlgorithm],
    checkpoint: Checkpoint,
    base: VecEnv,
    run: Path,
    allow_pickle: bool,
) -> tuple[BaseAlgorithm, VecEnv]:
    venv = base
    if checkpoint.vecnormalize is not None:
        if checkpoint.vecnormalize.suffix == ".json":
            state = read_vecnormalize_json(checkpoint.vecnormalize, base.observation_space.shape)
            venv = vecnormalize_from_state(state, base)
        else:  # a pickle: only here with allow_pickle
            assert allow_pickle
            venv = VecNormalize.load(str(checkpoint.vecnormalize), base)
    kwargs: dict[str, Any] = {"env": venv, "device": "cpu", "tensorboard_log": str(run)}
    if allow_pickle:
        return algo.load(checkpoint.model, **kwargs), venv
    obs_space, act_space = base.observation_space, base.action_space
    return load_sb3(algo, checkpoint.model, obs_space, act_space, **kwargs), venv


def load_checkpoint(
    algo: type[BaseAlgorithm],
    run: Path,
    venv: VecEnv,
    normalized: bool,
    allow_pickle: bool = False,
) -> tuple[BaseAlgorithm, VecEnv, Checkpoint, list[str]]:
    """The newest complete checkpoint that loads, on ``venv`` (its VecNormalize rebuilt with the
    checkpoint's statistics); returns the model, the env it trains on, the checkpoint and a note
    for each newer one skipped.

    Raises
    ------
    TrainingError
        If no checkpoint loads (naming each one and why), or one needs a pickle read and
        ``allow_pickle`` is False.
    """
    norm = unwrap_vec_normalize(venv)
    base = venv if norm is None else norm.venv
    complete, notes = checkpoint_candidates(run, normalized, allow_pickle)
    for checkpoint in complete:
        try:
            model, trained_on = _load_one(algo, checkpoint, base, run, allow_pickle)
        except UnsafeModelFileError as exc:
            raise TrainingError(f"--resume: {str(exc).replace(OPT_IN, '--allow-pickle')}") from exc
        except Exception as exc:  # a corrupt zip raises many types
            notes.append(f"{checkpoint.model} is unreadable ({type(exc).__name__}: {exc})")
            continue
        return model, trained_on, checkpoint, notes
    raise TrainingError(_none_complete(run, notes))


class PairCheckpointCallback(BaseCallback):
    """Every ``save_freq`` calls (``n_envs`` env steps each), the checkpoint pair
    ``model_<steps>_steps.zip`` and ``model_vecnormalize_<steps>_steps.json`` (named as SB3's
    CheckpointCallback names them), written atomically, the statistics last."""

    def __init__(self, save_path: Path, save_freq: int) -> None:
        super().__init__()
        self.save_path = save_path
        self.save_freq = save_freq

    def _on_step(self) -> bool:
        if self.n_calls % self.save_freq == 0:
            save_checkpoint(self.model, self.training_env, self.save_path, "")
        return True


def save_checkpoint(model: BaseAlgorithm, venv: VecEnv, folder: Path, kind: str) -> Path:
    """The pair ``model_<kind><steps>_steps.zip`` and its statistics in ``folder``; returns the
    model's path."""
    name = f"{kind}{model.num_timesteps}_steps"
    path = folder / f"model_{name}.zip"
    save_pair(model, path, unwrap_vec_normalize(venv), stats_files(path)[0])
    return path


def checkpoint_callback(run: Path, every_steps: int, n_envs: int) -> PairCheckpointCallback:
    """The checkpoint pair every ``every_steps`` env steps."""
    return PairCheckpointCallback(run / "checkpoints", max(every_steps // n_envs, 1))


def save_interrupted(model: BaseAlgorithm, venv: VecEnv, run: Path) -> Path:
    """Save a checkpoint named ``model_interrupted_<steps>_steps`` (and its statistics)."""
    return save_checkpoint(model, venv, run / "checkpoints", "interrupted_")


def learn_with_interrupt(
    model: BaseAlgorithm,
    steps: int,
    callback: BaseCallback,
    run: Path,
    resume_cmd: str,
    progress: ProgressCallback | None = None,
) -> bool:
    """``model.learn``; on Ctrl-C (or SIGTERM) save a checkpoint and return False.

    ``progress``, if given, runs after ``callback`` and is closed however training ends. Off the
    main thread (a Ray Tune trial), signals cannot be caught there: SIGTERM is left alone."""

    def _term(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    if progress is not None:
        callback = CallbackList([callback, progress])
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _term) if main else None
    try:
        model.learn(
            total_timesteps=steps,
            callback=callback,
            reset_num_timesteps=False,
            tb_log_name="tb",
        )
    except KeyboardInterrupt:
        if progress is not None:
            progress.close()
        path = save_interrupted(model, model.get_env(), run)  # type: ignore[arg-type]
        print(f"\ninterrupted at {model.num_timesteps} steps; checkpoint {path}")
        print(f"resume with: {resume_cmd}")
        return False
    finally:
        if progress is not None:
            progress.close()
        if main:
            signal.signal(signal.SIGTERM, previous)
    return True
