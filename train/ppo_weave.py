"""Train PPO on the weave env (``DirectionalGyroWeave-v0``: three corrections and a heading
rate off the route) and compare it, on held-out seeds, with lqg without a weave.

``python train/ppo_weave.py`` trains on ``weave-randomized`` with
``configs/train/ppo-weave.yaml`` through the native batched weave env (SB3 adapter,
VecNormalize), saves ``model.zip``, ``vecnormalize.json`` and ``run.json`` in
``runs/weave__ppo__<seed>__<time>/``, and prints the paired comparison on the weave test
scenarios (``weave-heading-1deg``, ``weave-heading-179deg``). The full comparison with the
weave references is ``eval/evaluate_weave.py``; the machinery is :mod:`dg_env.training.weave_runs`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from stable_baselines3 import PPO

from dg_env.cli import parse_args, run_script
from dg_env.files.package_data import TRAIN_CONFIG_DIR
from dg_env.training import TrainingError
from dg_env.training.weave_runs import WeaveTrainArgs, run_weave


@dataclass
class Args(WeaveTrainArgs):
    """Train PPO on the weave env; evaluate against lqg without a weave."""

    hyperparameters: Path = TRAIN_CONFIG_DIR / "ppo-weave.yaml"
    """hyperparameter YAML (keys are SB3 PPO keyword arguments; rl-zoo3 layout)"""


def main() -> None:
    try:
        run_weave("ppo", PPO, parse_args(Args), __file__)
    except TrainingError as exc:
        raise SystemExit(f"error: {exc}") from exc


if __name__ == "__main__":
    run_script(main)
