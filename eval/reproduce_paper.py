"""Reproduce the paper's results: a seeded Monte Carlo of its closed loop, figures and a table.

The paper's correction law (:class:`dg_env.agents.fixed_gain.FixedGainAgent`'s ``control``: feedback
of the Kalman estimates, u = [k1 β̂, k2 γ̂, k3 δV̂_N] with k = (−0.2, −0.2, −0.1) 1/s; the
improved variant also feeds the estimated systematic Z drift forward, u_z = k2 γ̂ − ω̂_z^s) runs
on every scenario of the table through :func:`dg_env.analysis.rollout.closed_loop` (one batch, no
loop over runs). Heading results are the paper's metric, |γ averaged over the last 50 s|
(:func:`dg_env.analysis.evaluation.paper_metric`), with 95 % normal intervals
(:func:`dg_env.analysis.statistics.mean_ci`); the paper's values come from ``--paper-values``.

Writes to ``--out-dir`` (default ``runs/reproduce/<time>/``; ``docs/paper/`` through
``tools/regenerate_docs.py``): ``fig4.png`` (γ, β, δV_N against time),
``fig5.png`` (the six instrument-error estimates against truth, one run, 0–200 s),
``reproduction.json`` (per result: ours, the paper's, the criterion, agreement and the numbers
behind them) and ``reproduction.md`` (the same as a table). What the numbers mean is written
by hand in ``docs/paper/README.md``.

Usage: ``python eval/reproduce_paper.py --runs 1000 --seed 0`` (``--help`` for all options).
"""

from __future__ import annotations

import json
import platform
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray

from dg_env.agents.fixed_gain import PAPER_GAINS_PER_S, FixedGainAgent
from dg_env.analysis.evaluation import paper_metric
from dg_env.analysis.observability import gramian_report, prior_floor, rank_report
from dg_env.analysis.plots import plot_error_histories, plot_estimates_vs_truth
from dg_env.analysis.rollout import ClosedLoopRun, closed_loop, rollout_bytes
from dg_env.analysis.statistics import mean_ci
from dg_env.cli import output_folder, parse_args, require, require_memory
from dg_env.params import ARCMIN, DEG_PER_H, Scenario
from dg_env.physics.kinematics import velocity_components
from dg_env.physics.model import (
    STATE_SYMBOLS,
    StateIndex,
    continuous_model,
    heading_coupling_rate,
)
from dg_env.progress import track
from dg_env.scenarios.loader import load_scenario
from dg_env.sim.plan import compile_scenario
from dg_env.task.observation import tilt_heading_sigma_arcmin
from dg_env.task.spaces import OBS_STATE_SCALE, OBS_STATE_UNITS

Array = NDArray[np.float64]

ROOT = Path(__file__).resolve().parent.parent
"""The repository (the paper's reported values are a file of its docs/)."""

SCHEMA_VERSION = 2
"""2: rows carry no prose ``explanation`` (docs/paper/README.md has it); more numbers in data."""
ROW_KEYS = ("id", "claim", "paper", "ours", "filter_sigma", "criterion", "agrees", "data")
"""Keys of every row of reproduction.json."""
JOBS = {
    "paper": ("paper", False),
    "paper_zcomp": ("paper", True),
    "heading_1deg": ("paper-heading-1deg", False),
    "heading_179deg": ("paper-heading-179deg", False),
    "drift_2dph": ("paper-drift-2dph", False),
}
"""Closed loops run: key → (scenario, Z-drift compensation)."""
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
APPROX_TOLERANCE = 0.5
"""The paper's "about X" results agree when |ours / X − 1| ≤ this."""
APPROX_CRITERION = "our mean within ±50 % of the paper's approximate value"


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


def run_metric(run: ClosedLoopRun) -> Array:
    """(N,) each run's paper metric [rad]: |true γ averaged over the last 50 s|."""
    # γ after each step, (N, T)
    return paper_metric(run.x[1:, :, StateIndex.GAMMA].T, run.t_s[1] - run.t_s[0])


def heading_summary(run: ClosedLoopRun, paper_arcmin: float) -> dict[str, Any]:
    """The paper's metric across runs, in arcmin, against the paper's value."""
    g = run_metric(run) / ARCMIN
    m = mean_ci(g)
    return {
        "mean_arcmin": m.value,
        "ci95_arcmin": [m.lo, m.hi],
        "median_arcmin": float(np.median(g)),
        "rms_arcmin": float(np.sqrt(np.mean(g**2))),
        "filter_sigma_arcmin": float(tilt_heading_sigma_arcmin(run.sigma)[-1, StateIndex.GAMMA]),
        "paper_value_percentile": float(100.0 * np.mean(g <= paper_arcmin)),
    }


def heading_prior_floor_arcmin(scenario: str) -> float:
    """The γ σ left when everything observable is known: set by the prior along v1 [arcmin]."""
    sc = load_scenario(scenario)
    cm = continuous_model(sc)
    rr = rank_report(cm.A, cm.H)
    floor = prior_floor(compile_scenario(sc).law.P0, rr.null_basis)
    return float(np.sqrt(floor[StateIndex.GAMMA, StateIndex.GAMMA]) / ARCMIN)


def fmt_ci(d: dict[str, Any], unit: str, scale: float = 1.0) -> str:
    lo, hi = d["ci95_arcmin"]
    return f"{d['mean_arcmin'] * scale:.3g} {unit} [{lo * scale:.3g}, {hi * scale:.3g}]"


def row(
    row_id: str,
    paper: dict[str, dict[str, Any]],
    ours: str,
    filter_sigma: str,
    criterion: str,
    agrees: bool,
    data: dict[str, Any],
) -> dict[str, Any]:
    """One row of reproduction.json; claim and paper value from the paper-values file."""
    values = (row_id, paper[row_id]["claim"], paper[row_id]["paper"], ours, filter_sigma)
    return dict(zip(ROW_KEYS, (*values, criterion, bool(agrees), data), strict=True))


def heading_error_row(
    runs: dict[str, ClosedLoopRun], paper: dict[str, dict[str, Any]]
) -> dict[str, Any]:
    d = heading_summary(runs["paper"], paper["heading_error"]["value_arcmin"])
    return row(
        "heading_error",
        paper,
        fmt_ci(d, "arcmin"),
        f"{d['filter_sigma_arcmin']:.3g} arcmin",
        "the paper's single run lies inside the central 95 % of our runs",
        2.5 < d["paper_value_percentile"] < 97.5,
        d | {"prior_floor_arcmin": heading_prior_floor_arcmin("paper")},
    )


def observability_row(
    runs: dict[str, ClosedLoopRun], paper: dict[str, dict[str, Any]]
) -> dict[str, Any]:
    sc = load_scenario("paper")
    cm = continuous_model(sc)
    rr = rank_report(cm.A, cm.H)
    gram = gramian_report(sc)
    # information of the Gramian direction that is mostly ω_z^s
    wz_info = float(gram.information[np.argmax(np.abs(gram.directions[:, StateIndex.OMEGA_Z_S]))])
    wz_sigma = float(runs["paper"].sigma[-1, StateIndex.OMEGA_Z_S] / DEG_PER_H)
    wz_prior = sc.instrument.gyro_z.systematic / DEG_PER_H
    return row(
        "observability",
        paper,
        f"float rank {rr.float_rank}, exact rank {rr.exact_rank}; Gramian over 300 s: "
        f"rank {gram.rank}, {len(gram.weak)} directions below the prior's information",
        f"σ(ω_z^s) at 300 s = {wz_sigma:.3g} deg/h (prior {wz_prior:.3g})",
        "same floating-point rank",
        rr.float_rank == paper["observability"]["rank"],
        {
            "float_rank": rr.float_rank,
            "exact_rank": rr.exact_rank,
            "gramian_rank": gram.rank,
            "gramian_information": gram.information.tolist(),
            "gramian_weak_directions": len(gram.weak),
            "omega_z_s_information": wz_info,
            "omega_z_s_filter_sigma_end_dph": wz_sigma,
            "omega_z_s_prior_dph": wz_prior,
        },
    )


def near_pole_heading_row(
    row_id: str, runs: dict[str, ClosedLoopRun], paper: dict[str, dict[str, Any]]
) -> dict[str, Any]:
    """Headings 0 ± 1 and 180 ± 1 deg: ``row_id`` is ``heading_1deg`` or ``heading_179deg``."""
    target = paper[row_id]["value_arcmin"]
    d = heading_summary(runs[row_id], target)
    vehicle = load_scenario(JOBS[row_id][0]).vehicle
    v_east = float(velocity_components(vehicle.speed_mps, vehicle.heading_rad).east_mps)
    return row(
        row_id,
        paper,
        fmt_ci(d, "deg", 1 / 60),
        f"{d['filter_sigma_arcmin'] / 60:.3g} deg",
        APPROX_CRITERION,
        abs(d["mean_arcmin"] / target - 1.0) <= APPROX_TOLERANCE,
        d
        | {"prior_floor_arcmin": heading_prior_floor_arcmin(JOBS[row_id][0]), "v_east_mps": v_east},
    )


def z_compensation_row(
    runs: dict[str, ClosedLoopRun], paper: dict[str, dict[str, Any]], k2_per_s: float
) -> dict[str, Any]:
    target = paper["z_compensation"]["value_arcmin"]
    zc = heading_summary(runs["paper_zcomp"], target)
    # paired difference (common random numbers): zcomp − plain, per run
    diff = mean_ci((run_metric(runs["paper_zcomp"]) - run_metric(runs["paper"])) / ARCMIN)
    wz_hat_end = runs["paper"].x_hat[-1, :, StateIndex.OMEGA_Z_S] / DEG_PER_H
    wz = load_scenario("paper").instrument.gyro_z.systematic
    # largest γ offset a perfectly known constant Z drift leaves under γ̂-feedback: ω/|k2|
    bound_arcmin = wz / abs(k2_per_s) / ARCMIN
    ours = fmt_ci(zc, "arcmin") + f"; change vs. without: {diff.value:+.2g} arcmin "
    return row(
        "z_compensation",
        paper,
        ours + f"[{diff.lo:+.2g}, {diff.hi:+.2g}] (paired)",
        f"{zc['filter_sigma_arcmin']:.3g} arcmin",
        "the paper's value inside our 95 % confidence interval",
        zc["ci95_arcmin"][0] <= target <= zc["ci95_arcmin"][1],
        zc
        | {
            "paired_change_arcmin": [diff.value, diff.lo, diff.hi],
            "omega_z_s_hat_end_dph_mean": float(wz_hat_end.mean()),
            "omega_z_s_true_dph": wz / DEG_PER_H,
            "max_effect_arcmin": bound_arcmin,
        },
    )


def drift_row(runs: dict[str, ClosedLoopRun], paper: dict[str, dict[str, Any]]) -> dict[str, Any]:
    target = paper["drift_2dph"]["value_arcmin"]
    d = heading_summary(runs["drift_2dph"], target)
    sc = load_scenario(JOBS["drift_2dph"][0])
    v_east = float(velocity_components(sc.vehicle.speed_mps, sc.vehicle.heading_rad).east_mps)
    # ω′ = ω_η + V_E / R couples a constant X drift to γ (A[γ, β] = ω_η)
    omega_p = float(
        heading_coupling_rate(continuous_model(sc).A[StateIndex.GAMMA, StateIndex.BETA], v_east)
    )
    return row(
        "drift_2dph",
        paper,
        fmt_ci(d, "arcmin"),
        f"{d['filter_sigma_arcmin']:.3g} arcmin",
        APPROX_CRITERION,
        abs(d["mean_arcmin"] / target - 1.0) <= APPROX_TOLERANCE,
        d
        | {
            "prior_floor_arcmin": heading_prior_floor_arcmin(JOBS["drift_2dph"][0]),
            # σ_δV / V_E: the heading error that a δV_N of one prior σ balances in y2
            "velocity_sigma_over_v_east_arcmin": sc.initial.velocity_mps / v_east / ARCMIN,
            "omega_prime_radps": omega_p,
        },
    )


def omega_x_row(runs: dict[str, ClosedLoopRun], paper: dict[str, dict[str, Any]]) -> dict[str, Any]:
    wx_hat_end = runs["paper"].x_hat[-1, :, StateIndex.OMEGA_X_S] / DEG_PER_H
    m, sd = mean_ci(wx_hat_end), float(wx_hat_end.std(ddof=1))
    return row(
        "omega_x_estimate",
        paper,
        f"{m.value:.3g} deg/h [{m.lo:.3g}, {m.hi:.3g}]",
        f"{runs['paper'].sigma[-1, StateIndex.OMEGA_X_S] / DEG_PER_H:.3g} deg/h",
        "the paper's run within 2 run-to-run standard deviations of our mean",
        abs(paper["omega_x_estimate"]["value_dph"] - m.value) <= 2 * sd,
        {"mean_dph": float(wx_hat_end.mean()), "std_dph": sd},
    )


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
    path.write_text("\n".join(lines) + "\n")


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
    (out_dir / "reproduction.json").write_text(json.dumps(doc, indent=2) + "\n")
    write_markdown(doc, out_dir / "reproduction.md")
    print(f"wrote {out_dir} in {time.perf_counter() - start:.1f} s", file=sys.stderr)
    for r in doc["rows"]:
        print(f"{r['id']:>18}: paper {r['paper']}; ours {r['ours']}")
    return doc


if __name__ == "__main__":
    main(parse_args(Args))
