"""Reference costs of every bundled scenario: the table behind the optimality gaps and the score.

Per scenario, the expected episode cost J = −E[return] of
- ``zero``, ``fixed-gain`` (the paper's law), ``lqg`` (the unconstrained LQG law clipped to the
  action box) and ``mpc`` (constrained receding-horizon LQ), each as run in the env: Monte
  Carlo on ``--episodes`` paired episodes, with control variates where the scenario's loop is
  linear (the same episodes under the unclipped fixed-gain and LQG laws, whose exact expected
  costs are known: :mod:`dg_env.analysis.references`), with its 95 % interval;
- the unclipped linear laws' exact costs (moment propagation, :mod:`dg_env.analysis.moments`) where
the
  loop is linear;
- the proven lower bound where the filter's model is exact (the exact cost of unconstrained
  LQG: no policy beats it), and there the dual bound (:mod:`dg_env.analysis.dual_bound`,
  which knows the action box, with its interval and its paired gap to ``lqg``), the best
  reference (the better of ``lqg`` and ``mpc``, with their paired difference), and the top of
  the normalized score with how it was obtained (the dual bound where the filter is exact,
  else the best reference).

Writes ``--out-dir``/reference_costs.md and reference_costs.json (default
``runs/reference-costs/<time>/``), the JSON to ``--table`` instead if given (the table that
:func:`dg_env.score` reads is ``dg_env/data/reference_costs.json``; ``tools/regenerate_docs.py``
rewrites it and ``docs/reference_costs.md``); a scenario's row carries a fingerprint of its content,
so an evaluation never scores a different scenario that shares its name.

Usage: ``python eval/reference_costs.py`` (about a minute per scenario with ``mpc``).
"""

from __future__ import annotations

import shlex
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from dg_env.agents import make_agent
from dg_env.analysis import moments
from dg_env.analysis.dual_bound import dual_bound
from dg_env.analysis.evaluation import scenario_precision, with_controls
from dg_env.analysis.metrics import episode_metrics
from dg_env.analysis.rollout import rollout, rollout_bytes
from dg_env.analysis.score import SCHEMA, row_digest, scenario_fingerprint
from dg_env.analysis.statistics import NORMAL_Z, paired_difference
from dg_env.analysis.summary import expected_cost
from dg_env.cli import (
    given_path,
    mark_complete,
    output_folder,
    parse_args,
    require,
    require_memory,
    run_script,
    scenario_arguments,
)
from dg_env.files.atomic import atomic_write_text
from dg_env.files.generated import rounded, write_json
from dg_env.params import Scenario
from dg_env.progress import track

AGENTS = ("zero", "fixed-gain", "lqg", "mpc")
"""The agents whose costs the table holds."""
DUAL_METHOD = (
    "information relaxation: a_0 non-anticipative, LQG-value penalty, control variates "
    "(dg_env.analysis.dual_bound)"
)
"""How the dual bound is obtained (docs/optimum.md, "The dual bound")."""
MAX_RANGE_HALF_WIDTH = 0.1
"""A scenario is scored only where J_fixed − J_top is known to this relative 95 % half-width
(where the references hardly differ, a score would be noise)."""


@dataclass
class Args:
    """Reference costs of the bundled scenarios (exact where linear, else Monte Carlo)."""

    scenarios: str = ""
    """comma-separated scenarios (default: every bundled one)"""
    episodes: int = field(default=1000, metadata={"lo": 10})
    """paired Monte Carlo episodes per agent and scenario"""
    max_episodes: int = field(default=4000, metadata={"lo": 10})
    """where J_fixed − J_top is not resolved to 10 % with --episodes, the scenario is run again
    with as many episodes as that needs, if it needs at most this many"""
    seed: int = field(default=7_000_000, metadata={"lo": 0})
    """seed of episode 0 (held out from training, 0–2 999 999, and evaluation, 1000…)"""
    out_dir: Path = Path("runs/reference-costs/{time}")
    """folder for reference_costs.md and reference_costs.json"""
    table: Path = Path("")
    """write the JSON table here instead of --out-dir (the one dg_env.score reads:
    dg_env/data/reference_costs.json)"""


def _mc(cost: np.ndarray, precision: Any, linear: bool) -> dict[str, Any]:
    # one agent's Monte Carlo cost, with the control variates where there are some
    est = expected_cost(cost, precision).as_dict()
    method = "monte carlo, control variates" if linear else "monte carlo"
    return {"cost": est.pop("value"), **est, "method": method}


def scenario_row(sc: Scenario, episodes: int, seed: int) -> dict[str, Any]:
    """The table's row of one scenario (module docstring)."""
    refs, precision = scenario_precision(make_agent, sc)
    precision = with_controls(sc, refs, precision, episodes, seed)
    linear = bool(refs.linear)
    costs = {
        n: episode_metrics(rollout(make_agent(n, sc), sc, episodes, seed))["cost"] for n in AGENTS
    }
    row: dict[str, Any] = {
        "fingerprint": scenario_fingerprint(sc),
        "episodes": episodes,
        "not_linear": refs.not_linear,
    }
    for name in AGENTS:
        row[name.replace("-", "_")] = _mc(costs[name], precision, linear)
    for r in refs.linear:
        row[f"{r.name.replace('-', '_')}_unclipped"] = {"cost": r.exact_cost, "method": "exact"}
    if linear:
        zero = moments.expected_cost(sc, np.zeros((sc.n_steps, 3, 9))).total
        row["zero_unclipped"] = {"cost": zero, "method": "exact"}
    d = paired_difference(costs["mpc"], costs["lqg"])
    best = "mpc" if row["mpc"]["cost"] < row["lqg"]["cost"] else "lqg"
    row["mpc_minus_lqg"] = {
        "value": d.mean,
        "ci_low": d.mean - NORMAL_Z * d.se,
        "ci_high": d.mean + NORMAL_Z * d.se,
        "method": "paired monte carlo",
    }
    row["best_reference"] = best
    row["lower_bound"] = (
        None
        if refs.lower_bound is None
        else {"cost": refs.lower_bound, "method": "exact: unclipped LQG, filter exact"}
    )
    row["dual_bound"] = row["lqg_minus_dual_bound"] = None
    if sc.filter_is_exact:
        # the bound that knows the box: the tightest valid lower bound, so the score's top
        db = dual_bound(sc, episodes, seed, show_progress=False)
        bound, gap = db.bound(), db.gap()
        row["dual_bound"] = {**_interval_of(bound.mean, bound.se), "method": DUAL_METHOD}
        row["lqg_minus_dual_bound"] = {
            **_interval_of(gap.mean, gap.se, key="value"),
            "method": "paired on the same episodes, control variates",
        }
        row["top"] = {"what": "dual bound", "cost": bound.mean, "method": DUAL_METHOD}
        # J_fixed − L: each with its own control variates, their errors added in quadrature
        fixed = expected_cost(costs["fixed-gain"], precision)
        span = Estimate(fixed.mean - bound.mean, float(np.hypot(fixed.se, bound.se)))
    elif refs.lower_bound is not None:
        row["top"] = {
            "what": "lower bound",
            "cost": refs.lower_bound,
            "method": "exact: unclipped LQG, filter exact",
        }
        # J_fixed − J_bound: the bound is exact
        span = Estimate(*expected_cost(costs["fixed-gain"] - refs.lower_bound, precision)[:2])
    else:
        row["top"] = {"what": best, "cost": row[best]["cost"], "method": "best reference"}
        # J_fixed − J_best, paired over the same episodes
        span = Estimate(*expected_cost(costs["fixed-gain"] - costs[best], precision)[:2])
    half = NORMAL_Z * span.se
    rel = half / abs(span.mean) if span.mean != 0 else np.inf
    row["score_range"] = {
        "value": span.mean,
        "se": span.se,
        "ci_low": span.mean - half,
        "ci_high": span.mean + half,
        "relative_half_width": rel if np.isfinite(rel) else None,  # None: a zero span
        "method": "paired monte carlo" + (", control variates" if linear else ""),
    }
    # a score is defined where its unit, J_fixed − J_top, is resolved to 10 %
    row["scored"] = bool(span.mean > 0 and rel <= MAX_RANGE_HALF_WIDTH)
    return row


class Estimate(NamedTuple):
    """A mean and its standard error."""

    mean: float
    se: float


def _interval_of(mean: float, se: float, key: str = "cost") -> dict[str, float]:
    return {key: mean, "ci_low": mean - NORMAL_Z * se, "ci_high": mean + NORMAL_Z * se}


def _cell(entry: dict[str, Any] | None) -> str:
    if entry is None:
        return "—"
    if "ci_low" in entry:
        return f"{entry['cost']:.2f} [{entry['ci_low']:.2f}, {entry['ci_high']:.2f}]"
    return f"{entry['cost']:.2f} (exact)"


def _gap_cell(row: dict[str, Any]) -> str:
    d = row["lqg_minus_dual_bound"]
    if d is None:
        return "—"
    return f"{d['value']:+.2g} [{d['ci_low']:+.2g}, {d['ci_high']:+.2g}]"


def markdown(table: dict[str, Any], command: str) -> str:
    """The table as Markdown, numbers only."""
    lines = [
        "# Reference costs J = −E[return] of the bundled scenarios",
        "",
        f"Generated by `{command}`: {table['episodes']} paired episodes per agent from seed "
        f"{table['seed']} (more where the score's unit needed them: the JSON's `episodes`). "
        "Monte Carlo values: mean [95 % normal interval], with control "
        "variates where the loop is linear; exact values by moment propagation (`zero` is "
        "exact where the loop is linear: its action never clips).",
        "",
        "| scenario | zero | fixed-gain | fixed-gain unclipped | lqg (clipped) | lqg unclipped "
        "| mpc | mpc − lqg (paired) | lower bound | dual bound | lqg − dual bound (paired) "
        "| best reference | score 100 at | J_fixed − J_top (paired) | scored |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in table["scenarios"].items():
        d = r["mpc_minus_lqg"]
        lines.append(
            f"| {name} | {_cell(r.get('zero_unclipped', r['zero']))} | {_cell(r['fixed_gain'])} | "
            f"{_cell(r.get('fixed_gain_unclipped'))} | {_cell(r['lqg'])} | "
            f"{_cell(r.get('lqg_unclipped'))} | {_cell(r['mpc'])} | "
            f"{d['value']:+.2g} [{d['ci_low']:+.2g}, {d['ci_high']:+.2g}] | "
            f"{_cell(r['lower_bound'])} | {_cell(r['dual_bound'])} | {_gap_cell(r)} | "
            f"{r['best_reference']} | "
            f"{r['top']['what']} ({r['top']['cost']:.2f}) | "
            f"{r['score_range']['value']:.3g} [{r['score_range']['ci_low']:.3g}, "
            f"{r['score_range']['ci_high']:.3g}] | {'yes' if r['scored'] else 'no'} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Compute every row, write the JSON and the Markdown."""
    argv = sys.argv[1:] if argv is None else argv
    args = parse_args(Args, argv)
    require(
        args.max_episodes >= args.episodes,
        "--max-episodes",
        f"must be >= --episodes ({args.episodes}), got {args.max_episodes}",
    )
    scenarios = scenario_arguments(args.scenarios)
    for sc in scenarios:  # the agents' rollouts and the two linear laws' controls
        need = rollout_bytes(sc, args.max_episodes, len(AGENTS) + 2)
        require_memory(need, "--max-episodes", f"{args.max_episodes} episodes of {sc.name!r}")
    if given_path(args.table) is not None:  # checked first: a refusal leaves nothing behind
        output_folder(args.table.parent, "--table", own=False)
    out_dir = output_folder(args.out_dir)
    t0 = time.perf_counter()
    rows = {}
    for sc in track(scenarios, "reference costs", "scenario"):
        row = scenario_row(sc, args.episodes, args.seed)
        rel = row["score_range"]["relative_half_width"]
        rel = np.inf if rel is None else rel
        # the half-width falls as 1/√E: aim at 80 % of the limit
        needed = int(np.ceil(args.episodes * (rel / (0.8 * MAX_RANGE_HALF_WIDTH)) ** 2))
        if not row["scored"] and args.episodes < needed <= args.max_episodes:
            row = scenario_row(sc, needed, args.seed)
        # the row as the file will hold it (series rounded), with its digest
        final = rounded(row)
        rows[sc.name] = {**final, "digest": row_digest(final)}
    table = {
        "schema": SCHEMA,
        "episodes": args.episodes,
        "seed": args.seed,
        "wall_s": time.perf_counter() - t0,
        "scenarios": rows,
    }
    json_path = given_path(args.table) or out_dir / "reference_costs.json"
    write_json(json_path, table)
    print(f"wrote {json_path}")
    md = markdown(table, shlex.join(["python", "eval/reference_costs.py", *argv]))
    atomic_write_text(out_dir / "reference_costs.md", md + "\n")
    print(md)
    mark_complete(out_dir)
    print(f"wrote {out_dir}/reference_costs.md in {table['wall_s']:.0f} s")
    return table


if __name__ == "__main__":
    run_script(lambda: main())
