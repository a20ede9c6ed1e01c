"""A training run from start to finish: train (or resume), save, evaluate the saved model on
held-out seeds against ``fixed-gain`` and ``lqg``, and print the comparison.

The run holds its folder's lock throughout (:class:`dg_env.training.files.RunLock`) and writes
every file atomically, so that a run killed at any point (SIGKILL included) leaves a folder
that ``--resume`` continues from its newest complete checkpoint.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.vec_env import VecEnv, unwrap_vec_normalize

from dg_env.agents import make_agent
from dg_env.agents.sb3_agent import RUN_HYPERPARAMETERS
from dg_env.agents.vecnormalize_stats import VECNORMALIZE_FILE, VECNORMALIZE_PICKLE
from dg_env.analysis.evaluation import evaluate
from dg_env.analysis.report import markdown_table
from dg_env.cli import (
    check_bounds,
    output_folder,
    python_command,
    scenario_argument,
    scenario_arguments,
)
from dg_env.files.atomic import atomic_write_text, is_disk_full
from dg_env.files.generated import write_json
from dg_env.params import Scenario
from dg_env.scenarios import load_scenario
from dg_env.training.args import TrainArgs
from dg_env.training.callbacks import (
    FreezeNormalization,
    PairedEvalCallback,
    ProgressCallback,
    freeze_normalization,
)
from dg_env.training.checkpoints import (
    check_run_folder,
    checkpoint_callback,
    checkpoint_candidates,
    learn_with_interrupt,
    load_checkpoint,
    restore_args,
)
from dg_env.training.errors import TrainingError
from dg_env.training.files import RunLock, remove_temporaries, save_pair
from dg_env.training.hyperparameters import Hyperparameters, load_hyperparameters
from dg_env.training.run_folder import (
    MODEL_FILE,
    new_run_dir,
    read_run_json,
    write_run_files,
    write_run_json,
)
from dg_env.training.vec_envs import FINAL_EVAL_SEED, make_vec_env


def final_evaluation(run: Path, algo: str, scenarios: list[str], episodes: int) -> dict[str, Any]:
    """Evaluate the saved model against fixed-gain and lqg on held-out seeds; write
    ``evaluation.json`` and ``evaluation.md`` to the run folder and return the results."""
    model_name = f"sb3:{run / MODEL_FILE}"

    def factory(name: str, scenario: Scenario) -> Any:
        return make_agent(model_name if name == algo else name, scenario)

    results = evaluate(
        factory,
        [algo, "fixed-gain", "lqg"],
        [load_scenario(s) for s in scenarios],
        episodes,
        FINAL_EVAL_SEED,
        progress=True,
    )
    results["model"] = str(run / MODEL_FILE)
    write_json(run / "evaluation.json", results)
    md = markdown_table(results)
    atomic_write_text(run / "evaluation.md", md + "\n")
    return results


def summary_lines(results: dict[str, Any], algo: str) -> list[str]:
    """One line per scenario: the policy's return vs fixed-gain (paired), its gap to lqg
    (paired) and its normalized score where the scenario has one."""
    lines = []
    for name, sc in results["scenarios"].items():
        row = sc["agents"][algo]
        d, g = row["return_minus_reference"], row["gap_to_lqg"]
        line = (
            f"{name:>10s}: {algo} − fixed-gain = {d['value']:+.1f} [{d['ci_low']:+.1f}, "
            f"{d['ci_high']:+.1f}]  gap to lqg = {100 * g['value']:.1f}% "
            f"[{100 * g['ci_low']:.1f}, {100 * g['ci_high']:.1f}]"
        )
        if "score" in row:
            s = row["score"]
            line += f"  score = {s['value']:.1f} [{s['ci_low']:.1f}, {s['ci_high']:.1f}]"
        lines.append(line)
    return lines


def _check(args: TrainArgs) -> None:
    """Arguments no run can start with (the bounds of :class:`TrainArgs`'s fields, the
    final evaluation's scenarios), checked before any training."""
    try:
        check_bounds(args)
        scenario_arguments(args.final_scenarios, "--final-scenarios")
        if not args.resume:  # a resumed run keeps its folder and its scenario
            scenario_argument(args.scenario)
            output_folder(args.runs_dir, "--runs-dir", own=False)
    except SystemExit as exc:
        raise TrainingError(str(exc.code)) from None


class Session(NamedTuple):
    """What a training session works on."""

    model: BaseAlgorithm
    venv: VecEnv
    """The env the model trains on (VecNormalize outermost, if any)."""
    run_dir: Path
    scenario: Scenario
    hyper: Hyperparameters
    """The hyperparameter file, ``n_envs`` and ``n_timesteps`` as overridden by the arguments."""
    lock: RunLock
    """The run folder's lock, held until the session ends."""


def _resolve(algo: type[BaseAlgorithm], args: TrainArgs) -> tuple[Scenario, Hyperparameters]:
    """The scenario and the hyperparameters, ``n_envs`` and ``n_timesteps`` overridden."""
    scenario = load_scenario(args.scenario)
    hyper = load_hyperparameters(args.hyperparameters, algo)
    if hyper.action_limits == "reference" and args.env_version != 1:
        raise TrainingError(
            f"{args.hyperparameters}: action_limits: reference needs --env-version 1 (the "
            "limits observed)"
        )
    hyper = dataclasses.replace(
        hyper,
        n_envs=args.n_envs or hyper.n_envs,
        n_timesteps=args.total_timesteps or hyper.n_timesteps,
    )
    return scenario, hyper


def _vec_env(scenario: Scenario, hyper: Hyperparameters, args: TrainArgs) -> VecEnv:
    """The training env of the resolved scenario and hyperparameters."""
    return make_vec_env(
        scenario,
        hyper.n_envs,
        args.seed,
        hyper.normalize,
        args.env_version == 1,
        hyper.action_limits,
        hyper.action_mapping,
    )


def _lock(run_dir: Path) -> RunLock:
    try:
        return RunLock(run_dir)
    except TrainingError as exc:
        raise TrainingError(f"--resume: {exc}") from exc


def _resume(algo: type[BaseAlgorithm], args: TrainArgs) -> Session:
    """The newest complete checkpoint of ``args.resume`` (whose run.json supplies the
    arguments), its folder locked."""
    run_dir = Path(args.resume)
    check_run_folder(run_dir)
    lock = _lock(run_dir)
    try:
        restore_args(args, run_dir)
        scenario, hyper = _resolve(algo, args)
        venv = _vec_env(scenario, hyper, args)
        for folder in (run_dir, run_dir / "checkpoints"):
            for p in remove_temporaries(folder):
                print(f"note: removed {p}, the partial write of a process that was stopped")
        if _never_checkpointed(run_dir):
            # stopped before its first checkpoint (a full disk): the same run from step 0
            print(f"note: {run_dir} holds no checkpoint yet: training starts again from step 0")
            _truncate_learning_curve(run_dir / "learning_curve.json", 0)
            model = _new_model(algo, hyper, venv, args.seed, run_dir)
            return Session(model, venv, run_dir, scenario, hyper, lock)
        model, venv, checkpoint, notes = load_checkpoint(
            algo, run_dir, venv, hyper.normalize is not None, args.allow_pickle
        )
        if "action_noise" in hyper.algo_kwargs:
            # not read from the checkpoint (a pickle): the file's noise again
            model.action_noise = hyper.algo_kwargs["action_noise"]
        for note in notes:
            print(f"note: skipped {note}")
        print(f"resuming {run_dir} from {checkpoint.model.name} ({checkpoint.steps} steps)")
        _truncate_learning_curve(run_dir / "learning_curve.json", checkpoint.steps)
    except BaseException:
        lock.release()
        raise
    return Session(model, venv, run_dir, scenario, hyper, lock)


def _never_checkpointed(run_dir: Path) -> bool:
    """Whether ``run_dir`` is a run this project started (its resolved scenario and
    hyperparameters written) that holds no model at all: no checkpoint zip, no final model."""
    started = all((run_dir / f).is_file() for f in ("scenario.yaml", RUN_HYPERPARAMETERS))
    models = [*(run_dir / "checkpoints").glob("*.zip"), *run_dir.glob(MODEL_FILE)]
    return started and not models


def _truncate_learning_curve(path: Path, steps: int) -> None:
    """Drop the points evaluated after the checkpoint resumed from (a run killed after an
    evaluation): the curve continues from the checkpoint."""
    if not path.is_file():
        return
    try:
        curve = json.loads(path.read_text())
        points = curve["points"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise TrainingError(f"--resume: {path} is unreadable ({exc})") from exc
    kept = [p for p in points if p["timesteps"] <= steps]
    if len(kept) < len(points):
        print(f"note: dropped {len(points) - len(kept)} point(s) after {steps} steps from {path}")
        write_json(path, {**curve, "points": kept})


def _start_or_resume(algo_name: str, algo: type[BaseAlgorithm], args: TrainArgs) -> Session:
    """A new model in a new run folder, or the newest complete checkpoint of ``args.resume``;
    the run folder locked."""
    if args.resume:
        return _resume(algo, args)
    scenario, hyper = _resolve(algo, args)
    venv = _vec_env(scenario, hyper, args)
    run_dir = new_run_dir(args.runs_dir, scenario.name, algo_name, args.seed)
    lock = RunLock(run_dir)
    try:
        write_run_files(run_dir, args, scenario, hyper, algo_name)
        model = _new_model(algo, hyper, venv, args.seed, run_dir)
    except BaseException:
        lock.release()
        raise
    print(f"run folder: {run_dir}")
    return Session(model, venv, run_dir, scenario, hyper, lock)


def _new_model(
    algo: type[BaseAlgorithm], hyper: Hyperparameters, venv: VecEnv, seed: int, run_dir: Path
) -> BaseAlgorithm:
    """``algo`` with the file's arguments, on the CPU, logging to the run folder."""
    return algo(
        hyper.policy,
        venv,
        seed=seed,
        device="cpu",
        tensorboard_log=str(run_dir),
        **hyper.algo_kwargs,
    )


def _save(model: BaseAlgorithm, venv: VecEnv, run_dir: Path, trained: int, wall_s: float) -> None:
    """The final model and its statistics (atomically, as a pair), and the session's training
    figures in run.json."""
    save_pair(model, run_dir / MODEL_FILE, unwrap_vec_normalize(venv), run_dir / VECNORMALIZE_FILE)
    (run_dir / VECNORMALIZE_PICKLE).unlink(missing_ok=True)  # an older format's, now stale
    meta = read_run_json(run_dir)
    meta["training"] = {
        "timesteps": int(model.num_timesteps),
        "wall_s_this_session": wall_s,
        "fps_this_session": trained / wall_s if wall_s > 0 and trained > 0 else None,
    }
    write_run_json(run_dir, meta)


def run(
    algo_name: str,
    algo: type[BaseAlgorithm],
    args: TrainArgs,
    script: str,
    on_evaluation: Callable[[dict[str, float]], None] | None = None,
) -> Path:
    """Train (or resume), save, evaluate on held-out seeds and print the comparison.

    Returns the run folder. ``on_evaluation``, if given, is called with each point of the
    learning curve (:class:`dg_env.training.PairedEvalCallback`).

    Raises
    ------
    TrainingError
        For a bad argument, hyperparameter file, run folder or checkpoint (naming it).
    SystemExit
        With status 130 when interrupted (a checkpoint is saved first).
    """
    _check(args)
    torch.set_num_threads(args.threads)
    try:
        session = _start_or_resume(algo_name, algo, args)
    except OSError as exc:
        if not is_disk_full(exc):
            raise
        raise TrainingError(
            f"no room to write {exc.filename or 'a file'} ({exc.strerror})"
        ) from None
    try:
        return _train_and_evaluate(session, algo_name, args, script, on_evaluation)
    except OSError as exc:
        if not is_disk_full(exc):
            raise
        raise TrainingError(_disk_full(exc, session.run_dir, script)) from None
    finally:
        session.lock.release()


def _disk_full(exc: OSError, run_dir: Path, script: str) -> str:
    # one line: what could not be written, what the run folder keeps, how to go on
    try:
        kept = f"its last complete checkpoint, {checkpoint_candidates(run_dir)[0][0].model.name}"
    except (TrainingError, IndexError):
        kept = "no checkpoint yet (--resume starts it again from step 0)"
    return (
        f"no room to write {exc.filename or 'a file'} ({exc.strerror}): training stopped; "
        f"{run_dir} keeps {kept}; free space, then resume with: "
        f"{python_command(script, '--resume', str(run_dir))}"
    )


def _train_and_evaluate(
    session: Session,
    algo_name: str,
    args: TrainArgs,
    script: str,
    on_evaluation: Callable[[dict[str, float]], None] | None,
) -> Path:
    """:func:`run` once the session has started."""
    model, venv, run_dir, scenario, hyper, _ = session
    evaluation = PairedEvalCallback(
        scenario,
        args.eval_freq,
        args.eval_episodes,
        run_dir / "learning_curve.json",
        on_evaluation,
        hyper.action_limits,
        hyper.action_mapping,
    )
    checkpoints = checkpoint_callback(run_dir, args.checkpoint_freq, hyper.n_envs)
    callbacks: list[BaseCallback] = [evaluation, checkpoints]
    if hyper.freeze_normalization_after is not None:
        # a resumed run past the point: frozen before its first reset updates them
        freeze_normalization(venv, model.num_timesteps, hyper.freeze_normalization_after)
        callbacks.append(FreezeNormalization(hyper.freeze_normalization_after))
    callback = CallbackList(callbacks)
    remaining = hyper.n_timesteps - model.num_timesteps
    t0 = time.perf_counter()
    done = remaining <= 0 or learn_with_interrupt(
        model,
        remaining,
        callback,
        run_dir,
        python_command(script, "--resume", str(run_dir)),
        ProgressCallback(evaluation.summary),
    )
    if not done:
        raise SystemExit(130)
    elapsed = time.perf_counter() - t0
    if remaining <= 0:  # nothing was learned, so the callbacks were never bound to the model
        # a logger with no output (SB3's configure(None, []) would make a folder in /tmp)
        model.set_logger(Logger(folder=None, output_formats=[]))
        callback.init_callback(model)
        evaluation.num_timesteps = model.num_timesteps  # set by on_step, which never ran
    if not evaluation.curve or evaluation.curve[-1]["timesteps"] != model.num_timesteps:
        evaluation.evaluate_now()  # the final point (unless a resumed finished run has it)
    _save(model, venv, run_dir, remaining, elapsed)
    scenarios = [s.strip() for s in args.final_scenarios.split(",") if s.strip()]
    results = final_evaluation(run_dir, algo_name, scenarios, args.final_episodes)
    print(markdown_table(results))
    print("\n".join(summary_lines(results, algo_name)))
    evaluate_script = Path(script).parent.parent / "eval" / "evaluate.py"
    agents = f"sb3:{run_dir / MODEL_FILE},fixed-gain,lqg"
    print(
        f"saved {run_dir / MODEL_FILE} (evaluate with: "
        f"{python_command(evaluate_script, '--agents', agents)})"
    )
    return run_dir
