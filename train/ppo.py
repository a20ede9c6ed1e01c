"""Train PPO on DirectionalGyro-v0 and compare it, on held-out seeds, with the paper's fixed
gains and the LQG optimum.

``python train/ppo.py`` (no arguments) trains on ``nominal`` with ``configs/train/ppo.yaml``
through the native batched vector env (SB3 adapter, VecNormalize), then prints the paired
comparison on ``nominal`` and ``paper``. Everything goes to
``runs/<scenario>__ppo__<seed>__<time>/``: resolved scenario, hyperparameters, seeds, package
versions, TensorBoard logs, checkpoints, the model and its VecNormalize statistics,
``learning_curve.json`` and ``evaluation.json``. Ctrl-C saves a checkpoint; ``--resume RUN``
continues from the newest one.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from stable_baselines3 import PPO

from dg_env.cli import parse_args, run_script
from dg_env.files.package_data import TRAIN_CONFIG_DIR
from dg_env.training import TrainArgs, TrainingError, run


@dataclass
class Args(TrainArgs):
    """Train PPO on DirectionalGyro-v0; evaluate against fixed-gain and lqg."""

    hyperparameters: Path = TRAIN_CONFIG_DIR / "ppo.yaml"
    """hyperparameter YAML (keys are SB3 PPO keyword arguments; rl-zoo3 layout)"""


def main() -> None:
    try:
        run("ppo", PPO, parse_args(Args), __file__)
    except TrainingError as exc:
        raise SystemExit(f"error: {exc}") from exc


if __name__ == "__main__":
    run_script(main)
