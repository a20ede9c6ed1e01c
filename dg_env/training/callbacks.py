"""The evaluation during training: every so many env steps, the policy on held-out seeds,
paired with the fixed gains and the LQG optimum on the same seeds (the learning curve); and
the training's progress display (:mod:`dg_env.progress`), showing the latest evaluation; and
the end of VecNormalize's updates (``freeze_normalization_after``).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import TextIO

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.type_aliases import TrainFreq, TrainFrequencyUnit
from stable_baselines3.common.vec_env import VecEnv, unwrap_vec_normalize

from dg_env.agents import make_agent
from dg_env.agents.sb3_agent import SB3Agent
from dg_env.analysis.rollout import rollout
from dg_env.analysis.statistics import bootstrap, optimality_gap, paired_difference
from dg_env.analysis.summary import OPTIMUM, REFERENCE
from dg_env.files.generated import write_json
from dg_env.params import Scenario
from dg_env.progress import Progress
from dg_env.training.vec_envs import EVAL_SEED


def freeze_normalization(venv: VecEnv, steps: int, after: int | None) -> bool:
    """Stop the updates of ``venv``'s VecNormalize statistics (``training`` False) once
    ``steps`` ≥ ``after`` (None: never); True if this call froze them."""
    vecnorm = unwrap_vec_normalize(venv)
    if after is None or vecnorm is None or not vecnorm.training or steps < after:
        return False
    vecnorm.training = False
    return True


class FreezeNormalization(BaseCallback):
    """``freeze_normalization_after: N``: VecNormalize's running statistics stop at the first
    step at which N env steps are done, and stay as they are for the rest of training (a
    resumed run's are frozen from its start: :func:`freeze_normalization`).

    While the statistics move, a policy's weights stand for different laws: a linear actor's
    gain on an entry is its weight ÷ that entry's running σ, which shrinks as the policy
    improves and its episodes' errors with it (docs/results_notes.md, "Off-policy baselines").
    """

    def __init__(self, after: int) -> None:
        super().__init__()
        self.after = after

    def _on_step(self) -> bool:
        if freeze_normalization(self.training_env, self.num_timesteps, self.after):
            print(f"normalization statistics frozen at {self.num_timesteps} steps", flush=True)
        return True


class PairedEvalCallback(BaseCallback):
    """Every ``eval_freq`` env steps, the policy's return on held-out seeds, paired with
    ``fixed-gain`` and ``lqg`` on the same seeds; logged to TensorBoard and to
    ``learning_curve.json`` in the run folder (appended to when a run is resumed). Each point:
    the env steps, the mean return and its standard error, the paired difference to
    fixed-gain and its standard error, the gap to lqg with its paired 95 % bootstrap interval
    (``gap_to_lqg_ci_low``, ``gap_to_lqg_ci_high``), the baselines' returns, and ``wall_s``:
    seconds since the run's training started, evaluations included (a resumed run's clock goes
    on from its last point; ``eval/time_to_target.py`` reads it).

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
    on_point : callable, optional
        Called with each new point (a hyperparameter search reports it to Ray Tune).
    action_limits : str
        The units of the policy's actions (:data:`dg_env.agents.policy_file.ACTION_LIMITS`).
    action_mapping : str
        How the policy's output becomes its action (:data:`dg_env.task.spaces.ACTION_MAPPINGS`).
    """

    def __init__(
        self,
        scenario: Scenario,
        eval_freq: int,
        episodes: int,
        out: Path,
        on_point: Callable[[dict[str, float]], None] | None = None,
        action_limits: str = "episode",
        action_mapping: str = "linear",
    ) -> None:
        super().__init__()
        self.on_point = on_point
        self.action_limits = action_limits
        self.action_mapping = action_mapping
        self.scenario = scenario
        self.eval_freq = eval_freq
        self.episodes = episodes
        self.out = out
        self.curve: list[dict[str, float]] = (
            json.loads(out.read_text())["points"] if out.is_file() else []
        )
        self._next = 0
        # wall time of the run: a resumed run's clock goes on from its last point
        self._wall_before = float(self.curve[-1].get("wall_s", 0.0)) if self.curve else 0.0
        self._t0 = time.perf_counter()
        # per-episode returns of fixed-gain and lqg on the held-out seeds, computed once
        self.baselines = {
            name: rollout(make_agent(name, scenario), scenario, episodes, EVAL_SEED).rewards.sum(1)
            for name in (REFERENCE, OPTIMUM)
        }

    def _on_training_start(self) -> None:
        self._next = self.num_timesteps
        self._t0 = time.perf_counter()

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self._next = self.num_timesteps + self.eval_freq
            self.evaluate_now()
        return True

    def summary(self) -> str | None:
        """The latest evaluation in a few words (for the progress display); None before
        the first."""
        if not self.curve:
            return None
        p = self.curve[-1]
        return (
            f"eval@{p['timesteps']}: vs fixed-gain {p['minus_fixed_gain']:+.1f} "
            f"(se {p['minus_fixed_gain_se']:.1f}), gap to lqg {100 * p['gap_to_lqg']:.1f}%"
        )

    def evaluate_now(self) -> dict[str, float]:
        """Evaluate the policy now (deterministic, the VecNormalize statistics of this step);
        log the point and rewrite ``learning_curve.json``."""
        agent = SB3Agent.from_model(
            self.model,
            unwrap_vec_normalize(self.training_env),
            action_limits=self.action_limits,
            action_mapping=self.action_mapping,
        )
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
            # its 95 % interval, paired (episodes resampled jointly) and seeded: the same returns
            # give the same bounds
            **_gap_interval(ret, lqg),
            # seconds since this run's training started (evaluations included: what a user
            # waits), resumed runs counting their earlier processes' time
            "wall_s": self._wall_before + time.perf_counter() - self._t0,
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
        write_json(self.out, curve)
        if self.on_point is not None:
            self.on_point(point)
        return point


def _gap_interval(ret: np.ndarray, ret_opt: np.ndarray) -> dict[str, float]:
    gap = bootstrap(optimality_gap, ret, ret_opt, rng=np.random.default_rng(EVAL_SEED))
    return {"gap_to_lqg_ci_low": gap.lo, "gap_to_lqg_ci_high": gap.hi}


def final_timesteps(model: BaseAlgorithm, target: int) -> int:
    """The model's step count when ``learn`` stops at ``target`` (absolute) steps: SB3 runs
    whole rollouts, so it rounds ``target − num_timesteps`` up to them — ``n_steps × n_envs``
    for PPO (on-policy), ``train_freq × n_envs`` for SAC (off-policy, steps), else
    ``n_envs``."""
    start = model.num_timesteps
    if target <= start:
        return start
    chunk = model.n_envs
    if isinstance(model, OnPolicyAlgorithm):
        chunk = model.n_steps * model.n_envs
    elif isinstance(model, OffPolicyAlgorithm):
        freq = model.train_freq
        if isinstance(freq, TrainFreq) and freq.unit == TrainFrequencyUnit.STEP:
            chunk = freq.frequency * model.n_envs
    return start + -(-(target - start) // chunk) * chunk


class ProgressCallback(BaseCallback):
    """The training's progress (:class:`dg_env.progress.Progress`, on stderr): a bar on a
    terminal, else a status line every few seconds and a final one.

    Its total is the step count SB3 will reach (:func:`final_timesteps`), its count starts at
    the model's (a resumed run starts where it stopped), and ``extra`` (e.g.
    :meth:`PairedEvalCallback.summary`) is shown after the counts. Put it after the
    evaluation callback so that it shows an evaluation of the same step; :meth:`close` ends
    the display where training ends without ``on_training_end`` (Ctrl-C).

    Parameters
    ----------
    extra : callable or None
        Returns the text shown after the counts (or None); called at every step.
    desc : str
        The display's label.
    enabled : bool
        False: no display.
    stream : TextIO or None
        Where to write; None: ``sys.stderr``.
    """

    def __init__(
        self,
        extra: Callable[[], str | None] | None = None,
        desc: str = "train",
        enabled: bool = True,
        stream: TextIO | None = None,
    ) -> None:
        super().__init__()
        self.extra = extra
        self.desc = desc
        self.enabled = enabled
        self.stream = stream
        self.progress: Progress | None = None

    def _on_training_start(self) -> None:
        self.close()  # a display left open by an earlier learn
        total = final_timesteps(self.model, int(self.locals["total_timesteps"]))
        self.progress = Progress(
            total,
            self.desc,
            "step",
            initial=self.num_timesteps,
            enabled=self.enabled,
            stream=self.stream,
        )
        self._show()

    def _on_step(self) -> bool:
        self._show()
        return True

    def _on_training_end(self) -> None:
        self._show()
        self.close()

    def _show(self) -> None:
        if self.progress is None:
            return
        if self.extra is not None:
            self.progress.set_extra(self.extra())
        self.progress.update_to(self.model.num_timesteps)

    def close(self) -> None:
        """End the display (its final line); nothing if none is open."""
        if self.progress is not None:
            self.progress.close()
            self.progress = None
