"""API: the Gymnasium surface of DirectionalGyro-v0.

Both env checkers with warnings as errors, determinism, pickling, fresh outputs, truncation,
registration, the ``scenario=`` argument, rendering; then bad input, clipping, and the claim
that the paper's gains never saturate the default limits. Parametrized over every bundled
scenario where it is cheap (the longer ones: over ``env_helpers.FAST_SCENARIOS`` in the fast
tier). The native vector env is ``tests/envs/test_vector_env.py``'s, the SB3 adapter
``tests/envs/test_sb3_adapter.py``'s.
"""

from __future__ import annotations

import importlib
import json
import pickle
import re
import subprocess
import sys
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from env_helpers import (
    HORIZON,
    SCENARIOS,
    Rollout,
    random_actions,
    raw_env,
    scenario_params,
    warnings_are_errors,
)
from gymnasium.envs.registration import EnvSpec
from gymnasium.error import ResetNeeded
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import dg_env
from dg_env import ENV_ID
from dg_env.envs import render
from dg_env.envs.single import DirectionalGyroEnv
from dg_env.envs.vector import DirectionalGyroVectorEnv
from dg_env.physics.model import StateIndex
from dg_env.scenarios import ScenarioError, bundled_scenarios, load_scenario
from dg_env.task.spaces import control_to_action, estimate_from_observation


@pytest.fixture(autouse=True)
def _warnings_are_errors() -> Iterator[None]:
    # every test here runs with warnings as errors: a checker's warning is a failure
    with warnings_are_errors():
        yield


# ------------------------------------------------------------------ checkers


@pytest.mark.parametrize(
    ("render_mode", "scenario"),
    [*scenario_params(None), *scenario_params("ansi"), *scenario_params("rgb_array")],
)
def test_gymnasium_check_env_passes(scenario: str, render_mode: str | None) -> None:
    env = gym.make(ENV_ID, scenario=scenario, render_mode=render_mode)
    gym_check_env(env.unwrapped, skip_render_check=False)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_sb3_check_env_passes(scenario: str) -> None:
    sb3_check_env(gym.make(ENV_ID, scenario=scenario).unwrapped, warn=True)


# ------------------------------------------------------------------ determinism, pickling


@pytest.mark.parametrize("scenario", scenario_params())
def test_same_seed_same_rollout_different_seed_differs(scenario: str) -> None:
    actions = random_actions(0, (HORIZON, 3), scale=0.05)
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


@pytest.mark.parametrize("scenario", scenario_params())
def test_pickled_env_continues_identically(scenario: str) -> None:
    env = gym.make(ENV_ID, scenario=scenario)
    env.reset(seed=3)
    actions = random_actions(1, (2 * HORIZON, 3), scale=0.05)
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
    actions = random_actions(2, (20, 3), scale=0.1)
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
    assert raw_env(gym.make(EnvSpec.from_json(text))).scenario.name == "nominal"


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
            assert raw_env(again).scenario == raw_env(env).scenario, (env_id, kwargs)
            assert np.array_equal(again.reset(seed=3)[0], obs)
        monkeypatch.chdir(path.parent)


def test_one_id_per_bundled_scenario() -> None:
    assert set(dg_env.SCENARIO_IDS) == set(bundled_scenarios())
    for name, env_id in dg_env.SCENARIO_IDS.items():
        assert env_id.startswith("dg_env/") and env_id.endswith("-v0")
        assert gym.spec(env_id).namespace == "dg_env"
        assert raw_env(gym.make(env_id)).scenario == load_scenario(name)


# ------------------------------------------------------------------ registration


@pytest.mark.slow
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
    by_path = raw_env(gym.make(ENV_ID, scenario=str(path)))
    assert by_path.scenario.vehicle.heading_rad == pytest.approx(np.deg2rad(30.0))
    assert by_path.scenario.name == "heading30"
    by_object = raw_env(gym.make(ENV_ID, scenario=load_scenario(path)))
    by_pathlib = raw_env(gym.make(ENV_ID, scenario=path))
    assert by_object.scenario == by_path.scenario == by_pathlib.scenario
    by_name = raw_env(gym.make(ENV_ID, scenario="paper"))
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


@pytest.mark.parametrize("mode", [5, b"ansi", ["ansi"], 1.5])
@pytest.mark.parametrize("env_id", ["DirectionalGyro-v0", ENV_ID, "DirectionalGyroWeave-v0"])
def test_a_render_mode_of_another_type_is_named_through_gym_make(env_id: str, mode: object) -> None:
    # Gymnasium's make calls render_mode.endswith on a mode missing from the metadata (a raw
    # AttributeError for 5); the metadata's RenderModes passes a non-string on to the env
    with pytest.raises(
        ValueError, match=rf"render_mode must be one of .* got {re.escape(repr(mode))}"
    ):
        gym.make(env_id, render_mode=mode)
    with pytest.raises(ValueError, match="render_mode must be one of"):
        gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", render_mode=mode)
    modes = gym.spec(env_id).make().metadata["render_modes"]  # still a list for other tools
    assert modes == ["rgb_array", "ansi"] and "rgb_array" in modes and "human" not in modes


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


# ------------------------------------------------------------------ clipping


def test_out_of_range_actions_are_clipped_and_counted(started: gym.Env) -> None:
    u_max = raw_env(started).scenario.limits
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
    raw = raw_env(env)
    assert np.array_equal(frames[-1], render.episode_figure(raw._history, raw.scenario))


def test_rendering_reuses_one_figure_and_close_releases_it() -> None:
    import matplotlib.pyplot as plt

    env = gym.make(ENV_ID, render_mode="rgb_array")
    env.reset(seed=0)
    env.render()
    renderer = raw_env(env)._renderer
    figure, fignums = renderer.figure, plt.get_fignums()
    _rendered_steps(env, 20, scale=1.0)
    assert raw_env(env)._renderer is renderer and renderer.figure is figure
    assert plt.get_fignums() == fignums  # never registered with pyplot
    clone = pickle.loads(pickle.dumps(env))  # the copy draws on a figure of its own
    assert np.array_equal(clone.render(), env.render())
    assert raw_env(clone)._renderer.figure is not figure
    env.close()
    assert raw_env(env)._renderer is None and renderer.figure is None
    with pytest.raises(RuntimeError, match="closed"):
        renderer.frame(*[np.zeros(1)] * 5, np.zeros((0, 2)))


def test_axis_limits_are_on_the_ladder_and_hold_the_values() -> None:
    assert render.axis_limits(np.zeros(3)) == (-1.0, 1.0)
    assert render.axis_limits(np.array([np.nan, np.inf])) == (-1.0, 1.0)
    assert render.axis_limits(np.array([0.9, -0.2])) == (-0.3, 1.0)
    assert render.axis_limits(np.array([1700.0])) == (-200.0, 2000.0)  # a tenth at least
    lo, hi = render.axis_limits(np.array([-0.0123, 0.004]), np.array([np.nan]))
    assert (lo, hi) == (-0.015, 0.005)


def test_a_masked_action_is_refused_and_an_unmasked_one_is_its_data() -> None:
    env = gym.make(dg_env.ENV_ID_V1, scenario="paper")
    env.reset(seed=0)
    masked = np.ma.masked_array(np.zeros(3, np.float32), mask=[False, True, False])
    with pytest.raises(ValueError, match=r"masked entries at index \[\(1,\)\]"):
        env.step(masked)
    plain = gym.make(dg_env.ENV_ID_V1, scenario="paper")
    plain.reset(seed=0)
    env.reset(seed=0)
    action = np.array([0.3, -0.2, 0.1], np.float32)
    a = env.step(np.ma.masked_array(action, mask=False))
    b = plain.step(action)
    assert np.array_equal(a[0], b[0]) and a[1] == b[1]


def test_other_array_subclasses_act_as_their_data_or_are_refused(tmp_path: Path) -> None:
    # np.asarray reads a subclass's own buffer: a memmap, a matrix row (in the vector env, where
    # it has the batch's shape) and a read-only view act as the plain array; a record array (a
    # structured dtype) and a matrix of the wrong shape are refused naming what is wrong
    action = np.array([0.3, -0.2, 0.1], np.float32)
    mapped = np.memmap(tmp_path / "a.bin", dtype=np.float32, mode="w+", shape=(3,))
    mapped[:] = action
    readonly = action.copy()
    readonly.flags.writeable = False
    plain = gym.make(dg_env.ENV_ID_V1, scenario="paper")
    plain.reset(seed=0)
    expected = plain.step(action)
    for given in (mapped, readonly):
        env = gym.make(dg_env.ENV_ID_V1, scenario="paper")
        env.reset(seed=0)
        got = env.step(given)
        assert np.array_equal(got[0], expected[0]) and got[1] == expected[1], type(given)
    with warnings.catch_warnings():  # numpy's PendingDeprecationWarning for np.matrix itself
        warnings.simplefilter("ignore", PendingDeprecationWarning)
        row = np.matrix(action)
    venv = DirectionalGyroVectorEnv(num_envs=1, scenario="paper", observe_limits=True)
    venv.reset(seed=0)
    assert np.array_equal(venv.step(row)[0][0], expected[0])
    env = gym.make(dg_env.ENV_ID_V1, scenario="paper")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(3,\), got \(1, 3\)"):
        env.step(row)
    records = np.rec.fromarrays([action[:1], action[1:2], action[2:]], names="a,b,c")
    with pytest.raises(ValueError, match="real numeric array"):
        env.step(records)
