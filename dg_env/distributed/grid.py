"""The results grid on Ray Tune: one trial per training run, restored when interrupted.

Each trial trains one (recipe, seed) of ``eval/results.py`` in its Ray worker, in-process: the
recipe's own training script (``train/<script>.py``) is loaded for its ``Args`` defaults and its
algorithm, and :func:`dg_env.training.run` trains, saves and runs the run's paired held-out
evaluation (``evaluation.json``: the policy against fixed-gain and lqg on ``nominal``), exactly
as ``python train/<script>.py`` with the same arguments would. The trial declares
``cpus_per_trial`` CPUs, and its torch and BLAS threads are pinned to them
(:func:`dg_env.distributed.init_ray`); its output goes to ``<runs-dir>/<recipe>-<seed>.log``.
It reports the run folder and the evaluation's two figures on ``nominal``.

A run already finished when the grid starts is a trial that only reports it. The experiment is
named after the grid (recipes, seeds and overrides: :func:`grid_name`) under
``<runs-dir>/tune/``, so the same command after an interruption (Ctrl-C, a lost machine)
restores it with :meth:`ray.tune.Tuner.restore`: completed trials are not run again, the
unfinished ones start again.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import json
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from types import ModuleType
from typing import Any

from dg_env.files.atomic import atomic_write_text
from dg_env.training.errors import TrainingError
from dg_env.training.run_folder import is_finished

TRIAL_METRIC = "minus_fixed_gain"
"""What a trial reports beside its run folder: the paired return − fixed-gain of its final
evaluation."""


def grid_name(spec: dict[str, Any]) -> str:
    """The experiment's folder name: ``grid-`` and a digest of the grid's definition."""
    text = json.dumps(spec, sort_keys=True)
    return "grid-" + hashlib.sha256(text.encode()).hexdigest()[:12]


def trial_name(trial: Any) -> str:
    """A grid trial's name and folder: its log's, ``<recipe>-<seed>``."""
    return Path(trial.config["trial"]["log"]).stem


def train_trial(config: dict[str, Any]) -> None:
    """The Tune trainable: train one run (or take the finished ``config["reuse"]``) and report
    ``{"run": folder, "minus_fixed_gain": …, "gap_to_lqg": …}`` from its ``evaluation.json``.

    ``config["trial"]`` holds ``script`` (the training script's path), ``algo`` (its name: ``ppo``,
    ``sac``, ``td3``), ``argv`` (its command-line arguments), ``log`` (the log file) and
    ``reuse`` (a finished run folder, or ``""``), ``cwd`` (the folder the recipe's relative
    paths start from) and ``marker`` (where the trial notes the run folder it finished, so that
    a restored grid does not train it again when Tune stopped before recording the result).
    """
    from ray import tune

    trial = config["trial"]
    # a run this trial finished before the grid was interrupted, though Tune never recorded it
    marker = Path(trial["marker"])
    done = Path(marker.read_text().strip()) if marker.is_file() else None
    if trial["reuse"]:
        run_dir = Path(trial["reuse"])
    elif done is not None and is_finished(done):
        run_dir = done
    else:
        run_dir = train_script(trial)
        marker.parent.mkdir(parents=True, exist_ok=True)
        marker.write_text(f"{run_dir}\n")
    tune.report({**run_metrics(run_dir, trial["algo"]), "node": node_id()})


def node_id() -> str:
    """The Ray node this process runs on (a hex id, unique per raylet: local nodes share an IP)."""
    import ray

    return str(ray.get_runtime_context().get_node_id())


PLACEMENT = "placement.json"
"""The file in a grid's experiment folder that maps each trial to the node it ran on."""


def train_script(
    config: dict[str, Any], on_evaluation: Callable[[dict[str, float]], None] | None = None
) -> Path:
    """Train as ``python <config["script"]> <config["argv"]>`` would, in this process, with the
    output to ``config["log"]``; return the run folder. The script is loaded for its ``Args``
    (their defaults: hyperparameter file, evaluation and checkpoint periods) and its algorithm,
    then the pipeline its ``__main__`` calls runs (``on_evaluation``: see
    :func:`dg_env.training.run`).

    Raises
    ------
    RuntimeError
        For a bad argument or file (the :class:`dg_env.training.TrainingError`, with the
        command).
    """
    from dg_env.cli import parse_args
    from dg_env.training import run

    script, algo = config["script"], config["algo"]
    os.chdir(config["cwd"])  # the recipe's relative paths (Tune starts a trial in its own folder)
    namespace = load_script(Path(script))
    args = parse_args(namespace.Args, config["argv"])
    log = Path(config["log"])
    log.parent.mkdir(parents=True, exist_ok=True)
    with log.open("w") as f, contextlib.redirect_stdout(f), contextlib.redirect_stderr(f):
        try:
            return run(algo, getattr(namespace, algo.upper()), args, script, on_evaluation)
        except TrainingError as exc:
            raise RuntimeError(f"{Path(script).name} {' '.join(config['argv'])}: {exc}") from exc


def load_script(path: Path) -> ModuleType:
    """A flat script loaded as a module (its ``__main__`` block not run), kept in
    ``sys.modules`` so that its dataclasses' annotations resolve."""
    name = f"dg_env_script_{path.stem}"
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise RuntimeError(f"{path}: not a Python script")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def run_metrics(run_dir: Path, algo: str) -> dict[str, Any]:
    """A finished run's folder and its final evaluation's paired figures on its first scenario
    (the grid's runs are evaluated on ``nominal`` alone)."""
    evaluation = json.loads((run_dir / "evaluation.json").read_text())
    scenario, result = next(iter(evaluation["scenarios"].items()))
    row = result["agents"][algo]
    return {
        "run": str(run_dir),
        "scenario": scenario,
        TRIAL_METRIC: float(row["return_minus_reference"]["value"]),
        "gap_to_lqg": float(row["gap_to_lqg"]["value"]),
    }


def run_grid(
    trials: Sequence[dict[str, Any]],
    storage: Path,
    name: str,
    cpus_per_trial: int = 1,
    max_concurrent: int = 0,
) -> list[Path]:
    """Run ``trials`` (configs of :func:`train_trial`) as one Tune experiment; return each
    trial's run folder, in the order given, and write which Ray node each trial ran on to
    ``<storage>/<name>/placement.json`` (:data:`PLACEMENT`: ``{"nodes": {trial: node id}}``).

    Ray must be initialized (:func:`dg_env.distributed.init_ray`). Each trial gets its
    ``marker`` here (``<storage>/<name>/finished/<trial>.run``). An experiment ``name``
    already in ``storage`` is restored instead (its completed trials keep their results and are
    not run again); ``trials`` must then be the ones it was started with, which the name (a
    digest of them: :func:`grid_name`) ensures.

    Raises
    ------
    RuntimeError
        If a trial failed (naming it and its log).
    GridInterruptedError
        If the experiment stopped with trials unfinished (an interruption: the same command
        continues it).
    """
    from ray import tune

    trainable = tune.with_resources(train_trial, {"cpu": cpus_per_trial})
    path = storage.resolve() / name
    trials = [
        {**t, "marker": str(path / "finished" / f"{Path(t['log']).stem}.run")} for t in trials
    ]
    if tune.Tuner.can_restore(str(path)):
        print(f"restoring the interrupted grid {path} (completed trials are kept)", flush=True)
        tuner = tune.Tuner.restore(str(path), trainable, resume_errored=True)
    else:
        tuner = tune.Tuner(
            trainable,
            param_space={"trial": tune.grid_search(list(trials))},
            tune_config=tune.TuneConfig(
                max_concurrent_trials=max_concurrent or None,
                reuse_actors=True,
                trial_name_creator=trial_name,
                trial_dirname_creator=trial_name,
            ),
            run_config=tune.RunConfig(name=name, storage_path=str(storage.resolve()), verbose=0),
        )
    results = tuner.fit()
    by_log: dict[str, Path] = {}
    nodes: dict[str, str] = {}
    for result in (results[i] for i in range(len(results))):
        cfg = (result.config or {}).get("trial")
        if cfg is not None and result.error is not None:
            raise RuntimeError(
                f"trial {Path(cfg['log']).stem} failed ({result.error}); see {cfg['log']}"
            )
        metrics = result.metrics or {}
        if cfg is not None and "run" in metrics:
            by_log[cfg["log"]] = Path(metrics["run"])
            nodes[Path(cfg["log"]).stem] = str(metrics.get("node", ""))
    unfinished = [Path(t["log"]).stem for t in trials if t["log"] not in by_log]
    if unfinished:
        raise GridInterruptedError(
            f"the grid stopped with {len(unfinished)} of {len(trials)} trials unfinished "
            f"({', '.join(unfinished)}); the same command continues it from {path}"
        )
    # where each trial ran, beside the experiment (a restored trial: where it last reported)
    atomic_write_text(path / PLACEMENT, json.dumps({"nodes": nodes}, indent=1) + "\n")
    return [by_log[t["log"]] for t in trials]


class GridInterruptedError(RuntimeError):
    """The grid stopped (Ctrl-C, a lost worker) before every trial finished."""
