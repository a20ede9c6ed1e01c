"""The command-line arguments the training scripts share (each script subclasses them)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from dg_env.files.package_data import TRAIN_CONFIG_DIR


@dataclass
class TrainArgs:
    """Arguments shared by the training scripts (each script subclasses it for --help)."""

    scenario: str = "nominal"
    """scenario to train on: a bundled name or a YAML path"""
    hyperparameters: Path = TRAIN_CONFIG_DIR / "ppo.yaml"
    """hyperparameter YAML (keys are SB3 keyword arguments; rl-zoo3 layout)"""
    env_version: int = field(default=0, metadata={"lo": 0, "hi": 1})
    """0: DirectionalGyro-v0's observation; 1: v1's, which ends with the correction limits (for
    scenarios that draw them, e.g. randomized-wide)"""
    seed: int = field(default=0, metadata={"lo": 0, "hi": 99})
    """training seed (algorithm and env seeds derive from it; < 100 keeps them disjoint)"""
    total_timesteps: int = field(default=0, metadata={"lo": 0})
    """override the file's n_timesteps (0: use the file's)"""
    n_envs: int = field(default=0, metadata={"lo": 0, "hi": 65_536})
    """override the file's n_envs (0: use the file's)"""
    eval_freq: int = field(default=250_000, metadata={"lo": 1})
    """env steps between paired evaluations on held-out seeds"""
    eval_episodes: int = field(default=100, metadata={"lo": 2, "hi": 100_000})
    """held-out episodes per evaluation during training (>= 2: paired standard errors)"""
    final_episodes: int = field(default=200, metadata={"lo": 2, "hi": 100_000})
    """held-out episodes of the final evaluation"""
    final_scenarios: str = "nominal,paper"
    """comma-separated scenarios of the final evaluation"""
    checkpoint_freq: int = field(default=1_000_000, metadata={"lo": 1})
    """env steps between checkpoints"""
    runs_dir: Path = Path("runs")
    """where run folders are created"""
    resume: str = ""
    """a run folder to resume from its latest checkpoint"""
    threads: int = field(default=1, metadata={"lo": 1, "hi": 1024})
    """torch threads"""
    allow_pickle: bool = False
    """with --resume, also read pickle-based checkpoint files (a model_vecnormalize_*.pkl, the
    pickled entries of an SB3 zip), which run code when loaded: model files from others are
    code: only for files you trust"""
