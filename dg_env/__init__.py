"""dg-env: a Gymnasium benchmark for learned correction control of a GNSS-corrected
directional gyroscope (the paper in ``../shared/paper/``).

``import dg_env`` registers ``DirectionalGyro-v0`` (once), with a native vector entry point:

>>> import gymnasium as gym
>>> import dg_env
>>> env = gym.make("DirectionalGyro-v0", scenario="nominal")
>>> env.spec.max_episode_steps
300
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
from gymnasium.envs.registration import register, registry

from dg_env.config import ScenarioError, bundled_scenarios, load_scenario
from dg_env.normalized_score import score
from dg_env.params import Scenario

__version__ = "0.1.0"
ENV_ID = "DirectionalGyro-v0"

if ENV_ID not in registry:
    register(
        id=ENV_ID,
        entry_point="dg_env.env:DirectionalGyroEnv",
        vector_entry_point="dg_env.vector_env:DirectionalGyroVectorEnv",
        max_episode_steps=300,
        kwargs={"scenario": "paper"},
    )


def make(scenario: str | Path | Scenario = "paper", **kwargs: Any) -> gym.Env:
    """``gym.make`` with the scenario's own episode length as ``max_episode_steps``."""
    sc = load_scenario(scenario)
    kwargs.setdefault("max_episode_steps", sc.n_steps)
    return gym.make(ENV_ID, scenario=scenario, **kwargs)


__all__ = [
    "ENV_ID",
    "Scenario",
    "ScenarioError",
    "bundled_scenarios",
    "load_scenario",
    "make",
    "score",
]
