"""The recipes of ``docs/other_codebases.md``, run as they stand in the doc.

A fenced block that follows a ``<!-- recipe: NAME -->`` comment there is read from the doc and
executed (python), run as a command (bash) or applied (the CleanRL diff), with only the long
budgets and the ``/tmp/zoo_logs`` folder replaced. The doc's other claims (the id list, which
vector wrappers accept the native env's SAME_STEP autoreset, the error messages) are checked
against what the libraries do. Dependencies outside the core ones come with the ``dev`` extras.
"""

from __future__ import annotations

import importlib.util
import os
import re
import shlex
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import gymnasium.wrappers.vector as vw
import numpy as np
import pytest
import warm_python
import yaml
from gymnasium.vector import AutoresetMode

import dg_env
from dg_env.envs.vector import DirectionalGyroVectorEnv

REPO = Path(__file__).resolve().parents[2]
DOC = REPO / "docs" / "other_codebases.md"
DOC_TEXT = DOC.read_text()
CONF = REPO / "dg_env" / "configs" / "rl_zoo3" / "ppo.yml"
CLEANRL = REPO / "tests" / "cleanrl_ppo_continuous_action.py"
ZOO_LOGS = "/tmp/zoo_logs"  # the doc's scratch folder, replaced by tmp_path
ENV_ID = dg_env.ENV_ID

RECIPE = re.compile(
    r"<!-- recipe: (?P<name>[\w-]+) -->\n```(?P<lang>\w+)\n(?P<body>.*?)\n```", re.S
)
RECIPES = {m["name"]: (m["lang"], m["body"]) for m in RECIPE.finditer(DOC_TEXT)}
TESTED = {
    "gym-make",
    "make-vec",
    "vector-wrappers",
    "sb3-make-vec-env",
    "sb3-evaluate",
    "sb3-ppo",
    "zoo-train",
    "zoo-enjoy",
    "zoo-load",
    "cleanrl-diff",
    "cleanrl-run",
    "tianshou",
}


def recipe(name: str, replace: dict[str, str] | None = None) -> str:
    body = RECIPES[name][1]
    for old, new in (replace or {}).items():
        assert old in body, f"{old!r} not in recipe {name!r}"
        body = body.replace(old, new)
    return body


def run_recipe(name: str, replace: dict[str, str] | None = None) -> dict[str, Any]:
    assert RECIPES[name][0] == "python"
    namespace: dict[str, Any] = {"__name__": f"recipe_{name.replace('-', '_')}"}
    exec(compile(recipe(name, replace), f"{DOC}:{name}", "exec"), namespace)
    return namespace


def command(name: str, replace: dict[str, str] | None = None) -> list[str]:
    assert RECIPES[name][0] == "bash"
    words = shlex.split(recipe(name, replace).replace("\\\n", " "))
    assert words[0] == "python"
    return [sys.executable, *words[1:]]


def run(args: list[str], cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    env = {
        **os.environ,
        "MPLBACKEND": "Agg",
        "OMP_NUM_THREADS": "1",
        "OPENBLAS_NUM_THREADS": "1",
        "MKL_NUM_THREADS": "1",
    }
    if args[0] == sys.executable:  # a script or -m module: a warm start (tests/warm_python.py)
        done = warm_python.run(args[1:], cwd=cwd, env=env, timeout=timeout)
    else:
        done = subprocess.run(
            args, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout, check=False
        )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return done


def require(module: str, install: str) -> None:
    """Fail (not skip) without an optional dependency, saying how to install it."""
    if importlib.util.find_spec(module) is None:
        pytest.fail(
            f"{module} is not installed: `pip install {install}` (it is in the dev extras: "
            "`pip install -e '.[dev]'`)",
            pytrace=False,
        )


def test_every_recipe_in_the_doc_is_tested() -> None:
    assert set(RECIPES) == TESTED
    assert DOC_TEXT.count("<!-- recipe:") == len(RECIPES)  # none missed by the pattern


# ------------------------------------------------------------------ ids


def test_doc_lists_every_scenario_id_in_order() -> None:
    section = DOC_TEXT.split("## Ids", 1)[1].split("\n## ", 1)[0]
    rows = re.findall(r"^\| `([\w-]+)` \| `(dg_env/\w+-v\d+)` \|$", section, re.M)
    assert rows == list(dg_env.SCENARIO_IDS.items())


# ------------------------------------------------------------------ gymnasium


def test_gym_make_recipe() -> None:
    ns = run_recipe("gym-make")
    env, same = ns["env"], ns["same"]
    assert env.spec.id == "dg_env/Nominal-v0"
    assert env.unwrapped.scenario.name == same.unwrapped.scenario.name == "nominal"
    assert ns["obs"].shape == (25,) and ns["obs"].dtype == np.float32
    np.testing.assert_array_equal(same.reset(seed=0)[0], ns["obs"])
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (3,), np.float32)


def test_make_vec_recipe_native_sync_and_async_agree() -> None:
    ns = run_recipe("make-vec")
    native, sync, parallel = ns["native"], ns["sync"], ns["parallel"]
    try:
        assert isinstance(native, DirectionalGyroVectorEnv) and native.num_envs == 64
        assert isinstance(sync, gym.vector.SyncVectorEnv)
        assert isinstance(parallel, gym.vector.AsyncVectorEnv)
        assert native.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
        assert sync.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
        assert parallel.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
        actions = np.random.default_rng(0).uniform(-1, 1, (4, 3)).astype(np.float32)
        native_step = native.step(np.concatenate([actions, np.zeros((60, 3), np.float32)]))
        for other in (sync, parallel):
            obs, _ = other.reset(seed=0)
            np.testing.assert_array_equal(obs, ns["obs"][:4])
            step = other.step(actions)
            np.testing.assert_array_equal(step[0], native_step[0][:4])
            np.testing.assert_array_equal(step[1], native_step[1][:4])
    finally:
        parallel.close()


# the vector wrappers of the doc's table, each with arguments that fit the env
WRAPPERS: dict[str, Callable[[gym.vector.VectorEnv], gym.vector.VectorEnv]] = {
    "RecordEpisodeStatistics": vw.RecordEpisodeStatistics,
    "NormalizeReward": vw.NormalizeReward,
    "TransformReward": lambda e: vw.TransformReward(e, lambda r: np.clip(r, -10, 10)),
    "ClipReward": lambda e: vw.ClipReward(e, -10.0, 10.0),
    "ClipAction": vw.ClipAction,
    "RescaleAction": lambda e: vw.RescaleAction(e, np.float32(-2), np.float32(2)),
    "TransformAction": lambda e: vw.TransformAction(e, lambda a: 0.5 * a),
    "DictInfoToList": vw.DictInfoToList,
    "NormalizeObservation": vw.NormalizeObservation,
    "TransformObservation": lambda e: vw.TransformObservation(e, lambda o: np.clip(o, -10, 10)),
    "VectorizeTransformObservation": lambda e: vw.VectorizeTransformObservation(
        e, gym.wrappers.TransformObservation, func=lambda o: 2 * o, observation_space=None
    ),
    "FlattenObservation": vw.FlattenObservation,
    "ReshapeObservation": lambda e: vw.ReshapeObservation(e, (5, 5)),
    "RescaleObservation": lambda e: vw.RescaleObservation(e, np.float32(-1), np.float32(1)),
    "DtypeObservation": lambda e: vw.DtypeObservation(e, np.float32),
}
TABLE = dict(
    re.findall(r"^\| `(\w+)` \| (accepts|refuses) \| accepts \|$", DOC_TEXT, re.M)
)  # wrapper → what the native env meets; sync/async always "accepts"


def test_wrapper_table_lists_the_wrappers_tried() -> None:
    assert list(TABLE) == list(WRAPPERS)
    assert set(TABLE.values()) == {"accepts", "refuses"}


@pytest.mark.parametrize("mode", [None, "sync", "async"])
@pytest.mark.parametrize("name", list(WRAPPERS))
def test_vector_wrapper_accepts_or_refuses_as_the_doc_says(name: str, mode: str | None) -> None:
    kwargs = {} if mode is None else {"vectorization_mode": mode}
    envs = gym.make_vec("dg_env/Nominal-v0", num_envs=3, max_episode_steps=4, **kwargs)
    try:
        if mode is None and TABLE[name] == "refuses":
            with pytest.raises(ValueError) as refused:
                WRAPPERS[name](envs)
            assert str(refused.value) == (
                "Expected autoreset_mode to be NEXT_STEP or DISABLED, got AutoresetMode.SAME_STEP"
            )
            assert f"ValueError: {refused.value}" in DOC_TEXT
            return
        wrapped = WRAPPERS[name](envs)
        wrapped.reset(seed=0)
        rng = np.random.default_rng(0)
        ended = 0
        for _ in range(6):  # through the autoreset after step 4
            action = rng.uniform(-1, 1, (3, 3)).astype(np.float32)
            _, reward, terminated, truncated, _ = wrapped.step(action)
            assert np.all(np.isfinite(reward))
            ended += int(np.sum(terminated | truncated))
        assert ended == 3
    finally:
        envs.close()


def test_record_episode_statistics_on_native_equals_sync() -> None:
    returns = []
    for kwargs in ({}, {"vectorization_mode": "sync"}):
        envs = vw.RecordEpisodeStatistics(
            gym.make_vec("dg_env/Nominal-v0", num_envs=3, max_episode_steps=4, **kwargs)
        )
        envs.reset(seed=5)
        rng = np.random.default_rng(1)
        for _ in range(4):
            *_, info = envs.step(rng.uniform(-1, 1, (3, 3)).astype(np.float32))
        assert info["_episode"].all() and (info["episode"]["l"] == 4).all()
        returns.append(info["episode"]["r"])
    np.testing.assert_allclose(returns[0], returns[1], rtol=1e-12)


def test_normalize_reward_on_native_restarts_the_return_in_the_ending_step() -> None:
    actions = np.random.default_rng(2).uniform(-1, 1, (4, 3, 3)).astype(np.float32)
    wrapped = {}
    for mode in ("vector_entry_point", "sync"):
        envs = vw.NormalizeReward(
            gym.make_vec("dg_env/Nominal-v0", 3, mode, max_episode_steps=4), gamma=0.9
        )
        envs.reset(seed=7)
        rewards = np.array([envs.step(a)[1] for a in actions])  # step 4 truncates all 3
        wrapped[mode] = envs, rewards
    (native, native_rewards), (sync, sync_rewards) = wrapped.values()
    np.testing.assert_allclose(native_rewards, sync_rewards, rtol=1e-10)
    assert np.all(native.accumulated_reward == 0)  # restarted in the ending step
    # NEXT_STEP: the return goes on after a truncation (only a termination zeroes it)
    assert np.all(sync.accumulated_reward != 0)


def test_observation_wrappers_refuse_a_same_step_sync_vector_env() -> None:
    envs = gym.make_vec(
        "dg_env/Nominal-v0",
        num_envs=2,
        vectorization_mode="sync",
        vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP},
    )
    with pytest.raises(ValueError, match=re.escape("got AutoresetMode.SAME_STEP")):
        vw.NormalizeObservation(envs)


def test_record_video_takes_the_native_env_without_the_last_frames(tmp_path: Path) -> None:
    require("moviepy", "moviepy")
    envs = gym.make_vec(
        "dg_env/Nominal-v0", num_envs=2, max_episode_steps=4, render_mode="rgb_array"
    )
    warning = "Recorded episodes will not contain the last frame of the episode."
    with pytest.warns(UserWarning, match=re.escape(warning)) as warned:
        video = vw.RecordVideo(envs, str(tmp_path / "videos"))
    assert re.search(r"WARN: (.*?episode\.)", str(warned[0].message))[1] in DOC_TEXT
    video.reset(seed=0)
    for _ in range(6):
        video.step(np.zeros((2, 3), np.float32))
    video.close()
    assert sorted(p.name for p in (tmp_path / "videos").glob("*.mp4")) == [
        "rl-video-episode-0.mp4",
        "rl-video-episode-1.mp4",
    ]


def test_vector_wrappers_recipe() -> None:
    ns = run_recipe("vector-wrappers")
    for name in ("fast", "normalized", "per_env"):
        envs = ns[name]
        envs.reset(seed=0)
        _, reward, *_ = envs.step(envs.action_space.sample())
        assert np.all(np.isfinite(reward))
        envs.close()
    assert isinstance(ns["fast"].unwrapped, DirectionalGyroVectorEnv)
    assert isinstance(ns["per_env"].envs[0], gym.wrappers.NormalizeObservation)


# ------------------------------------------------------------------ stable-baselines3


def test_sb3_make_vec_env_recipe() -> None:
    ns = run_recipe("sb3-make-vec-env")
    venv, by_id = ns["venv"], ns["by_id"]
    assert venv.num_envs == by_id.num_envs == 4
    assert venv.envs[0].unwrapped.scenario.name == by_id.envs[0].unwrapped.scenario.name
    np.testing.assert_array_equal(venv.reset(), by_id.reset())


@pytest.mark.slow
def test_sb3_make_vec_env_needs_the_import_or_the_prefix(tmp_path: Path) -> None:
    code = (
        "import sys\n"
        "from gymnasium.error import NameNotFound\n"
        "from stable_baselines3.common.env_util import make_vec_env\n"
        "try:\n"
        "    make_vec_env('DirectionalGyro-v0')\n"
        "except NameNotFound as error:\n"
        "    print(f'{type(error).__module__}.{type(error).__name__}: {error}')\n"
        "assert 'dg_env' not in sys.modules\n"
        "venv = make_vec_env('dg_env:DirectionalGyro-v0', n_envs=2)\n"
        "print(venv.reset().shape, venv.envs[0].unwrapped.scenario.name)\n"
        "venv = make_vec_env('dg_env:dg_env/Nominal-v0', n_envs=2)\n"
        "print(venv.reset().shape, venv.envs[0].unwrapped.scenario.name)\n"
    )
    lines = run([sys.executable, "-c", code], cwd=tmp_path).stdout.splitlines()
    assert lines[1:] == ["(2, 25) paper", "(2, 25) nominal"]
    assert lines[0] == "gymnasium.error.NameNotFound: Environment `DirectionalGyro` doesn't exist."
    assert lines[0] in DOC_TEXT


def test_sb3_evaluate_recipe_native_equals_dummy() -> None:
    ns = run_recipe("sb3-evaluate")
    assert np.isfinite(ns["mean"]) and ns["mean"] < 0
    assert ns["mean"] == pytest.approx(ns["mean_dummy"], rel=1e-6)
    assert ns["std"] == pytest.approx(ns["std_dummy"], rel=1e-5)


@pytest.mark.slow
def test_sb3_ppo_recipe() -> None:
    ns = run_recipe("sb3-ppo", {"total_timesteps=100_000": "total_timesteps=4_096"})
    assert ns["model"].num_timesteps == 4096


# ------------------------------------------------------------------ rl-zoo3


def test_hyperparameter_file_is_plain_sb3_kwargs() -> None:
    entry = yaml.safe_load(CONF.read_text())[ENV_ID]
    assert entry["policy"] == "MlpPolicy" and entry["normalize"] is True
    assert entry["n_envs"] >= 1 and float(entry["n_timesteps"]) > 0
    # no string that rl-zoo3 would eval(): kwargs are YAML mappings
    assert isinstance(entry["policy_kwargs"], dict)
    assert entry["policy_kwargs"]["log_std_init"] < 0
    rollout = entry["n_envs"] * entry["n_steps"]
    assert rollout % entry["batch_size"] == 0  # SB3 warns on a truncated mini-batch
    # the doc's tiny run keeps whole mini-batches too
    assert (entry["n_envs"] * 128) % entry["batch_size"] == 0
    assert "n_steps:128" in recipe("zoo-train")


@pytest.mark.slow
def test_rl_zoo3_train_enjoy_and_load_recipes(tmp_path: Path) -> None:
    require("rl_zoo3", "rl-zoo3")
    logs = {ZOO_LOGS: str(tmp_path)}
    run(command("zoo-train", logs), cwd=REPO)
    run_dir = tmp_path / "ppo" / f"{ENV_ID}_1"
    assert (run_dir / f"{ENV_ID}.zip").is_file(), sorted(p.name for p in run_dir.iterdir())
    config = dict(yaml.unsafe_load((run_dir / ENV_ID / "config.yml").read_text()))
    assert config["normalize"] is True and config["n_steps"] == 128

    enjoyed = run(command("zoo-enjoy", logs), cwd=REPO).stdout
    found = re.findall(r"^Episode Reward: (-?[\d.]+)$", enjoyed, re.M)
    assert len(found) == 1, enjoyed[-2000:]
    assert "Episode Length 300" in enjoyed

    ns = run_recipe("zoo-load", logs)
    model = ns["model"]
    assert model.num_timesteps == 2048
    assert model.policy.log_std.detach().numpy() == pytest.approx(-2.0, abs=0.05)
    assert ns["lengths"] == [300]
    # the SB3 replay on the native batch is the episode enjoy ran (printed to 2 decimals)
    assert ns["rewards"][0] == pytest.approx(float(found[0]), abs=0.02)


@pytest.mark.slow
def test_rl_zoo3_refuses_the_module_prefix_and_ids_without_hyperparameters(
    tmp_path: Path,
) -> None:
    require("rl_zoo3", "rl-zoo3")
    code = (
        "import sys\n"
        "from rl_zoo3.train import train\n"
        f"base = ['train', '--algo', 'ppo', '--conf-file', {str(CONF)!r},\n"
        f"        '-f', {str(tmp_path)!r}]\n"
        "for env in (['dg_env:DirectionalGyro-v0'], ['dg_env/Nominal-v0', '--gym-packages', "
        "'dg_env']):\n"
        "    sys.argv = [*base, '--env', *env]\n"
        "    try:\n"
        "        train()\n"
        "    except ValueError as error:\n"
        "        print(f'ValueError: {error}')\n"
    )
    out = run([sys.executable, "-c", code], cwd=REPO).stdout
    lines = [line for line in out.splitlines() if line.startswith("ValueError: ")]
    assert len(lines) == 2, out[-2000:]
    assert lines[0] == (
        "ValueError: dg_env:DirectionalGyro-v0 not found in gym registry, you maybe meant "
        "'no close match found...'?"
    )
    assert lines[1] == (
        "ValueError: Hyperparameters not found for ppo-dg_env/Nominal-v0 in " + str(CONF)
    )
    assert lines[0] in DOC_TEXT
    assert "ValueError: Hyperparameters not found for ppo-dg_env/Nominal-v0 in " in DOC_TEXT


# ------------------------------------------------------------------ cleanrl


def test_cleanrl_diff_is_the_vendored_scripts_edit() -> None:
    vendored = CLEANRL.read_text().splitlines()
    diff = recipe("cleanrl-diff").splitlines()
    added = [line[1:] for line in diff if line.startswith("+")]
    removed = [line[1:] for line in diff if line.startswith("-")]
    context = [line[1:] for line in diff if line.startswith(" ")]
    assert len(added) == 8 and len(removed) == 7
    for line in added + context:
        assert line in vendored, line
    for line in removed:
        assert line not in vendored, line
    assert sum(line.lstrip().startswith("# dg-env edit ") for line in vendored) == 3
    assert "Copyright (c) 2019 CleanRL developers" in CLEANRL.read_text()


def test_cleanrl_edits_are_needed_on_gymnasium_1() -> None:
    """What the doc says happens to CleanRL's code without each edit."""
    require("tyro", "tyro")
    spec = importlib.util.spec_from_file_location("cleanrl_ppo", CLEANRL)
    assert spec is not None and spec.loader is not None
    cleanrl = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cleanrl)  # defines make_env; the training is under __main__
    # 1: the upstream call
    with pytest.raises(TypeError) as missing:
        gym.wrappers.TransformObservation(gym.make("dg_env/Nominal-v0"), lambda obs: obs)
    assert f"TypeError: {missing.value}" in DOC_TEXT
    thunks = [cleanrl.make_env("dg_env/Nominal-v0", i, False, "run", 0.99) for i in range(2)]
    zero = np.zeros((2, 3), np.float32)
    # 2: upstream's SyncVectorEnv is NEXT_STEP: no final_info, then a reset step of reward 0
    envs = gym.vector.SyncVectorEnv(thunks)
    envs.reset(seed=1)
    for _ in range(300):
        *_, truncated, infos = envs.step(zero)
        assert "final_info" not in infos
    assert truncated.all()
    assert np.all(envs.step(zero)[1] == 0)
    # 3: with SAME_STEP, final_info is a dict of arrays: upstream's loop meets its keys (str)
    envs = gym.vector.SyncVectorEnv(thunks, autoreset_mode=AutoresetMode.SAME_STEP)
    envs.reset(seed=1)
    for _ in range(300):
        *_, infos = envs.step(zero)
    final_info = infos["final_info"]
    assert isinstance(final_info, dict) and "episode" in list(final_info)
    with pytest.raises(TypeError) as upstream:
        for info in final_info:
            if info and "episode" in info:
                _ = info["episode"]["r"]
    assert f"TypeError: {upstream.value}" in DOC_TEXT
    assert final_info["_episode"].all() and (final_info["episode"]["l"] == 300).all()


@pytest.mark.slow
def test_cleanrl_script_runs_on_the_env(tmp_path: Path) -> None:
    require("tyro", "tyro")
    require("tensorboard", "tensorboard")
    args = command("cleanrl-run", {"tests/cleanrl_ppo_continuous_action.py": str(CLEANRL)})
    out = run(args, cwd=tmp_path, timeout=180).stdout
    returns = [float(r) for r in re.findall(r"episodic_return=(-?[\d.e+-]+)", out)]
    # 2 envs × 1024 steps: at least 3 episodes of ≤ 300 steps each (edit 3 logs them)
    assert len(returns) >= 6 and all(np.isfinite(returns)), out[-2000:]
    assert out.count("SPS:") == 2  # 2048 steps = 2 iterations of 2 × 512
    assert list(tmp_path.glob("runs/*/events.out.tfevents.*"))


# ------------------------------------------------------------------ tianshou


@pytest.mark.slow
def test_tianshou_recipe_collects_the_seeded_episodes() -> None:
    require("tianshou", "tianshou==2.0.1")
    ns = run_recipe("tianshou")
    stats = ns["stats"]
    assert stats.n_collected_episodes == 2 and list(stats.lens) == [300, 300]
    agent = ns["policy"].agent
    expected = []
    for i in range(2):  # the episode after each sub-env's seeded reset
        env = gym.make("dg_env/Nominal-v0")
        env.reset(seed=i)
        obs, _ = env.reset()
        total, done = 0.0, False
        while not done:
            action, _ = agent.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            done = terminated or truncated
        expected.append(total)
    np.testing.assert_allclose(sorted(stats.returns), sorted(expected), rtol=1e-9)
