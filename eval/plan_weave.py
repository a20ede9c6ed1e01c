"""The planned weave: the heading plan of least exact expected cost on each fixed-route weave
scenario, checked against the env's Monte Carlo.

``python eval/plan_weave.py`` does, for each scenario of ``--scenarios`` (default
``weave-heading-1deg``, ``weave-heading-179deg``: their episodes share one route):

1. records the plans of the periodic weave (A ``--amplitude-deg``, P ``--period-s``) and of the
   σ_γ heuristic (that weave while σ_γ > ``--threshold-arcmin``, then back onto the route) as
   ``lqg`` runs them (their rates do not depend on the noise), and computes the exact expected
   cost of each and of ``lqg`` without a weave (:mod:`dg_env.analysis.weave_plan`);
2. optimizes the plan from the heuristic's (:func:`~dg_env.analysis.weave_plan.optimize_plan`:
   knots of the heading offset every ``--spacing`` steps, L-BFGS-B on the exact cost with
   time-varying LQG along the plan, at most ``--max-iterations`` iterations);
3. runs every plan in the weave env on ``--episodes`` paired episodes (seeds from ``--seed``)
   and reports the Monte Carlo cost beside the exact one, and the planned weave's paired
   difference to the heuristic.

Writes ``weave_plans.md``, ``weave_plans.json`` and ``weave_plans_<scenario>.png`` (heading
offset and σ_γ of each plan) into ``--out-dir``, the table (without the figures' series) also
to ``--table`` if given (the one
the ``planned-weave`` agent and :func:`dg_env.score` read is ``dg_env/data/weave_plans.json``).
The defaults of A, P and the threshold are the ones ``eval/evaluate_weave.py``'s search found
(``docs/weave.md``). About 5 minutes per scenario on a 2-core machine.
"""

from __future__ import annotations

import shlex
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dg_env.agents import make_agent
from dg_env.agents.weave_agents import (
    NoWeave,
    PeriodicWeave,
    PlannedWeave,
    SigmaWeave,
    WeaveAgent,
    WeavePredictor,
)
from dg_env.analysis import weave_plan
from dg_env.analysis.plots import plot_weave_plans
from dg_env.analysis.rollout import rollout_weave
from dg_env.analysis.score import WEAVE_SCHEMA, row_digest, weave_fingerprint
from dg_env.analysis.statistics import NORMAL_Z, mean_ci, paired_difference
from dg_env.cli import (
    given_path,
    mark_complete,
    output_folder,
    parse_args,
    require,
    run_script,
    scenario_arguments,
)
from dg_env.files.atomic import atomic_write_text
from dg_env.files.generated import stored, write_json
from dg_env.params import ARCMIN, DEG, Scenario
from dg_env.progress import Progress


@dataclass
class Args:
    """Optimize the weave plan of each fixed-route weave scenario; check its exact cost."""

    scenarios: str = "weave-heading-1deg,weave-heading-179deg"
    """comma-separated weave scenarios whose episodes share one route"""
    amplitude_deg: float = field(default=20.0, metadata={"lo": 0.0, "hi": 90.0})
    """the periodic weave's amplitude A [deg] (and the heuristic's)"""
    period_s: float = field(default=30.0, metadata={"lo": 1.0, "hi": 10_000.0})
    """the periodic weave's period P [s] (and the heuristic's)"""
    threshold_arcmin: float = field(default=8.0, metadata={"lo": 0.0, "hi": 10_000.0})
    """the heuristic's σ_γ threshold [arcmin]"""
    spacing: int = field(default=5, metadata={"lo": 1, "hi": 10_000})
    """steps between the knots of the optimized heading offset"""
    max_iterations: int = field(default=60, metadata={"lo": 0, "hi": 10_000})
    """L-BFGS-B iterations at most, per scenario"""
    episodes: int = field(default=1000, metadata={"lo": 2, "hi": 100_000})
    """Monte Carlo episodes per plan (paired)"""
    seed: int = field(default=3_000_000, metadata={"lo": 0})
    """first seed of the Monte Carlo episodes"""
    table: Path = Path("")
    """also write the table (weave_plans.json) here, e.g. dg_env/data/weave_plans.json"""
    out_dir: Path = Path("runs/weave-plans/{time}")
    """folder for weave_plans.md, weave_plans.json and the figures"""


def _mc(cost: np.ndarray, exact: float) -> dict[str, Any]:
    # the Monte Carlo mean with its 95 % interval, and whether the exact cost lies inside it
    ci = mean_ci(cost)
    return {
        "cost": ci.value,
        "ci": ci.half_width,
        "exact_inside": bool(abs(ci.value - exact) <= ci.half_width),
    }


def scenario_row(
    sc: Scenario, args: Args, progress: Progress
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The table's row of one scenario (the plans' exact and Monte Carlo costs, the optimized
    plan), and the series of its figure (each plan's heading offset and σ_γ per step)."""
    lqg = make_agent("lqg", sc)
    lqg_gains = lqg.linear_gains(sc.n_steps)
    a, p = args.amplitude_deg * DEG, args.period_s
    steering = {
        "no weave": NoWeave(sc),
        "periodic weave": PeriodicWeave(sc, a, p),
        "σ_γ heuristic": SigmaWeave(sc, a, p, args.threshold_arcmin),
    }
    plans = {name: weave_plan.recorded_plan(WeaveAgent(lqg, s), sc) for name, s in steering.items()}
    start = time.perf_counter()
    result = weave_plan.optimize_plan(
        sc,
        plans["σ_γ heuristic"],
        spacing=args.spacing,
        max_iterations=args.max_iterations,
        callback=lambda i, c: progress.update(1),
    )
    # the plan as the table stores it (rounded), so that every figure is the stored plan's
    actions = np.asarray(stored([float(v) for v in result.actions]), dtype=np.float32)
    plans["planned weave"] = weave_plan.plan_actions(sc, actions)
    planned = PlannedWeave(sc, plans["planned weave"])
    agents: dict[str, WeavePredictor] = {n: WeaveAgent(lqg, s) for n, s in steering.items()}
    agents["planned weave"] = planned
    exact, loops, mc = {}, {}, {}
    runs = {}
    for name, plan in plans.items():
        gains = planned.gains if name == "planned weave" else lqg_gains
        cost = weave_plan.plan_cost(sc, plan, gains)
        exact[name], loops[name] = cost, cost.plan
        rollout = rollout_weave(agents[name], sc, args.episodes, args.seed)
        runs[name] = -rollout.rewards.sum(axis=1)
        mc[name] = _mc(runs[name], cost.total)
    d = paired_difference(runs["σ_γ heuristic"], runs["planned weave"])
    # how much the estimate's part of the cost to go moves between the plan and no weave
    weight = weave_plan.estimate_weight(sc, plans["planned weave"], plans["no weave"])
    controllers = {
        name: {
            "exact_cost": exact[name].total,
            "route_cost": exact[name].route,
            "final_sigma_gamma_arcmin": float(loops[name].sigma_gamma[-1] / ARCMIN),
            "monte_carlo": mc[name],
        }
        for name in plans
    }
    return {
        "fingerprint": weave_fingerprint(sc),
        "start": {
            "amplitude_deg": args.amplitude_deg,
            "period_s": args.period_s,
            "threshold_arcmin": args.threshold_arcmin,
        },
        "spacing": args.spacing,
        "optimizer": {
            "max_iterations": args.max_iterations,
            "iterations": result.iterations,
            "stopped": result.message,
            "last_iterations": result.trace[-5:],
            "evaluations": result.evaluations,
            "seconds": time.perf_counter() - start,
            "start_cost": result.start_cost,
        },
        "no_weave": {"cost": exact["no weave"].total},
        "planned": {"cost": exact["planned weave"].total, "route": exact["planned weave"].route},
        "controllers": controllers,
        "planned_vs_heuristic": {"mean": d.mean, "ci": NORMAL_Z * d.se},
        "estimate_weight": weight,
        "episodes": args.episodes,
        "seed": args.seed,
        "actions": [float(v) for v in plans["planned weave"]],
    }, {
        "heading_offset_deg": {n: (pl.heading_offset / DEG).tolist() for n, pl in loops.items()},
        "sigma_gamma_arcmin": {n: (pl.sigma_gamma / ARCMIN).tolist() for n, pl in loops.items()},
        "cost_per_iteration": result.trace,
    }


def markdown(table: dict[str, Any], command: str) -> str:
    """weave_plans.md: one table per scenario."""
    lines = [
        "# The planned weave: exact expected costs (generated)",
        "",
        f"Written by `{command}`. Exact: the expected episode cost by moment propagation along "
        "the plan (route cost included, corrections unclipped); Monte Carlo: the plan run in "
        "the weave env (corrections clipped to the action box) on the same "
        f"{table['episodes']} episodes for every plan (seeds from {table['seed']}), 95 % "
        "intervals. The periodic weave and the heuristic use `lqg`'s corrections, the planned "
        "weave time-varying LQG along its plan.",
        "",
    ]
    for name, row in table["scenarios"].items():
        d = row["planned_vs_heuristic"]
        lines += [
            f"## {name}",
            "",
            "| plan | exact cost | Monte Carlo cost | exact inside the interval | route cost "
            "| final σ_γ ′ | score |",
            "|---|---|---|---|---|---|---|",
        ]
        low, top = row["no_weave"]["cost"], row["planned"]["cost"]
        for plan, c in row["controllers"].items():
            m = c["monte_carlo"]
            points = 100.0 * (low - c["exact_cost"]) / (low - top)
            lines.append(
                f"| {plan} | {c['exact_cost']:.1f} | {m['cost']:.1f} ± {m['ci']:.1f} | "
                f"{'yes' if m['exact_inside'] else 'no'} | {c['route_cost']:.1f} | "
                f"{c['final_sigma_gamma_arcmin']:.2f} | {points:.1f} |"
            )
        opt = row["optimizer"]
        lines += [
            "",
            f"Planned weave − σ_γ heuristic, paired Monte Carlo: {-d['mean']:+.1f} ± {d['ci']:.1f} "
            f"(negative: the plan costs less). Optimizer: knots every {row['spacing']} steps, "
            f"from the heuristic's plan ({opt['start_cost']:.1f} as knots), "
            f"{opt['iterations']} iterations ({opt['evaluations']} exact evaluations, "
            f"{opt['seconds']:.0f} s), stopped: {opt['stopped']}; the last iterations' costs "
            f"{', '.join(f'{c:.2f}' for c in opt['last_iterations'])}. Score: 0 = no weave, "
            "100 = the planned weave (exact costs). The estimate's part of the cost to go, "
            "E[x̂ᵀ S_k x̂], moves by at most "
            f"{row['estimate_weight']:.2g} between the planned weave and no weave (their costs "
            f"differ by {low - top:.1f}).",
            "",
            f"![plans](weave_plans_{name}.png)",
            "",
        ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Plan each scenario, write the table, the page and the figures."""
    argv = sys.argv[1:] if argv is None else argv
    args = parse_args(Args, argv)
    scenarios = scenario_arguments(args.scenarios)
    for sc in scenarios:
        why = weave_plan.fixed_episode_error(sc)
        require(why is None, "--scenarios", str(why))
    if given_path(args.table) is not None:  # checked first: a refusal leaves nothing behind
        output_folder(args.table.parent, "--table", own=False)
    out = output_folder(args.out_dir)
    t0 = time.perf_counter()
    rows, series = {}, {}
    with Progress(len(scenarios) * args.max_iterations, desc="weave plans", unit="iter") as bar:
        for sc in scenarios:
            found, series[sc.name] = scenario_row(sc, args, bar)
            row = stored(found)
            rows[sc.name] = {**row, "digest": row_digest(row)}
    table = {
        "schema": WEAVE_SCHEMA,
        "episodes": args.episodes,
        "seed": args.seed,
        "wall_s": time.perf_counter() - t0,
        "scenarios": rows,
    }
    for sc in scenarios:
        plot_weave_plans(
            stored(series[sc.name]),
            sc.episode.dt_s,
            out / f"weave_plans_{sc.name}.png",
            title=f"{sc.name}: each plan's heading offset and the filter's σ_γ",
        )
    if given_path(args.table) is not None:
        write_json(args.table, table)
    write_json(out / "weave_plans.json", {**table, "series": series})
    md = markdown(table, shlex.join(["python", "eval/plan_weave.py", *argv]))
    atomic_write_text(out / "weave_plans.md", md)
    print(md)
    mark_complete(out)
    written = f"{args.table} and " if given_path(args.table) is not None else ""
    print(f"wrote {written}{out}/weave_plans.md in {table['wall_s']:.0f} s")
    return table


if __name__ == "__main__":
    run_script(lambda: main())
