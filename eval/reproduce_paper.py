"""Reproduce the paper's results: a seeded Monte Carlo of its closed loop, figures and a table.

The paper's correction law (:class:`dg_env.agents.fixed_gain.FixedGainAgent`'s ``control``: feedback
of the Kalman estimates, u = [k1 β̂, k2 γ̂, k3 δV̂_N] with k = (−0.2, −0.2, −0.1) 1/s; the
improved variant also feeds the estimated systematic Z drift forward, u_z = k2 γ̂ − ω̂_z^s) runs
on every scenario of the table through :func:`dg_env.analysis.rollout.closed_loop` (one batch, no
loop over runs). Heading results are the paper's metric, |γ averaged over the last 50 s|
(:func:`dg_env.analysis.metrics.paper_metric`), with 95 % normal intervals
(:func:`dg_env.analysis.statistics.mean_ci`); the paper's values come from ``--paper-values``.

Writes to ``--out-dir`` (default ``runs/reproduce/<time>/``; ``docs/paper/`` through
``tools/regenerate_docs.py``): ``fig4.png`` (γ, β, δV_N against time),
``fig5.png`` (the six instrument-error estimates against truth, one run, 0–200 s),
``reproduction.json`` (per result: ours, the paper's, the criterion, agreement and the numbers
behind them; the rows are :mod:`dg_env.analysis.paper_rows`') and ``reproduction.md`` (the
same as a table). What the numbers mean is written by hand in ``docs/paper/README.md``.

Usage: ``python eval/reproduce_paper.py --runs 1000 --seed 0`` (``--help`` for all options).
"""

from __future__ import annotations

import platform
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from dg_env.agents.fixed_gain import PAPER_GAINS_PER_S, FixedGainAgent
from dg_env.analysis.paper_rows import (
    JOBS,
    drift_row,
    heading_error_row,
    near_pole_heading_row,
    observability_row,
    omega_x_row,
    z_compensation_row,
)
from dg_env.analysis.plots import plot_error_histories, plot_estimates_vs_truth
from dg_env.analysis.rollout import ClosedLoopRun, closed_loop, rollout_bytes
from dg_env.cli import mark_complete, output_folder, parse_args, require, require_memory, run_script
from dg_env.files.atomic import atomic_write_text
from dg_env.files.generated import write_json
from dg_env.params import Scenario
from dg_env.physics.model import STATE_SYMBOLS, StateIndex
from dg_env.progress import track
from dg_env.scenarios import load_scenario
from dg_env.task.spaces import OBS_STATE_SCALE, OBS_STATE_UNITS

ROOT = Path(__file__).resolve().parent.parent
"""The repository (the paper's reported values are a file of its docs/)."""

SCHEMA_VERSION = 2
"""2: rows carry no prose ``explanation`` (docs/paper/README.md has it); more numbers in data."""
PAPER_NUMBERS = {
    "heading_error": ("value_arcmin", "legend_gamust_arcmin"),
    "observability": ("rank", "states"),
    "heading_1deg": ("value_arcmin",),
    "heading_179deg": ("value_arcmin",),
    "z_compensation": ("value_arcmin",),
    "drift_2dph": ("value_arcmin",),
    "omega_x_estimate": ("value_dph", "truth_dph"),
}
"""Rows of the table, in order, and the numbers each reads from the paper-values file."""


@dataclass
class Args:
    """Reproduce the paper's results with a seeded Monte Carlo of its closed loop."""

    runs: int = field(default=1000, metadata={"lo": 2})
    """Monte Carlo runs per scenario (all advanced together as one batch)"""
    seed: int = field(default=0, metadata={"lo": 0})
    """root seed; run i of every scenario uses child i of numpy's SeedSequence(seed)"""
    out_dir: Path = Path("runs/reproduce/{time}")
    """folder for fig4.png, fig5.png, reproduction.md and reproduction.json"""
    gains: tuple[float, ...] = PAPER_GAINS_PER_S
    """feedback gains k1 k2 k3 [1/s] on the estimates of β, γ, δV_N"""
    paper_values: Path = ROOT / "docs" / "paper" / "paper_values.yaml"
    """the paper's reported results (YAML) the table compares against"""


def load_paper_values(path: Path) -> dict[str, dict[str, Any]]:
    """The paper's results from ``path``: every row of :data:`PAPER_NUMBERS`, strictly.

    Raises
    ------
    ValueError
        On a missing or unknown result or key, a missing ``claim``/``paper`` text or a
        non-number, naming the key and the file.
    """
    raw = yaml.safe_load(path.read_text())
    if not isinstance(raw, dict) or set(raw) != set(PAPER_NUMBERS):
        got = sorted(raw) if isinstance(raw, dict) else type(raw).__name__
        raise ValueError(f"{path}: expected the results {sorted(PAPER_NUMBERS)}, got {got}")
    out: dict[str, dict[str, Any]] = {}
    for row_id, numbers in PAPER_NUMBERS.items():
        entry = raw[row_id]
        if not isinstance(entry, dict):
            raise ValueError(f"{path}: {row_id} must be a mapping of its values")
        unknown = sorted(set(entry) - {"claim", "paper", "source", *numbers})
        if unknown:
            raise ValueError(f"{path}: {row_id}: unknown keys {unknown}")
        for key in ("claim", "paper"):
            if not isinstance(entry.get(key), str):
                raise ValueError(f"{path}: {row_id}.{key} must be a string")
        out[row_id] = dict(entry)
        for key in numbers:
            try:  # PyYAML reads 1e5 as a string: coerce
                out[row_id][key] = float(entry[key])
            except (KeyError, TypeError, ValueError) as exc:
                raise ValueError(f"{path}: {row_id}.{key} must be a number") from exc
    return out


def run_paper_closed_loop(
    scenario: str | Scenario,
    zcomp: bool = False,
    runs: int = 1000,
    seed: int = 0,
    gains: tuple[float, ...] = PAPER_GAINS_PER_S,
) -> ClosedLoopRun:
    """``runs`` seeded episodes of the paper's law on ``scenario`` (:func:`closed_loop`)."""
    if len(gains) != 3:
        raise ValueError(f"gains must be 3 values k1 k2 k3, got {gains}")
    sc = load_scenario(scenario)
    law = FixedGainAgent(sc.limits, (gains[0], gains[1], gains[2]), z_compensation=zcomp)
    return closed_loop(sc, law.control, runs, seed)


def build_results(args: Args) -> tuple[dict[str, Any], dict[str, ClosedLoopRun]]:
    """Run every scenario of the table and assemble the JSON document."""
    paper = load_paper_values(args.paper_values)
    runs: dict[str, ClosedLoopRun] = {}
    for key, (name, zcomp) in track(JOBS.items(), "Monte Carlo", "scenario"):
        runs[key] = run_paper_closed_loop(name, zcomp, args.runs, args.seed, args.gains)
    rows = [
        heading_error_row(runs, paper),
        observability_row(runs, paper),
        near_pole_heading_row("heading_1deg", runs, paper),
        near_pole_heading_row("heading_179deg", runs, paper),
        z_compensation_row(runs, paper, args.gains[1]),
        drift_row(runs, paper),
        omega_x_row(runs, paper),
    ]
    doc = {
        "schema_version": SCHEMA_VERSION,
        "args": {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(args).items()},
        "versions": {"python": platform.python_version(), "numpy": np.__version__},
        "rows": rows,
    }
    return doc, runs


def write_markdown(doc: dict[str, Any], path: Path) -> None:
    """The rows as a table under a one-line header naming the command and the sources."""
    a = doc["args"]
    lines = [
        "# Reproduction of the paper's results",
        "",
        f"Generated by `python eval/reproduce_paper.py --runs {a['runs']} --seed {a['seed']}` "
        f"(gains k = {tuple(a['gains'])} 1/s; paper values: `{a['paper_values']}`; figures: "
        "[fig4.png](fig4.png), [fig5.png](fig5.png); what it means: [README.md](README.md)).",
        "",
        f"| result | paper | ours (mean [95 % CI], {a['runs']} runs) | filter σ at the end | "
        "criterion | agrees |",
        "|---|---|---|---|---|---|",
    ]
    for r in doc["rows"]:
        cells = [r["claim"], r["paper"], r["ours"], r["filter_sigma"], r["criterion"]]
        cells.append("yes" if r["agrees"] else "**no**")
        lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    atomic_write_text(path, "\n".join(lines) + "\n")


def write_figures(runs: dict[str, ClosedLoopRun], out_dir: Path) -> None:
    r = runs["paper"]
    idx = [StateIndex.GAMMA, StateIndex.BETA, StateIndex.DV_N]
    scale = OBS_STATE_SCALE[idx]
    plot_error_histories(
        r.t_s,
        r.x[:, :, idx] * scale,
        r.sigma[:, idx] * scale,
        [f"{STATE_SYMBOLS[i]} [{OBS_STATE_UNITS[i]}]" for i in idx],
        out_dir / "fig4.png",
        title=f"Paper closed loop (Fig. 4), {r.x.shape[1]} runs",
    )
    six = [
        StateIndex.OMEGA_X_S,
        StateIndex.OMEGA_X_R,
        StateIndex.OMEGA_Z_S,
        StateIndex.OMEGA_Z_R,
        StateIndex.DA_S,
        StateIndex.DA_R,
    ]
    units = OBS_STATE_SCALE[six]
    window = r.t_s <= 200.0
    plot_estimates_vs_truth(
        r.t_s[window],
        r.x[window, 0][:, six] * units,
        r.x_hat[window, 0][:, six] * units,
        r.sigma[window][:, six] * units,
        [f"{STATE_SYMBOLS[i]} [{OBS_STATE_UNITS[i]}]" for i in six],
        out_dir / "fig5.png",
        title="Instrument-error estimates vs truth, run 0 (Fig. 5)",
    )


CLOSED_LOOP_FLOATS_PER_STEP = 9 + 9 + 3
"""Floats :class:`dg_env.analysis.rollout.ClosedLoopRun` records per run and step (x, x̂, u)."""


def main(args: Args) -> dict[str, Any]:
    start = time.perf_counter()
    require(len(args.gains) == 3, "--gains", f"give 3 values k1 k2 k3, got {len(args.gains)}")
    require(args.paper_values.is_file(), "--paper-values", f"{args.paper_values} does not exist")
    sc = load_scenario("paper")
    records = args.runs * (sc.n_steps + 1) * CLOSED_LOOP_FLOATS_PER_STEP * 8
    need = len(JOBS) * (records + rollout_bytes(sc, args.runs, agents=0))  # every job's runs kept
    require_memory(need, "--runs", f"{args.runs} runs of {len(JOBS)} scenarios")
    out_dir = output_folder(args.out_dir)
    doc, runs = build_results(args)
    write_figures(runs, out_dir)
    write_json(out_dir / "reproduction.json", doc)
    write_markdown(doc, out_dir / "reproduction.md")
    mark_complete(out_dir)
    print(f"wrote {out_dir} in {time.perf_counter() - start:.1f} s", file=sys.stderr)
    for r in doc["rows"]:
        print(f"{r['id']:>18}: paper {r['paper']}; ours {r['ours']}")
    return doc


if __name__ == "__main__":
    run_script(lambda: main(parse_args(Args)))
