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

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dg_env.analysis.metrics import episode_metrics, rms_curve
from dg_env.analysis.references import ScenarioReferences, control_costs, scenario_references
from dg_env.analysis.rollout import Predictor, Rollout, rollout
from dg_env.analysis.score import checked_row, reference_costs, scenario_fingerprint
from dg_env.analysis.statistics import (
    NORMAL_Z,
)
from dg_env.analysis.summary import (
    LINEAR_REFERENCES,
    OPTIMUM,
    REFERENCE,
    Precision,
    expected_cost,
    paired_estimate,
    summarize,
    to_jsonable,
)
from dg_env.params import Scenario
from dg_env.progress import Progress

Array = NDArray[np.float64]


SCHEMA = "dg-env/evaluation/v2"


PILOT_EPISODES = 200
"""Episodes of the pilot that sizes an evaluation run without a fixed episode count."""


MAX_EPISODES = 4000
"""The most episodes the sizing asks for."""


TARGET_HALF_WIDTH = 0.01
"""Target 95 % half-width of the fixed-gain agent's gap (to the bound or best reference), as
a fraction of the top cost: 1 percentage point."""


def _table_row(scenario: Scenario) -> dict[str, Any] | None:
    # the committed reference-cost row of this very scenario, or None: no row of its name, or
    # the row of another scenario under its name (an evaluation without a score); a row edited
    # by hand or broken is an error (dg_env.analysis.score.checked_row)
    row = reference_costs().get(scenario.name)
    if row is None or row.get("fingerprint") != scenario_fingerprint(scenario):
        return None
    return dict(checked_row(scenario) or {})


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
        est = paired_estimate(cost[REFERENCE], cost[OPTIMUM], pilot)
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
