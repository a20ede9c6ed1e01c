"""The strict hyperparameter loader of ``dg_env.training`` (exact): PyYAML 1.1's numeric strings
coerced, rl-zoo3's defaults, the ``normalize`` and activation keys, errors that name the file
and the key, every bundled file taken by SB3 as written; the action-noise keys, features
extractors by name, linear schedules in rl-zoo3's notation. The scripts that use it:
``tests/training/test_train_scripts.py``.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
import yaml
from stable_baselines3 import PPO, SAC, TD3
from train_configs import GENERALIST_MLP_YAML, GENERALIST_YAML, PPO_YAML, SAC_YAML, TD3_YAML

from dg_env.agents.policies import POLICIES
from dg_env.scenarios import load_scenario
from dg_env.training import (
    ACTIVATIONS,
    OWN_KEYS,
    ZOO_KEYS,
    TrainingError,
    load_hyperparameters,
    make_vec_env,
)

ROOT = Path(__file__).resolve().parents[2]
torch.set_num_threads(1)


def write(path: Path, data: dict[str, Any]) -> Path:
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


# --------------------------------------------------------------------------- exact: the loader


def test_numeric_strings_are_coerced(tmp_path: Path) -> None:
    # PyYAML 1.1 reads 3e-4 and 1e5 (no dot or no exponent sign) as strings
    path = tmp_path / "hp.yaml"
    path.write_text("learning_rate: 3e-4\nn_timesteps: 1e5\nn_envs: 8\ngamma: 0.9\n")
    assert yaml.safe_load(path.read_text())["learning_rate"] == "3e-4"
    hyper = load_hyperparameters(path, PPO)
    assert hyper.algo_kwargs["learning_rate"] == 3e-4
    assert isinstance(hyper.algo_kwargs["learning_rate"], float)
    assert hyper.algo_kwargs["gamma"] == 0.9
    assert (hyper.n_envs, hyper.n_timesteps) == (8, 100_000)
    assert isinstance(hyper.n_timesteps, int)
    assert hyper.raw["learning_rate"] == "3e-4"  # the file as written is kept


def test_non_numeric_strings_are_kept(tmp_path: Path) -> None:
    # SAC's ent_coef default is the string "auto"; PPO's clip_range a float: a string that
    # is not a number stays a string for SB3 to judge
    hyper = load_hyperparameters(write(tmp_path / "s.yaml", {"ent_coef": "auto_0.1"}), SAC)
    assert hyper.algo_kwargs["ent_coef"] == "auto_0.1"


def test_integer_arguments_written_as_exponents_stay_integers(tmp_path: Path) -> None:
    path = tmp_path / "sac.yaml"
    path.write_text("buffer_size: 1e5\nlearning_starts: 1e2\n")
    kwargs = load_hyperparameters(path, SAC).algo_kwargs
    assert kwargs["buffer_size"] == 100_000 and isinstance(kwargs["buffer_size"], int)
    assert kwargs["learning_starts"] == 100 and isinstance(kwargs["learning_starts"], int)


def test_defaults_when_zoo_keys_absent(tmp_path: Path) -> None:
    hyper = load_hyperparameters(write(tmp_path / "empty.yaml", {"gamma": 0.9}), PPO)
    assert (hyper.n_envs, hyper.n_timesteps, hyper.policy) == (16, 1_000_000, "MlpPolicy")
    assert hyper.normalize is None
    assert hyper.algo_kwargs == {"gamma": 0.9}


@pytest.mark.parametrize(
    ("value", "expected"),
    [
        (True, {}),
        (False, None),
        (None, None),
        ({"norm_obs": True, "norm_reward": False, "gamma": 0.9}, None),
    ],
    ids=["true", "false", "null", "mapping"],
)
def test_normalize(tmp_path: Path, value: Any, expected: Any) -> None:
    hyper = load_hyperparameters(write(tmp_path / "n.yaml", {"normalize": value}), PPO)
    assert hyper.normalize == (value if isinstance(value, dict) else expected)
    assert "normalize" not in hyper.algo_kwargs


def test_activation_names_become_classes(tmp_path: Path) -> None:
    for name, cls in ACTIVATIONS.items():
        path = write(tmp_path / f"{name}.yaml", {"policy_kwargs": {"activation_fn": name}})
        assert load_hyperparameters(path, PPO).algo_kwargs["policy_kwargs"]["activation_fn"] is cls


@pytest.mark.parametrize(
    ("text", "needles"),
    [
        ("learning_rat: 3e-4\n", ["'learning_rat'", "valid keys", "learning_rate", "n_envs"]),
        ("policy_kwargs:\n  activation_fn: swish\n", ["'swish'", "tanh", "relu"]),
        ("normalize:\n  norm_obz: true\n", ["normalize.norm_obz", "norm_obs", "clip_obs"]),
        ("normalize: sometimes\n", ["normalize must be true, false or a mapping"]),
        ("n_envs: many\n", ["n_envs and n_timesteps must be numbers"]),
        ("- a\n- list\n", ["expected a mapping"]),
        ("gamma: [0.9\n", ["malformed YAML"]),
    ],
    ids=[
        "unknown-key",
        "activation",
        "vecnormalize-key",
        "normalize-type",
        "n_envs",
        "list",
        "yaml",
    ],
)
def test_loader_errors_name_file_and_key(tmp_path: Path, text: str, needles: list[str]) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(TrainingError) as info:
        load_hyperparameters(path, PPO)
    message = str(info.value)
    for needle in [str(path), *needles]:
        assert needle in message, message


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(TrainingError, match="does not exist"):
        load_hyperparameters(tmp_path / "nope.yaml", PPO)


@pytest.mark.parametrize(
    ("path", "algo"),
    [
        (PPO_YAML, PPO),
        (SAC_YAML, SAC),
        (TD3_YAML, TD3),
        (GENERALIST_YAML, PPO),
        (GENERALIST_MLP_YAML, PPO),
        (ROOT / "configs/train/ppo-stock.yaml", PPO),
    ],
    ids=["ppo", "sac", "td3", "ppo-generalist", "ppo-generalist-mlp", "ppo-stock"],
)
def test_bundled_configs_are_accepted_by_sb3(path: Path, algo: type[PPO] | type[SAC]) -> None:
    raw = yaml.safe_load(path.read_text())
    hyper = load_hyperparameters(path, algo)
    # every key of the file is used: an SB3 argument, one of rl-zoo3's keys (the noise keys
    # become action_noise) or this project's (action_limits, freeze_normalization_after)
    noise = {"action_noise"} if "noise_type" in raw else set()
    own = set(raw) & {*ZOO_KEYS, *OWN_KEYS}
    assert (set(hyper.algo_kwargs) - noise) | own == set(raw)
    assert hyper.action_limits == raw.get("action_limits", "episode")
    assert hyper.action_mapping == raw.get("action_mapping", "linear")
    assert hyper.policy == POLICIES.get(raw["policy"], raw["policy"])
    assert hyper.freeze_normalization_after == raw.get("freeze_normalization_after")
    assert hyper.n_envs == raw["n_envs"]
    assert hyper.n_timesteps == int(float(raw["n_timesteps"]))
    assert hyper.normalize == ({} if raw["normalize"] is True else raw["normalize"])
    if "policy_kwargs" in raw:
        activation = raw["policy_kwargs"]["activation_fn"]
        assert hyper.algo_kwargs["policy_kwargs"]["activation_fn"] is ACTIVATIONS[activation]
    # and SB3 itself takes every value (8 envs: a whole PPO minibatch; no training)
    venv = make_vec_env(load_scenario("nominal"), 8, 0, hyper.normalize)
    model = algo(hyper.policy, venv, device="cpu", **hyper.algo_kwargs)
    for key, value in hyper.algo_kwargs.items():
        if key not in ("policy_kwargs", "learning_rate", "clip_range", "ent_coef", "train_freq"):
            assert getattr(model, key) == value, key
    venv.close()


# --------------------------------------------------------------------------- exact: the other keys


def test_action_noise_keys(tmp_path: Path) -> None:
    raw = yaml.safe_load(TD3_YAML.read_text())
    hyper = load_hyperparameters(TD3_YAML, TD3)
    noise = hyper.algo_kwargs["action_noise"]
    assert np.array_equal(noise._sigma, np.full(3, raw["noise_std"]))
    for change, needle in (
        ({"noise_type": "ornstein"}, "noise_type must be one of ['normal']"),
        ({"noise_std": -1}, "noise_std must be finite and > 0"),
        ({"noise_std": "x"}, "noise_std must be a number"),
    ):
        path = write(tmp_path / "td3.yaml", {**raw, **change})
        with pytest.raises(TrainingError, match=re.escape(needle)):
            load_hyperparameters(path, TD3)
    ppo = write(tmp_path / "ppo.yaml", {**yaml.safe_load(PPO_YAML.read_text()), "noise_std": 0.1})
    with pytest.raises(TrainingError, match="this algorithm takes no action noise"):
        load_hyperparameters(ppo, PPO)


def test_features_extractor_by_name(tmp_path: Path) -> None:
    from dg_env.agents.features import ObservationSubset

    raw = yaml.safe_load(SAC_YAML.read_text())
    raw["policy_kwargs"] = {
        "features_extractor_class": "observation_subset",
        "features_extractor_kwargs": {"indices": [0, 1]},
    }
    hyper = load_hyperparameters(write(tmp_path / "sac.yaml", raw), SAC)
    assert hyper.algo_kwargs["policy_kwargs"]["features_extractor_class"] is ObservationSubset
    raw["policy_kwargs"]["features_extractor_class"] = "cnn"
    with pytest.raises(TrainingError, match="features_extractor_class 'cnn' unknown"):
        load_hyperparameters(write(tmp_path / "sac.yaml", raw), SAC)
    with pytest.raises(ValueError, match="indices must be observation entries"):
        ObservationSubset(gym.spaces.Box(-1.0, 1.0, (25,)), [30])


def test_linear_schedules_in_rl_zoo3_notation(tmp_path: Path) -> None:
    raw = yaml.safe_load(PPO_YAML.read_text())
    raw.update(learning_rate="lin_3e-4", clip_range="lin_0.2")
    hyper = load_hyperparameters(write(tmp_path / "ppo.yaml", raw), PPO)
    lr = hyper.algo_kwargs["learning_rate"]
    # from the value at the start of training (progress remaining 1) to 0 at its end
    assert (lr(1.0), lr(0.5), lr(0.0)) == (3e-4, 1.5e-4, 0.0)
    assert hyper.algo_kwargs["clip_range"](1.0) == 0.2
    for bad, needle in (("lin_x", "expected lin_<number>"), ("lin_-1", "must start > 0")):
        raw["learning_rate"] = bad
        with pytest.raises(TrainingError, match=needle):
            load_hyperparameters(write(tmp_path / "ppo.yaml", raw), PPO)
    # a model trained with one loads through the pickle-free loader
    raw["learning_rate"] = "lin_3e-4"
    hyper = load_hyperparameters(write(tmp_path / "ppo.yaml", raw), PPO)
    model = PPO(
        "MlpPolicy",
        gym.make("DirectionalGyro-v0"),
        device="cpu",
        n_steps=16,
        batch_size=16,
        learning_rate=hyper.algo_kwargs["learning_rate"],
    )
    model.save(tmp_path / "model.zip")
    from dg_env.agents.sb3_agent import SB3Agent

    SB3Agent(tmp_path / "model.zip")
