"""Benchmark: time to target. The wall time and env steps a training run takes until its paired
gap to ``lqg`` first falls to ``--target`` or below.

Each run is trained by its recipe as ``eval/results.py`` trains it (``RECIPES``:
``train/<script>.py --seed s`` with the recipe's arguments), one run at a time, so that each
run's times are its own. Or ``--runs`` names finished run folders, which are only read. A run's
learning curve (``learning_curve.json``) holds a paired evaluation every ``--eval-freq`` env
steps on held-out episodes of its training scenario: the gap to lqg, with its paired 95 %
bootstrap interval, and the run's wall time since its training started, evaluations included.
The target is reached at the first point whose gap is at most ``--target``.

Usage: ``python eval/time_to_target.py --recipes ppo --seeds 0,1,2 [--target 0.01]``
(``--help`` for all options). Prints the table and writes ``time_to_target.md`` and ``.json``
to ``--out-dir``.
"""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dg_env.cli import given_path, mark_complete, output_folder, parse_args, require, run_script
from dg_env.distributed.grid import load_script
from dg_env.files.atomic import atomic_write_text
from dg_env.files.generated import write_json
from dg_env.progress import track
from dg_env.training.run_folder import is_finished

ROOT = Path(__file__).resolve().parent.parent


@dataclass
class Args:
    """Train recipes (or read runs) and report when each first reaches the target gap."""

    recipes: str = "ppo"
    """comma-separated recipes of eval/results.py (ppo, sac, td3, ppo-generalist)"""
    seeds: str = "0,1,2"
    """comma-separated training seeds"""
    runs: str = ""
    """comma-separated finished run folders to read instead of training"""
    target: float = field(default=0.01, metadata={"lo": 1e-6, "hi": 10.0})
    """gap to lqg to reach, as a fraction (0.01: 1 %)"""
    eval_freq: int = field(default=0, metadata={"lo": 0})
    """env steps between the runs' evaluations (0: the recipes'; smaller: a finer curve)"""
    total_timesteps: int = field(default=0, metadata={"lo": 0})
    """override every run's training steps (0: the recipes')"""
    runs_dir: Path = Path("")
    """where the trained runs go (empty: <out-dir>/runs)"""
    out_dir: Path = Path("runs/time_to_target/{time}")
    """time_to_target.md and .json"""


def reached(curve: dict[str, Any], target: float) -> dict[str, Any]:
    """The first point of ``curve`` (a ``learning_curve.json``) with a gap ≤ ``target``, and the
    last point; ``first`` is None where the run never got there."""
    points = curve["points"]
    first = next((p for p in points if p["gap_to_lqg"] <= target), None)
    return {"scenario": curve["scenario"], "first": first, "last": points[-1]}


def _train(results: Any, recipe: str, seed: int, args: Args, runs_dir: Path) -> Path:
    # one run of the recipe, as eval/results.py's trial, into runs_dir; its folder
    grid_args = results.Args(
        algos=recipe, runs_dir=runs_dir, total_timesteps=args.total_timesteps, n_envs=0
    )
    trial = results.trial_config(recipe, seed, grid_args, None)
    argv = [*trial["argv"], *(["--eval-freq", str(args.eval_freq)] if args.eval_freq else [])]
    before = set(runs_dir.glob("*__*__*"))
    with Path(trial["log"]).open("w") as log:
        done = subprocess.run(
            [sys.executable, trial["script"], *argv],
            stdout=log,
            stderr=subprocess.STDOUT,
            cwd=trial["cwd"],
        )
    (run,) = set(runs_dir.glob("*__*__*")) - before
    if done.returncode != 0 or not is_finished(run):
        raise SystemExit(f"{recipe} seed {seed}: the training failed; see {trial['log']}")
    return run


def _row(name: str, found: dict[str, Any]) -> str:
    first, last = found["first"], found["last"]
    gap = f"{100 * last['gap_to_lqg']:.2f} % [{_ci(last)}]"
    if first is None:
        return f"| {name} | {found['scenario']} | not reached | — | — | {gap} |"
    hit = f"{100 * first['gap_to_lqg']:.2f} % [{_ci(first)}]"
    wall = f"{first['wall_s']:.0f}" if "wall_s" in first else "—"
    return f"| {name} | {found['scenario']} | {first['timesteps']:,} | {wall} | {hit} | {gap} |"


def _ci(point: dict[str, Any]) -> str:
    if "gap_to_lqg_ci_low" not in point:
        return "no interval"
    return f"{100 * point['gap_to_lqg_ci_low']:.2f}, {100 * point['gap_to_lqg_ci_high']:.2f}"


def main() -> None:
    args = parse_args(Args)
    results = load_script(ROOT / "eval" / "results.py")
    given = [Path(r.strip()) for r in args.runs.split(",") if r.strip()]
    for run in given:
        require(
            (run / "learning_curve.json").is_file(), "--runs", f"{run} has no learning_curve.json"
        )
    jobs = []
    if not given:
        recipes = [r.strip() for r in args.recipes.split(",") if r.strip()]
        for r in recipes:
            require(r in results.RECIPES, "--recipes", f"unknown recipe {r!r}")
        jobs = [(r, s) for r in recipes for s in results.training_seeds(args.seeds)]
    out_dir = output_folder(args.out_dir)
    runs = {run.name: run for run in given}
    if jobs:
        runs_dir = given_path(args.runs_dir) or out_dir / "runs"
        runs_dir = output_folder(runs_dir, "--runs-dir", own=False)
        for recipe, seed in track(jobs, "time to target", "run"):
            runs[f"{recipe}-s{seed}"] = _train(results, recipe, seed, args, runs_dir)
    found = {
        name: reached(json.loads((run / "learning_curve.json").read_text()), args.target)
        for name, run in runs.items()
    }
    text = "\n".join(
        [
            f"Time to a gap to lqg of at most {100 * args.target:g} % (each run's first paired "
            "evaluation there; the gap's 95 % paired bootstrap interval in brackets; wall time "
            "since the run's training started, its evaluations included).",
            "",
            "| run | evaluated on | env steps | wall [s] | gap there | gap at the end |",
            "|---|---|---:|---:|---|---|",
            *(_row(name, f) for name, f in found.items()),
            "",
        ]
    )
    print(text)
    atomic_write_text(out_dir / "time_to_target.md", text)
    write_json(out_dir / "time_to_target.json", {"target": args.target, "runs": found})
    mark_complete(out_dir, sys.argv)
    print(f"wrote {out_dir / 'time_to_target.md'}")


if __name__ == "__main__":
    run_script(main)
