"""Wall time of the results grid's training: Ray Tune trials against a subprocess pool, in one
sitting.

The same training runs (``eval/results.py``'s recipes × seeds, each with the arguments of its
grid trial: ``trial_config``) are trained twice, each time into a fresh runs folder:

1. *pool*: ``--parallel`` subprocesses at a time, each ``python train/<script>.py <argv>`` (how
   ``eval/results.py`` trained before its grid moved to Ray);
2. *Ray*: :func:`dg_env.distributed.grid.run_grid` on a local Ray of ``--parallel`` CPUs, one
   per trial (Ray's start included).

Each wall time runs from the start to the last run finished; the page's evaluation after the
training is the same code either way and is not timed. Both must finish every run. Prints
the tables (the two wall times; each run's training time) and writes them to ``--output``
(default ``runs/bench_grid/<time>/grid.md``; the figures in a ``.json`` of the same name);
``tools/regenerate_docs.py`` writes it to ``docs/performance_grid.md``, which
``eval/bench_env.py --grid-table`` embeds in ``docs/performance.md``.

Usage: ``python eval/bench_grid.py --algos ppo --seeds 0,1,2`` (``--help`` for all options).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dg_env.cli import output_folder, parse_args, require, run_script
from dg_env.distributed import require_ray
from dg_env.distributed.grid import load_script
from dg_env.files.generated import write_json
from dg_env.training.run_folder import is_finished, read_run_json

ROOT = Path(__file__).resolve().parent.parent


@dataclass
class Args:
    """Time the results grid's training on Ray Tune and on a subprocess pool, in one sitting."""

    algos: str = "ppo"
    """comma-separated recipes of eval/results.py"""
    seeds: str = "0,1,2"
    """comma-separated training seeds"""
    parallel: int = field(default=2, metadata={"lo": 1, "hi": 4096})
    """runs at a time, both ways (the pool's processes; Ray's CPUs, one per trial)"""
    total_timesteps: int = field(default=0, metadata={"lo": 0})
    """override every run's training steps (0: the recipes' files'; a tiny value is a smoke
    test)"""
    n_envs: int = field(default=0, metadata={"lo": 0, "hi": 65_536})
    """override every run's number of envs (0: the files')"""
    output: Path = Path("runs/bench_grid/{time}/grid.md")
    """markdown table (grid.json beside it)"""


def finished(runs_dir: Path) -> dict[str, float]:
    """The run folders in ``runs_dir`` with a model and its evaluation, and each one's training
    wall time [s] (its run.json)."""
    out = {}
    for r in sorted(runs_dir.glob("*__*__*")):
        if is_finished(r):
            meta = read_run_json(r)
            out[r.name] = float(meta.get("training", {}).get("wall_s_this_session", 0.0))
    return out


def pool(trials: list[dict[str, Any]], parallel: int) -> float:
    """Wall time [s] of the trials as subprocesses, ``parallel`` at a time."""

    def train(trial: dict[str, Any]) -> None:
        with Path(trial["log"]).open("w") as log:
            subprocess.run(
                [sys.executable, trial["script"], *trial["argv"]],
                stdout=log,
                stderr=subprocess.STDOUT,
                check=True,
                cwd=trial["cwd"],
            )

    t0 = time.perf_counter()
    with ThreadPoolExecutor(max_workers=parallel) as workers:
        list(workers.map(train, trials))
    return time.perf_counter() - t0


def ray_grid(trials: list[dict[str, Any]], parallel: int, storage: Path) -> float:
    """Wall time [s] of the trials on a local Ray of ``parallel`` CPUs, its start included."""
    import ray

    from dg_env.distributed import init_ray
    from dg_env.distributed.grid import grid_name, run_grid

    t0 = time.perf_counter()
    init_ray("", 1, num_cpus=parallel)
    run_grid(trials, storage, grid_name({"trials": trials}), 1, parallel)
    elapsed = time.perf_counter() - t0
    ray.shutdown()
    return elapsed


def _paired(per_run: dict[str, dict[str, float]]) -> list[tuple[str, float]]:
    # each pool run (named <scenario>__<algo>__<seed>__<time>) beside the Ray run of the same
    # scenario, algorithm and seed, renamed to the pool's name
    ray = {name.rsplit("__", 1)[0]: s for name, s in per_run["ray"].items()}
    return [(name, ray[name.rsplit("__", 1)[0]]) for name in per_run["pool"]]


def main(args: Args) -> None:
    results = load_script(ROOT / "eval" / "results.py")
    algos = [a.strip() for a in args.algos.split(",") if a.strip()]
    for algo in algos:
        require(algo in results.RECIPES, "--algos", f"unknown recipe {algo!r}")
    seeds = results.training_seeds(args.seeds)
    require_ray("the grid benchmark")
    out = output_folder(args.output.parent, "--output", own=False) / args.output.name
    work = Path(tempfile.mkdtemp(prefix="bench_grid_"))
    walls: dict[str, float] = {}
    per_run: dict[str, dict[str, float]] = {}
    try:
        for way in ("pool", "ray"):
            runs_dir = work / way
            runs_dir.mkdir()
            grid_args = results.Args(
                algos=args.algos,
                runs_dir=runs_dir,
                total_timesteps=args.total_timesteps,
                n_envs=args.n_envs,
            )
            trials = [results.trial_config(a, s, grid_args, None) for a in algos for s in seeds]
            print(f"{way}: training {len(trials)} runs, {args.parallel} at a time", flush=True)
            if way == "pool":
                walls[way] = pool(trials, args.parallel)
            else:
                walls[way] = ray_grid(trials, args.parallel, runs_dir / "tune")
            per_run[way] = finished(runs_dir)
            if len(per_run[way]) != len(trials):
                raise SystemExit(
                    f"{way}: {len(per_run[way])} of {len(trials)} runs finished; see {runs_dir}"
                )
            print(f"{way}: {walls[way]:.1f} s", flush=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    n = len(algos) * len(seeds)
    budget = "the recipes' budgets" if not args.total_timesteps else f"{args.total_timesteps} steps"
    text = "\n".join(
        [
            f"Generated by `python eval/bench_grid.py --algos {args.algos} --seeds {args.seeds} "
            f"--parallel {args.parallel}` ({n} training runs of {budget}, {args.parallel} at a "
            "time; the same runs both ways, one after the other; wall time from the start to "
            "the last run finished, Ray's start included).",
            "",
            "| grid | runs | subprocess pool [s] | Ray Tune [s] | Ray ÷ pool |",
            "|---|---:|---:|---:|---:|",
            f"| {args.algos} × seeds {args.seeds} | {n} | {walls['pool']:.1f} | "
            f"{walls['ray']:.1f} | {walls['ray'] / walls['pool']:.3f} |",
            "",
            "What a trial costs: each run's training wall time [s] (its run.json; the run's "
            "own final evaluation and the process or actor start are outside it).",
            "",
            "| run | subprocess pool [s] | Ray Tune [s] |",
            "|---|---:|---:|",
            *(
                f"| {name.rsplit('__', 1)[0]} | {per_run['pool'][name]:.1f} | {ray_s:.1f} |"
                for name, ray_s in _paired(per_run)
            ),
            "",
        ]
    )
    print(text)
    out.write_text(text)
    record = {
        "args": {k: str(v) for k, v in vars(args).items()},
        "wall_s": walls,
        "runs": n,
        "training_wall_s": per_run,
    }
    write_json(out.with_suffix(".json"), record)
    print(f"wrote {out}")


if __name__ == "__main__":
    run_script(lambda: main(parse_args(Args)))
