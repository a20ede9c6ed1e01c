"""Paired Monte Carlo evaluation of any agents on any scenarios: a table, a JSON and a plot.

Every agent sees the same seeds and hence the same initial errors and noise (sub-env i of the native
vector env is seeded seed + i), so differences between agents are paired. Per agent × scenario it
reports the mean and IQM return, the expected cost J = −mean return (with control variates: the same
episodes under the unclipped linear laws, whose exact expected costs are known), its gap to the
proven lower bound (where the filter is exact, ``nominal``) and to the best reference
(``dg_env/data/reference_costs.json``), the normalized score (0 = fixed gains, 100 = the bound or
best reference), the pooled RMS true heading error, the paper's metric (|mean γ| over the last 50
s), the RMS of γ at the last step, the fraction of saturated steps, the paired gap to the clipped
LQG agent, and the paired return difference and probability of improvement over ``fixed-gain``; each
with a 95 % confidence interval.

Without ``--episodes`` each scenario runs as many episodes as a 1-point half-width of the
fixed-gain gap needs (a pilot of 200 sizes it).

Usage::

    python eval/evaluate.py --agents fixed-gain,lqg,sb3:runs/.../model.zip \\
        --scenarios paper,paper-heading-1deg --seed 1000

Writes ``<out-dir>/evaluation.md`` (default ``runs/evaluate/<time>/``) (the tables, under a line
naming the command), ``evaluation.json`` (schema in the README; a generated file,
:mod:`dg_env.files.generated`: its RMS curves thinned, 68 points of a 300-step episode) and
``evaluation.png`` (drawn from every step). How to read the tables is written by hand in
``docs/results_notes.md``.
"""

from __future__ import annotations

import shlex
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dg_env.agents import AGENT_NAMES, is_agent_name, make_agent
from dg_env.analysis.evaluation import MAX_EPISODES, evaluate
from dg_env.analysis.plots import plot_rms_curves
from dg_env.analysis.report import markdown_table
from dg_env.analysis.rollout import rollout_bytes
from dg_env.cli import (
    mark_complete,
    output_folder,
    parse_args,
    require,
    require_memory,
    run_script,
    scenario_arguments,
)
from dg_env.files.atomic import atomic_write_text
from dg_env.files.generated import thin_curves, write_json
from dg_env.params import Scenario


@dataclass
class Args:
    """Paired Monte Carlo evaluation of agents on scenarios."""

    agents: str = "fixed-gain,fixed-gain-zcomp,lqg,zero"
    """comma-separated agents: fixed-gain, fixed-gain-zcomp, lqg, mpc, zero, ppo-nominal,
    ppo-generalist, sb3:PATH (a saved SB3 model), rllib:PATH (an RLlib checkpoint)"""
    scenarios: str = "nominal,paper"
    """comma-separated bundled scenario names or YAML paths"""
    episodes: int = field(default=0, metadata={"lo": 0})
    """paired episodes per agent and scenario; 0: per scenario, as many as a 1-point 95 %
    half-width of the fixed-gain gap needs (200–4000, with control variates)"""
    seed: int = field(default=1000, metadata={"lo": 0})
    """seed of episode 0 (episode i uses seed + i)"""
    n_boot: int = field(default=2000, metadata={"lo": 1, "hi": 100_000})
    """bootstrap resamples for the confidence intervals"""
    out_dir: Path = Path("runs/evaluate/{time}")
    """folder for evaluation.md, evaluation.json and evaluation.png"""
    progress: bool = True
    """show progress (a bar on a terminal, else a status line every few seconds)"""
    allow_pickle: bool = False
    """also read pickle-based model files (a vecnormalize.pkl beside an sb3:PATH model, the
    pickled entries of its zip), which run code when loaded: model files from others are code:
    only for files you trust"""


def parse_list(text: str, what: str) -> list[str]:
    """Split a comma-separated list; an empty one is an error naming ``what``."""
    items = [t.strip() for t in text.split(",") if t.strip()]
    if not items:
        raise SystemExit(f"--{what}: give at least one name")
    return items


def check_agents(names: list[str]) -> None:
    """Exit naming the valid agents if a name is unknown."""
    for n in names:
        if not is_agent_name(n):
            raise SystemExit(
                f"--agents: unknown agent {n!r}; valid agents: {', '.join(AGENT_NAMES)}"
            )


MAX_BOOT = 100_000
"""The most bootstrap resamples (each is a pass over the episodes)."""


def check_numbers(args: Args, scenarios: list[Scenario], n_agents: int) -> None:
    """Exit naming the argument if a number is out of range or the run would not fit in memory."""
    require(args.seed >= 0, "--seed", f"must be >= 0 (a Gymnasium seed), got {args.seed}")
    require(
        1 <= args.n_boot <= MAX_BOOT, "--n-boot", f"must be in [1, {MAX_BOOT}], got {args.n_boot}"
    )
    require(
        args.episodes == 0 or args.episodes >= 5,
        "--episodes",
        f"need at least 5 episodes for confidence intervals (0: sized per scenario), got "
        f"{args.episodes}",
    )
    episodes = args.episodes or MAX_EPISODES  # sized runs stop at MAX_EPISODES
    for sc in scenarios:  # the listed agents and the two references, one scenario at a time
        # the rollouts, and the bootstrap's (n_boot, episodes) stacks of resampled values
        need = rollout_bytes(sc, episodes, n_agents + 2) + 8 * args.n_boot * episodes * 4
        require_memory(need, "--episodes", f"{episodes} episodes of {sc.name!r}")


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Parse arguments, evaluate, write the Markdown, JSON and PNG; return the results."""
    argv = sys.argv[1:] if argv is None else argv
    args = parse_args(Args, argv)
    names = parse_list(args.agents, "agents")
    check_agents(names)
    scenarios = scenario_arguments(",".join(parse_list(args.scenarios, "scenarios")))
    check_numbers(args, scenarios, len(names))
    factory = make_agent
    if args.allow_pickle:
        from dg_env.agents import agent_factory

        factory = agent_factory(allow_pickle=True)
    try:  # load saved models once up front, so a bad path fails before any rollout
        for n in names:
            if n.startswith(("sb3:", "rllib:")):
                factory(n, scenarios[0])
    except (ValueError, FileNotFoundError) as exc:
        raise SystemExit(f"--agents: {exc}") from exc
    out_dir = output_folder(args.out_dir)  # before the evaluation: an unwritable folder fails now
    t0 = time.perf_counter()
    episodes = args.episodes if args.episodes > 0 else None
    results = evaluate(factory, names, scenarios, episodes, args.seed, args.n_boot, args.progress)
    results["wall_s"] = time.perf_counter() - t0
    md = markdown_table(results, command=shlex.join(["python", "eval/evaluate.py", *argv]))
    atomic_write_text(out_dir / "evaluation.md", md + "\n")
    write_json(out_dir / "evaluation.json", thin_curves(results))
    plot_rms_curves(results, out_dir / "evaluation.png")
    print(md)
    mark_complete(out_dir)
    print(f"wrote {out_dir}/evaluation.{{md,json,png}} in {results['wall_s']:.1f} s")
    return results


if __name__ == "__main__":
    run_script(lambda: main(sys.argv[1:]))
