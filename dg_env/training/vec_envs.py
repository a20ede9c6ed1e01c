"""The seed plan (training, evaluation during training, final evaluation: disjoint seeds) and
the training VecEnv it seeds, with the policy's action in the units its hyperparameter file
names (``action_limits``, ``action_mapping``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, VecMonitor, VecNormalize
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

from dg_env.envs.sb3 import DirectionalGyroSB3VecEnv
from dg_env.params import Scenario
from dg_env.task.spaces import (
    ACTION_MAPPINGS,
    OBS_DIM_V1,
    REFERENCE_LIMITS,
    action_for_limits,
    map_action,
)

TRAIN_SEED_STRIDE = 10_000
"""Training envs of seed s use env seeds s·10 000 + i: disjoint across training seeds."""
EVAL_SEED = 1_000_000
"""First seed of the held-out episodes evaluated during training (never used for training)."""
FINAL_EVAL_SEED = 2_000_000
"""First seed of the held-out episodes of the final evaluation."""


class PolicyActions(VecEnvWrapper):
    """The policy's output a ∈ [−1, 1]³ as its hyperparameter file says (``action_mapping``,
    ``action_limits``): first mapped, ã = g(a) (:func:`dg_env.task.spaces.map_action`; ``linear``:
    ã = a), then, in the units of the default limits (``action_limits: reference``), the
    correction ã ∘ u_ref (u_ref = :data:`REFERENCE_LIMITS`), which the env gets as
    ã ∘ u_ref ÷ u_max of each env's own limits, clipped to [−1, 1] (the env's box).

    The limits are read from each env's latest v1 observation, as
    :class:`dg_env.agents.SB3Agent` reads them when it acts for a policy trained so: one
    mapping (:func:`dg_env.task.spaces.map_action`, :func:`dg_env.task.spaces.action_for_limits`) in
    training and in use.
    """

    def __init__(
        self,
        venv: VecEnv,
        action_limits: str = "reference",
        action_mapping: str = ACTION_MAPPINGS[0],
    ) -> None:
        if action_limits == "reference" and venv.observation_space.shape != (OBS_DIM_V1,):
            raise ValueError(
                "action_limits: reference needs the limits in the observation (env version 1)"
            )
        super().__init__(venv)
        self.action_limits = action_limits
        self.action_mapping = action_mapping
        self._obs: np.ndarray | None = None

    def reset(self) -> VecEnvObs:
        obs = self.venv.reset()
        self._obs = np.asarray(obs)
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        assert self._obs is not None, "reset() before step()"
        a = map_action(actions, self.action_mapping)
        if self.action_limits == "reference":
            a = np.clip(action_for_limits(a, REFERENCE_LIMITS, self._obs), -1.0, 1.0)
        self.venv.step_async(a.astype(np.float32))

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        self._obs = np.asarray(obs)  # after an autoreset: the next episode's first observation
        return obs, rewards, dones, infos


def make_vec_env(
    scenario: Scenario,
    n_envs: int,
    seed: int,
    normalize: dict[str, Any] | None,
    observe_limits: bool = False,
    action_limits: str = "episode",
    action_mapping: str = ACTION_MAPPINGS[0],
) -> VecEnv:
    """The native batched env through its SB3 adapter, monitored and (optionally) normalized;
    ``observe_limits``: v1 observations (with the correction limits); ``action_limits``
    ``reference``: the policy's actions in the default limits' units, ``action_mapping``: how
    its output becomes the action (:class:`PolicyActions`)."""
    venv: VecEnv = DirectionalGyroSB3VecEnv(
        num_envs=n_envs, scenario=scenario, observe_limits=observe_limits
    )
    venv.seed(seed * TRAIN_SEED_STRIDE)
    venv = VecMonitor(venv)
    if action_limits == "reference" or action_mapping != ACTION_MAPPINGS[0]:
        venv = PolicyActions(venv, action_limits, action_mapping)
    if normalize is not None:
        venv = VecNormalize(venv, **normalize)
    return venv
