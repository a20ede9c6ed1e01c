"""The evaluation during training: every so many env steps, the policy on held-out seeds,
paired with the fixed gains and the LQG optimum on the same seeds (the learning curve).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import unwrap_vec_normalize

from dg_env.agents import make_agent
from dg_env.agents.sb3_agent import SB3Agent
from dg_env.evaluation import OPTIMUM, REFERENCE
from dg_env.params import Scenario
from dg_env.rollout import rollout
from dg_env.statistics import optimality_gap, paired_difference
from dg_env.training.envs import EVAL_SEED


class PairedEvalCallback(BaseCallback):
    """Every ``eval_freq`` env steps, the policy's return on held-out seeds, paired with
    ``fixed-gain`` and ``lqg`` on the same seeds; logged to TensorBoard and to
    ``learning_curve.json`` in the run folder (appended to when a run is resumed).

    Parameters
    ----------
    scenario : Scenario
        The scenario evaluated (the training one).
    eval_freq : int
        Env steps between evaluations (the first is at the start of training).
    episodes : int
        Held-out episodes per evaluation, seeds ``EVAL_SEED`` … ``EVAL_SEED + episodes − 1``.
    out : Path
        ``learning_curve.json``.
    """

    def __init__(self, scenario: Scenario, eval_freq: int, episodes: int, out: Path) -> None:
        super().__init__()
        self.scenario = scenario
        self.eval_freq = eval_freq
        self.episodes = episodes
        self.out = out
        self.curve: list[dict[str, float]] = (
            json.loads(out.read_text())["points"] if out.is_file() else []
        )
        self._next = 0
        # per-episode returns of fixed-gain and lqg on the held-out seeds, computed once
        self.baselines = {
            name: rollout(make_agent(name, scenario), scenario, episodes, EVAL_SEED).rewards.sum(1)
            for name in (REFERENCE, OPTIMUM)
        }

    def _on_training_start(self) -> None:
        self._next = self.num_timesteps

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self._next = self.num_timesteps + self.eval_freq
            self.evaluate_now()
        return True

    def evaluate_now(self) -> dict[str, float]:
        """Evaluate the policy now (deterministic, the VecNormalize statistics of this step);
        log the point and rewrite ``learning_curve.json``."""
        agent = SB3Agent.from_model(self.model, unwrap_vec_normalize(self.training_env))
        ret = rollout(agent, self.scenario, self.episodes, EVAL_SEED).rewards.sum(1)
        fixed, lqg = self.baselines[REFERENCE], self.baselines[OPTIMUM]
        minus_fixed = paired_difference(ret, fixed)
        point = {
            "timesteps": int(self.num_timesteps),
            "return": float(ret.mean()),
            # the standard error of the mean return (unpaired: it is the return alone)
            "return_se": float(ret.std(ddof=1) / np.sqrt(len(ret))),
            "minus_fixed_gain": minus_fixed.mean,
            "minus_fixed_gain_se": minus_fixed.se,
            "gap_to_lqg": float(optimality_gap(ret, lqg)),
            "fixed_gain_return": float(fixed.mean()),
            "lqg_return": float(lqg.mean()),
        }
        for key in ("return", "minus_fixed_gain", "gap_to_lqg"):
            self.logger.record(f"eval/{key}", point[key])
        self.curve.append(point)
        curve = {
            "scenario": self.scenario.name,
            "episodes": self.episodes,
            "seed": EVAL_SEED,
            "points": self.curve,
        }
        self.out.write_text(json.dumps(curve, indent=1) + "\n")
        return point
