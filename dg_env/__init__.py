"""dg-env: a Gymnasium benchmark for learned correction control of a GNSS-corrected
directional gyroscope (the model: ``docs/model.md``).

``import dg_env`` registers ``DirectionalGyro-v1``, the recommended id (scenario ``paper`` unless
``scenario=`` says otherwise), and one id per bundled scenario, ``dg_env/<Name>-v1``
(:data:`SCENARIO_IDS_V1`), each with a native vector entry point; v0 (:data:`ENV_ID`,
:data:`SCENARIO_IDS`) stays registered unchanged, and Gymnasium notes that v1 exists each time a
v0 id is made (the env's Version History). An episode ends at its scenario's length:

>>> import gymnasium as gym
>>> import dg_env
>>> env = gym.make("dg_env/Nominal-v1")
>>> env.unwrapped.scenario.name, env.unwrapped.scenario.n_steps, env.observation_space.shape
('nominal', 300, (28,))
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
from gymnasium.envs.registration import register, registry

from dg_env.analysis.score import score
from dg_env.params import Scenario
from dg_env.scenarios import ScenarioError, bundled_scenarios, load_scenario, weave_scenarios

__version__ = "0.2.0"
ENV_ID = "DirectionalGyro-v0"
ENV_ID_V1 = "DirectionalGyro-v1"
"""v1, the recommended id: the observation ends with the correction limits (28 entries; the env's
Version History)."""
RECOMMENDED_ENV_ID = ENV_ID_V1
"""The id the README, the examples and :func:`make` use (the latest version)."""
ENV_ID_WEAVE = "DirectionalGyroWeave-v0"
"""The weave env: a fourth action, the heading rate off the route (:mod:`dg_env.envs.weave`)."""
NAMESPACE = "dg_env"
V0_NOTICE = r".*is out of date\. You should consider upgrading to version `v1`"
"""The message of Gymnasium's DeprecationWarning on making a v0 id once its v1 is registered
(for ``warnings.filterwarnings``): v0 stays, and the notice only says that v1 exists."""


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
SCENARIO_IDS_V1 = {name: scenario_env_id(name, 1) for name in bundled_scenarios()}
"""Bundled scenario name → its v1 id (``ENV_ID_V1`` with that scenario: limits observed)."""


WEAVE_SCENARIO_IDS = {name: scenario_env_id(name) for name in weave_scenarios()}
"""Weave scenario name → its registered id (``ENV_ID_WEAVE`` with that scenario)."""


def _register(env_id: str, scenario: str, observe_limits: bool, weave: bool = False) -> None:
    # No TimeLimit (max_episode_steps=None): the env truncates itself at its scenario's length,
    # which a registration cannot know for a scenario given at make time.
    if env_id not in registry:
        kwargs: dict[str, Any] = {"scenario": scenario}
        if observe_limits and not weave:
            kwargs["observe_limits"] = True
        module, name = ("envs.weave", "Weave") if weave else ("envs.single", "DirectionalGyro")
        vector = "envs.weave:WeaveVectorEnv" if weave else "envs.vector:DirectionalGyroVectorEnv"
        register(
            id=env_id,
            entry_point=f"dg_env.{module}:{name}Env",
            vector_entry_point=f"dg_env.{vector}",
            kwargs=kwargs,
        )


_register(ENV_ID, "paper", False)
_register(ENV_ID_V1, "paper", True)
for _name in SCENARIO_IDS:
    _register(SCENARIO_IDS[_name], _name, False)
    _register(SCENARIO_IDS_V1[_name], _name, True)
_register(ENV_ID_WEAVE, "weave-heading-1deg", True, weave=True)
for _name in WEAVE_SCENARIO_IDS:
    _register(WEAVE_SCENARIO_IDS[_name], _name, True, weave=True)


def make(scenario: str | Path | Scenario = "paper", **kwargs: Any) -> gym.Env:
    """``gym.make(RECOMMENDED_ENV_ID, scenario=scenario, **kwargs)``: the latest version, v1;
    the episode ends at the scenario's own length (the env truncates itself)."""
    return gym.make(RECOMMENDED_ENV_ID, scenario=scenario, **kwargs)


__all__ = [
    "ENV_ID",
    "ENV_ID_V1",
    "ENV_ID_WEAVE",
    "NAMESPACE",
    "RECOMMENDED_ENV_ID",
    "SCENARIO_IDS",
    "SCENARIO_IDS_V1",
    "V0_NOTICE",
    "WEAVE_SCENARIO_IDS",
    "Scenario",
    "ScenarioError",
    "bundled_scenarios",
    "load_scenario",
    "make",
    "scenario_env_id",
    "score",
]
