"""API: the native vector env (:class:`dg_env.envs.vector.DirectionalGyroVectorEnv`).

Against N single envs bit for bit (across the SAME_STEP autoreset, over every bundled
scenario: over ``env_helpers.FAST_SCENARIOS`` in the fast tier); a CleanRL-style
``SyncVectorEnv`` against it; then its bad input, its clipping counts and its frames (one per
env, as the single envs draw them). Warnings are errors here.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from clean_runs import run_cleanly
from env_helpers import HORIZON, random_actions, scenario_params, warnings_are_errors

from dg_env import ENV_ID
from dg_env.envs.single import DirectionalGyroEnv
from dg_env.envs.vector import DirectionalGyroVectorEnv
from dg_env.scenarios import load_scenario


@pytest.fixture(autouse=True)
def _warnings_are_errors() -> Iterator[None]:
    # every test here runs with warnings as errors: a checker's warning is a failure
    with warnings_are_errors():
        yield


# ------------------------------------------------------------------ vector env ≡ single envs


def _assert_vector_equals_singles(
    scenario: str, n_envs: int, seed: int, actions: np.ndarray
) -> tuple[int, int]:
    """Step the native vector env and n single envs side by side; returns (#terminated,
    #truncated) episode ends seen. Single env i is seeded seed + i, then reset without seed."""
    venv = gym.make_vec(ENV_ID, num_envs=n_envs, scenario=scenario)
    assert isinstance(venv, DirectionalGyroVectorEnv)
    singles = [gym.make(ENV_ID, scenario=scenario) for _ in range(n_envs)]
    obs, info = venv.reset(seed=seed)
    for i, env in enumerate(singles):
        obs_i, info_i = env.reset(seed=seed + i)
        assert np.array_equal(obs[i], obs_i)
        assert np.array_equal(info["true_state"][i], info_i["true_state"])
    ends = [0, 0]
    for t, a in enumerate(actions):
        obs, reward, terminated, truncated, info = venv.step(a)
        final = info.get("_final_obs", np.zeros(n_envs, dtype=bool))
        for i, env in enumerate(singles):
            obs_i, reward_i, term_i, trunc_i, info_i = env.step(a[i])
            where = f"step {t}, env {i}"
            assert reward[i] == reward_i, where
            assert (bool(terminated[i]), bool(truncated[i])) == (term_i, trunc_i), where
            assert bool(final[i]) == (term_i or trunc_i), where
            if term_i or trunc_i:
                ends[0 if term_i else 1] += 1
                assert np.array_equal(info["final_obs"][i], obs_i), where
                assert np.array_equal(info["final_info"]["true_state"][i], info_i["true_state"])
                obs_i, info_i = env.reset()
            assert np.array_equal(obs[i], obs_i), where
            assert np.array_equal(info["true_state"][i], info_i["true_state"]), where
            if "nis" in info_i:
                assert info["nis"][i] == info_i["nis"], where
    return ends[0], ends[1]


@pytest.mark.parametrize("scenario", scenario_params())
def test_vector_env_of_one_equals_single_env(scenario: str) -> None:
    actions = random_actions(3, (2 * HORIZON + 10, 1, 3), scale=0.05)
    terminated, truncated = _assert_vector_equals_singles(scenario, 1, 11, actions)
    assert (terminated, truncated) == (0, 2)


@pytest.mark.parametrize("scenario", scenario_params())
def test_vector_env_equals_single_envs_across_autoreset(scenario: str) -> None:
    # per-env action scales: the full-range envs diverge (terminate) at different steps (seven
    # of them: where the limits are drawn, some episodes' are too small to), the small ones
    # run to the time-out, the 1.5 one is clipped; so the envs fall out of step
    scale = np.array([1.0, 0.02, 1.5, 0.3, 0.02, 1.0, 1.0, 1.0, 1.0, 1.0])[:, None]
    actions = random_actions(4, (2 * HORIZON + 100, len(scale), 3), scale=scale)
    terminated, truncated = _assert_vector_equals_singles(scenario, len(scale), 20, actions)
    assert terminated >= 2 and truncated >= 2, (terminated, truncated)


def test_vector_env_rejects_bad_num_envs() -> None:
    for bad in (0, -3):
        with pytest.raises(ValueError, match="num_envs must be a positive integer"):
            DirectionalGyroVectorEnv(num_envs=bad)
    with pytest.raises(ValueError, match="num_envs"):
        gym.make_vec(ENV_ID, num_envs=0)


# ------------------------------------------------------------------ CleanRL-style


def make_env(idx: int, scenario: str = "paper") -> Callable[[], gym.Env]:
    """CleanRL's thunk: each sub-env built in its own call, with episode statistics."""

    def thunk() -> gym.Env:
        env = gym.make(ENV_ID, scenario=scenario)
        return gym.wrappers.RecordEpisodeStatistics(env)

    return thunk


def test_cleanrl_style_sync_vector_env_equals_the_native_one() -> None:
    envs = gym.vector.SyncVectorEnv([make_env(i) for i in range(4)])
    assert envs.single_action_space == DirectionalGyroEnv(scenario="paper").action_space
    obs, _ = envs.reset(seed=1)
    native = DirectionalGyroVectorEnv(num_envs=4)
    native_obs, _ = native.reset(seed=1)
    assert np.array_equal(obs, native_obs)  # both seed sub-env i with seed + i
    zero = np.zeros((4, 3), np.float32)
    for _ in range(HORIZON):
        obs, reward, terminated, truncated, info = envs.step(zero)
        native_obs, native_reward, *_ = native.step(zero)
        if not truncated.any():
            assert np.array_equal(obs, native_obs) and np.array_equal(reward, native_reward)
    assert truncated.all() and not terminated.any()
    assert np.array_equal(info["episode"]["l"], [HORIZON] * 4)


# ------------------------------------------------------------------ bad input


def test_wrong_action_shape_of_the_vector_env_is_a_value_error() -> None:
    venv = DirectionalGyroVectorEnv(num_envs=3)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must have shape \(3, 3\), got \(3,\)"):
        venv.step(np.zeros(3, np.float32))


@pytest.mark.parametrize("seed", [1.5, -1, "3", np.float64(2.0)])
def test_vector_reset_validates_seeds_as_the_single_env(seed: Any) -> None:
    with pytest.raises(gym.error.Error) as single:
        DirectionalGyroEnv().reset(seed=seed)
    with pytest.raises(gym.error.Error) as vector:
        DirectionalGyroVectorEnv(num_envs=2).reset(seed=seed)
    assert str(vector.value) == str(single.value)
    with pytest.raises(gym.error.Error):  # a per-env list: each entry by the same rule
        DirectionalGyroVectorEnv(num_envs=2).reset(seed=[0, seed])


# ------------------------------------------------------------------ clipping


def test_vector_env_counts_clipping_per_env() -> None:
    venv = DirectionalGyroVectorEnv(num_envs=3)
    venv.reset(seed=0)
    actions = np.array([[0.0, 0.0, 0.0], [1.5, 0.0, 0.0], [-2.0, 2.0, 9.0]], np.float32)
    for expected_total in ([0, 1, 3], [0, 2, 6]):
        *_, info = venv.step(actions)
        np.testing.assert_array_equal(info["n_clipped"], [0, 1, 3])
        np.testing.assert_array_equal(info["n_clipped_total"], expected_total)


# ------------------------------------------------------------------ rendering


def test_vector_env_renders_one_frame_per_env_as_the_single_envs() -> None:
    n_envs, seed, horizon = 3, 5, 5
    venv = gym.make_vec(
        ENV_ID,
        num_envs=n_envs,
        vectorization_mode="vector_entry_point",
        render_mode="rgb_array",
        max_episode_steps=horizon,
    )
    assert isinstance(venv, DirectionalGyroVectorEnv) and venv.render_mode == "rgb_array"
    assert "rgb_array" in venv.metadata["render_modes"]
    singles = [gym.make(ENV_ID, render_mode="rgb_array") for _ in range(n_envs)]
    venv.reset(seed=seed)
    for i, env in enumerate(singles):
        env.reset(seed=seed + i)
    rng = np.random.default_rng(2)
    for k in range(1, horizon + 3):  # across the autoreset at the horizon
        actions = (rng.uniform(-1.0, 1.0, (n_envs, 3)) * 0.3).astype(np.float32)
        venv.step(actions)
        for env, action in zip(singles, actions, strict=True):
            env.step(action)
            if k == horizon:
                env.reset()
        if k in (1, horizon, horizon + 2):
            frames = venv.render()
            assert isinstance(frames, tuple) and len(frames) == n_envs
            for frame, env in zip(frames, singles, strict=True):
                assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
                assert np.array_equal(frame, env.render())
    renderer = venv.unwrapped._renderer
    venv.close()
    assert renderer.figure is None


def test_vector_env_render_mode_is_checked() -> None:
    with pytest.raises(ValueError, match="render_mode must be one of"):
        DirectionalGyroVectorEnv(num_envs=2, render_mode="ansi")
    venv = DirectionalGyroVectorEnv(num_envs=2)
    venv.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode=None"):
        assert venv.render() is None
    with pytest.raises(RuntimeError, match=r"call reset\(\) before render\(\)"):
        DirectionalGyroVectorEnv(num_envs=2, render_mode="rgb_array").render()


@pytest.mark.slow
def test_the_planned_memory_is_within_a_quarter_of_the_measured_peak(tmp_path: Path) -> None:
    # eval/bench_memory.py: each env class (fixed matrices, per-env randomized matrices, the
    # weave env) built at 8000 envs in a fresh interpreter, its peak resident memory against
    # what the constructor planned (dg_env.envs.memory; the script's default run covers every
    # bundled scenario)
    scenarios = ["paper", "randomized-wide", "weave-randomized"]
    args = ["--num-envs", "8000", "--steps", "2", "--scenarios", ",".join(scenarios)]
    done = run_cleanly("eval/bench_memory.py", args, tmp_path)
    rows = re.findall(r"^(\S+) +(\S+) +(\d+) +(\d+) +([\d.]+)$", done.stdout, re.M)
    assert [r[1] for r in rows] == scenarios, done.stdout
    for env_id, scenario, plan, peak, ratio in rows:
        assert 0.75 <= int(plan) / int(peak) <= 1.25, (env_id, scenario, plan, peak)
        assert float(ratio) == pytest.approx(int(plan) / int(peak), abs=0.02)
    assert {r[0] for r in rows} == {"DirectionalGyro-v1", "DirectionalGyroWeave-v0"}


def test_a_batch_past_the_memory_budget_is_refused_naming_num_envs(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # the plan (dg_env.envs.memory) is checked before any buffer of the batch is allocated
    from dg_env.envs import memory
    from dg_env.sim import memory as sim_memory

    held = memory.env_bytes(DirectionalGyroVectorEnv, load_scenario("paper"))
    budget = sim_memory.MEMORY_FRACTION * sim_memory.physical_memory()
    too_many = int(budget / held.held) + 1000
    with pytest.raises(sim_memory.MemoryBudgetError, match=f"num_envs={too_many}"):
        DirectionalGyroVectorEnv(num_envs=too_many, scenario="paper")
    assert held.planned(10**4) >= 10**4 * held.held
    assert held.planned(10**4) - 10**4 * held.held == pytest.approx(
        max(10**4 * held.step_temporaries, memory.RESET_CHUNK * held.reset_temporaries)
    )
