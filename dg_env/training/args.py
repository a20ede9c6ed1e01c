"""The command-line arguments the training scripts share (each script subclasses them)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from dg_env.package_data import TRAIN_CONFIG_DIR


@dataclass
class TrainArgs:
    """Arguments shared by the training scripts (each script subclasses it for --help)."""

    scenario: str = "nominal"
    """scenario to train on: a bundled name or a YAML path"""
    hyperparameters: Path = TRAIN_CONFIG_DIR / "ppo.yaml"
    """hyperparameter YAML (keys are SB3 keyword arguments; rl-zoo3 layout)"""
    seed: int = 0
    """training seed (algorithm and env seeds derive from it); must be < 100"""
    total_timesteps: int = 0
    """override the file's n_timesteps (0: use the file's)"""
    n_envs: int = 0
    """override the file's n_envs (0: use the file's)"""
    eval_freq: int = 250_000
    """env steps between paired evaluations on held-out seeds"""
    eval_episodes: int = 100
    """held-out episodes per evaluation during training"""
    final_episodes: int = 200
    """held-out episodes of the final evaluation"""
    final_scenarios: str = "nominal,paper"
    """comma-separated scenarios of the final evaluation"""
    checkpoint_freq: int = 1_000_000
    """env steps between checkpoints"""
    runs_dir: Path = Path("runs")
    """where run folders are created"""
    resume: str = ""
    """a run folder to resume from its latest checkpoint"""
    threads: int = 1
    """torch threads"""
    allow_pickle: bool = False
    """with --resume, also read pickle-based checkpoint files (a model_vecnormalize_*.pkl, the
    pickled entries of an SB3 zip), which run code when loaded: model files from others are
    code: only for files you trust"""
