"""Paired Monte Carlo evaluation of agents on the native vector env, with bootstrap statistics.

Every agent runs the same episodes: the vector env is reset with one seed, sub-env i gets
seed + i, and each sub-env draws its initial state and noise from its own stream, so agent A's
episode i and agent B's episode i share every random number. Differences between agents are
then paired, and their confidence intervals are far tighter than those of the raw returns.

Statistics (:mod:`dg_env.analysis.statistics`) follow Agarwal et al. (2021), *Deep RL at the edge of
the statistical precipice*: percentile-bootstrap 95% confidence intervals over episodes, the
interquartile mean (IQM), and the probability of improvement P(return_A > return_B) (ties
count one half) over paired episodes. The episodes come from :mod:`dg_env.analysis.rollout`.

The paper's metric, |mean γ| over the last 50 s of a run, is defined once here
(:func:`paper_metric`).
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Mapping
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import stats

from dg_env.analysis.references import ScenarioReferences, control_costs, scenario_references
from dg_env.analysis.rollout import Predictor, Rollout, rollout
from dg_env.analysis.score import reference_costs
from dg_env.analysis.statistics import (
    CONFIDENCE,
    NORMAL_Z,
    ControlVariateEstimate,
    Estimate,
    bootstrap,
    control_variate_mean,
    optimality_gap,
)
from dg_env.params import Scenario
from dg_env.progress import Progress

Array = NDArray[np.float64]
SCHEMA = "dg-env/evaluation/v2"
REFERENCE = "fixed-gain"
"""Agent every other is compared with, paired."""
OPTIMUM = "lqg"
"""Agent the paired gap ``gap_to_lqg`` is measured against (the clipped LQG law: the proven
optimum is the lower bound, where there is one)."""
LINEAR_REFERENCES = ("fixed-gain", "lqg")
"""Agents whose unclipped linear laws serve as control variates
(:mod:`dg_env.analysis.references`)."""
PILOT_EPISODES = 200
"""Episodes of the pilot that sizes an evaluation run without a fixed episode count."""
MAX_EPISODES = 4000
"""The most episodes the sizing asks for."""
TARGET_HALF_WIDTH = 0.01
"""Target 95 % half-width of the fixed-gain agent's gap (to the bound or best reference), as
a fraction of the top cost: 1 percentage point."""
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


def _paired(cost: Array, base: Array, precision: Precision) -> ControlVariateEstimate:
    # E[cost − base] over the same episodes, with the control variates where there are some
    return expected_cost(cost - base, precision)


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
    if precision.top is not None and precision.top[0] != "lower bound":
        best, j_best = precision.top
        if best in costs:
            # (J − J_best) / J_best, paired: the difference over the same episodes
            j_best = expected_cost(costs[best], precision).mean
            row["gap_to_best_reference"] = _ratio(_paired(cost, costs[best], precision), j_best)
        else:
            row["gap_to_best_reference"] = _relative(est, j_best)
    if precision.score_range is not None and reference in costs:
        # score = 100 (J_fixed − J) / (J_fixed − J_top), J_fixed − J paired on these episodes
        gain = _paired(costs[reference], cost, precision)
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
            "return": boot(_mean, m["return"]),
            "return_iqm": boot(_iqm, m["return"]),
            "heading_rms_pooled_arcmin": boot(_pooled_rms, m["heading_sq_sum"], m["n_run"]),
            "heading_rms_episode_mean_arcmin": boot(_mean, m["heading_rms_arcmin"]),
            "paper_metric_arcmin": boot(_mean, m["paper_metric_arcmin"]),
            "final_rms_arcmin": boot(_rms, m["final_gamma_arcmin"]),
            "saturated_fraction": boot(_mean, m["saturated_fraction"]),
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


def scenario_fingerprint(scenario: Scenario) -> str:
    """A digest of the scenario's content (its frozen dataclass repr): a reference-table row is
    never used for a different scenario that shares its name."""
    return hashlib.sha256(repr(scenario).encode()).hexdigest()[:16]


def _table_row(scenario: Scenario) -> dict[str, Any] | None:
    # the committed reference-cost row of this very scenario, or None
    try:
        row = reference_costs().get(scenario.name)
    except (FileNotFoundError, ValueError):
        return None
    if row is None or row.get("fingerprint") != scenario_fingerprint(scenario):
        return None
    return dict(row)


def scenario_precision(
    make_agent: Callable[[str, Scenario], Predictor], scenario: Scenario
) -> tuple[ScenarioReferences, Precision]:
    """The exact references of ``scenario`` (from the agents' linear laws) and the table's
    score ends; control variates are filled in per run (:func:`with_controls`)."""
    laws: dict[str, Array] = {}
    for name in LINEAR_REFERENCES:
        gains = getattr(make_agent(name, scenario), "linear_gains", None)
        law = gains(scenario.n_steps) if gains is not None else None
        if law is not None:
            laws[name] = law
    refs = scenario_references(scenario, laws)
    row = _table_row(scenario)
    top = score_range = None
    if row is not None:
        top = (str(row["top"]["what"]), float(row["top"]["cost"]))
        if row["scored"]:
            score_range = float(row["score_range"]["value"])
    elif refs.lower_bound is not None:
        top = ("lower bound", refs.lower_bound)
    return refs, Precision(lower_bound=refs.lower_bound, top=top, score_range=score_range)


def with_controls(
    scenario: Scenario, refs: ScenarioReferences, precision: Precision, episodes: int, seed: int
) -> Precision:
    """``precision`` with the control variates of ``episodes`` episodes from ``seed``."""
    if not refs.linear:
        return precision
    controls, means = control_costs(scenario, refs, episodes, seed)
    return precision._replace(controls=controls, control_means=means)


def episodes_needed(
    make_agent: Callable[[str, Scenario], Predictor],
    scenario: Scenario,
    seed: int,
    target: float = TARGET_HALF_WIDTH,
) -> int:
    """Episodes for a 95 % half-width ≤ ``target`` of the fixed-gain agent's gap, from a pilot
    of :data:`PILOT_EPISODES` episodes, within [PILOT_EPISODES, MAX_EPISODES]: its gap to the
    proven bound (J_fixed's half-width over the bound) where there is one, else its gap to
    ``lqg`` paired on the pilot's episodes (the best reference is ``lqg`` or ``mpc``, equal to
    1e-7 on the bundled scenarios). The half-width shrinks as 1/√E."""
    refs, precision = scenario_precision(make_agent, scenario)
    pilot = with_controls(scenario, refs, precision, PILOT_EPISODES, seed)
    cost = {
        n: episode_metrics(rollout(make_agent(n, scenario), scenario, PILOT_EPISODES, seed))["cost"]
        for n in (REFERENCE, OPTIMUM)
    }
    if precision.lower_bound is not None:
        est, j_top = expected_cost(cost[REFERENCE], pilot), precision.lower_bound
    else:
        est = _paired(cost[REFERENCE], cost[OPTIMUM], pilot)
        j_top = expected_cost(cost[OPTIMUM], pilot).mean
    half = NORMAL_Z * est.se / abs(j_top)
    needed = int(np.ceil(PILOT_EPISODES * (half / target) ** 2))
    return int(np.clip(needed, PILOT_EPISODES, MAX_EPISODES))


def _is_int_at_least(value: Any, low: int) -> bool:
    return (
        isinstance(value, int | np.integer) and not isinstance(value, bool) and bool(value >= low)
    )


def evaluate(
    make_agent: Callable[[str, Scenario], Predictor],
    agent_names: list[str],
    scenarios: list[Scenario],
    episodes: int | None,
    seed: int,
    n_boot: int = 2000,
    progress: bool = False,
) -> dict[str, Any]:
    """Run every agent on every scenario (paired) and return the JSON-able results.

    ``make_agent(name, scenario)`` builds each agent (``dg_env.agents.make_agent``); ``lqg`` and
    ``fixed-gain`` are also run as references when not listed, for the paired comparisons.
    ``episodes`` None sizes each scenario's run for a 1-point half-width of the fixed-gain
    gap (:func:`episodes_needed`). The result's layout is documented in the README
    ("Evaluation JSON").

    Raises
    ------
    ValueError
        For no agent or no scenario, ``episodes`` < 2, ``n_boot`` < 1 or a negative seed (each
        message names the argument).
    """
    if not agent_names or not all(isinstance(n, str) for n in agent_names):
        raise ValueError(f"agent_names must be a non-empty list of names, got {agent_names!r:.80}")
    if not scenarios:
        raise ValueError("scenarios: give at least one scenario")
    if episodes is not None and not _is_int_at_least(episodes, 2):
        raise ValueError(f"episodes must be None (sized) or an integer >= 2, got {episodes!r}")
    if not _is_int_at_least(n_boot, 1):
        raise ValueError(f"n_boot must be an integer >= 1, got {n_boot!r}")
    if not _is_int_at_least(seed, 0):
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    names = list(dict.fromkeys(agent_names))
    reference_only = [n for n in (OPTIMUM, REFERENCE) if n not in names]
    sizes = {
        sc.name: episodes if episodes is not None else episodes_needed(make_agent, sc, seed)
        for sc in scenarios
    }
    total_steps = sum(sc.n_steps for sc in scenarios) * (len(names) + len(reference_only))
    bar = Progress(total_steps, "evaluate", "step", enabled=progress)
    results: dict[str, Any] = {}
    rng = np.random.default_rng(seed)
    for sc in scenarios:
        n = sizes[sc.name]
        refs, precision = scenario_precision(make_agent, sc)
        precision = with_controls(sc, refs, precision, n, seed)
        rollouts: dict[str, Rollout] = {}
        counters: dict[str, dict[str, int]] = {}
        for name in names + reference_only:
            bar.set_extra(f"{sc.name}: {name}")
            agent = make_agent(name, sc)
            rollouts[name] = rollout(agent, sc, n, seed, bar.update)
            counters[name] = dict(getattr(agent, "counters", dict)())
        summary = summarize(rollouts, rng, REFERENCE, OPTIMUM, n_boot, precision)
        for name, counted in counters.items():
            if counted:
                summary[name]["counters"] = counted
        results[sc.name] = {
            "episodes": n,
            "optimum_proven": refs.lower_bound is not None,
            "lower_bound": refs.lower_bound,
            "top": None
            if precision.top is None
            else dict(zip(("what", "cost"), precision.top, strict=True)),
            "control_variates": [r.name for r in refs.linear],
            "not_linear": refs.not_linear,
            "agents": {k: to_jsonable({k: summary[k]})[k] for k in names},
            "reference_agents": {k: to_jsonable({k: summary[k]})[k] for k in reference_only},
            "curves": {k: rms_curve(rollouts[k], rng) for k in names},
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
