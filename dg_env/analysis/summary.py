"""The summary of an evaluation: control-variate means, paired differences against the references,
ratios to the optimum."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from dg_env.analysis.metrics import (
    episode_mean,
    episode_metrics,
    interquartile_mean,
    root_mean_square,
)
from dg_env.analysis.rollout import Rollout
from dg_env.analysis.statistics import (
    NORMAL_Z,
    ControlVariateEstimate,
    Estimate,
    bootstrap,
    control_variate_mean,
    optimality_gap,
)

Array = NDArray[np.float64]


REFERENCE = "fixed-gain"
"""Agent every other is compared with, paired."""


OPTIMUM = "lqg"
"""Agent the paired gap ``gap_to_lqg`` is measured against (the clipped LQG law: the proven
optimum is the lower bound, where there is one)."""


LINEAR_REFERENCES = ("fixed-gain", "lqg")
"""Agents whose unclipped linear laws serve as control variates
(:mod:`dg_env.analysis.references`)."""


class Precision(NamedTuple):
    """What a scenario's summary is measured against (:func:`summarize`)."""

    controls: Array | None = None
    """(E, m) per-episode costs of the linear references on the same seeds, or None."""
    control_means: Array | None = None
    """(m,) their exact expected costs."""
    lower_bound: float | None = None
    """The proven lower bound on the expected cost, or None."""
    top: tuple[str, float] | None = None
    """(what, J) of score 100: ``lower bound`` or the best reference's name, or None."""
    score_range: float | None = None
    """J_fixed − J_top of the reference table where it resolves it (the score's unit), or None."""


def _pooled_rms(sq_sum: Array, n_run: Array) -> Array:
    # √(Σ over episodes and steps of γ² / steps), for bootstrap stacks (B, E)
    return np.sqrt(sq_sum.sum(axis=1) / n_run.sum(axis=1))


def expected_cost(cost: Array, precision: Precision) -> ControlVariateEstimate:
    """E[cost] of an agent: with the control variates where there are some and enough episodes
    to fit them (m + 2 for m controls), else the mean."""
    if (
        precision.controls is None
        or precision.control_means is None
        or len(cost) < precision.controls.shape[1] + 2
    ):
        return control_variate_mean(cost, np.zeros((len(cost), 0)), np.zeros(0))
    return control_variate_mean(cost, precision.controls, precision.control_means)


def _ratio(est: ControlVariateEstimate, to: float, scale: float = 1.0) -> dict[str, float]:
    # est / to · scale with est's normal 95 % interval (``to`` a constant)
    lo, hi = sorted(((est.mean - NORMAL_Z * est.se) / to, (est.mean + NORMAL_Z * est.se) / to))
    return {"value": scale * est.mean / to, "ci_low": scale * lo, "ci_high": scale * hi}


def paired_estimate(cost: Array, base: Array, precision: Precision) -> ControlVariateEstimate:
    # E[cost − base] over the same episodes, with the control variates where there are some
    return expected_cost(cost - base, precision)


BOUNDS = ("lower bound", "dual bound")
"""The tops that are bounds, not a reference agent: no paired gap to them."""


def _relative(est: ControlVariateEstimate, to: float) -> dict[str, float]:
    # (J − to) / to with J's normal 95 % interval (``to`` exact or a constant)
    return _ratio(est._replace(mean=est.mean - to), to)


def _reference_rows(
    name: str, costs: Mapping[str, Array], precision: Precision, reference: str
) -> dict[str, Any]:
    # the agent's expected cost, its gaps to the bound and to the best reference, and the
    # normalized score, paired with the references run on the same episodes where they are
    cost = costs[name]
    est = expected_cost(cost, precision)
    row: dict[str, Any] = {"expected_cost": est.as_dict()}
    if precision.lower_bound is not None:
        row["gap_to_bound"] = _relative(est, precision.lower_bound)
    if precision.top is not None and precision.top[0] not in BOUNDS:
        best, j_best = precision.top
        if best in costs:
            # (J − J_best) / J_best, paired: the difference over the same episodes
            j_best = expected_cost(costs[best], precision).mean
            row["gap_to_best_reference"] = _ratio(
                paired_estimate(cost, costs[best], precision), j_best
            )
        else:
            row["gap_to_best_reference"] = _relative(est, j_best)
    if precision.score_range is not None and reference in costs:
        # score = 100 (J_fixed − J) / (J_fixed − J_top), J_fixed − J paired on these episodes
        gain = paired_estimate(costs[reference], cost, precision)
        row["score"] = _ratio(gain, precision.score_range, scale=100.0)
    return row


def summarize(
    rollouts: Mapping[str, Rollout],
    rng: np.random.Generator,
    reference: str = "fixed-gain",
    optimum: str = "lqg",
    n_boot: int = 2000,
    precision: Precision | None = None,
) -> dict[str, dict[str, Any]]:
    """Per-agent statistics of one scenario, paired against ``reference`` and ``optimum``.

    Returns, per agent, as :class:`Estimate` with 95% bootstrap intervals: mean and IQM
    return, the pooled heading RMS √(mean over episodes and steps of γ²), the mean over
    episodes of each episode's RMS, the paper's metric (|mean γ| over the last 50 s), the RMS
    of γ at the last step (over episodes), the fraction of saturated steps, the paired gap
    (J − J_lqg)/|J_lqg| to the clipped LQG agent (J = −E[return]), the paired return
    difference to the reference and the probability of improving on it; and, from
    ``precision``: the expected cost (with control variates where the scenario has them), its
    gap to the proven bound and to the best reference, and the normalized score.
    """
    precision = Precision() if precision is None else precision
    metrics = {name: episode_metrics(r) for name, r in rollouts.items()}
    costs = {name: m["cost"] for name, m in metrics.items()}
    out: dict[str, dict[str, Any]] = {}
    for name, m in metrics.items():

        def boot(stat: Callable[..., Array], *samples: Array) -> Estimate:
            return bootstrap(stat, *samples, rng=rng, n_boot=n_boot)

        row: dict[str, Any] = {
            "return": boot(episode_mean, m["return"]),
            "return_iqm": boot(interquartile_mean, m["return"]),
            "heading_rms_pooled_arcmin": boot(_pooled_rms, m["heading_sq_sum"], m["n_run"]),
            "heading_rms_episode_mean_arcmin": boot(episode_mean, m["heading_rms_arcmin"]),
            "paper_metric_arcmin": boot(episode_mean, m["paper_metric_arcmin"]),
            "final_rms_arcmin": boot(root_mean_square, m["final_gamma_arcmin"]),
            "saturated_fraction": boot(episode_mean, m["saturated_fraction"]),
            "diverged_fraction": float(m["diverged"].mean()),
        }
        if optimum in metrics:
            row["gap_to_lqg"] = boot(optimality_gap, m["return"], metrics[optimum]["return"])
        if reference in metrics:
            ref = metrics[reference]["return"]
            row["return_minus_reference"] = boot(
                lambda a, b: (a - b).mean(axis=1), m["return"], ref
            )
            row["prob_improvement"] = boot(
                lambda a, b: ((a > b) + 0.5 * (a == b)).mean(axis=1), m["return"], ref
            )
        row.update(_reference_rows(name, costs, precision, reference))
        out[name] = row
    return out


def to_jsonable(summary: Mapping[str, Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """Estimates as ``{"value", "ci_low", "ci_high"}`` dicts, everything else as is."""
    return {
        agent: {k: (v.as_dict() if isinstance(v, Estimate) else v) for k, v in row.items()}
        for agent, row in summary.items()
    }
