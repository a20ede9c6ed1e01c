"""Training on the weave env (``DirectionalGyroWeave-v0``), behind ``train/ppo_weave.py`` and
``train/td3_weave.py``: train through the native batched weave env (SB3 adapter, VecNormalize),
save ``model.zip``, ``vecnormalize.json`` and ``run.json`` in
``runs/weave__<algo>__<seed>__<time>/``, and print the paired comparison with lqg without a
weave on the weave test scenarios. The full comparison with the weave references is
``eval/evaluate_weave.py``.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecEnv, VecMonitor, VecNormalize

from dg_env.agents import make_agent
from dg_env.agents.vecnormalize_stats import vecnormalize_json
from dg_env.agents.weave_agents import NoWeave, WeaveAgent, WeavePolicy
from dg_env.analysis.rollout import rollout_weave
from dg_env.analysis.statistics import paired_difference
from dg_env.cli import output_folder, python_command, require, scenario_argument
from dg_env.envs.sb3 import DirectionalGyroSB3VecEnv
from dg_env.envs.weave import WEAVE_ACTION_DIM, WeaveVectorEnv
from dg_env.training.callbacks import ProgressCallback
from dg_env.training.errors import TrainingError
from dg_env.training.hyperparameters import load_hyperparameters
from dg_env.training.vec_envs import FINAL_EVAL_SEED, TRAIN_SEED_STRIDE

TEST_SCENARIOS = ("weave-heading-1deg", "weave-heading-179deg")
"""The weave scenarios of the final comparison (near 0° and 180°)."""


@dataclass
class WeaveTrainArgs:
    """The command line of the weave training scripts (each sets its hyperparameter file)."""

    hyperparameters: Path
    """hyperparameter YAML (keys are SB3 keyword arguments of the algorithm; rl-zoo3 layout)"""
    scenario: str = "weave-randomized"
    """training scenario (a weave scenario: bundled name or YAML path)"""
    seed: int = field(default=0, metadata={"lo": 0, "hi": 99})
    """training seed (envs use seed·10 000 + i; < 100 keeps them disjoint)"""
    total_timesteps: int = field(default=0, metadata={"lo": 0})
    """training budget in env steps (0: the file's n_timesteps)"""
    episodes: int = field(default=200, metadata={"lo": 2, "hi": 100_000})
    """held-out episodes per test scenario in the final comparison"""
    runs_dir: Path = Path("runs")
    """where the run folder is made"""


def run_weave(algo_name: str, algo: type[BaseAlgorithm], args: WeaveTrainArgs, script: str) -> Path:
    """Train ``algo`` on the weave env, save, compare; returns the run folder."""
    torch.set_num_threads(1)
    scenario = scenario_argument(args.scenario)
    require(scenario.weave.is_set, "--scenario", f"{scenario.name}: no weave section")
    hyper = load_hyperparameters(args.hyperparameters, algo, action_dim=WEAVE_ACTION_DIM)
    if hyper.action_limits != "episode":
        raise TrainingError(
            f"{args.hyperparameters}: action_limits: {hyper.action_limits} is for the v1 env; "
            "the weave env's actions are in its episodes' limits"
        )
    for key, value in (
        ("freeze_normalization_after", hyper.freeze_normalization_after),
        ("action_mapping", None if hyper.action_mapping == "linear" else hyper.action_mapping),
    ):
        if value is not None:
            raise TrainingError(f"{args.hyperparameters}: {key} is not for the weave trainer")
    output_folder(args.runs_dir, "--runs-dir", own=False)
    budget = args.total_timesteps or hyper.n_timesteps
    run = args.runs_dir / f"weave__{algo_name}__{args.seed}__{time.strftime('%Y%m%d-%H%M%S')}"
    run.mkdir(parents=True)
    native = WeaveVectorEnv(hyper.n_envs, scenario)
    venv: VecEnv = VecMonitor(DirectionalGyroSB3VecEnv(vector_env=native))
    venv.seed(args.seed * TRAIN_SEED_STRIDE)
    if hyper.normalize is not None:
        venv = VecNormalize(venv, **hyper.normalize)
    model = algo(hyper.policy, venv, seed=args.seed, verbose=0, **hyper.algo_kwargs)
    start = time.perf_counter()
    progress = ProgressCallback(desc="train")
    model.learn(budget, callback=progress)
    progress.close()
    wall = time.perf_counter() - start
    model.save(run / "model.zip")
    if isinstance(venv, VecNormalize):
        (run / "vecnormalize.json").write_text(vecnormalize_json(venv))
    policy = WeavePolicy(run / "model.zip")
    results: dict[str, dict[str, float]] = {}
    for name in TEST_SCENARIOS:
        test = scenario_argument(name)
        mine = -rollout_weave(policy, test, args.episodes, FINAL_EVAL_SEED).rewards.sum(axis=1)
        ref = WeaveAgent(make_agent("lqg", test), NoWeave(test))
        base = -rollout_weave(ref, test, args.episodes, FINAL_EVAL_SEED).rewards.sum(axis=1)
        d = paired_difference(base, mine)
        results[name] = {"cost": float(np.mean(mine)), "lqg_no_weave": float(np.mean(base))}
        results[name].update(gain=d.mean, gain_se=d.se)
        print(
            f"{name}: cost {np.mean(mine):.1f} vs lqg without a weave {np.mean(base):.1f}: "
            f"gain {d.mean:+.1f} ± {1.96 * d.se:.1f} (95 %, {args.episodes} paired episodes)"
        )
    record = {
        "command": python_command(script, *sys.argv[1:]),
        "algorithm": algo_name,
        "args": {k: str(v) for k, v in asdict(args).items()},
        "hyperparameters": hyper.raw,
        "total_timesteps": budget,
        "wall_time_s": wall,
        "final_evaluation": results,
    }
    (run / "run.json").write_text(json.dumps(record, indent=2) + "\n")
    print(f"run folder: {run} (training {wall:.0f} s)")
    return run
