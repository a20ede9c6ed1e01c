"""What an evaluation measures against: exact costs of linear laws, control variates, the bound.

A scenario whose closed loop is linear under a linear law (no gate, no GNSS faults, no
randomization: :func:`dg_env.analysis.moments.linearity_error`) gives the exact expected cost of any
linear law a_k = −G_k x̂_k (:func:`dg_env.analysis.moments.expected_cost`). Two uses:

- control variates: the same episodes' costs under the unclipped linear references
  (fixed gains, unclipped LQG), simulated on the agents' own seeds
  (:func:`dg_env.analysis.moments.per_episode_costs`), have exactly known means; regressing an
  agent's
  per-episode cost on them (:func:`dg_env.analysis.statistics.control_variate_mean`) removes most of
  its Monte Carlo error;
- the lower bound: where the filter's model is exact (``Scenario.filter_is_exact``), the exact
  cost of the unconstrained LQG law is a lower bound on the expected cost of every admissible
  policy (the separation principle makes it the optimum over all causal policies of the
  unconstrained problem; the action box only removes policies).

The linear laws come from the agents (``linear_gains``), handed in by the caller, so this
module does not import ``agents``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from dg_env.analysis import moments
from dg_env.params import Scenario

Array = NDArray[np.float64]


class LinearReference(NamedTuple):
    """A linear law with its exact expected cost on one scenario."""

    name: str
    gains: Array
    """(T, 3, 9) G_k of a_k = −G_k x̂_k."""
    exact_cost: float
    """E[Σ_k cost_k] (:func:`dg_env.analysis.moments.expected_cost`)."""


class ScenarioReferences(NamedTuple):
    """The exact references of one scenario (empty where its loop is not linear)."""

    linear: tuple[LinearReference, ...]
    """The control variates' laws; () where the scenario is not linear."""
    lower_bound: float | None
    """Exact cost of unconstrained LQG where the filter is exact (a proven bound), else None."""
    not_linear: str | None
    """Why there are no exact references, or None."""


def scenario_references(
    scenario: Scenario, laws: Mapping[str, Array], bound_law: str = "lqg"
) -> ScenarioReferences:
    """Exact costs of the linear ``laws`` (name → (T, 3, 9) gains) on ``scenario``, and the
    lower bound (the exact cost of ``laws[bound_law]``, unconstrained LQG, where the filter's
    model is exact)."""
    reason = moments.linearity_error(scenario)
    if reason is not None:
        return ScenarioReferences((), None, reason)
    linear = tuple(
        LinearReference(name, np.asarray(G, dtype=float), moments.expected_cost(scenario, G).total)
        for name, G in laws.items()
    )
    bound = None
    if scenario.filter_is_exact and bound_law in laws:
        bound = next(r.exact_cost for r in linear if r.name == bound_law)
    return ScenarioReferences(linear, bound, None)


def control_costs(
    scenario: Scenario, refs: ScenarioReferences, episodes: int, seed: int
) -> tuple[Array, Array]:
    """(E, m) per-episode costs of the m linear references on the evaluation's seeds, and
    their (m,) exact means: the control variates of
    :func:`dg_env.analysis.statistics.control_variate_mean`.
    """
    costs = [moments.per_episode_costs(scenario, r.gains, episodes, seed) for r in refs.linear]
    means = np.array([r.exact_cost for r in refs.linear])
    if not costs:
        return np.zeros((episodes, 0)), means
    return np.stack(costs, axis=-1), means
