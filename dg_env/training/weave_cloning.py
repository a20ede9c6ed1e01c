"""Behaviour cloning of the planned weave, behind ``train/bc_weave.py``: a learned weave policy
from a teacher that knows the optimized plan.

The teacher is the planned weave in its tracking form
(:class:`dg_env.agents.weave_agents.PlannedWeave` with ``track``): time-varying LQG's
corrections, and the rate that steers back to the plan's heading offset. It runs on the two
fixed-route scenarios (``weave-heading-1deg``, ``weave-heading-179deg``), its actions perturbed
by Gaussian noise of σ ``action_noise`` so that the data hold states off the plan's path, each
labelled with the teacher's own action there (the noise-injection form of DAgger: the student
learns to come back, not only to follow). The student is the PPO recipe's actor-critic
(``configs/train/ppo-weave.yaml``: its network and its observation normalization, the
statistics taken from the data), whose Gaussian's mean is fitted to the labels by least
squares (Adam, minibatches). It is saved as a weave run (``model.zip``, ``vecnormalize.json``,
``run.json``) that :class:`~dg_env.agents.weave_agents.WeavePolicy` loads, and compared, on
held-out episodes, with the σ_γ heuristic and with the planned weave itself.

Why a teacher: ``docs/weave_notes.md``, "The learned weave that works on every seed".
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.vec_env import VecNormalize

from dg_env.agents import make_agent
from dg_env.agents.vecnormalize_stats import vecnormalize_json
from dg_env.agents.weave_agents import PlannedWeave, SigmaWeave, WeaveAgent, WeavePolicy
from dg_env.analysis.rollout import rollout_weave
from dg_env.analysis.score import weave_row
from dg_env.analysis.statistics import NORMAL_Z, paired_difference
from dg_env.cli import output_folder, python_command
from dg_env.envs.sb3 import DirectionalGyroSB3VecEnv
from dg_env.envs.weave import WEAVE_ACTION_DIM, WeaveVectorEnv
from dg_env.files.package_data import TRAIN_CONFIG_DIR
from dg_env.params import DEG
from dg_env.progress import Progress
from dg_env.scenarios import load_scenario
from dg_env.training.hyperparameters import Hyperparameters, load_hyperparameters
from dg_env.training.vec_envs import FINAL_EVAL_SEED, TRAIN_SEED_STRIDE
from dg_env.training.weave_runs import TEST_SCENARIOS


@dataclass
class CloneArgs:
    """Clone the planned weave into the PPO recipe's network; compare on held-out seeds."""

    seed: int = field(default=0, metadata={"lo": 0, "hi": 99})
    """training seed (the teacher's episodes use seed·10 000 + i; the network's init, the
    minibatches)"""
    teacher_episodes: int = field(default=200, metadata={"lo": 1, "hi": 10_000})
    """teacher episodes per scenario"""
    action_noise: float = field(default=0.1, metadata={"lo": 0.0, "hi": 1.0})
    """σ of the Gaussian noise on the teacher's executed actions (not on its labels)"""
    epochs: int = field(default=1000, metadata={"lo": 1, "hi": 100_000})
    """passes over the data"""
    batch_size: int = field(default=4096, metadata={"lo": 1, "hi": 10_000_000})
    """minibatch size"""
    learning_rate: float = field(default=1e-3, metadata={"lo": 1e-7, "hi": 1.0})
    """Adam's step size"""
    hyperparameters: Path = TRAIN_CONFIG_DIR / "ppo-weave.yaml"
    """the PPO recipe whose network and observation normalization the student takes"""
    episodes: int = field(default=200, metadata={"lo": 2, "hi": 100_000})
    """held-out episodes per test scenario in the final comparison"""
    runs_dir: Path = Path("runs")
    """where the run folder is made"""


def teacher_data(args: CloneArgs) -> tuple[np.ndarray, np.ndarray]:
    """Observations (M, 31) and the teacher's actions there (M, 4), M = 2 · E · T."""
    rng = np.random.default_rng(args.seed)
    obs_rows, action_rows = [], []
    for j, name in enumerate(TEST_SCENARIOS):
        sc = load_scenario(name)
        teacher = PlannedWeave(sc, track=True)
        env = WeaveVectorEnv(args.teacher_episodes, sc)
        first = args.seed * TRAIN_SEED_STRIDE + j * args.teacher_episodes
        obs, _ = env.reset(seed=first)
        for _ in range(sc.n_steps):
            action, _ = teacher.predict(obs)
            obs_rows.append(obs.copy())
            action_rows.append(action)
            noise = args.action_noise * rng.standard_normal(action.shape)
            obs, _, _, _, _ = env.step(np.clip(action + noise, -1.0, 1.0).astype(np.float32))
        env.close()
    return np.concatenate(obs_rows), np.concatenate(action_rows)


def recipe(args: CloneArgs) -> Hyperparameters:
    """The PPO weave recipe the student takes its network and normalization from (a
    TrainingError naming the file if it does not load)."""
    return load_hyperparameters(args.hyperparameters, PPO, action_dim=WEAVE_ACTION_DIM)


def clone(
    args: CloneArgs, obs: np.ndarray, actions: np.ndarray
) -> tuple[BaseAlgorithm, VecNormalize, list[float]]:
    """The student: the recipe's PPO model, its normalization from ``obs``, its mean action
    fitted to ``actions``; and the mean squared error of each epoch."""
    hyper = recipe(args)
    native = WeaveVectorEnv(1, load_scenario(TEST_SCENARIOS[0]))
    venv = VecNormalize(DirectionalGyroSB3VecEnv(vector_env=native), **(hyper.normalize or {}))
    # the statistics of the data (VecNormalize's running ones would start at zero)
    rms = RunningMeanStd(shape=obs.shape[1:])
    rms.mean, rms.var, rms.count = obs.mean(axis=0), obs.var(axis=0), float(len(obs))
    cast(Any, venv).obs_rms = rms  # SB3 types it as the dict observation spaces' form
    algo: type[BaseAlgorithm] = PPO
    model = algo(hyper.policy, venv, seed=args.seed, verbose=0, **hyper.algo_kwargs)
    policy = cast(ActorCriticPolicy, model.policy)
    x = torch.as_tensor(venv.normalize_obs(obs), dtype=torch.float32)
    y = torch.as_tensor(actions, dtype=torch.float32)
    optimizer = torch.optim.Adam(policy.parameters(), lr=args.learning_rate)
    order = torch.Generator().manual_seed(args.seed)
    losses = []
    with Progress(args.epochs, desc="clone", unit="epoch") as bar:
        for _ in range(args.epochs):
            total = 0.0
            for batch in torch.randperm(len(x), generator=order).split(args.batch_size):
                # the Gaussian's mean (its mode): the deterministic action
                mean = policy.get_distribution(x[batch]).mode()
                loss = ((mean - y[batch]) ** 2).mean()
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
                total += float(loss.detach()) * len(batch)
            losses.append(total / len(x))
            bar.update(1)
    return model, venv, losses


def clone_weave(args: CloneArgs, script: str) -> Path:
    """Collect, clone, save and compare; returns the run folder."""
    torch.set_num_threads(1)
    recipe(args)  # before any work: a bad file is named at once
    output_folder(args.runs_dir, "--runs-dir", own=False)
    run = args.runs_dir / f"weave__bc__{args.seed}__{time.strftime('%Y%m%d-%H%M%S')}"
    run.mkdir(parents=True)
    start = time.perf_counter()
    obs, actions = teacher_data(args)
    model, venv, losses = clone(args, obs, actions)
    wall = time.perf_counter() - start
    model.save(run / "model.zip")
    (run / "vecnormalize.json").write_text(vecnormalize_json(venv))
    policy = WeavePolicy(run / "model.zip")
    results: dict[str, dict[str, float]] = {}
    for name in TEST_SCENARIOS:
        sc = load_scenario(name)
        start_row = weave_row(sc)["start"]
        heuristic = WeaveAgent(
            make_agent("lqg", sc),
            SigmaWeave(
                sc,
                start_row["amplitude_deg"] * DEG,
                start_row["period_s"],
                start_row["threshold_arcmin"],
            ),
        )
        agents = {"bc": policy, "heuristic": heuristic, "planned": PlannedWeave(sc)}
        costs = {
            label: -rollout_weave(agent, sc, args.episodes, FINAL_EVAL_SEED).rewards.sum(axis=1)
            for label, agent in agents.items()
        }
        d = paired_difference(costs["heuristic"], costs["bc"])
        gap = float(costs["bc"].mean() / costs["planned"].mean() - 1.0)
        results[name] = {
            "cost": float(costs["bc"].mean()),
            "heuristic": float(costs["heuristic"].mean()),
            "planned": float(costs["planned"].mean()),
            "gain_vs_heuristic": d.mean,
            "gain_vs_heuristic_ci": NORMAL_Z * d.se,
            "above_planned": gap,
        }
        print(
            f"{name}: cost {costs['bc'].mean():.1f}; σ_γ heuristic − this {d.mean:+.1f} ± "
            f"{NORMAL_Z * d.se:.1f} (95 %, {args.episodes} paired episodes); "
            f"{100 * gap:+.1f} % against the planned weave ({costs['planned'].mean():.1f})"
        )
    record = {
        "command": python_command(script, *sys.argv[1:]),
        "algorithm": "bc",
        "args": {k: str(v) for k, v in asdict(args).items()},
        "samples": len(obs),
        "loss_first_last": [losses[0], losses[-1]],
        "wall_time_s": wall,
        "final_evaluation": results,
    }
    (run / "run.json").write_text(json.dumps(record, indent=2) + "\n")
    print(f"run folder: {run} (data and cloning {wall:.0f} s)")
    return run
