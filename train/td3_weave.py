"""Train TD3 (the off-policy baseline) on the weave env and compare it, on held-out seeds,
with lqg without a weave: ``train/ppo_weave.py`` with ``configs/train/td3-weave.yaml``
(same run folder, ``runs/weave__td3__<seed>__<time>/``, and final comparison).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from stable_baselines3 import TD3

from dg_env.cli import parse_args, run_script
from dg_env.files.package_data import TRAIN_CONFIG_DIR
from dg_env.training import TrainingError
from dg_env.training.weave_runs import WeaveTrainArgs, run_weave


@dataclass
class Args(WeaveTrainArgs):
    """Train TD3 on the weave env; evaluate against lqg without a weave."""

    hyperparameters: Path = TRAIN_CONFIG_DIR / "td3-weave.yaml"
    """hyperparameter YAML (keys are SB3 TD3 keyword arguments; rl-zoo3 layout)"""


def main() -> None:
    try:
        run_weave("td3", TD3, parse_args(Args), __file__)
    except TrainingError as exc:
        raise SystemExit(f"error: {exc}") from exc


if __name__ == "__main__":
    run_script(main)
