"""``action_mapping: logarithmic`` (dg_env.task.spaces.map_action): a policy's output a ↦ g(a) with
fine resolution near zero, before the limits scale it.

- Exact: g's values (each third of |a| a decade, the ends, odd and increasing); the training
  env under the mapping is the plain env under g(a) (then the reference limits' rescaling), bit
  for bit; the SB3 agent of such a policy gives the env the same actions.
- API: the policy file carries the mapping (left out for ``linear``: older files still read),
  is read strictly; the hyperparameter key is checked; the weave trainer refuses it.
"""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml
from stable_baselines3 import PPO

import dg_env
from dg_env.agents.policy_file import POLICY_FILE, policy_file_text, read_policy_file
from dg_env.agents.sb3_agent import SB3Agent
from dg_env.envs.sb3 import DirectionalGyroSB3VecEnv
from dg_env.scenarios import load_scenario
from dg_env.task.spaces import ACTION_DECADES, REFERENCE_LIMITS, limits_from_observation, map_action
from dg_env.training import TrainingError
from dg_env.training.hyperparameters import load_hyperparameters
from dg_env.training.vec_envs import PolicyActions, make_vec_env

ROOT = Path(__file__).resolve().parents[2]
GENERALIST_YAML = ROOT / "configs/train/ppo-generalist.yaml"
N_ENVS = 6


def test_each_third_is_a_decade_and_the_ends_are_kept() -> None:
    a = np.array([0.0, 1 / 3, 2 / 3, 1.0])
    expected = (10.0 ** (ACTION_DECADES * a) - 1) / (10.0**ACTION_DECADES - 1)
    np.testing.assert_allclose(map_action(a, "logarithmic"), expected, rtol=1e-13, atol=0)
    assert map_action(a, "logarithmic").tolist()[::3] == [0.0, 1.0]
    np.testing.assert_array_equal(map_action(-a, "logarithmic"), -map_action(a, "logarithmic"))
    grid = np.linspace(-1, 1, 2001)
    assert np.all(np.diff(map_action(grid, "logarithmic")) > 0)
    # the slope at 0: k ln 10 / (10^k - 1), the resolution the mapping buys
    slope = ACTION_DECADES * math.log(10) / (10**ACTION_DECADES - 1)
    assert map_action(1e-9, "logarithmic") == pytest.approx(1e-9 * slope, rel=1e-8)
    np.testing.assert_array_equal(map_action(grid, "linear"), grid)
    with pytest.raises(ValueError, match="must be one of"):
        map_action(grid, "cubic")


def _vec(observe_limits: bool) -> DirectionalGyroSB3VecEnv:
    venv = DirectionalGyroSB3VecEnv(
        num_envs=N_ENVS, scenario=load_scenario("randomized-wide"), observe_limits=observe_limits
    )
    venv.seed(11)
    return venv


@pytest.mark.parametrize("action_limits", ["reference", "episode"])
def test_wrapped_env_is_the_plain_env_under_the_mapped_actions(action_limits: str) -> None:
    v1 = action_limits == "reference"
    wrapped = PolicyActions(_vec(v1), action_limits, "logarithmic")
    plain = _vec(v1)
    obs_w, obs_p = wrapped.reset(), plain.reset()
    rng = np.random.default_rng(1)
    for _ in range(300):  # past the first episodes' ends: the autoreset's limits are used
        a = rng.uniform(-1, 1, (N_ENVS, 3)).astype(np.float32)
        a_env = map_action(a, "logarithmic")
        if v1:
            a_env = np.clip(a_env * (REFERENCE_LIMITS / limits_from_observation(obs_p)), -1, 1)
        obs_w, r_w, d_w, _ = wrapped.step(a)
        obs_p, r_p, d_p, _ = plain.step(a_env.astype(np.float32))
        assert obs_w.tobytes() == obs_p.tobytes()
        assert r_w.tobytes() == r_p.tobytes() and d_w.tobytes() == d_p.tobytes()


def test_agent_maps_its_policys_output_as_training_did(tmp_path: Path) -> None:
    kwargs = {"net_arch": {"pi": [], "vf": [8]}, "log_std_init": 0.0}
    model = PPO("MlpPolicy", gym.make(dg_env.ENV_ID_V1), policy_kwargs=kwargs, device="cpu", seed=0)
    model.save(tmp_path / "model.zip")
    (tmp_path / POLICY_FILE).write_text(policy_file_text("reference", "logarithmic"))
    agent = SB3Agent(tmp_path / "model.zip")
    assert (agent.action_limits, agent.action_mapping) == ("reference", "logarithmic")
    venv = _vec(True)
    obs = venv.reset()
    raw, _ = model.predict(obs, deterministic=True)
    # what the training wrapper hands the env for the same output
    wrapper = PolicyActions(venv, "reference", "logarithmic")
    wrapper._obs = obs
    sent: list[np.ndarray] = []
    venv.step_async = sent.append  # type: ignore[method-assign]
    wrapper.step_async(raw)
    np.testing.assert_array_equal(agent.predict(obs)[0], sent[0])
    assert np.any(np.abs(raw) > 0.01)  # a case where the mapping changes the action


def test_policy_file_round_trip_and_strict_reading(tmp_path: Path) -> None:
    path = tmp_path / POLICY_FILE
    for limits in ("episode", "reference"):
        for mapping in ("linear", "logarithmic"):
            path.write_text(policy_file_text(limits, mapping))
            assert read_policy_file(path) == (limits, mapping)
    # a linear policy's file is the one written before the mapping existed
    assert policy_file_text("reference") == '{"action_limits": "reference"}\n'
    path.write_text('{"action_limits": "reference", "action_mapping": "cubic"}')
    with pytest.raises(ValueError, match="action_mapping must be one of") as info:
        read_policy_file(path)
    assert str(path) in str(info.value)
    path.write_text('{"action_mapping": "logarithmic"}')
    with pytest.raises(ValueError, match="expected"):
        read_policy_file(path)


def _with(tmp_path: Path, **keys: object) -> Path:
    raw = {**yaml.safe_load(GENERALIST_YAML.read_text()), **keys}
    path = tmp_path / "hyper.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


def test_hyperparameter_key_is_checked_and_applied(tmp_path: Path) -> None:
    path = _with(tmp_path, action_mapping="cubic")
    with pytest.raises(TrainingError, match="action_mapping must be one of") as info:
        load_hyperparameters(path, PPO)
    assert str(path) in str(info.value)
    hyper = load_hyperparameters(_with(tmp_path, action_mapping="logarithmic"), PPO)
    assert hyper.action_mapping == "logarithmic"
    assert load_hyperparameters(GENERALIST_YAML, PPO).action_mapping in ("linear", "logarithmic")
    sc = load_scenario("nominal")
    venv = make_vec_env(sc, 2, 0, None, False, "episode", "logarithmic")
    assert isinstance(venv, PolicyActions) and venv.action_mapping == "logarithmic"
    assert not isinstance(make_vec_env(sc, 2, 0, None), PolicyActions)


def test_weave_trainer_refuses_the_mapping(tmp_path: Path) -> None:
    from dg_env.training.weave_runs import WeaveTrainArgs, run_weave

    path = tmp_path / "weave.yaml"
    path.write_text(yaml.safe_dump({"n_envs": 2, "action_mapping": "logarithmic"}))
    args = WeaveTrainArgs(hyperparameters=path, runs_dir=tmp_path)
    with pytest.raises(TrainingError, match="action_mapping is not for the weave trainer"):
        run_weave("ppo", PPO, args, "train/weave_ppo.py")
