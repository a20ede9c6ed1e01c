"""Heading and latitude sweeps of the paper's closed loop, and the urban σ_γ history.

For each heading (a coarse grid plus a fine one around 0 and 180 deg, where the paper reports
that the error reaches about 0.5 deg because V_E and with it the term −V_E γ in y2 vanish) and
each latitude, the scenario's vehicle is set to it, the ``fixed-gain`` agent (the paper's law,
:func:`agents.make_agent`) runs ``--episodes`` seeded episodes through
:func:`dg_env.evaluation.rollout`, and the metric is the paper's: the RMS of the true γ over the
last 50 s of each episode, averaged over episodes (with a 95 % normal interval), beside the
filter's own σ_γ at the end of the run.

Writes to ``--out-dir`` (default ``docs/sweeps/``): ``sweep.png`` (heading error against
heading and against latitude), ``urban_sigma_gamma.png`` (σ_γ over time, ``urban`` against the
straight ``paper`` run) and ``sweep.json`` (every number plotted). The plotting code is in this
script (:func:`plot_sweeps`, :func:`plot_sigma_gamma`), not in ``eval/plots.py``.

Usage: ``python eval/sweep.py --episodes 64 --seed 0`` (``--help`` for all options).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np

from agents import make_agent
from dg_env.cli import parse_args
from dg_env.config import load_scenario
from dg_env.evaluation import LAST_WINDOW_S, rollout
from dg_env.params import DEG, Scenario
from dg_env.simulator import scenario_core

matplotlib.use("Agg")
import matplotlib.pyplot as plt

FINE_OFFSETS_DEG = (-4.0, -2.0, -1.0, -0.5, -0.25, 0.0, 0.25, 0.5, 1.0, 2.0, 4.0)
"""Headings around 0 and 180 deg where the paper's degradation sits."""


@dataclass
class Args:
    scenario: str = "paper"
    """scenario swept (its vehicle heading, then its latitude, is replaced)"""
    agent: str = "fixed-gain"
    """agent run at each point (agents.make_agent name)"""
    episodes: int = 64
    """seeded episodes per point (the same seeds at every point)"""
    seed: int = 0
    """seed of episode 0; episode i uses seed + i"""
    heading_step_deg: float = 15.0
    """step of the coarse heading grid over [0, 360)"""
    latitudes_deg: tuple[float, ...] = (0, 10, 20, 30, 40, 50, 60, 70, 75, 80, 85)
    """latitudes of the latitude sweep (|φ| < 89)"""
    out_dir: Path = Path("docs/sweeps")
    """folder for sweep.png, urban_sigma_gamma.png and sweep.json"""


def with_vehicle(scenario: Scenario, **changes: float) -> Scenario:
    """The scenario with vehicle fields replaced (``heading_rad``, ``latitude_rad``)."""
    return scenario.replace(vehicle=dataclasses.replace(scenario.vehicle, **changes))


def heading_grid(step_deg: float) -> np.ndarray:
    """Coarse grid over [0, 360) plus the fine offsets around 0 and 180 deg, sorted."""
    coarse = np.arange(0.0, 360.0, step_deg)
    fine = np.concatenate([np.mod(FINE_OFFSETS_DEG, 360.0), 180.0 + np.array(FINE_OFFSETS_DEG)])
    return np.unique(np.round(np.concatenate([coarse, fine]), 6))


def point(args: Args, scenario: Scenario) -> dict[str, float]:
    """Mean over episodes of the RMS true γ over the last 50 s [arcmin], its 95 % half-width,
    and the filter's σ_γ at the end [arcmin]."""
    r = rollout(make_agent(args.agent, scenario), scenario, args.episodes, args.seed)
    tail = round(LAST_WINDOW_S / r.dt_s)
    # per episode: RMS of γ over the last 50 s (NaN after a divergence: such episodes count as
    # diverged and are excluded from the mean, and counted)
    rms = np.sqrt(np.mean(r.gamma_arcmin[:, -tail:] ** 2, axis=1))
    ok = np.isfinite(rms)
    half = 1.96 * rms[ok].std(ddof=1) / np.sqrt(ok.sum()) if ok.sum() > 1 else float("nan")
    sigma = scenario_core(scenario).sigma_info[-1, 1]
    return {
        "gamma_rms_arcmin": float(rms[ok].mean()) if ok.any() else float("nan"),
        "ci95_arcmin": float(half),
        "sigma_gamma_arcmin": float(sigma),
        "diverged": int((~ok).sum()),
    }


def plot_sweeps(results: dict[str, Any], path: Path) -> None:
    """Two panels: heading error against heading, and against latitude (log scale)."""
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    for ax, key, xlabel in (
        (axes[0], "heading", "heading ψ [deg]"),
        (axes[1], "latitude", "latitude φ [deg]"),
    ):
        rows = results[key]
        x = np.array([row["x_deg"] for row in rows])
        y = np.array([row["gamma_rms_arcmin"] for row in rows])
        ci = np.array([row["ci95_arcmin"] for row in rows])
        sig = np.array([row["sigma_gamma_arcmin"] for row in rows])
        ax.errorbar(x, y, yerr=ci, fmt="o-", ms=3, label=f"{results['agent']}: RMS γ, last 50 s")
        ax.plot(x, sig, "--", label="filter σ_γ at the end")
        ax.set_yscale("log")
        ax.set_xlabel(xlabel)
        ax.set_ylabel("heading error [arcmin]")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].axhline(30.0, color="grey", lw=0.8, ls=":", label="0.5 deg (paper, ψ ≈ 0/180 ± 1)")
    axes[0].set_xticks(np.arange(0, 361, 45))
    axes[0].set_title(f"{results['scenario']}: heading sweep at φ = {results['latitude_deg']} deg")
    axes[1].set_title(f"{results['scenario']}: latitude sweep at ψ = {results['heading_deg']} deg")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_sigma_gamma(curves: dict[str, list[float]], dt_s: float, path: Path) -> None:
    """σ_γ against time for each named scenario."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for name, sigma in curves.items():
        ax.plot(np.arange(len(sigma)) * dt_s, sigma, label=name)
    ax.set_yscale("log")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("filter σ_γ [arcmin]")
    ax.set_title("Turns make γ observable: urban against the straight paper run")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(args: Args) -> dict[str, Any]:
    """Run both sweeps and the σ_γ comparison; write the figures and the JSON."""
    base = load_scenario(args.scenario)
    results: dict[str, Any] = {
        "scenario": base.name,
        "agent": args.agent,
        "episodes": args.episodes,
        "seed": args.seed,
        "latitude_deg": round(base.vehicle.latitude_rad / DEG, 6),
        "heading_deg": round(base.vehicle.heading_rad / DEG, 6),
        "heading": [],
        "latitude": [],
    }
    for h in heading_grid(args.heading_step_deg):
        row = point(args, with_vehicle(base, heading_rad=float(h) * DEG))
        results["heading"].append({"x_deg": float(h), **row})
    for lat in args.latitudes_deg:
        row = point(args, with_vehicle(base, latitude_rad=float(lat) * DEG))
        results["latitude"].append({"x_deg": float(lat), **row})
    curves = {
        name: scenario_core(load_scenario(name)).sigma_info[:, 1].tolist()
        for name in ("paper", "urban")
    }
    results["sigma_gamma_arcmin"] = curves
    args.out_dir.mkdir(parents=True, exist_ok=True)
    plot_sweeps(results, args.out_dir / "sweep.png")
    plot_sigma_gamma(curves, base.episode.dt_s, args.out_dir / "urban_sigma_gamma.png")
    (args.out_dir / "sweep.json").write_text(json.dumps(results, indent=1))
    for key in ("heading", "latitude"):
        worst = max(results[key], key=lambda r: r["gamma_rms_arcmin"])
        best = min(results[key], key=lambda r: r["gamma_rms_arcmin"])
        print(
            f"{key}: RMS γ from {best['gamma_rms_arcmin']:.2f} arcmin ({best['x_deg']} deg) to "
            f"{worst['gamma_rms_arcmin']:.2f} arcmin ({worst['x_deg']} deg)"
        )
    print(f"wrote {args.out_dir / 'sweep.png'}, urban_sigma_gamma.png, sweep.json")
    return results


if __name__ == "__main__":
    main(parse_args(Args))
