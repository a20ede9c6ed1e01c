"""``freeze_normalization_after`` (dg_env.training.callbacks.FreezeNormalization): VecNormalize's
statistics stop at the given env step, exact (their count) → API (the key's check) → smoke
(train/sac.py, new and resumed).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
import warm_python
import yaml
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.vec_env import VecNormalize

from dg_env.files.package_data import TRAIN_CONFIG_DIR
from dg_env.scenarios import load_scenario
from dg_env.training import TrainingError, make_vec_env
from dg_env.training.callbacks import FreezeNormalization
from dg_env.training.hyperparameters import load_hyperparameters

ROOT = Path(__file__).resolve().parents[2]
EPS_COUNT = 1e-4
"""RunningMeanStd's initial count."""


def test_statistics_stop_at_the_step_given() -> None:
    n_envs = 2
    venv = make_vec_env(load_scenario("nominal"), n_envs, 0, {"gamma": 0.6})
    assert isinstance(venv, VecNormalize)
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(128, callback=FreezeNormalization(after=32))
    # the first reset's observations, then n_envs per step until 32 env steps are done
    assert venv.obs_rms.count == pytest.approx(EPS_COUNT + n_envs * (1 + 32 // n_envs))
    assert model.num_timesteps == 128 and not venv.training


@pytest.mark.parametrize(
    ("value", "match"),
    [
        (0, "positive whole number"),
        (2.5, "positive whole number"),
        ("soon", "positive whole number"),
        (True, "positive whole number"),
    ],
)
def test_the_key_is_checked(value: object, match: str, tmp_path: Path) -> None:
    raw = yaml.safe_load((TRAIN_CONFIG_DIR / "sac.yaml").read_text())
    raw["freeze_normalization_after"] = value
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(TrainingError, match=match) as info:
        load_hyperparameters(path, SAC)
    assert f"{path}: freeze_normalization_after" in str(info.value)


def test_the_key_needs_normalization(tmp_path: Path) -> None:
    path = tmp_path / "h.yaml"
    path.write_text(yaml.safe_dump({"normalize": False, "freeze_normalization_after": "1e4"}))
    with pytest.raises(TrainingError, match="needs normalize"):
        load_hyperparameters(path, SAC)
    path.write_text(yaml.safe_dump({"normalize": True, "freeze_normalization_after": "1e4"}))
    assert load_hyperparameters(path, SAC).freeze_normalization_after == 10_000
    ppo = load_hyperparameters(TRAIN_CONFIG_DIR / "ppo.yaml", PPO)
    assert ppo.freeze_normalization_after is None


@pytest.mark.slow
def test_train_sac_keeps_them_frozen_when_resumed(tmp_path: Path) -> None:
    raw = yaml.safe_load((TRAIN_CONFIG_DIR / "sac.yaml").read_text())
    raw.update(freeze_normalization_after=200, learning_starts=64, batch_size=32, buffer_size=2000)
    hyper = tmp_path / "sac.yaml"
    hyper.write_text(yaml.safe_dump(raw))
    env = {**os.environ, "MPLBACKEND": "Agg", "OMP_NUM_THREADS": "1"}
    argv = ["train/sac.py", "--hyperparameters", str(hyper), "--n-envs", "2"]
    argv += ["--eval-freq", "100000", "--eval-episodes", "2", "--final-episodes", "2"]
    argv += ["--final-scenarios", "nominal", "--checkpoint-freq", "100"]
    runs = tmp_path / "runs"
    first = warm_python.run(
        [*argv, "--total-timesteps", "400", "--runs-dir", str(runs)], cwd=ROOT, env=env, timeout=300
    )
    assert first.returncode == 0, first.stderr[-3000:]
    assert "normalization statistics frozen at 200 steps" in first.stdout
    (run,) = runs.iterdir()
    frozen = EPS_COUNT + 2 * (1 + 200 // 2)  # the reset, then 2 observations a step
    stats = run / "vecnormalize.json"
    assert json.loads(stats.read_text())["obs_rms"]["count"] == pytest.approx(frozen)
    second = warm_python.run(
        [argv[0], "--resume", str(run), "--total-timesteps", "800"], cwd=ROOT, env=env, timeout=300
    )
    assert second.returncode == 0, second.stderr[-3000:]
    assert json.loads((run / "run.json").read_text())["training"]["timesteps"] >= 800
    # the resumed session's first reset and steps left them as they were
    assert json.loads(stats.read_text())["obs_rms"]["count"] == pytest.approx(frozen)
