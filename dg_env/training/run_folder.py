"""The run folder ``runs/<scenario>__<algo>__<seed>__<time>/``: created, and filled with the
resolved scenario, the hyperparameters, the seeds, the package versions and ``run.json``.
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

from dg_env.params import Scenario
from dg_env.training.args import TrainArgs
from dg_env.training.envs import EVAL_SEED, FINAL_EVAL_SEED, TRAIN_SEED_STRIDE
from dg_env.training.errors import TrainingError
from dg_env.training.hyperparameters import Hyperparameters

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


def new_run_dir(root: Path, scenario: str, algo: str, seed: int) -> Path:
    """``root/<scenario>__<algo>__<seed>__<time>/``, created."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    run = root / f"{scenario}__{algo}__{seed}__{stamp}"
    suffix = 1
    while run.exists():
        suffix += 1
        run = root / f"{scenario}__{algo}__{seed}__{stamp}-{suffix}"
    (run / "checkpoints").mkdir(parents=True)
    return run


def write_run_files(
    run: Path, args: TrainArgs, scenario: Scenario, hyper: Hyperparameters, algo: str
) -> None:
    """The resolved scenario (SI units), hyperparameters, seeds, versions and arguments."""
    (run / "scenario.yaml").write_text(
        "# resolved scenario, SI units (rad, rad/s, m/s, m/s², s)\n"
        + yaml.safe_dump(dataclasses.asdict(scenario), sort_keys=False, allow_unicode=True)
    )
    resolved = {**hyper.raw, "n_envs": hyper.n_envs, "n_timesteps": hyper.n_timesteps}
    (run / "hyperparameters.yaml").write_text(
        f"# resolved from {args.hyperparameters} and the command line\n"
        + yaml.safe_dump(resolved, sort_keys=False)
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


def read_run_json(run: Path) -> dict[str, Any]:
    """run.json of a run folder, or a TrainingError naming it."""
    try:
        return json.loads((run / "run.json").read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise TrainingError(f"--resume: {run}/run.json is unreadable ({exc})") from exc


def write_run_json(run: Path, meta: dict[str, Any]) -> None:
    """``run.json``, indented one space, as every run folder writes it."""
    (run / "run.json").write_text(json.dumps(meta, indent=1) + "\n")
