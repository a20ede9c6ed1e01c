"""dg-env: a Gymnasium benchmark for learned correction control of a GNSS-corrected
directional gyroscope (the model: ``docs/model.md``).

``import dg_env`` registers ``DirectionalGyro-v0`` (scenario ``paper`` unless ``scenario=`` says
otherwise) and one id per bundled scenario, ``dg_env/<Name>-v0`` (:data:`SCENARIO_IDS`), each
with a native vector entry point. An episode ends at its scenario's length:

>>> import gymnasium as gym
>>> import dg_env
>>> env = gym.make("dg_env/Nominal-v0")
>>> env.unwrapped.scenario.name, env.unwrapped.scenario.n_steps
('nominal', 300)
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
NAMESPACE = "dg_env"


def scenario_env_id(name: str, version: int = 0) -> str:
    """The registered id of a bundled scenario: ``dg_env/<CamelCase name>-v<version>``.

    >>> scenario_env_id("paper-heading-1deg")
    'dg_env/PaperHeading1deg-v0'
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"name must be a scenario's name, got {name!r:.80}")
    return f"{NAMESPACE}/{''.join(part.capitalize() for part in name.split('-'))}-v{version}"


SCENARIO_IDS = {name: scenario_env_id(name) for name in bundled_scenarios()}
"""Bundled scenario name → its registered id (the same env as ``ENV_ID`` with that scenario)."""


def _register(env_id: str, scenario: str) -> None:
    # No TimeLimit (max_episode_steps=None): the env truncates itself at its scenario's length,
    # which a registration cannot know for a scenario given at make time.
    if env_id not in registry:
        register(
            id=env_id,
            entry_point="dg_env.env:DirectionalGyroEnv",
            vector_entry_point="dg_env.vector_env:DirectionalGyroVectorEnv",
            kwargs={"scenario": scenario},
        )


_register(ENV_ID, "paper")
for _name, _env_id in SCENARIO_IDS.items():
    _register(_env_id, _name)


def make(scenario: str | Path | Scenario = "paper", **kwargs: Any) -> gym.Env:
    """``gym.make(ENV_ID, scenario=scenario, **kwargs)``; the episode ends at the scenario's own
    length (the env truncates itself)."""
    return gym.make(ENV_ID, scenario=scenario, **kwargs)


__all__ = [
    "ENV_ID",
    "NAMESPACE",
    "SCENARIO_IDS",
    "Scenario",
    "ScenarioError",
    "bundled_scenarios",
    "load_scenario",
    "make",
    "scenario_env_id",
    "score",
]
