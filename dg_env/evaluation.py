"""Paired Monte Carlo evaluation of agents on the native vector env, with bootstrap statistics.

Every agent runs the same episodes: the vector env is reset with one seed, sub-env i gets
seed + i, and each sub-env draws its initial state and noise from its own stream, so agent A's
episode i and agent B's episode i share every random number. Differences between agents are
then paired, and their confidence intervals are far tighter than those of the raw returns.

Statistics (:mod:`dg_env.statistics`) follow Agarwal et al. (2021), *Deep RL at the edge of
the statistical precipice*: percentile-bootstrap 95% confidence intervals over episodes, the
interquartile mean (IQM), and the probability of improvement P(return_A > return_B) (ties
count one half) over paired episodes. The episodes come from :mod:`dg_env.rollout`.

The paper's metric, |mean γ| over the last 50 s of a run, is defined once here
(:func:`paper_metric`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import stats
from tqdm import tqdm

from dg_env.params import Scenario
from dg_env.rollout import Predictor, Rollout, rollout
from dg_env.statistics import CONFIDENCE, Estimate, bootstrap, optimality_gap

Array = NDArray[np.float64]
SCHEMA = "dg-env/evaluation/v1"
REFERENCE = "fixed-gain"
"""Agent every other is compared with, paired."""
OPTIMUM = "lqg"
"""Agent whose expected cost defines the optimality gap."""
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


def _mean(x: Array) -> Array:
    return x.mean(axis=1)


def _iqm(x: Array) -> Array:
    return np.asarray(stats.trim_mean(x, 0.25, axis=1))


def _rms(x: Array) -> Array:
    return np.sqrt((x * x).mean(axis=1))


def episode_metrics(r: Rollout) -> dict[str, Array]:
    """Per-episode metrics (E,): return, heading RMS, the paper's metric, saturation.

    An episode that diverged at step e is scored on the steps it ran: its paper metric
    averages γ over its last 50 s before e, and its final γ is the one at e (beyond the
    divergence limit), so a diverged episode never counts as ending with a small error.
    """
    g = r.gamma_arcmin
    g0 = np.nan_to_num(g, nan=0.0)
    # alive is True on a prefix of each row: the episode ran n_run[i] steps
    n_run = np.maximum(r.alive.sum(axis=1), 1)
    return {
        "return": r.rewards.sum(axis=1),
        "heading_rms_arcmin": np.sqrt((g0 * g0).sum(axis=1) / n_run),
        "paper_metric_arcmin": paper_metric(g0, r.dt_s, n_run),
        "final_gamma_arcmin": g0[np.arange(len(g)), n_run - 1],
        "saturated_fraction": r.saturated.sum(axis=1) / np.maximum(r.alive.sum(axis=1), 1),
        "diverged": (~r.alive[:, -1]).astype(float),
    }


def summarize(
    rollouts: Mapping[str, Rollout],
    rng: np.random.Generator,
    reference: str = "fixed-gain",
    optimum: str = "lqg",
    n_boot: int = 2000,
) -> dict[str, dict[str, Any]]:
    """Per-agent statistics of one scenario, paired against ``reference`` and ``optimum``.

    Returns, per agent: mean and IQM return, heading RMS over the episode, the paper's metric
    (|mean γ| over the last 50 s), the RMS of γ at the last step (over episodes), the fraction
    of saturated steps, the optimality gap (J − J_opt)/|J_opt| with J = −E[return], the paired
    return difference to the reference and the probability of improving on it. Each value is
    an :class:`Estimate` with a 95% bootstrap interval.
    """
    metrics = {name: episode_metrics(r) for name, r in rollouts.items()}
    out: dict[str, dict[str, Any]] = {}
    for name, m in metrics.items():
        row: dict[str, Any] = {
            "return": bootstrap(_mean, m["return"], rng=rng, n_boot=n_boot),
            "return_iqm": bootstrap(_iqm, m["return"], rng=rng, n_boot=n_boot),
            "heading_rms_arcmin": bootstrap(_mean, m["heading_rms_arcmin"], rng=rng, n_boot=n_boot),
            "paper_metric_arcmin": bootstrap(
                _mean, m["paper_metric_arcmin"], rng=rng, n_boot=n_boot
            ),
            "final_rms_arcmin": bootstrap(_rms, m["final_gamma_arcmin"], rng=rng, n_boot=n_boot),
            "saturated_fraction": bootstrap(_mean, m["saturated_fraction"], rng=rng, n_boot=n_boot),
            "diverged_fraction": float(m["diverged"].mean()),
        }
        if optimum in metrics:
            opt = metrics[optimum]["return"]

            row["optimality_gap"] = bootstrap(
                optimality_gap, m["return"], opt, rng=rng, n_boot=n_boot
            )
        if reference in metrics:
            ref = metrics[reference]["return"]
            row["return_minus_reference"] = bootstrap(
                lambda a, b: (a - b).mean(axis=1), m["return"], ref, rng=rng, n_boot=n_boot
            )
            row["prob_improvement"] = bootstrap(
                lambda a, b: ((a > b) + 0.5 * (a == b)).mean(axis=1),
                m["return"],
                ref,
                rng=rng,
                n_boot=n_boot,
            )
        out[name] = row
    return out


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


def to_jsonable(summary: Mapping[str, Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """Estimates as ``{"value", "ci_low", "ci_high"}`` dicts, everything else as is."""
    return {
        agent: {k: (v.as_dict() if isinstance(v, Estimate) else v) for k, v in row.items()}
        for agent, row in summary.items()
    }


def evaluate(
    make_agent: Callable[[str, Scenario], Predictor],
    agent_names: list[str],
    scenarios: list[Scenario],
    episodes: int,
    seed: int,
    n_boot: int = 2000,
    progress: bool = False,
) -> dict[str, Any]:
    """Run every agent on every scenario (paired) and return the JSON-able results.

    ``make_agent(name, scenario)`` builds each agent (``agents.make_agent``); ``lqg`` and
    ``fixed-gain`` are also run as references when not listed, for the optimality gap and the
    paired comparison. The result's layout is documented in the README ("Evaluation JSON").
    """
    names = list(dict.fromkeys(agent_names))
    reference_only = [n for n in (OPTIMUM, REFERENCE) if n not in names]
    total_steps = sum(sc.n_steps for sc in scenarios) * (len(names) + len(reference_only))
    bar = tqdm(total=total_steps, desc="evaluate", unit="step", disable=not progress)
    results: dict[str, Any] = {}
    rng = np.random.default_rng(seed)
    for sc in scenarios:
        rollouts: dict[str, Rollout] = {}
        for name in names + reference_only:
            bar.set_postfix_str(f"{sc.name}: {name}")
            rollouts[name] = rollout(make_agent(name, sc), sc, episodes, seed, bar.update)
        summary = summarize(rollouts, rng, reference=REFERENCE, optimum=OPTIMUM, n_boot=n_boot)
        results[sc.name] = {
            "proven_optimum": sc.filter_is_exact,
            "agents": {n: to_jsonable({n: summary[n]})[n] for n in names},
            "reference_agents": {n: to_jsonable({n: summary[n]})[n] for n in reference_only},
            "curves": {n: rms_curve(rollouts[n], rng) for n in names},
        }
    bar.close()
    return {
        "schema": SCHEMA,
        "episodes": episodes,
        "seed": seed,
        "reference": REFERENCE,
        "optimum": OPTIMUM,
        "scenarios": results,
    }


def _fmt(est: dict[str, float] | None, digits: int = 2) -> str:
    if est is None:
        return "—"
    v, lo, hi = est["value"], est["ci_low"], est["ci_high"]
    return f"{v:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def markdown_table(results: dict[str, Any], command: str | None = None) -> str:
    """The results as Markdown: one table per scenario, values with 95% CIs.

    Numbers only, under a line naming ``command`` when given; the columns are defined in the
    README ("Evaluation JSON") and read in ``docs/results_notes.md``.
    """
    lines = [
        f"# Evaluation ({results['episodes']} paired episodes per agent, seeds "
        f"{results['seed']}..{results['seed'] + results['episodes'] - 1})",
        "",
    ]
    if command is not None:
        lines += [f"Generated by `{command}`.", ""]
    lines += [
        "Mean [95 % percentile-bootstrap CI] over episodes; Δ return and P(improve) paired "
        f"against `{results['reference']}`; optimality gap (J − J_{results['optimum']})/"
        f"|J_{results['optimum']}|, J = −mean return.",
        "",
    ]
    for sc_name, sc in results["scenarios"].items():
        proven = "yes" if sc["proven_optimum"] else "no"
        lines += [
            f"## {sc_name}",
            "",
            f"Proven optimum `{results['optimum']}` (truth drawn from the filter's prior): "
            f"{proven}.",
            "",
            "| agent | return | return IQM | Δ return vs fixed-gain | P(improve) | "
            "optimality gap | heading RMS [′] | paper metric [′] | final RMS [′] | "
            "saturated | diverged |",
            "|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for name, row in sc["agents"].items():
            lines.append(
                f"| {name} | {_fmt(row['return'])} | {_fmt(row['return_iqm'])} | "
                f"{_fmt(row.get('return_minus_reference'))} | "
                f"{_fmt(row.get('prob_improvement'))} | "
                f"{_fmt(row.get('optimality_gap'), 4)} | {_fmt(row['heading_rms_arcmin'])} | "
                f"{_fmt(row['paper_metric_arcmin'])} | {_fmt(row['final_rms_arcmin'])} | "
                f"{_fmt(row['saturated_fraction'], 4)} | {row['diverged_fraction']:.3f} |"
            )
        if sc["reference_agents"]:
            lines += ["", f"(also run as references: {', '.join(sc['reference_agents'])})"]
        lines.append("")
    return "\n".join(lines)
