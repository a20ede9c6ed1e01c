"""API: the native vector env's ``NEXT_STEP`` autoreset against Gymnasium's own.

Bit for bit ``SyncVectorEnv(..., autoreset_mode=NEXT_STEP)`` of single envs over seeded runs
whose envs end at different steps (diverged and timed out); each env's random stream is its
own whatever the batch's size and the steps the other envs sit out; a loop written for
Gymnasium 1.x's default (CleanRL's: the vector ``RecordEpisodeStatistics`` read through
``infos["episode"]``) records the same episodes on both. Warnings are errors here.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from env_helpers import HORIZON, random_actions, scenario_params, warnings_are_errors
from gymnasium.vector import AutoresetMode

from dg_env import ENV_ID, ENV_ID_V1
from dg_env.envs.vector import DirectionalGyroVectorEnv

NEXT = AutoresetMode.NEXT_STEP
SCALES = np.array([1.0, 0.02, 1.5, 0.3, 0.02, 1.0, 1.0, 1.0, 1.0, 1.0])[:, None]
"""Per-env action scales: the full-range envs diverge at different steps (seven of them: where
the limits are drawn, some episodes' are too small to), the small ones run to the time-out, so
the envs fall out of step (the SAME_STEP test's, tests/envs/test_vector_env.py)."""


@pytest.fixture(autouse=True)
def _warnings_are_errors() -> Iterator[None]:
    with warnings_are_errors():
        yield


def _sync(env_id: str, scenario: str, n: int) -> gym.vector.SyncVectorEnv:
    return gym.vector.SyncVectorEnv(
        [lambda: gym.make(env_id, scenario=scenario) for _ in range(n)], autoreset_mode=NEXT
    )


def _assert_info_equal(native: dict[str, Any], sync: dict[str, Any], where: str) -> None:
    # Sync's entries where its mask is set; elsewhere (a reset env's step-only entries) 0
    for key, value in sync.items():
        if key.startswith("_"):
            continue
        mask = sync[f"_{key}"]
        got = np.asarray(native[key])
        assert np.array_equal(got[mask], np.asarray(value)[mask]), (where, key)
        assert not np.any(got[~mask]), (where, key, "a reset env's step-only entry is not 0")
    assert set(native) == {k for k in sync if not k.startswith("_")}, where


FAST = ("paper", "randomized-wide")
"""The fast tier's sample: the fixed matrices and every per-env draw (limits, outages, legs)."""


@pytest.mark.parametrize(
    "scenario",
    [
        p if p.values[0] in FAST else pytest.param(*p.values, marks=pytest.mark.slow, id=p.id)
        for p in scenario_params()
    ],
)
def test_next_step_equals_sync_vector_env_bit_for_bit(scenario: str) -> None:
    n = len(SCALES)
    native = gym.make_vec(ENV_ID_V1, num_envs=n, scenario=scenario, autoreset_mode=NEXT)
    assert isinstance(native, DirectionalGyroVectorEnv)
    assert native.metadata["autoreset_mode"] is NEXT
    sync = _sync(ENV_ID_V1, scenario, n)
    obs, info = native.reset(seed=20)
    obs_s, info_s = sync.reset(seed=20)
    assert np.array_equal(obs, obs_s)
    _assert_info_equal(info, info_s, "reset")
    ends = [0, 0]
    # past the time-out at HORIZON: divergences before it, the time-outs and their reset steps
    for t, a in enumerate(random_actions(4, (HORIZON + 20, n, 3), scale=SCALES)):
        obs, reward, terminated, truncated, info = native.step(a)
        obs_s, reward_s, terminated_s, truncated_s, info_s = sync.step(a)
        where = f"step {t}"
        assert np.array_equal(obs, obs_s), where
        assert np.array_equal(reward, reward_s), where
        assert np.array_equal(terminated, terminated_s), where
        assert np.array_equal(truncated, truncated_s), where
        _assert_info_equal(info, info_s, where)
        ends[0] += int(terminated.sum())
        ends[1] += int(truncated.sum())
    assert ends[0] >= 2 and ends[1] >= 2, ends  # both kinds of end, and their reset steps


def test_each_env_is_its_own_whatever_the_batch_and_the_steps_others_sit_out() -> None:
    # env i of a batch of 10 (others ending and sitting out reset steps at other times) against
    # the same env alone (seed 20 + i, its own actions)
    actions = random_actions(5, (2 * HORIZON + 50, len(SCALES), 3), scale=SCALES)
    batch = DirectionalGyroVectorEnv(len(SCALES), "randomized-wide", autoreset_mode=NEXT)
    rows = [batch.reset(seed=20)[0]]
    rows += [batch.step(a)[0] for a in actions]
    for i in (0, 1, 3):
        alone = DirectionalGyroVectorEnv(1, "randomized-wide", autoreset_mode="NextStep")
        mine = [alone.reset(seed=20 + i)[0][0]]
        mine += [alone.step(a[i : i + 1])[0][0] for a in actions]
        assert np.array_equal(np.stack(mine), np.stack(rows)[:, i]), i


def _episodes(envs: gym.vector.VectorEnv, actions: np.ndarray) -> list[tuple[int, int, Any]]:
    # CleanRL's ppo_continuous_action.py logic on Gymnasium 1.x: (step, env, return, length)
    envs = gym.wrappers.vector.RecordEpisodeStatistics(envs)
    envs.reset(seed=3)
    seen = []
    for t, a in enumerate(actions):
        _, _, _, _, infos = envs.step(a)
        if "episode" in infos:
            for i in np.flatnonzero(infos["_episode"]):
                seen.append((t, int(i), (infos["episode"]["r"][i], infos["episode"]["l"][i])))
    return seen


def test_a_loop_for_the_default_mode_records_the_same_episodes_as_on_sync_vector_env() -> None:
    n = 4
    actions = random_actions(6, (2 * HORIZON + 20, n, 3), scale=SCALES[:n])
    native = _episodes(gym.make_vec(ENV_ID, num_envs=n, autoreset_mode=NEXT), actions)
    sync = _episodes(_sync(ENV_ID, "paper", n), actions)
    assert native == sync
    assert len(native) >= 2 * n and {i for _, i, _ in native} == set(range(n))


def test_the_mode_is_checked_and_the_weave_env_refuses_next_step() -> None:
    for bad in (AutoresetMode.DISABLED, "Disabled", "next", 1):
        with pytest.raises(ValueError, match="autoreset_mode must be"):
            DirectionalGyroVectorEnv(2, autoreset_mode=bad)
    with pytest.raises(ValueError, match="the weave env resets SAME_STEP only"):
        gym.make_vec("DirectionalGyroWeave-v0", num_envs=2, autoreset_mode=NEXT)
    default = DirectionalGyroVectorEnv(2)
    assert default.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    assert DirectionalGyroVectorEnv.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
