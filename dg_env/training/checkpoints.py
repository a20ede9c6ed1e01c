"""Checkpoints: saved periodically and on Ctrl-C (SIGINT) or SIGTERM, and the newest one
resumed with the run's own arguments.

A checkpoint is SB3's ``CheckpointCallback`` pair ``checkpoints/model_<steps>_steps.zip`` and
``checkpoints/model_vecnormalize_<steps>_steps.pkl``; an interrupted run adds
``model_interrupted_<steps>_steps.zip`` (and its pickle).
"""

from __future__ import annotations

import re
import signal
from pathlib import Path
from typing import Any, NamedTuple

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback
from stable_baselines3.common.vec_env import VecEnv, VecNormalize, unwrap_vec_normalize

from dg_env.training.args import TrainArgs
from dg_env.training.callbacks import ProgressCallback
from dg_env.training.errors import TrainingError
from dg_env.training.run_folder import read_run_json

CHECKPOINT_RE = re.compile(r"model_(?:interrupted_)?(\d+)_steps\.zip$")
"""A checkpoint's model zip; the group is its env steps."""
FIXED_ON_RESUME = ("scenario", "seed", "n_envs")
"""Arguments the model depends on: a resumed run always keeps its own."""


class Checkpoint(NamedTuple):
    """The newest checkpoint of a run folder."""

    model: Path
    """The model zip."""
    vecnormalize: Path | None
    """Its VecNormalize pickle, or None if the run does not normalize."""
    steps: int
    """Env steps trained when it was saved."""


def latest_checkpoint(run: Path) -> Checkpoint:
    """The newest checkpoint of a run folder.

    Raises
    ------
    TrainingError
        If the folder, its run.json or any checkpoint is missing.
    """
    if not run.is_dir():
        raise TrainingError(f"--resume: run folder {run} does not exist")
    if not (run / "run.json").is_file():
        raise TrainingError(f"--resume: {run} has no run.json: not a run folder of train/")
    found = []
    for p in (run / "checkpoints").glob("*.zip"):
        m = CHECKPOINT_RE.search(p.name)
        if m:
            found.append((int(m.group(1)), p.stat().st_mtime, p))
    if not found:
        raise TrainingError(f"--resume: {run}/checkpoints holds no checkpoint to resume from")
    steps, _, model = max(found)
    stem = model.name.replace(".zip", "").replace("model_", "model_vecnormalize_")
    pkl = model.with_name(stem + ".pkl")
    return Checkpoint(model, pkl if pkl.is_file() else None, steps)


def restore_args(args: TrainArgs, run: Path) -> None:
    """Overwrite ``args`` with the arguments saved in ``run``'s run.json.

    The hyperparameter file and :data:`FIXED_ON_RESUME` are always the run's own; any other
    argument is the command line's where it was given (differs from its default).
    """
    saved = read_run_json(run)["args"]
    if saved.get("hyperparameters"):
        args.hyperparameters = Path(saved["hyperparameters"])
    defaults = type(args)()
    for key, value in saved.items():
        if key in ("resume", "hyperparameters") or not hasattr(args, key):
            continue
        if key in FIXED_ON_RESUME or getattr(args, key) == getattr(defaults, key):
            setattr(args, key, type(getattr(defaults, key))(value))


def load_checkpoint(
    algo: type[BaseAlgorithm], checkpoint: Checkpoint, venv: VecEnv, run: Path
) -> tuple[BaseAlgorithm, VecEnv]:
    """The checkpoint's model on ``venv``, its VecNormalize statistics restored; returns the
    model and the env it trains on.

    Raises
    ------
    TrainingError
        If the model zip cannot be loaded.
    """
    if checkpoint.vecnormalize is not None:
        norm = unwrap_vec_normalize(venv)
        venv = VecNormalize.load(str(checkpoint.vecnormalize), venv if norm is None else norm.venv)
    try:
        model = algo.load(checkpoint.model, env=venv, device="cpu", tensorboard_log=str(run))
    except Exception as exc:  # a corrupt zip raises many types
        raise TrainingError(
            f"--resume: checkpoint {checkpoint.model} is unreadable ({exc})"
        ) from exc
    return model, venv


def checkpoint_callback(run: Path, every_steps: int, n_envs: int) -> CheckpointCallback:
    """SB3's CheckpointCallback saving model and VecNormalize every ``every_steps`` env steps."""
    return CheckpointCallback(
        save_freq=max(every_steps // n_envs, 1),
        save_path=str(run / "checkpoints"),
        name_prefix="model",
        save_vecnormalize=True,
    )


def save_interrupted(model: BaseAlgorithm, venv: VecEnv, run: Path) -> Path:
    """Save a checkpoint named ``model_interrupted_<steps>_steps`` (and its VecNormalize)."""
    path = run / "checkpoints" / f"model_interrupted_{model.num_timesteps}_steps.zip"
    model.save(path)
    norm = unwrap_vec_normalize(venv)
    if norm is not None:
        norm.save(str(path).replace("model_", "model_vecnormalize_").replace(".zip", ".pkl"))
    return path


def learn_with_interrupt(
    model: BaseAlgorithm,
    steps: int,
    callback: BaseCallback,
    run: Path,
    resume_cmd: str,
    progress: ProgressCallback | None = None,
) -> bool:
    """``model.learn``; on Ctrl-C (or SIGTERM) save a checkpoint and return False.

    ``progress``, if given, runs after ``callback`` and is closed however training ends."""

    def _term(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    if progress is not None:
        callback = CallbackList([callback, progress])
    previous = signal.signal(signal.SIGTERM, _term)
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
        signal.signal(signal.SIGTERM, previous)
    return True
