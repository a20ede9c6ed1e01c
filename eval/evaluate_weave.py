"""Active sensing on the weave scenarios: the weave references, and learned weave policies.

``python eval/evaluate_weave.py`` does, for each test scenario (``weave-heading-1deg``,
``weave-heading-179deg``):

1. grid-searches the periodic weave δψ*(t) = A sin(2π t / P) with lqg's corrections over
   ``--amplitudes-deg`` × ``--periods-s`` on ``--grid-episodes`` training episodes (seeds from
   ``--train-seed``), and keeps the lowest mean cost;
2. picks the σ_γ threshold of the information-driven heuristic (that weave while the filter's
   σ_γ exceeds the threshold, then back onto the route) on the same training episodes;
3. evaluates, on ``--episodes`` test episodes (seeds from ``--test-seed``, never searched on),
   lqg without a weave, fixed-gain without a weave, lqg with the frozen periodic weave, lqg
   with the heuristic, the planned weave where ``dg_env/data/weave_plans.json`` has one
   (``eval/plan_weave.py``), and every trained policy given with ``--policies`` (run folders of
   ``train/ppo_weave.py`` or ``train/td3_weave.py``), all on the same episodes (paired).

It writes ``weave.md`` and ``weave.json`` (total cost, heading RMS, cross-track RMS, the final
σ_γ, paired differences against the periodic weave) and ``weave_sigma_gamma_<scenario>.png``
(the filter's σ_γ over time per controller) into ``--out-dir``.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3 import PPO, TD3
from stable_baselines3.common.base_class import BaseAlgorithm

from dg_env.agents import make_agent
from dg_env.agents.weave_agents import (
    NoWeave,
    PeriodicWeave,
    PlannedWeave,
    SigmaWeave,
    WeaveAgent,
    WeavePolicy,
)
from dg_env.analysis.plots import plot_sigma_gamma
from dg_env.analysis.rollout import WeaveRollout, rollout_weave
from dg_env.analysis.score import planned_weave_scenarios
from dg_env.analysis.statistics import NORMAL_Z, mean_ci, paired_difference
from dg_env.cli import (
    mark_complete,
    output_folder,
    parse_args,
    python_command,
    require,
    run_script,
    scenario_argument,
)
from dg_env.envs.weave import WEAVE_ACTION_DIM
from dg_env.files.atomic import atomic_write_text
from dg_env.files.generated import write_json
from dg_env.files.package_data import TRAIN_CONFIG_DIR, TRAINED_AGENT_DIR
from dg_env.params import DEG, Scenario
from dg_env.progress import Progress
from dg_env.training.export import export_weave_agent
from dg_env.training.hyperparameters import load_hyperparameters


@dataclass
class Args:
    """Weave references (grid-searched periodic weave, σ_γ heuristic) and learned weave policies."""

    scenarios: str = "weave-heading-1deg,weave-heading-179deg"
    """comma-separated weave scenarios to evaluate on"""
    amplitudes_deg: str = "2.5,5,7.5,10,15,20"
    """periodic weave amplitudes A searched [deg]"""
    periods_s: str = "15,20,30,45,60,90"
    """periodic weave periods P searched [s]"""
    thresholds_arcmin: str = "2,3,5,8,12"
    """σ_γ thresholds of the heuristic searched [arcmin]"""
    grid_episodes: int = field(default=200, metadata={"lo": 2, "hi": 100_000})
    """training episodes per grid point"""
    train_seed: int = field(default=5_000_000, metadata={"lo": 0})
    """first seed of the training episodes (the searches)"""
    episodes: int = field(default=1000, metadata={"lo": 2, "hi": 100_000})
    """test episodes per controller"""
    test_seed: int = field(default=3_000_000, metadata={"lo": 0})
    """first seed of the test episodes"""
    policies: str = ""
    """comma-separated run folders of train/ppo_weave.py or train/td3_weave.py (model.zip,
    vecnormalize.json)"""
    train_seeds: str = ""
    """comma-separated seeds of train/ppo_weave.py to evaluate too: a finished run of that seed
    and hyperparameter file under --runs-dir is reused, else it is trained (about 7 min each)"""
    hyperparameters: Path = TRAIN_CONFIG_DIR / "ppo-weave.yaml"
    """the hyperparameter file of the --train-seeds runs"""
    td3_seeds: str = ""
    """comma-separated seeds of train/td3_weave.py (the off-policy baseline) to evaluate too,
    reused or trained as --train-seeds (about 20 min each)"""
    td3_hyperparameters: Path = TRAIN_CONFIG_DIR / "td3-weave.yaml"
    """the hyperparameter file of the --td3-seeds runs"""
    runs_dir: Path = Path("runs/weave")
    """where the --train-seeds runs are looked for and made"""
    ship: bool = False
    """export the --train-seeds policies as dg_env/data/agents/ppo-weave-seed<N>/"""
    out_dir: Path = Path("runs/weave/{time}")
    """folder for weave.md, weave.json and the figures"""


def _numbers(text: str, argument: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise SystemExit(f"error: {argument}: comma-separated numbers, got {text!r}") from None
    require(bool(values) and all(v > 0 for v in values), argument, "positive numbers")
    return values


def _cost(r: WeaveRollout) -> np.ndarray:
    return -r.rewards.sum(axis=1)


def summary(
    r: WeaveRollout, reference: WeaveRollout | None, heuristic: WeaveRollout | None = None
) -> dict[str, Any]:
    """Per-controller figures: mean cost (95 % CI), heading RMS, cross-track RMS, route cost,
    final σ_γ, and the paired cost differences reference − this and heuristic − this
    (positive: this is better)."""
    cost = mean_ci(_cost(r))
    row: dict[str, Any] = {
        "cost": cost.value,
        "cost_ci": cost.half_width,
        "heading_rms_arcmin": float(np.sqrt(np.nanmean(r.gamma_arcmin**2))),
        "final_heading_rms_arcmin": float(np.sqrt(np.nanmean(r.gamma_arcmin[:, -1] ** 2))),
        "cross_track_rms_m": float(np.sqrt(np.nanmean(r.cross_track_m**2))),
        "route_cost": float(r.route_cost.sum(axis=1).mean()),
        "final_sigma_gamma_arcmin": float(np.nanmean(r.sigma_gamma_arcmin[:, -1])),
    }
    if reference is not None:
        d = paired_difference(_cost(reference), _cost(r))
        row.update(gain_vs_periodic=d.mean, gain_vs_periodic_ci=NORMAL_Z * d.se)
    if heuristic is not None:
        d = paired_difference(_cost(heuristic), _cost(r))
        row.update(gain_vs_heuristic=d.mean, gain_vs_heuristic_ci=NORMAL_Z * d.se)
    return row


def search(
    scenario: Scenario, args: Args, progress: Progress
) -> tuple[tuple[float, float], float, list[dict[str, float]]]:
    """The best (A, P) and σ_γ threshold on the training episodes, and every grid point."""
    lqg = make_agent("lqg", scenario)
    grid: list[dict[str, float]] = []
    for a in _numbers(args.amplitudes_deg, "--amplitudes-deg"):
        for p in _numbers(args.periods_s, "--periods-s"):
            agent = WeaveAgent(lqg, PeriodicWeave(scenario, a * DEG, p))
            cost = _cost(rollout_weave(agent, scenario, args.grid_episodes, args.train_seed))
            grid.append({"amplitude_deg": a, "period_s": p, "cost": float(cost.mean())})
            progress.update(1)
    best = min(grid, key=lambda g: g["cost"])
    a, p = best["amplitude_deg"], best["period_s"]
    costs = {}
    for th in _numbers(args.thresholds_arcmin, "--thresholds-arcmin"):
        agent = WeaveAgent(lqg, SigmaWeave(scenario, a * DEG, p, th))
        costs[th] = float(
            _cost(rollout_weave(agent, scenario, args.grid_episodes, args.train_seed)).mean()
        )
        grid.append({"amplitude_deg": a, "period_s": p, "threshold_arcmin": th, "cost": costs[th]})
        progress.update(1)
    return (a, p), min(costs, key=lambda t: costs[t]), grid


def evaluate(scenario: Scenario, args: Args, progress: Progress) -> dict[str, Any]:
    """Search on the training episodes, then every controller on the test episodes."""
    (a, p), threshold, grid = search(scenario, args, progress)
    lqg = make_agent("lqg", scenario)
    controllers: dict[str, Any] = {
        "fixed-gain, no weave": WeaveAgent(make_agent("fixed-gain", scenario), NoWeave(scenario)),
        "lqg, no weave": WeaveAgent(lqg, NoWeave(scenario)),
        f"lqg + periodic weave (A {a:g} deg, P {p:g} s)": WeaveAgent(
            lqg, PeriodicWeave(scenario, a * DEG, p)
        ),
        f"lqg + σ_γ heuristic (weave while σ_γ > {threshold:g}′)": WeaveAgent(
            lqg, SigmaWeave(scenario, a * DEG, p, threshold)
        ),
    }
    if scenario.name in planned_weave_scenarios():
        controllers["planned weave (time-varying lqg)"] = PlannedWeave(scenario)
    for folder in [f for f in args.policies.split(",") if f.strip()]:
        path = Path(folder)
        controllers[policy_label(path)] = WeavePolicy(path / "model.zip")
    periodic_name = list(controllers)[2]
    runs = {}
    for name, agent in controllers.items():
        runs[name] = rollout_weave(agent, scenario, args.episodes, args.test_seed)
        progress.update(1)
    heuristic = runs[list(controllers)[3]]
    rows = {name: summary(r, runs[periodic_name], heuristic) for name, r in runs.items()}
    sigma = {name: np.nanmean(r.sigma_gamma_arcmin, axis=0).tolist() for name, r in runs.items()}
    return {
        "periodic": {"amplitude_deg": a, "period_s": p},
        "threshold_arcmin": threshold,
        "grid": grid,
        "controllers": rows,
        "sigma_gamma_arcmin": sigma,
        "dt_s": scenario.episode.dt_s,
    }


def policy_label(path: Path) -> str:
    """A policy's row name: ``<algo>, seed <N> (<folder>)`` for a run folder
    (``weave__<algo>__<seed>__<time>``) or a shipped one (``<algo>-weave-seed<N>``), else the
    folder's name.

    >>> policy_label(Path("runs/weave/weave__bc__2__20261225-150000"))
    'bc, seed 2 (weave__bc__2__20261225-150000)'
    >>> policy_label(Path("dg_env/data/agents/ppo-weave-seed0"))
    'ppo, seed 0 (shipped ppo-weave-seed0)'
    """
    parts = path.name.split("__")
    if len(parts) == 4:
        return f"{parts[1]}, seed {parts[2]} ({path.name})"
    shipped = re.fullmatch(r"([a-z0-9]+)-weave-seed(\d+)", path.name)
    if shipped:
        return f"{shipped[1]}, seed {shipped[2]} (shipped {path.name})"
    return path.name


def page(results: dict[str, Any], args: Args, command: str) -> str:
    """weave.md: one table per scenario."""
    lines = [
        "# Active sensing: weaving off the route (generated)",
        "",
        f"Written by `{command}`. Periodic weave and heuristic searched on {args.grid_episodes} "
        f"training episodes (seeds from {args.train_seed}); every controller then runs the same "
        f"{args.episodes} test episodes (seeds from {args.test_seed}). Cost: the episode's sum "
        "of −reward, route cost included; gain: the periodic weave's (or the σ_γ heuristic's) "
        "cost − this one's, paired (95 % CI; positive: better than it).",
        "",
    ]
    for name, res in results.items():
        lines += [
            f"## {name}",
            "",
            "| controller | cost (95 % CI) | gain vs periodic | gain vs heuristic | heading RMS ′ "
            "| final heading RMS ′ | cross-track RMS m | route cost | final σ_γ ′ |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for ctrl, row in res["controllers"].items():
            lines.append(
                f"| {ctrl} | {row['cost']:.1f} ± {row['cost_ci']:.1f} | "
                f"{row['gain_vs_periodic']:+.1f} ± {row['gain_vs_periodic_ci']:.1f} | "
                f"{row['gain_vs_heuristic']:+.1f} ± {row['gain_vs_heuristic_ci']:.1f} | "
                f"{row['heading_rms_arcmin']:.2f} | {row['final_heading_rms_arcmin']:.2f} | "
                f"{row['cross_track_rms_m']:.1f} | {row['route_cost']:.1f} | "
                f"{row['final_sigma_gamma_arcmin']:.2f} |"
            )
        lines += ["", f"![σ_γ over time](weave_sigma_gamma_{name}.png)", ""]
    return "\n".join(lines) + "\n"


def _seeds(text: str, argument: str) -> list[int]:
    # comma-separated whole numbers in [0, 99] (exits naming the argument otherwise)
    try:
        seeds = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        seeds = [-1]
    require(all(0 <= v <= 99 for v in seeds), argument, f"whole numbers in [0, 99], got {text!r}")
    return seeds


def train_seeds(args: Args) -> list[int]:
    """The --train-seeds, whole numbers in [0, 99] (exits naming the argument otherwise)."""
    return _seeds(args.train_seeds, "--train-seeds")


def seed_runs(args: Args, algo: str = "ppo") -> list[Path]:
    """The run folder of each --train-seeds seed (``algo`` "ppo") or --td3-seeds seed ("td3"):
    a finished one with the same hyperparameters (by content) and budget, or a new one trained
    now by train/<algo>_weave.py."""
    cls: type[BaseAlgorithm] = PPO
    seeds, hyper_file = train_seeds(args), args.hyperparameters
    if algo == "td3":
        cls, hyper_file = TD3, args.td3_hyperparameters
        seeds = _seeds(args.td3_seeds, "--td3-seeds")
    if not seeds:
        return []
    wanted = load_hyperparameters(hyper_file, cls, action_dim=WEAVE_ACTION_DIM).raw
    folders = []
    for seed in seeds:
        found = None
        for run in sorted(args.runs_dir.glob(f"weave__{algo}__{seed}__*"), reverse=True):
            record = run / "run.json"
            if (run / "model.zip").is_file() and record.is_file():
                meta = json.loads(record.read_text())
                if meta.get("hyperparameters") == wanted and meta["args"]["total_timesteps"] == "0":
                    found = run
                    break
        if found is None:
            print(f"training seed {seed} (train/{algo}_weave.py)")
            script = Path(__file__).resolve().parents[1] / "train" / f"{algo}_weave.py"
            before = set(args.runs_dir.glob(f"weave__{algo}__{seed}__*"))
            command = [sys.executable, str(script), "--seed", str(seed)]
            command += ["--hyperparameters", str(hyper_file)]
            subprocess.run([*command, "--runs-dir", str(args.runs_dir)], check=True)
            (found,) = set(args.runs_dir.glob(f"weave__{algo}__{seed}__*")) - before
        else:
            print(f"{algo} seed {seed}: reusing {found}")
        folders.append(found)
    return folders


def main(args: Args) -> None:
    """Search, evaluate, write the page, the JSON and the figures."""
    names = [s.strip() for s in args.scenarios.split(",") if s.strip()]
    scenarios = [scenario_argument(s, "--scenarios") for s in names]
    for sc in scenarios:
        require(sc.weave.is_set, "--scenarios", f"{sc.name}: no weave section")
    for folder in [f for f in args.policies.split(",") if f.strip()]:
        model = Path(folder) / "model.zip"
        require(model.is_file(), "--policies", f"{folder}: no model.zip there")
    train_seeds(args)
    _seeds(args.td3_seeds, "--td3-seeds")
    require(not args.ship or bool(args.train_seeds), "--ship", "needs --train-seeds")
    n_grid = len(_numbers(args.amplitudes_deg, "--amplitudes-deg")) * len(
        _numbers(args.periods_s, "--periods-s")
    ) + len(_numbers(args.thresholds_arcmin, "--thresholds-arcmin"))
    out = output_folder(args.out_dir)
    trained = seed_runs(args)
    off_policy = seed_runs(args, "td3")
    given = [f for f in args.policies.split(",") if f.strip()]
    args.policies = ",".join([*given, *map(str, trained), *map(str, off_policy)])
    n_policies = len(given) + len(trained) + len(off_policy)
    start = time.perf_counter()
    results = {}
    planned = sum(sc.name in planned_weave_scenarios() for sc in scenarios)
    total = len(scenarios) * (n_grid + 4 + n_policies) + planned
    with Progress(total, desc="weave", unit="rollout") as progress:
        for sc in scenarios:
            results[sc.name] = evaluate(sc, args, progress)
    for name, res in results.items():
        plot_sigma_gamma(
            res["sigma_gamma_arcmin"],
            res["dt_s"],
            out / f"weave_sigma_gamma_{name}.png",
            title=f"{name}: the filter's σ_γ, mean over the test episodes",
        )
    command = python_command(__file__, *sys.argv[1:])
    write_json(out / "weave.json", results)
    atomic_write_text(out / "weave.md", page(results, args, command))
    print(page(results, args, command))
    if args.ship:
        for run in trained:
            seed = run.name.split("__")[2]
            shipped = TRAINED_AGENT_DIR / f"ppo-weave-seed{seed}"
            train_command = python_command("train/ppo_weave.py", "--seed", seed)
            print(f"shipped {run} as {export_weave_agent(run, shipped, train_command)}")
    mark_complete(out)
    print(f"wrote {out}/weave.md in {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    run_script(lambda: main(parse_args(Args)))
