"""API: the Gymnasium surface of DirectionalGyro-v0, its native vector env and the SB3 adapter.

Both env checkers with warnings as errors, determinism, pickling, fresh outputs, truncation,
registration, the ``scenario=`` argument, rendering; then the native vector env against N
single envs bit for bit (across the SAME_STEP autoreset), the SB3 adapter, a CleanRL-style
``SyncVectorEnv``; then bad input, clipping, and the claim that the paper's gains never
saturate the default limits. Parametrized over every bundled scenario where it is cheap.
"""

from __future__ import annotations

import importlib
import json
import pickle
import subprocess
import sys
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.envs.registration import EnvSpec
from gymnasium.error import ResetNeeded
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3 import PPO
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import dg_env
from dg_env import ENV_ID, V0_NOTICE
from dg_env.envs import render
from dg_env.envs.sb3 import DirectionalGyroSB3VecEnv
from dg_env.envs.single import DirectionalGyroEnv
from dg_env.envs.vector import DirectionalGyroVectorEnv
from dg_env.physics.model import StateIndex
from dg_env.scenarios import ScenarioError, bundled_scenarios, load_scenario
from dg_env.task.spaces import control_to_action, estimate_from_observation

SCENARIOS = sorted(dg_env.bundled_scenarios())
HORIZON = 300
"""Steps of every bundled scenario (300 s at h = 1 s)."""


@pytest.fixture(autouse=True)
def _warnings_are_errors() -> Iterator[None]:
    # every test here runs with warnings as errors: a checker's warning is a failure
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # Gymnasium's registry notice on making a v0 id now that v1 exists (v0 is kept, and is
        # what these tests check): not a checker's warning
        warnings.filterwarnings("ignore", message=V0_NOTICE, category=DeprecationWarning)
        yield


def _actions(seed: int, shape: tuple[int, ...], scale: float | np.ndarray = 1.0) -> np.ndarray:
    """Uniform random actions in [−scale, scale], float32, from their own Generator."""
    rng = np.random.default_rng(seed)
    return (rng.uniform(-1.0, 1.0, size=shape) * scale).astype(np.float32)


def _raw(env: gym.Env) -> DirectionalGyroEnv:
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


# ------------------------------------------------------------------ checkers


@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("render_mode", [None, "ansi", "rgb_array"])
def test_gymnasium_check_env_passes(scenario: str, render_mode: str | None) -> None:
    env = gym.make(ENV_ID, scenario=scenario, render_mode=render_mode)
    gym_check_env(env.unwrapped, skip_render_check=False)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_sb3_check_env_passes(scenario: str) -> None:
    sb3_check_env(gym.make(ENV_ID, scenario=scenario).unwrapped, warn=True)


# ------------------------------------------------------------------ determinism, pickling


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_same_seed_same_rollout_different_seed_differs(scenario: str) -> None:
    actions = _actions(0, (HORIZON, 3), scale=0.05)
    first = Rollout(gym.make(ENV_ID, scenario=scenario), 7, actions)
    again = Rollout(gym.make(ENV_ID, scenario=scenario), 7, actions)
    other = Rollout(gym.make(ENV_ID, scenario=scenario), 8, actions)
    assert first.same_as(again)
    # the first obs's estimates are the seed-free prior x̂0 = 0 (its σ and context are too,
    # except in a randomized scenario, whose episode values follow the seed); the truth and
    # every later obs differ
    assert np.array_equal(first.obs[0][:9], other.obs[0][:9])
    if not load_scenario(scenario).randomize.is_set:
        assert np.array_equal(first.obs[0], other.obs[0])
    assert not np.array_equal(first.true_state[0], other.true_state[0])
    assert not any(np.array_equal(a, b) for a, b in zip(first.obs[1:], other.obs[1:], strict=True))


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_pickled_env_continues_identically(scenario: str) -> None:
    env = gym.make(ENV_ID, scenario=scenario)
    env.reset(seed=3)
    actions = _actions(1, (2 * HORIZON, 3), scale=0.05)
    for a in actions[:40]:
        env.step(a)
    clone = pickle.loads(pickle.dumps(env))
    # the rest of this episode, then a reset without seed: the generator state was pickled too
    for a in actions[40:HORIZON]:
        assert _steps_equal(env.step(a), clone.step(a))
    assert np.array_equal(env.reset()[0], clone.reset()[0])
    assert Rollout(env, None, actions[HORIZON:]).same_as(Rollout(clone, None, actions[HORIZON:]))


def _steps_equal(a: tuple[Any, ...], b: tuple[Any, ...]) -> bool:
    return (
        np.array_equal(a[0], b[0])
        and a[1:4] == b[1:4]
        and np.array_equal(a[4]["true_state"], b[4]["true_state"])
    )


# ------------------------------------------------------------------ fresh outputs, types


def test_outputs_are_fresh_and_typed() -> None:
    actions = _actions(2, (20, 3), scale=0.1)
    reference = Rollout(gym.make(ENV_ID), 5, actions)
    env = gym.make(ENV_ID)
    obs, info = env.reset(seed=5)
    previous_info = info
    for t, a in enumerate(actions):
        assert type(obs) is np.ndarray and obs.dtype == np.float32 and obs.shape == (25,)
        assert env.observation_space.contains(obs)
        # vandalize what was returned: the env must not read it back
        obs[:] = 1e3
        info["true_state"][:] = 1.0
        obs, reward, terminated, truncated, info = env.step(a)
        assert np.array_equal(obs, reference.obs[t + 1])
        assert np.array_equal(info["true_state"], reference.true_state[t + 1])
        assert type(reward) is float and reward == reference.rewards[t]
        assert type(terminated) is bool and type(truncated) is bool
        assert type(info) is dict and info is not previous_info
        previous_info = info


# ------------------------------------------------------------------ episode end, spec


def test_episode_truncates_at_step_300_and_not_before() -> None:
    env = gym.make(ENV_ID)
    # no TimeLimit from the registration: the env ends the episode at its scenario's length
    assert env.spec is not None and env.spec.max_episode_steps is None
    env.reset(seed=0)
    flags = [env.step(np.zeros(3, np.float32))[2:4] for _ in range(HORIZON)]
    assert flags[:-1] == [(False, False)] * (HORIZON - 1)
    assert flags[-1] == (False, True)


def test_truncation_comes_from_time_limit() -> None:
    # a shorter TimeLimit than the scenario's horizon: only the wrapper can truncate at 50
    env = gym.make(ENV_ID, max_episode_steps=50)
    env.reset(seed=0)
    flags = [env.step(np.zeros(3, np.float32))[3] for _ in range(50)]
    assert flags == [False] * 49 + [True]


def test_spec_to_json_round_trips() -> None:
    env = gym.make(ENV_ID, scenario="nominal")
    assert env.spec is not None
    text = env.spec.to_json()
    assert json.loads(text)["kwargs"] == {"scenario": "nominal"}
    assert _raw(gym.make(EnvSpec.from_json(text))).scenario.name == "nominal"


def test_spec_round_trips_for_every_way_of_passing_a_scenario(
    write_yaml: Callable[..., Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = write_yaml("extends: urban\nvehicle:\n  heading_deg: 30.0\n", "urban30.yaml")
    monkeypatch.chdir(path.parent)
    ways: list[tuple[str, dict[str, Any]]] = [
        (ENV_ID, {}),
        (ENV_ID, {"scenario": "urban"}),
        (ENV_ID, {"scenario": load_scenario("urban")}),
        (ENV_ID, {"scenario": Path(path.name)}),  # relative: resolved at make time
        (ENV_ID, {"scenario": path.name}),
        (dg_env.SCENARIO_IDS["urban"], {}),
    ]
    for env_id, kwargs in ways:
        env = gym.make(env_id, **kwargs)
        assert env.spec is not None
        text = env.spec.to_json()
        obs = env.reset(seed=3)[0]
        monkeypatch.chdir(tmp_path)  # the spec makes the same env from another directory
        for spec in (env.spec, EnvSpec.from_json(text)):
            again = gym.make(spec)
            assert _raw(again).scenario == _raw(env).scenario, (env_id, kwargs)
            assert np.array_equal(again.reset(seed=3)[0], obs)
        monkeypatch.chdir(path.parent)


def test_one_id_per_bundled_scenario() -> None:
    assert set(dg_env.SCENARIO_IDS) == set(bundled_scenarios())
    for name, env_id in dg_env.SCENARIO_IDS.items():
        assert env_id.startswith("dg_env/") and env_id.endswith("-v0")
        assert gym.spec(env_id).namespace == "dg_env"
        assert _raw(gym.make(env_id)).scenario == load_scenario(name)


# ------------------------------------------------------------------ registration


def test_fresh_interpreter_makes_env_by_module_prefix(tmp_path: Path) -> None:
    code = (
        "import sys, gymnasium as gym\n"
        "assert 'dg_env' not in sys.modules\n"
        "env = gym.make('dg_env:DirectionalGyro-v0', scenario='paper')\n"
        "obs, info = env.reset(seed=0)\n"
        "print(type(env.unwrapped).__name__, obs.shape, env.unwrapped.scenario.n_steps)\n"
    )
    done = subprocess.run(
        [sys.executable, "-W", "error", "-c", code],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "DirectionalGyroEnv (25,) 300"


def test_registering_twice_is_harmless() -> None:
    importlib.reload(dg_env)
    importlib.reload(dg_env)
    assert gym.spec(ENV_ID).entry_point == "dg_env.envs.single:DirectionalGyroEnv"
    assert isinstance(gym.make(ENV_ID).unwrapped, DirectionalGyroEnv)


# ------------------------------------------------------------------ the scenario argument


def test_scenario_by_name_path_or_object_is_the_one_used(write_yaml: Callable[..., Path]) -> None:
    path = write_yaml("extends: paper\nvehicle:\n  heading_deg: 30.0\n", "heading30.yaml")
    by_path = _raw(gym.make(ENV_ID, scenario=str(path)))
    assert by_path.scenario.vehicle.heading_rad == pytest.approx(np.deg2rad(30.0))
    assert by_path.scenario.name == "heading30"
    by_object = _raw(gym.make(ENV_ID, scenario=load_scenario(path)))
    by_pathlib = _raw(gym.make(ENV_ID, scenario=path))
    assert by_object.scenario == by_path.scenario == by_pathlib.scenario
    by_name = _raw(gym.make(ENV_ID, scenario="paper"))
    assert by_name.scenario == load_scenario("paper") != by_path.scenario
    # the heading is in the observation (sin ψ, cos ψ): the scenario really is used
    assert by_path.reset(seed=0)[0][21] == pytest.approx(0.5, rel=1e-6)
    assert by_name.reset(seed=0)[0][21] == pytest.approx(np.sqrt(0.5), rel=1e-6)


def test_every_maker_keeps_the_scenarios_episode_length(write_yaml: Callable[..., Path]) -> None:
    for duration in (120.0, 600.0):
        path = write_yaml(f"extends: paper\nepisode:\n  duration_s: {duration}\n", "len.yaml")
        steps = int(duration)
        for env in (gym.make(ENV_ID, scenario=str(path)), dg_env.make(path)):
            env.reset(seed=0)
            flags = [env.step(np.zeros(3, np.float32))[3] for _ in range(steps)]
            assert flags == [False] * (steps - 1) + [True]
        for mode in ("vector_entry_point", "sync"):
            venv = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode=mode, scenario=str(path))
            venv.reset(seed=0)
            ends = [venv.step(np.zeros((2, 3), np.float32))[3] for _ in range(steps)]
            assert not np.any(ends[:-1]) and np.all(ends[-1]), (duration, mode)


# ------------------------------------------------------------------ rendering


def test_ansi_renders_one_line_and_rgb_array_a_non_blank_frame() -> None:
    metadata = DirectionalGyroEnv.metadata
    assert set(metadata["render_modes"]) == {"ansi", "rgb_array"}
    assert metadata["render_fps"] > 0
    ansi = gym.make(ENV_ID, render_mode="ansi")
    ansi.reset(seed=0)
    ansi.step(np.zeros(3, np.float32))
    line = ansi.render()
    assert isinstance(line, str) and "\n" not in line and line.startswith("step    1/300")
    rgb = gym.make(ENV_ID, render_mode="rgb_array")
    rgb.reset(seed=0)
    for _ in range(5):
        rgb.step(np.zeros(3, np.float32))
    frame = rgb.render()
    assert isinstance(frame, np.ndarray) and frame.dtype == np.uint8
    assert frame.ndim == 3 and frame.shape[2] == 3 and min(frame.shape[:2]) > 100
    assert frame.std() > 0  # not a blank canvas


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


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_vector_env_of_one_equals_single_env(scenario: str) -> None:
    actions = _actions(3, (2 * HORIZON + 10, 1, 3), scale=0.05)
    terminated, truncated = _assert_vector_equals_singles(scenario, 1, 11, actions)
    assert (terminated, truncated) == (0, 2)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_vector_env_equals_single_envs_across_autoreset(scenario: str) -> None:
    # per-env action scales: the full-range envs diverge (terminate) at different steps (seven
    # of them: where the limits are drawn, some episodes' are too small to), the small ones
    # run to the time-out, the 1.5 one is clipped; so the envs fall out of step
    scale = np.array([1.0, 0.02, 1.5, 0.3, 0.02, 1.0, 1.0, 1.0, 1.0, 1.0])[:, None]
    actions = _actions(4, (2 * HORIZON + 100, len(scale), 3), scale=scale)
    terminated, truncated = _assert_vector_equals_singles(scenario, len(scale), 20, actions)
    assert terminated >= 2 and truncated >= 2, (terminated, truncated)


def test_vector_env_rejects_bad_num_envs() -> None:
    for bad in (0, -3):
        with pytest.raises(ValueError, match="num_envs must be a positive integer"):
            DirectionalGyroVectorEnv(num_envs=bad)
    with pytest.raises(ValueError, match="num_envs"):
        gym.make_vec(ENV_ID, num_envs=0)


# ------------------------------------------------------------------ SB3 adapter


def test_sb3_adapter_marks_time_outs() -> None:
    n_envs = 3
    venv = DirectionalGyroSB3VecEnv(num_envs=n_envs, scenario="paper")
    venv.seed(40)
    venv.reset()
    singles = [gym.make(ENV_ID) for _ in range(n_envs)]
    for i, env in enumerate(singles):
        env.reset(seed=40 + i)
    zero = np.zeros((n_envs, 3), np.float32)
    for t in range(HORIZON):
        obs, _, dones, infos = venv.step(zero)
        last = [env.step(zero[i])[0] for i, env in enumerate(singles)]
        assert dones.tolist() == [t == HORIZON - 1] * n_envs
    for i, info in enumerate(infos):
        assert info["TimeLimit.truncated"] is True
        assert np.array_equal(info["terminal_observation"], last[i])
        # the returned obs already starts the next episode (SB3's autoreset)
        assert np.array_equal(np.asarray(obs)[i], singles[i].reset()[0])


def test_sb3_adapter_seed_then_reset_is_deterministic() -> None:
    actions = _actions(5, (50, 4, 3))

    def run(seed: int) -> np.ndarray:
        venv = DirectionalGyroSB3VecEnv(num_envs=4, scenario="nominal")
        venv.seed(seed)
        out = [np.asarray(venv.reset())]
        out += [np.asarray(venv.step(a)[0]) for a in actions]
        return np.stack(out)

    assert np.array_equal(run(9), run(9))
    assert not np.array_equal(run(9), run(10))


def test_ppo_learns_on_sb3_adapter() -> None:
    # (imported here: the rest of this file needs neither the agents nor the evaluation)
    from dg_env.agents import make_agent
    from dg_env.agents.sb3_agent import SB3Agent
    from dg_env.analysis.rollout import rollout
    from dg_env.analysis.statistics import paired_difference

    torch.set_num_threads(1)
    scenario = load_scenario("paper")
    venv = DirectionalGyroSB3VecEnv(num_envs=8, scenario=scenario)
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=64,
        batch_size=128,
        learning_rate=1e-3,
        gamma=0.6,  # as configs/train/ppo.yaml: a correction acts on the next step's error
        gae_lambda=0.9,
        policy_kwargs={"log_std_init": -1.0, "net_arch": [32, 32]},
        seed=0,
        device="cpu",
    )

    def returns(agent: Any) -> np.ndarray:
        # 32 held-out episodes (seeds 10⁶ …; training uses 0 … 7), the policy deterministic
        return rollout(agent, scenario, 32, 1_000_000).rewards.sum(axis=1)

    untrained = returns(SB3Agent.from_model(model, None))
    model.learn(2048)
    trained = returns(SB3Agent.from_model(model, None))
    zero = returns(make_agent("zero", scenario))
    # Measured over training seeds 0-7 (this test's 2048 steps, about 1 s): the trained mean
    # return is -290 … -410 (fixed gains: -321), the zero policy's -10 395 and the untrained
    # policy's -3 900 … -75 000, a paired gain over it of 4.4 to 80 standard errors. Asserted:
    # a cost 10x lower than no feedback, and a gain over the untrained policy > 3 s.e.
    assert trained.mean() > 0.1 * zero.mean(), (trained.mean(), zero.mean())
    gain = paired_difference(trained, untrained)
    assert gain.mean > 3 * gain.se, gain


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


@pytest.fixture
def started() -> gym.Env:
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    return env


def test_non_finite_actions_are_named(started: gym.Env) -> None:
    with pytest.raises(ValueError, match=r"non-finite entries at index \[\(0,\), \(2,\)\]"):
        started.step(np.array([np.nan, 0.0, np.inf], np.float32))
    venv = DirectionalGyroVectorEnv(num_envs=3)
    venv.reset(seed=0)
    bad = np.zeros((3, 3), np.float32)
    bad[1, 2] = -np.inf
    with pytest.raises(ValueError, match=r"non-finite entries at index \[\(1, 2\)\]: \[-inf\]"):
        venv.step(bad)


@pytest.mark.parametrize("shape", [(4,), (1, 3), (2, 3), ()])
def test_wrong_action_shape_is_a_value_error(started: gym.Env, shape: tuple[int, ...]) -> None:
    with pytest.raises(ValueError, match=r"action must have shape \(3,\)"):
        started.step(np.zeros(shape, np.float32))


def test_wrong_action_shape_of_the_vector_env_is_a_value_error() -> None:
    venv = DirectionalGyroVectorEnv(num_envs=3)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must have shape \(3, 3\), got \(3,\)"):
        venv.step(np.zeros(3, np.float32))


def test_unknown_scenario_lists_bundled() -> None:
    with pytest.raises(ScenarioError, match="unknown scenario 'papr'") as err:
        gym.make(ENV_ID, scenario="papr")
    for name in SCENARIOS:
        assert name in str(err.value)


def test_unknown_keyword_is_named() -> None:
    with pytest.raises(TypeError, match="unexpected keyword argument 'gains'"):
        gym.make(ENV_ID, gains=[0.1, 0.2])


def test_unknown_render_mode_is_a_value_error() -> None:
    with pytest.raises(ValueError, match="render_mode must be one of"):
        DirectionalGyroEnv(render_mode="human")
    # through gym.make: Gymnasium first warns that the mode is not in the metadata
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(ValueError, match="render_mode must be one of"):
            gym.make(ENV_ID, render_mode="bogus")


def test_step_before_reset_raises() -> None:
    with pytest.raises(ResetNeeded):
        gym.make(ENV_ID).step(np.zeros(3, np.float32))
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        DirectionalGyroEnv().step(np.zeros(3, np.float32))
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        DirectionalGyroVectorEnv(num_envs=2).step(np.zeros((2, 3), np.float32))


def test_step_after_termination_raises_as_after_truncation(
    write_yaml: Callable[..., Path],
) -> None:
    # a divergence limit below the initial heading error's spread: terminated within a step or so
    path = write_yaml("extends: paper\nepisode:\n  divergence_limit_deg: 0.01\n", "tight.yaml")
    env = DirectionalGyroEnv(path)
    env.reset(seed=0)
    steps, terminated = 0, False
    while not terminated:
        *_, terminated, truncated, _ = env.step(np.ones(3, np.float32))
        steps += 1
        assert not truncated and steps < 300
    with pytest.raises(RuntimeError, match="terminated at step"):
        env.step(np.zeros(3, np.float32))
    env.reset(seed=1)  # a reset starts a new episode
    env.step(np.zeros(3, np.float32))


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


def test_out_of_range_actions_are_clipped_and_counted(started: gym.Env) -> None:
    u_max = _raw(started).scenario.limits
    *_, info = started.step(np.array([2.0, -3.0, 0.5], np.float32))
    assert (info["n_clipped"], info["n_clipped_total"]) == (2, 2)
    np.testing.assert_array_equal(control_to_action(info["control"], u_max), [1.0, -1.0, 0.5])
    *_, info = started.step(np.array([0.0, 1.0, -1.0001], np.float32))
    assert (info["n_clipped"], info["n_clipped_total"]) == (1, 3)
    *_, info = started.step(np.zeros(3, np.float32))
    assert (info["n_clipped"], info["n_clipped_total"]) == (0, 3)
    started.reset()
    *_, info = started.step(np.zeros(3, np.float32))
    assert info["n_clipped_total"] == 0


def test_vector_env_counts_clipping_per_env() -> None:
    venv = DirectionalGyroVectorEnv(num_envs=3)
    venv.reset(seed=0)
    actions = np.array([[0.0, 0.0, 0.0], [1.5, 0.0, 0.0], [-2.0, 2.0, 9.0]], np.float32)
    for expected_total in ([0, 1, 3], [0, 2, 6]):
        *_, info = venv.step(actions)
        np.testing.assert_array_equal(info["n_clipped"], [0, 1, 3])
        np.testing.assert_array_equal(info["n_clipped_total"], expected_total)


# ------------------------------------------------------------------ the paper's gains


def test_paper_gains_never_saturate_default_limits() -> None:
    # u = [k1 β̂, k2 γ̂, k3 δV̂_N], k = (−0.2, −0.2, −0.1) 1/s (paper, Fig. 4), from the obs only
    gains = np.array([-0.2, -0.2, -0.1])
    n_episodes = 200
    venv = DirectionalGyroVectorEnv(num_envs=n_episodes, scenario="paper")
    limits = venv.scenario.limits
    obs, _ = venv.reset(seed=2015)
    largest = np.zeros(3)
    for _ in range(HORIZON):
        x_hat = estimate_from_observation(obs)[
            :, [StateIndex.BETA, StateIndex.GAMMA, StateIndex.DV_N]
        ]
        action = control_to_action(gains * x_hat, limits)
        largest = np.maximum(largest, np.abs(action).max(axis=0))
        obs, _, terminated, truncated, info = venv.step(action)
        assert not terminated.any() and not info["n_clipped"].any()
    assert truncated.all()
    print(f"largest |a| per entry over {n_episodes} episodes: {np.round(largest, 4).tolist()}")
    assert largest.max() <= 1.0
    assert largest.max() > 1e-3  # the law did act


# ------------------------------------------------------------------ rendering: one figure reused


def _rendered_steps(env: gym.Env, n: int, scale: float = 0.3) -> list[np.ndarray]:
    rng = np.random.default_rng(1)
    frames = []
    for _ in range(n):
        env.step((rng.uniform(-1.0, 1.0, 3) * scale).astype(np.float32))
        frames.append(env.render())
    return frames


def test_rgb_array_frames_are_uint8_images_that_follow_the_episode() -> None:
    env = gym.make(ENV_ID, render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    frames = [first, *_rendered_steps(env, 3)]
    for frame in frames:
        assert isinstance(frame, np.ndarray) and frame.dtype == np.uint8
        assert frame.shape == first.shape and frame.ndim == 3 and frame.shape[2] == 3
        assert frame.flags.owndata  # a copy, not a view of the canvas that the next frame draws
    for k in range(1, len(frames)):
        assert not np.array_equal(frames[k - 1], frames[k])
    # the reused figure draws what a fresh figure draws
    raw = _raw(env)
    assert np.array_equal(frames[-1], render.episode_figure(raw._history, raw.scenario))


def test_rendering_reuses_one_figure_and_close_releases_it() -> None:
    import matplotlib.pyplot as plt

    env = gym.make(ENV_ID, render_mode="rgb_array")
    env.reset(seed=0)
    env.render()
    renderer = _raw(env)._renderer
    figure, fignums = renderer.figure, plt.get_fignums()
    _rendered_steps(env, 20, scale=1.0)
    assert _raw(env)._renderer is renderer and renderer.figure is figure
    assert plt.get_fignums() == fignums  # never registered with pyplot
    clone = pickle.loads(pickle.dumps(env))  # the copy draws on a figure of its own
    assert np.array_equal(clone.render(), env.render())
    assert _raw(clone)._renderer.figure is not figure
    env.close()
    assert _raw(env)._renderer is None and renderer.figure is None
    with pytest.raises(RuntimeError, match="closed"):
        renderer.frame(*[np.zeros(1)] * 5, np.zeros((0, 2)))


def test_axis_limits_are_on_the_ladder_and_hold_the_values() -> None:
    assert render.axis_limits(np.zeros(3)) == (-1.0, 1.0)
    assert render.axis_limits(np.array([np.nan, np.inf])) == (-1.0, 1.0)
    assert render.axis_limits(np.array([0.9, -0.2])) == (-0.3, 1.0)
    assert render.axis_limits(np.array([1700.0])) == (-200.0, 2000.0)  # a tenth at least
    lo, hi = render.axis_limits(np.array([-0.0123, 0.004]), np.array([np.nan]))
    assert (lo, hi) == (-0.015, 0.005)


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
