"""Stable-Baselines3 ``VecEnv`` adapter over the native vector env.

SB3 does not take Gymnasium vector envs. This adapter follows SB3's conventions: ``reset()``
returns only observations (seeds from ``seed()``), ``step_wait`` returns per-env info dicts,
and an episode that ended carries ``terminal_observation`` and ``TimeLimit.truncated`` so that
PPO bootstraps the value of time-outs. Autoreset is the same step, as SB3 expects.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

from dg_env.envs.vector import DirectionalGyroVectorEnv
from dg_env.params import Scenario

INFO_KEYS = ("gamma_arcmin", "beta_arcmin", "sigma_gamma_arcmin", "n_clipped")
"""Scalar diagnostics copied into each env's SB3 info dict (kept short: one dict per env)."""


class DirectionalGyroSB3VecEnv(VecEnv):
    """SB3 ``VecEnv`` of N batched DirectionalGyro envs.

    Examples
    --------
    >>> venv = DirectionalGyroSB3VecEnv(num_envs=2, scenario="paper")
    >>> _ = venv.seed(0)
    >>> venv.reset().shape
    (2, 25)
    """

    def __init__(
        self,
        num_envs: int = 8,
        scenario: str | Path | Scenario = "paper",
        vector_env: DirectionalGyroVectorEnv | None = None,
        observe_limits: bool = False,
    ) -> None:
        self.venv = vector_env or DirectionalGyroVectorEnv(
            num_envs=num_envs, scenario=scenario, observe_limits=observe_limits
        )
        self.render_mode = None
        super().__init__(
            self.venv.num_envs, self.venv.single_observation_space, self.venv.single_action_space
        )
        self._actions: np.ndarray | None = None

    @property
    def scenario(self) -> Scenario:
        """The scenario every env runs."""
        return self.venv.scenario

    def reset(self) -> VecEnvObs:
        seeds = self._seeds
        seed: list[int | None] | None = None if all(s is None for s in seeds) else list(seeds)
        obs, _ = self.venv.reset(seed=seed)
        self._reset_seeds()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_async() must be called before step_wait()")
        obs, reward, terminated, truncated, info = self.venv.step(self._actions)
        self._actions = None
        done = terminated | truncated
        infos: list[dict[str, Any]] = [
            {key: float(info[key][i]) for key in INFO_KEYS} for i in range(self.num_envs)
        ]
        for i in np.flatnonzero(done):
            infos[i]["terminal_observation"] = info["final_obs"][i]
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return obs, reward.astype(np.float32), done, infos

    def close(self) -> None:
        self.venv.close()

    def _indices(self, indices: VecEnvIndices) -> Iterable[int]:
        return self._get_indices(indices)

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        if attr_name == "render_mode":
            return [None for _ in self._indices(indices)]
        value = getattr(self.venv, attr_name)
        return [value for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise AttributeError(f"{type(self).__name__} envs are batched: cannot set {attr_name!r}")

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **kwargs: Any
    ) -> list[Any]:
        method = getattr(self.venv, method_name)
        return [method(*method_args, **kwargs) for _ in self._indices(indices)]

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        return [False for _ in self._indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None for _ in range(self.num_envs)]
