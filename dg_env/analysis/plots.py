"""Every figure of the eval/ scripts; the one module of the package that imports matplotlib.

The functions take plain arrays or the JSON-able results of the scripts (already in display
units) and write one PNG each; they know nothing of the simulator. They draw on
:class:`matplotlib.figure.Figure` directly, without pyplot, so importing this module selects no
backend and opens no window. The env's own ``render`` (:mod:`dg_env.envs.render`) is separate and
imports matplotlib lazily; the model, filter and env modules never import this one.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from numpy.typing import NDArray

from dg_env.files.atomic import atomic_write_bytes

Array = NDArray[np.float64]


def save_figure(fig: Figure, path: Path, title: str = "", dpi: int = 110) -> Path:
    """Give ``fig`` its title, lay it out and write it to ``path`` (creating the folder)."""
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()
    fig.savefig(buffer, dpi=dpi, format=path.suffix.lstrip(".") or "png")
    atomic_write_bytes(path, buffer.getvalue())  # a reader sees the old figure or the new one
    return path


def plot_error_histories(
    t_s: Array,
    truth: Array,
    filter_sigma: Array,
    labels: Sequence[str],
    path: Path,
    title: str = "",
    band: tuple[float, float] = (5.0, 95.0),
    sample: int = 0,
) -> Path:
    """One panel per quantity: Monte Carlo RMS, a percentile band, the filter's ±σ, one run.

    Parameters
    ----------
    t_s : (T,) times [s]
    truth : (T, N, q) true values of q quantities over N runs, in display units
    filter_sigma : (T, q) the filter's σ of the estimation error of each quantity
    labels : q axis labels with units
    path : PNG file to write
    band : percentiles of the runs shaded
    sample : index of the run drawn as a line
    """
    q = truth.shape[-1]
    fig = Figure(figsize=(8, 2.6 * q))
    axes = fig.subplots(q, 1, sharex=True, squeeze=False)
    lo, hi = np.percentile(truth, band, axis=1)
    rms = np.sqrt(np.mean(truth**2, axis=1))
    for j, ax in enumerate(axes[:, 0]):
        ax.fill_between(
            t_s,
            lo[:, j],
            hi[:, j],
            color="tab:blue",
            alpha=0.2,
            label=f"runs, {band[0]:g}–{band[1]:g} %",
        )
        ax.plot(t_s, rms[:, j], color="tab:blue", label=f"RMS over {truth.shape[1]} runs")
        ax.plot(t_s, filter_sigma[:, j], "k--", lw=1, label="filter ±σ")
        ax.plot(t_s, -filter_sigma[:, j], "k--", lw=1)
        ax.plot(t_s, truth[:, sample, j], color="tab:red", lw=1, label=f"run {sample}")
        ax.set_ylabel(labels[j])
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8, loc="upper right")
    axes[-1, 0].set_xlabel("time [s]")
    return save_figure(fig, path, title)


def plot_estimates_vs_truth(
    t_s: Array,
    truth: Array,
    estimate: Array,
    filter_sigma: Array,
    labels: Sequence[str],
    path: Path,
    title: str = "",
    ncols: int = 2,
) -> Path:
    """One panel per state: the truth, the estimate and the estimate ± the filter's σ (one run).

    Parameters
    ----------
    t_s : (T,) times [s]
    truth, estimate : (T, q) one run's true and estimated states, display units
    filter_sigma : (T, q) the filter's σ of each state
    labels : q panel titles with units
    path : PNG file to write
    """
    q = truth.shape[-1]
    nrows = -(-q // ncols)
    fig = Figure(figsize=(5 * ncols, 2.6 * nrows))
    axes = fig.subplots(nrows, ncols, squeeze=False)
    for j, ax in enumerate(axes.flat):
        if j >= q:
            ax.set_visible(False)
            continue
        ax.plot(t_s, truth[:, j], color="k", lw=1.5, label="truth")
        ax.plot(t_s, estimate[:, j], color="tab:orange", label="estimate")
        ax.fill_between(
            t_s,
            estimate[:, j] - filter_sigma[:, j],
            estimate[:, j] + filter_sigma[:, j],
            color="tab:orange",
            alpha=0.2,
            label="estimate ± σ",
        )
        ax.set_title(labels[j], fontsize=10)
        ax.grid(alpha=0.3)
        ax.set_xlabel("time [s]")
    axes.flat[0].legend(fontsize=8)
    return save_figure(fig, path, title)


def plot_rms_curves(results: dict[str, Any], path: Path) -> Path:
    """RMS true heading error vs time per agent, with 95% bootstrap bands; a panel per scenario.

    ``results`` is the output of :func:`dg_env.analysis.evaluation.evaluate`.
    """
    scenarios = results["scenarios"]
    # at most five panels a row: a wide single row makes the file large and the panels small
    ncols = min(5, len(scenarios))
    nrows = -(-len(scenarios) // ncols)
    fig = Figure(figsize=(5.5 * ncols, 4 * nrows))
    axes = fig.subplots(nrows, ncols, squeeze=False, sharey=False)
    for ax in axes.flat[len(scenarios) :]:
        ax.set_visible(False)
    for ax, (name, sc) in zip(axes.flat, scenarios.items(), strict=False):
        for i, (agent, c) in enumerate(sc["curves"].items()):
            ax.plot(c["t_s"], c["rms"], color=f"C{i}", label=agent)
            ax.fill_between(c["t_s"], c["lo"], c["hi"], color=f"C{i}", alpha=0.2)
        ax.set_yscale("log")
        ax.set_title(f"{name}" + (" (proven lower bound)" if sc["optimum_proven"] else ""))
        ax.set_xlabel("time [s]")
        ax.set_ylabel("RMS true heading error γ [arcmin]")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    return save_figure(
        fig, path, f"{results['episodes']} paired episodes, 95% bootstrap bands", dpi=72
    )


def plot_learning_curves(curves: dict[str, dict[str, Any]], path: Path) -> Path:
    """Evaluation return vs env steps per training run (a panel per algorithm), with the
    ``fixed-gain`` and ``lqg`` returns on the same held-out episodes as horizontal lines.

    ``curves`` maps ``<algo>-s<seed>`` to a run's ``learning_curve.json`` content.
    """
    algos = sorted({name.split("-s")[0] for name in curves})
    fig = Figure(figsize=(6 * len(algos), 4))
    axes = fig.subplots(1, len(algos), squeeze=False)
    for ax, algo in zip(axes[0], algos, strict=True):
        runs = {n: c for n, c in curves.items() if n.split("-s")[0] == algo}
        lowest = np.inf
        for i, (name, c) in enumerate(sorted(runs.items())):
            pts = c["points"]
            t = [p["timesteps"] for p in pts]
            ret = np.array([p["return"] for p in pts])
            # paired with fixed-gain on the same episodes: the uncertainty that matters here
            se = np.array([p["minus_fixed_gain_se"] for p in pts])
            ax.plot(t, ret, color=f"C{i}", marker=".", label=name)
            ax.fill_between(t, ret - 1.96 * se, ret + 1.96 * se, color=f"C{i}", alpha=0.15)
            lowest = min(lowest, float(ret[1:].min())) if len(ret) > 1 else lowest
        first = next(iter(runs.values()))["points"][0]
        fixed, lqg = first["fixed_gain_return"], first["lqg_return"]
        ax.axhline(fixed, color="k", ls="--", label="fixed-gain (paper)")
        ax.axhline(lqg, color="k", ls=":", label="lqg (optimum)")
        # from the worst return after the first evaluation (the untrained one is off scale)
        low = min(3 * fixed - 2 * lqg, lowest - 0.05 * abs(lowest))
        ax.set_ylim(low, lqg + 0.3 * (lqg - fixed))
        ax.set_xlabel("environment steps")
        ax.set_ylabel("mean return on held-out episodes")
        ax.set_title(f"{algo} on {next(iter(runs.values()))['scenario']}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="lower right")
    return save_figure(
        fig, path, "evaluation return vs environment steps (bands: ±1.96 SE paired with fixed-gain)"
    )


def plot_sweeps(results: dict[str, Any], path: Path) -> Path:
    """Two panels: heading error against heading, and against latitude (log scale).

    ``results`` is ``eval/sweep.py``'s ``sweep.json``: each point's RMS γ over the last 50 s
    with its 95 % half-width, beside the filter's σ_γ at the end of the run.
    """
    fig = Figure(figsize=(12, 4.5))
    axes = fig.subplots(1, 2)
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
    return save_figure(fig, path, dpi=120)


def plot_sigma_gamma(
    curves: Mapping[str, Sequence[float]],
    dt_s: float,
    path: Path,
    title: str = "Turns make γ observable: urban against the straight paper run",
) -> Path:
    """The filter's σ_γ [arcmin] against time for each named curve (scenario or controller)."""
    fig = Figure(figsize=(7, 4))
    ax = fig.subplots()
    for name, sigma in curves.items():
        ax.plot(np.arange(len(sigma)) * dt_s, sigma, label=name)
    ax.set_yscale("log")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("filter σ_γ [arcmin]")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    return save_figure(fig, path, dpi=120)


def plot_weave_plans(
    series: Mapping[str, Mapping[str, Sequence[float]]], dt_s: float, path: Path, title: str
) -> Path:
    """Two panels against time: each plan's heading offset δψ [deg] (``series
    ["heading_offset_deg"]``) and the filter's σ_γ [arcmin] along it
    (``series["sigma_gamma_arcmin"]``), by plan name."""
    fig = Figure(figsize=(7, 5.5))
    top, bottom = fig.subplots(2, 1, sharex=True)
    for name, offset in series["heading_offset_deg"].items():
        t = np.arange(len(offset)) * dt_s
        top.plot(t, offset, label=name)
        bottom.plot(t, series["sigma_gamma_arcmin"][name], label=name)
    top.set_ylabel("heading off the route δψ [deg]")
    bottom.set_yscale("log")
    bottom.set_ylabel("filter σ_γ [arcmin]")
    bottom.set_xlabel("t [s]")
    top.set_title(title)
    for ax in (top, bottom):
        ax.grid(True, which="both", alpha=0.3)
    top.legend()
    return save_figure(fig, path, dpi=80)
