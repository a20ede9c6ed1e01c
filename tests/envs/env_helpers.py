"""Helpers of the env API tests (``tests/envs/test_single_env.py``, ``test_vector_env.py``,
``test_sb3_adapter.py``): the bundled scenarios, random actions, one rollout of a single env,
and warnings as errors."""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import dg_env
from dg_env import V0_NOTICE
from dg_env.envs.single import DirectionalGyroEnv

SCENARIOS = sorted(dg_env.bundled_scenarios())
FAST_SCENARIOS = ("gnss-faults", "paper", "randomized-wide", "urban")
"""The fast tier's sample of :data:`SCENARIOS` where a test over every bundled scenario takes
more than a tenth of a second a scenario: one of each path of the step (the shared covariance
sequence; a route of legs with outages; the gate's per-env covariances; per-env randomized
matrices with drawn legs, outages and limits). The others are marked ``slow`` there
(:func:`scenario_params`)."""
assert set(FAST_SCENARIOS) <= set(SCENARIOS), FAST_SCENARIOS
HORIZON = 300
"""Steps of every bundled scenario (300 s at h = 1 s)."""


def scenario_params(*values: object) -> list[Any]:
    """One ``pytest.param(*values, scenario)`` per bundled scenario (id ``<values>-<scenario>``,
    as stacked parametrizations name them), marked ``slow`` outside :data:`FAST_SCENARIOS`."""
    return [
        pytest.param(
            *values,
            s,
            id="-".join([*map(str, values), s]),
            marks=[] if s in FAST_SCENARIOS else [pytest.mark.slow],
        )
        for s in SCENARIOS
    ]


@contextmanager
def warnings_are_errors() -> Iterator[None]:
    """Every warning an error inside (a checker's warning is a failure)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # Gymnasium's registry notice on making a v0 id now that v1 exists (v0 is kept, and is
        # what these tests check): not a checker's warning
        warnings.filterwarnings("ignore", message=V0_NOTICE, category=DeprecationWarning)
        yield


def random_actions(
    seed: int, shape: tuple[int, ...], scale: float | np.ndarray = 1.0
) -> np.ndarray:
    """Uniform random actions in [−scale, scale], float32, from their own Generator."""
    rng = np.random.default_rng(seed)
    return (rng.uniform(-1.0, 1.0, size=shape) * scale).astype(np.float32)


def raw_env(env: gym.Env) -> DirectionalGyroEnv:
    """The DirectionalGyroEnv under the wrappers gym.make adds."""
    raw = env.unwrapped
    assert isinstance(raw, DirectionalGyroEnv)
    return raw


class Rollout:
    """One trajectory of a single env: per-step obs, rewards, flags and true states."""

    def __init__(self, env: gym.Env, seed: int | None, actions: np.ndarray) -> None:
        obs, info = env.reset(seed=seed)
        self.obs = [obs]
        self.true_state = [info["true_state"]]
        self.rewards: list[float] = []
        self.flags: list[tuple[bool, bool]] = []
        for a in actions:
            obs, reward, terminated, truncated, info = env.step(a)
            self.obs.append(obs)
            self.true_state.append(info["true_state"])
            self.rewards.append(float(reward))
            self.flags.append((terminated, truncated))
            if terminated or truncated:
                break

    def same_as(self, other: Rollout) -> bool:
        return (
            len(self.obs) == len(other.obs)
            and all(np.array_equal(a, b) for a, b in zip(self.obs, other.obs, strict=True))
            and all(
                np.array_equal(a, b) for a, b in zip(self.true_state, other.true_state, strict=True)
            )
            and self.rewards == other.rewards
            and self.flags == other.flags
        )
