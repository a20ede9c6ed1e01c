"""Train SAC on DirectionalGyro-v0 and compare it, on held-out seeds, with the paper's fixed
gains and the LQG optimum. Same run folder, evaluation, checkpoints and ``--resume`` as
``train/ppo.py``; hyperparameters from ``configs/train/sac.yaml``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from stable_baselines3 import SAC

from dg_env.cli import parse_args, run_script
from dg_env.files.package_data import TRAIN_CONFIG_DIR
from dg_env.training import TrainArgs, TrainingError, run


@dataclass
class Args(TrainArgs):
    """Train SAC on DirectionalGyro-v0; evaluate against fixed-gain and lqg."""

    hyperparameters: Path = TRAIN_CONFIG_DIR / "sac.yaml"
    """hyperparameter YAML (keys are SB3 SAC keyword arguments; rl-zoo3 layout)"""
    eval_freq: int = 50_000
    """env steps between paired evaluations on held-out seeds"""
    checkpoint_freq: int = 100_000
    """env steps between checkpoints"""


def main() -> None:
    try:
        run("sac", SAC, parse_args(Args), __file__)
    except TrainingError as exc:
        raise SystemExit(f"error: {exc}") from exc


if __name__ == "__main__":
    run_script(main)
