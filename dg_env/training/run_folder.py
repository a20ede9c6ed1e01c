"""The run folder ``runs/<scenario>__<algo>__<seed>__<time>/``: created (race-free), and filled
with the resolved scenario, the hyperparameters, the seeds, the package versions and
``run.json`` (each written atomically, :mod:`dg_env.training.files`).
"""

from __future__ import annotations

import dataclasses
import json
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml

from dg_env.agents.policy_file import POLICY_FILE, policy_file_text
from dg_env.agents.sb3_agent import RUN_HYPERPARAMETERS
from dg_env.files.atomic import atomic_write_text
from dg_env.params import Scenario
from dg_env.training.args import TrainArgs
from dg_env.training.errors import TrainingError
from dg_env.training.hyperparameters import Hyperparameters
from dg_env.training.vec_envs import EVAL_SEED, FINAL_EVAL_SEED, TRAIN_SEED_STRIDE

MODEL_FILE = "model.zip"
"""The final model, in the run folder (its VecNormalize beside it, as ``agents`` expects)."""


def versions() -> dict[str, str]:
    """Versions of Python and of every package a run depends on."""
    import filterpy
    import gymnasium
    import scipy
    import stable_baselines3

    import dg_env

    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "torch": torch.__version__,
        "gymnasium": gymnasium.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "filterpy": filterpy.__version__,
        "dg_env": dg_env.__version__,
    }


MAX_SUFFIX = 100_000
"""Run folders of one name and second tried before giving up."""


def new_run_dir(root: Path, scenario: str, algo: str, seed: int) -> Path:
    """``root/<scenario>__<algo>__<seed>__<time>/`` (``…-2``, ``…-3``, … if taken), created.

    Race-free: each name is claimed with ``mkdir`` (atomic: exactly one of the processes
    creating a name at once gets it; the others try the next suffix).
    """
    stamp = time.strftime("%Y%m%d-%H%M%S")
    root.mkdir(parents=True, exist_ok=True)
    base = f"{scenario}__{algo}__{seed}__{stamp}"
    for suffix in range(1, MAX_SUFFIX):
        run = root / (base if suffix == 1 else f"{base}-{suffix}")
        try:
            run.mkdir(exist_ok=False)
        except FileExistsError:
            continue
        (run / "checkpoints").mkdir()
        return run
    raise TrainingError(f"{root}: {MAX_SUFFIX} run folders named {base}* already exist")


def write_run_files(
    run: Path, args: TrainArgs, scenario: Scenario, hyper: Hyperparameters, algo: str
) -> None:
    """The resolved scenario (SI units), hyperparameters, seeds, versions and arguments."""
    atomic_write_text(
        run / "scenario.yaml",
        "# resolved scenario, SI units (rad, rad/s, m/s, m/s², s)\n"
        + yaml.safe_dump(dataclasses.asdict(scenario), sort_keys=False, allow_unicode=True),
    )
    # what the policy's actions mean, beside the model for whoever loads it
    atomic_write_text(
        run / POLICY_FILE, policy_file_text(hyper.action_limits, hyper.action_mapping)
    )
    resolved = {**hyper.raw, "n_envs": hyper.n_envs, "n_timesteps": hyper.n_timesteps}
    atomic_write_text(
        run / RUN_HYPERPARAMETERS,
        f"# resolved from {args.hyperparameters} and the command line\n"
        + yaml.safe_dump(resolved, sort_keys=False),
    )
    meta = {
        "algo": algo,
        "args": {k: str(v.resolve()) if isinstance(v, Path) else v for k, v in vars(args).items()},
        "seeds": {
            "train_env_seeds": [
                args.seed * TRAIN_SEED_STRIDE,
                args.seed * TRAIN_SEED_STRIDE + hyper.n_envs - 1,
            ],
            "algorithm_seed": args.seed,
            "eval_seed": EVAL_SEED,
            "final_eval_seed": FINAL_EVAL_SEED,
        },
        "versions": versions(),
        "command": sys.argv,
        "started": time.strftime("%Y-%m-%dT%H:%M:%S"),
    }
    write_run_json(run, meta)


def is_finished(run: Path) -> bool:
    """Whether the run folder holds its final model and its final evaluation (the pipeline
    writes ``evaluation.json`` after the model)."""
    return (run / MODEL_FILE).is_file() and (run / "evaluation.json").is_file()


def read_run_json(run: Path) -> dict[str, Any]:
    """run.json of a run folder, or a TrainingError naming it."""
    try:
        return json.loads((run / "run.json").read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise TrainingError(f"--resume: {run}/run.json is unreadable ({exc})") from exc


def write_run_json(run: Path, meta: dict[str, Any]) -> None:
    """``run.json``, indented one space, as every run folder writes it (atomically)."""
    atomic_write_text(run / "run.json", json.dumps(meta, indent=1) + "\n")
