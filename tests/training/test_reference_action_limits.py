"""The generalist's actions in the default limits' units (``action_limits: reference``).

- Exact: the training env gives the env a ∘ u_ref ÷ u_max of each env's own limits, clipped:
  the wrapped env's trajectory equals the plain env's under those actions, bit for bit; the
  SB3 agent of such a policy maps its actions the same way.
- API: the policy file (``policy.json``) is read strictly and refused for a v0 model; the
  hyperparameter key is checked; the training env applies the file's choice.
"""

from __future__ import annotations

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
from dg_env.task.spaces import REFERENCE_LIMITS, limits_from_observation
from dg_env.training import TrainingError
from dg_env.training.hyperparameters import load_hyperparameters
from dg_env.training.vec_envs import PolicyActions, make_vec_env

ROOT = Path(__file__).resolve().parents[2]
GENERALIST_YAML = ROOT / "configs/train/ppo-generalist.yaml"
N_ENVS = 6


def _vec(observe_limits: bool = True) -> DirectionalGyroSB3VecEnv:
    venv = DirectionalGyroSB3VecEnv(
        num_envs=N_ENVS, scenario=load_scenario("randomized-wide"), observe_limits=observe_limits
    )
    venv.seed(7)
    return venv


def test_reference_units_are_the_plain_env_under_rescaled_actions() -> None:
    wrapped, plain = PolicyActions(_vec()), _vec()
    obs_w, obs_p = wrapped.reset(), plain.reset()
    rng = np.random.default_rng(0)
    for _ in range(400):  # past the first episodes' ends: the autoreset's limits are used
        a_ref = rng.uniform(-1, 1, (N_ENVS, 3)).astype(np.float32)
        u_max = limits_from_observation(obs_p)
        a_env = np.clip(a_ref * (REFERENCE_LIMITS / u_max), -1, 1).astype(np.float32)
        obs_w, r_w, d_w, _ = wrapped.step(a_ref)
        obs_p, r_p, d_p, _ = plain.step(a_env)
        assert obs_w.tobytes() == obs_p.tobytes()
        assert r_w.tobytes() == r_p.tobytes() and d_w.tobytes() == d_p.tobytes()
    # the draws span the limits: some envs are scaled by far more than 1
    assert np.ptp(np.log10(limits_from_observation(obs_p)[:, 1])) > 0.5


def test_reference_units_need_the_limits_observed() -> None:
    with pytest.raises(ValueError, match="env version 1"):
        PolicyActions(_vec(observe_limits=False))


def _ppo(tmp_path: Path) -> tuple[PPO, Path]:
    kwargs = {"net_arch": {"pi": [], "vf": [8]}}
    model = PPO("MlpPolicy", gym.make(dg_env.ENV_ID_V1), policy_kwargs=kwargs, device="cpu", seed=0)
    path = tmp_path / "model.zip"
    model.save(path)
    return model, path


def test_agent_of_a_reference_policy_rescales_to_each_rows_limits(tmp_path: Path) -> None:
    model, path = _ppo(tmp_path)
    (tmp_path / POLICY_FILE).write_text(policy_file_text("reference"))
    agent = SB3Agent(path)
    assert agent.action_limits == "reference"
    obs = _vec().reset().astype(np.float32)
    raw, _ = model.predict(obs, deterministic=True)  # the policy's own action, clipped
    expected = np.clip(raw * (REFERENCE_LIMITS / limits_from_observation(obs)), -1, 1)
    np.testing.assert_array_equal(agent.predict(obs)[0], expected.astype(np.float32))
    # without the file the same model acts in the episode's units
    (tmp_path / POLICY_FILE).unlink()
    np.testing.assert_array_equal(SB3Agent(path).predict(obs)[0], raw.astype(np.float32))


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("{", "not a readable policy file"),
        ('{"action_limits": "reference", "x": 1}', "expected"),
        ('{"action_limits": "physical"}', "must be one of"),
    ],
)
def test_policy_file_is_read_strictly(tmp_path: Path, text: str, match: str) -> None:
    path = tmp_path / POLICY_FILE
    path.write_text(text)
    with pytest.raises(ValueError, match=match) as info:
        read_policy_file(path)
    assert str(path) in str(info.value)


def test_reference_policy_file_refused_for_a_v0_model(tmp_path: Path) -> None:
    model = PPO("MlpPolicy", gym.make(dg_env.ENV_ID), device="cpu", seed=0)
    model.save(tmp_path / "model.zip")
    (tmp_path / POLICY_FILE).write_text(policy_file_text("reference"))
    with pytest.raises(ValueError, match="needs a v1 model"):
        SB3Agent(tmp_path / "model.zip")


def test_action_limits_key_is_checked(tmp_path: Path) -> None:
    raw = yaml.safe_load(GENERALIST_YAML.read_text())
    raw["action_limits"] = "physical"
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(TrainingError, match="action_limits must be one of") as info:
        load_hyperparameters(path, PPO)
    assert str(path) in str(info.value)


def test_training_env_applies_the_files_action_limits() -> None:
    sc = load_scenario("randomized-wide")
    venv = make_vec_env(sc, 2, 0, {}, True, "reference")
    assert isinstance(venv.venv, PolicyActions)  # under VecNormalize, over the monitor
    assert not isinstance(make_vec_env(sc, 2, 0, {}, True).venv, PolicyActions)
