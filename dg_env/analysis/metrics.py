"""Per-episode metrics of a rollout: the paper's heading metric, costs and RMS errors, and RMS
curves."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import stats

from dg_env.analysis.rollout import Rollout
from dg_env.analysis.statistics import (
    CONFIDENCE,
)

Array = NDArray[np.float64]


LAST_WINDOW_S = 50.0
"""The paper's metric averages γ over the last 50 s of the run."""


def last_window_steps(dt_s: float) -> int:
    """Steps in the paper's final window (the last :data:`LAST_WINDOW_S` seconds), at least 1."""
    return max(1, round(LAST_WINDOW_S / dt_s))


def paper_metric(gamma: ArrayLike, dt_s: float, n_run: ArrayLike | None = None) -> Array:
    """The paper's metric: |mean of γ over the last 50 s| of each episode, in γ's units.

    Parameters
    ----------
    gamma : (E, T) true heading error after each step k = 0 … T − 1 (any unit)
    dt_s : the step h [s]; the window is the last :func:`last_window_steps` steps
    n_run : (E,) steps each episode ran (default T); entries past them are ignored (may be NaN)

    Returns
    -------
    (E,) the metric, ``|Σ_window γ| / n_window``. An episode shorter than the window is
    averaged over the steps it ran.

    Examples
    --------
    >>> paper_metric(np.array([[9.0, -1.0, -3.0], [1.0, 2.0, np.nan]]), 25.0, np.array([3, 2]))
    array([2. , 1.5])
    """
    g = np.asarray(gamma, dtype=float)
    steps = np.arange(g.shape[-1])
    runs = np.full(g.shape[0], g.shape[-1]) if n_run is None else np.asarray(n_run)
    # window: the last n_last of the steps each episode ran
    window = (steps >= (runs - last_window_steps(dt_s))[:, None]) & (steps < runs[:, None])
    # |mean over the window of γ|
    return np.abs(np.where(window, g, 0.0).sum(axis=1) / window.sum(axis=1))


def episode_mean(x: Array) -> Array:
    return x.mean(axis=1)


def interquartile_mean(x: Array) -> Array:
    return np.asarray(stats.trim_mean(x, 0.25, axis=1))


def root_mean_square(x: Array) -> Array:
    return np.sqrt((x * x).mean(axis=1))


def episode_metrics(r: Rollout) -> dict[str, Array]:
    """Per-episode metrics (E,): return, cost, heading RMS, the paper's metric, saturation.

    An episode that diverged at step e is scored on the steps it ran: its paper metric
    averages γ over its last 50 s before e, and its final γ is the one at e (beyond the
    divergence limit), so a diverged episode never counts as ending with a small error.
    ``heading_sq_sum`` and ``n_run`` (Σ γ² [arcmin²] and the steps run) make the pooled RMS.
    """
    g = r.gamma_arcmin
    g0 = np.nan_to_num(g, nan=0.0)
    # alive is True on a prefix of each row: the episode ran n_run[i] steps
    n_run = np.maximum(r.alive.sum(axis=1), 1)
    sq_sum = (g0 * g0).sum(axis=1)
    ret = r.rewards.sum(axis=1)
    return {
        "return": ret,
        "cost": -ret,
        "heading_rms_arcmin": np.sqrt(sq_sum / n_run),
        "heading_sq_sum": sq_sum,
        "n_run": n_run.astype(float),
        "paper_metric_arcmin": paper_metric(g0, r.dt_s, n_run),
        "final_gamma_arcmin": g0[np.arange(len(g)), n_run - 1],
        "saturated_fraction": r.saturated.sum(axis=1) / np.maximum(r.alive.sum(axis=1), 1),
        "diverged": (~r.alive[:, -1]).astype(float),
    }


def rms_curve(r: Rollout, rng: np.random.Generator, n_boot: int = 200) -> dict[str, list[float]]:
    """RMS true heading error vs time [arcmin] with a 95% bootstrap band over episodes."""
    g2 = np.nan_to_num(r.gamma_arcmin, nan=0.0) ** 2
    n = np.maximum(r.alive.sum(axis=0), 1)
    rms = np.sqrt(g2.sum(axis=0) / n)
    idx = rng.integers(0, g2.shape[0], size=(n_boot, g2.shape[0]))
    boots = np.stack(
        [np.sqrt(g2[i].sum(axis=0) / np.maximum(r.alive[i].sum(axis=0), 1)) for i in idx]
    )
    alpha = (1 - CONFIDENCE) / 2
    lo, hi = np.quantile(boots, [alpha, 1 - alpha], axis=0)
    t = (np.arange(g2.shape[1]) + 1) * r.dt_s
    return {"t_s": t.tolist(), "rms": rms.tolist(), "lo": lo.tolist(), "hi": hi.tolist()}
