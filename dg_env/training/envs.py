"""The seed plan (training, evaluation during training, final evaluation: disjoint seeds) and
the training VecEnv it seeds.
"""

from __future__ import annotations

from typing import Any

from stable_baselines3.common.vec_env import VecEnv, VecMonitor, VecNormalize

from dg_env.params import Scenario
from dg_env.sb3 import DirectionalGyroSB3VecEnv

TRAIN_SEED_STRIDE = 10_000
"""Training envs of seed s use env seeds s·10 000 + i: disjoint across training seeds."""
EVAL_SEED = 1_000_000
"""First seed of the held-out episodes evaluated during training (never used for training)."""
FINAL_EVAL_SEED = 2_000_000
"""First seed of the held-out episodes of the final evaluation."""


def make_vec_env(
    scenario: Scenario,
    n_envs: int,
    seed: int,
    normalize: dict[str, Any] | None,
    observe_limits: bool = False,
) -> VecEnv:
    """The native batched env through its SB3 adapter, monitored and (optionally) normalized;
    ``observe_limits``: v1 observations (with the correction limits)."""
    venv: VecEnv = DirectionalGyroSB3VecEnv(
        num_envs=n_envs, scenario=scenario, observe_limits=observe_limits
    )
    venv.seed(seed * TRAIN_SEED_STRIDE)
    venv = VecMonitor(venv)
    if normalize is not None:
        venv = VecNormalize(venv, **normalize)
    return venv
