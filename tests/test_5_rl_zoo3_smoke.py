"""Smoke: rl-zoo3 trains PPO on DirectionalGyro-v0 with the shipped hyperparameter file.

Runs the documented command (``docs/other_codebases.md``) in a subprocess on a tiny budget,
then loads what it saved: the model, its VecNormalize statistics and the resolved config.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
CONF = REPO / "dg_env" / "configs" / "rl_zoo3" / "ppo.yml"
ENV_ID = "DirectionalGyro-v0"


def test_hyperparameter_file_is_plain_sb3_kwargs() -> None:
    entry = yaml.safe_load(CONF.read_text())[ENV_ID]
    assert entry["policy"] == "MlpPolicy" and entry["normalize"] is True
    assert entry["n_envs"] >= 1 and float(entry["n_timesteps"]) > 0
    # no string that rl-zoo3 would eval(): kwargs are YAML mappings
    assert isinstance(entry["policy_kwargs"], dict)
    assert entry["policy_kwargs"]["log_std_init"] < 0
    rollout = entry["n_envs"] * entry["n_steps"]
    assert rollout % entry["batch_size"] == 0  # SB3 warns on a truncated mini-batch


@pytest.mark.slow
def test_rl_zoo3_train_saves_a_loadable_model_and_normalizer(tmp_path: Path) -> None:
    n_envs = yaml.safe_load(CONF.read_text())[ENV_ID]["n_envs"]
    command = [
        sys.executable,
        "-m",
        "rl_zoo3.train",
        "--algo",
        "ppo",
        "--env",
        ENV_ID,
        "--gym-packages",
        "dg_env",
        "--conf-file",
        str(CONF),
        "--n-timesteps",
        "256",
        # one small rollout: n_steps × n_envs = 256 (the file's 512 × 8 is for real runs)
        "--hyperparams",
        "n_steps:32",
        "batch_size:64",
        "n_epochs:1",
        "--eval-freq",
        "-1",
        "--seed",
        "3",
        "--log-folder",
        str(tmp_path),
    ]
    env = {**os.environ, "MPLBACKEND": "Agg", "OMP_NUM_THREADS": "1"}
    done = subprocess.run(
        command, cwd=REPO, env=env, capture_output=True, text=True, timeout=120, check=False
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    run_dir = tmp_path / "ppo" / f"{ENV_ID}_1"
    assert (run_dir / f"{ENV_ID}.zip").is_file(), sorted(p.name for p in run_dir.iterdir())

    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from dg_env.sb3 import DirectionalGyroSB3VecEnv

    model = PPO.load(run_dir / f"{ENV_ID}.zip", device="cpu")
    assert model.num_timesteps == 256
    assert model.policy.log_std.detach().numpy() == pytest.approx(-2.0, abs=0.05)
    venv = VecNormalize.load(
        str(run_dir / ENV_ID / "vecnormalize.pkl"), DirectionalGyroSB3VecEnv(num_envs=n_envs)
    )
    venv.training = False
    action, _ = model.predict(np.asarray(venv.reset()), deterministic=True)
    assert action.shape == (n_envs, 3)
    config = yaml.unsafe_load((run_dir / ENV_ID / "config.yml").read_text())
    assert dict(config)["normalize"] is True
