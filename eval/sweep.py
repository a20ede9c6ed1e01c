"""Heading and latitude sweeps of the paper's closed loop, and the urban σ_γ history.

For each heading (a coarse grid plus a fine one around 0 and 180 deg, where the paper reports
that the error reaches about 0.5 deg because V_E and with it the term −V_E γ in y2 vanish) and
each latitude, the scenario's vehicle is set to it, the ``fixed-gain`` agent (the paper's law,
:func:`dg_env.agents.make_agent`) runs ``--episodes`` seeded episodes through
:func:`dg_env.analysis.rollout.rollout`, and two metrics are taken per episode: the RMS of the true
γ
over the last 50 s (:func:`last_window_rms`, plotted) and the paper's metric, |mean γ| over
the same window (:func:`dg_env.analysis.metrics.paper_metric`); each is averaged over episodes
with
a 95 % normal interval (:func:`dg_env.analysis.statistics.mean_ci`), beside the filter's own σ_γ at
the
end of the run.

Writes to ``--out-dir`` (default ``runs/sweep/<time>/``; ``docs/sweeps/`` through
``tools/regenerate_docs.py``): ``sweep.png`` (heading error against
heading and against latitude), ``urban_sigma_gamma.png`` (σ_γ over time, ``urban`` against the
straight ``paper`` run) and ``sweep.json`` (every number plotted). The figures are drawn by
:func:`dg_env.analysis.plots.plot_sweeps` and :func:`dg_env.analysis.plots.plot_sigma_gamma`.

Usage: ``python eval/sweep.py --episodes 64 --seed 0`` (``--help`` for all options).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dg_env.agents import AGENT_NAMES, is_agent_name, make_agent
from dg_env.analysis.metrics import last_window_steps, paper_metric
from dg_env.analysis.plots import plot_sigma_gamma, plot_sweeps
from dg_env.analysis.rollout import rollout
from dg_env.analysis.statistics import mean_ci
from dg_env.cli import (
    mark_complete,
    output_folder,
    parse_args,
    require,
    run_script,
    scenario_argument,
)
from dg_env.files.generated import write_json
from dg_env.params import DEG, MAX_LATITUDE_DEG, Scenario
from dg_env.physics.model import StateIndex
from dg_env.scenarios import load_scenario
from dg_env.sim.plan import compile_scenario

FINE_OFFSETS_DEG = (-4.0, -2.0, -1.0, -0.5, -0.25, 0.0, 0.25, 0.5, 1.0, 2.0, 4.0)
"""Headings around 0 and 180 deg where the paper's degradation sits."""


@dataclass
class Args:
    """Heading and latitude sweeps of the paper's closed loop, and the urban σ_γ history."""

    scenario: str = "paper"
    """scenario swept (its vehicle heading, then its latitude, is replaced)"""
    agent: str = "fixed-gain"
    """agent run at each point (dg_env.agents.make_agent name)"""
    episodes: int = field(default=64, metadata={"lo": 2, "hi": 100_000})
    """seeded episodes per point (the same seeds at every point)"""
    seed: int = field(default=0, metadata={"lo": 0})
    """seed of episode 0; episode i uses seed + i"""
    heading_step_deg: float = field(default=15.0, metadata={"lo": 0.5, "hi": 360.0})
    """step of the coarse heading grid over [0, 360)"""
    latitudes_deg: tuple[float, ...] = field(
        default=(0, 10, 20, 30, 40, 50, 60, 70, 75, 80, 85),
        metadata={"lo": -MAX_LATITUDE_DEG, "hi": MAX_LATITUDE_DEG},
    )
    """latitudes of the latitude sweep (|φ| < 89)"""
    out_dir: Path = Path("runs/sweep/{time}")
    """folder for sweep.png, urban_sigma_gamma.png and sweep.json"""


def with_vehicle(scenario: Scenario, **changes: float) -> Scenario:
    """The scenario with vehicle fields replaced (``heading_rad``, ``latitude_rad``)."""
    return scenario.replace(vehicle=dataclasses.replace(scenario.vehicle, **changes))


def heading_grid(step_deg: float) -> np.ndarray:
    """Coarse grid over [0, 360) plus the fine offsets around 0 and 180 deg, sorted."""
    coarse = np.arange(0.0, 360.0, step_deg)
    fine = np.concatenate([np.mod(FINE_OFFSETS_DEG, 360.0), 180.0 + np.array(FINE_OFFSETS_DEG)])
    return np.unique(np.round(np.concatenate([coarse, fine]), 6))


def last_window_rms(gamma: NDArray[np.float64], dt_s: float) -> NDArray[np.float64]:
    """(E,) RMS of γ (E, T) over the last 50 s of each episode; NaN for a diverged episode."""
    n = last_window_steps(dt_s)
    # √(mean of γ² over the window)
    return np.sqrt(np.mean(gamma[:, -n:] ** 2, axis=1))


def point(args: Args, scenario: Scenario) -> dict[str, float]:
    """Means over episodes of the last-50-s RMS γ [arcmin] (with its 95 % half-width) and of
    the paper's metric [arcmin], the filter's σ_γ at the end [arcmin], and the divergences."""
    r = rollout(make_agent(args.agent, scenario), scenario, args.episodes, args.seed)
    # NaN after a divergence: such episodes are excluded from the means, and counted
    rms = last_window_rms(r.gamma_arcmin, r.dt_s)
    ok = np.isfinite(rms)
    m = mean_ci(rms[ok]) if ok.any() else None
    metric = paper_metric(r.gamma_arcmin, r.dt_s)
    sigma = compile_scenario(scenario).sigma_arcmin[-1, StateIndex.GAMMA]
    return {
        "gamma_rms_arcmin": m.value if m is not None else float("nan"),
        "ci95_arcmin": m.half_width if m is not None else float("nan"),
        "paper_metric_arcmin": float(metric[ok].mean()) if ok.any() else float("nan"),
        "sigma_gamma_arcmin": float(sigma),
        "diverged": int((~ok).sum()),
    }


def main(args: Args) -> dict[str, Any]:
    """Run both sweeps and the σ_γ comparison; write the figures and the JSON."""
    base = scenario_argument(args.scenario)
    require(
        is_agent_name(args.agent),
        "--agent",
        f"unknown agent {args.agent!r}; valid agents: {', '.join(AGENT_NAMES)}",
    )
    out_dir = output_folder(args.out_dir)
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
        name: compile_scenario(load_scenario(name)).sigma_arcmin[:, StateIndex.GAMMA].tolist()
        for name in ("paper", "urban")
    }
    results["sigma_gamma_arcmin"] = curves
    plot_sweeps(results, out_dir / "sweep.png")
    plot_sigma_gamma(curves, base.episode.dt_s, out_dir / "urban_sigma_gamma.png")
    write_json(out_dir / "sweep.json", results)
    for key in ("heading", "latitude"):
        worst = max(results[key], key=lambda r: r["gamma_rms_arcmin"])
        best = min(results[key], key=lambda r: r["gamma_rms_arcmin"])
        print(
            f"{key}: RMS γ from {best['gamma_rms_arcmin']:.2f} arcmin ({best['x_deg']} deg) to "
            f"{worst['gamma_rms_arcmin']:.2f} arcmin ({worst['x_deg']} deg)"
        )
    mark_complete(out_dir)
    print(f"wrote {out_dir / 'sweep.png'}, urban_sigma_gamma.png, sweep.json")
    return results


if __name__ == "__main__":
    run_script(lambda: main(parse_args(Args)))
