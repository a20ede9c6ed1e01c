"""A policy that treats the action box stochastically: a one-step lookahead (rollout, Bertsekas)
of the clipped LQG law, each candidate action scored by sampled innovations, and its paired cost
against the clipped law on the env's episodes. Derivation: ``docs/optimum.md``, "Does anything
beat clipped LQG?".

At step k < ``steps`` the policy takes, among the clipped LQG action and its shifts by ``offsets``
on one action at a time (clipped to the box), the one of least estimated cost-to-go: the cost of
``samples`` futures x̂_{k+1} = Φ_k x̂_k + B_k a + e_{k+1}, then ``horizon`` steps of the clipped law,
then the LQG value x̂ᵀ P x̂ (the same innovation samples for every candidate); later it acts as the
clipped law. Where the filter is exact the innovations are N(0, Σ^e), so this is the rollout of
the clipped law on the problem itself, not on a certainty-equivalent copy.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from dg_env.analysis.dual_bound import clipped_law_paths, saturation_controls, scenario_problem
from dg_env.analysis.moments import episode_generators
from dg_env.analysis.statistics import ControlVariateEstimate, control_variate_mean
from dg_env.params import Scenario
from dg_env.sim.plan import compile_scenario
from dg_env.sim.step import reset_batch, step_batch
from dg_env.task.riccati import lqg_solution

Array = NDArray[np.float64]
OFFSETS = (-0.4, -0.2, -0.1, 0.1, 0.2, 0.4)
"""Default shifts of one action (action units) tried beside the clipped LQG action."""


class LookaheadComparison(NamedTuple):
    """The lookahead policy against the clipped law, on the same episodes."""

    difference: ControlVariateEstimate
    """E[J_lookahead − J_lqg] (cost on the estimate less the LQG penalty; control variates)."""
    changed: float
    """Fraction of (episode, step) decisions where the lookahead did not take the clipped action."""
    episodes: int


def _candidates(a: Array, offsets: tuple[float, ...]) -> Array:
    # (N, C, 3): the clipped action, then each offset on each action, clipped
    shifts = [np.zeros(3)] + [d * np.eye(3)[j] for j in range(3) for d in offsets]
    return np.clip(a[:, None, :] + np.array(shifts)[None], -1.0, 1.0)


def lookahead_actions(
    scenario: Scenario,
    x_hat: Array,
    k: int,
    rng: np.random.Generator,
    samples: int = 256,
    horizon: int = 15,
    offsets: tuple[float, ...] = OFFSETS,
) -> tuple[Array, Array]:
    """The lookahead's actions (N, 3) at step k for estimates x̂_k (N, 9), and whether each
    differs from the clipped LQG action (N,)."""
    T = scenario.n_steps
    sol = lqg_solution(scenario)
    problem, _ = scenario_problem(scenario)
    Phi, B, Q, R = problem.Phi, problem.B, problem.Q, problem.R
    base = np.clip(-x_hat @ sol.K[k].T, -1, 1)
    cand = _candidates(base, offsets)
    n, c = cand.shape[:2]
    end = min(T, k + 1 + horizon)
    # the same innovation samples for every candidate: (M, end − k, 9)
    # e_{j+1} = K ν with ν ~ N(0, S): Σ^e = K S Kᵀ has the rank of the measurement
    cov = compile_scenario(scenario).cov
    e = np.stack(
        [
            rng.standard_normal((samples, cov.S.shape[-1]))
            @ np.linalg.cholesky(cov.S[j]).T
            @ cov.K[j].T
            for j in range(k, end)
        ],
        axis=1,
    )
    x = np.broadcast_to(x_hat[:, None, None, :], (n, c, samples, 9))
    a = np.broadcast_to(cand[:, :, None, :], (n, c, samples, 3))
    cost = np.einsum("ncsi,ij,ncsj->ncs", a, R, a)
    for i, j in enumerate(range(k, end)):
        if j > k:
            a = np.clip(-x @ sol.K[j].T, -1, 1)
            cost = cost + np.einsum("ncsi,ij,ncsj->ncs", a, R, a)
        x = x @ Phi[j].T + a @ B[j].T + e[:, i]
        cost = cost + np.einsum("ncsi,ij,ncsj->ncs", x, Q if j + 1 < end else np.zeros_like(Q), x)
    # the LQG value of what is left: P_end includes the state weight of x_end
    cost = cost + np.einsum("ncsi,ij,ncsj->ncs", x, sol.P[end], x)
    best = np.argmin(cost.mean(axis=2), axis=1)
    return cand[np.arange(n), best], best != 0


def compare_lookahead(
    scenario: Scenario,
    episodes: int,
    seed: int,
    steps: int = 8,
    samples: int = 256,
    horizon: int = 15,
    offsets: tuple[float, ...] = OFFSETS,
) -> LookaheadComparison:
    """Run the lookahead policy on ``episodes`` episodes from ``seed`` (the env's seeds, as the
    reference table's) and pair it with the clipped LQG law on the same episodes; a ValueError
    where the filter is not exact (as :func:`~dg_env.analysis.dual_bound.scenario_problem`)."""
    problem, _ = scenario_problem(scenario)
    compiled = compile_scenario(scenario)
    sol = lqg_solution(scenario)
    T = scenario.n_steps
    ref = clipped_law_paths(scenario, sol.K, episodes, seed)
    state = reset_batch(compiled, episode_generators(seed, episodes))
    x_hat = np.empty((episodes, T + 1, 9))
    action = np.empty((episodes, T, 3))
    x_hat[:, 0] = state.x_hat
    rng = np.random.default_rng(seed)
    changed = 0
    for k in range(T):
        if k < steps:
            a, moved = lookahead_actions(scenario, state.x_hat, k, rng, samples, horizon, offsets)
            changed += int(moved.sum())
        else:
            a = np.clip(-state.x_hat @ sol.K[k].T, -1, 1)
        state, _ = step_batch(compiled, state, a * compiled.u_max)
        x_hat[:, k + 1], action[:, k] = state.x_hat, a
    e = x_hat[:, 1:] - np.einsum("tij,ntj->nti", problem.Phi, x_hat[:, :-1])
    e -= np.einsum("tij,ntj->nti", problem.B, action)
    if not np.allclose(e, ref.innovation, rtol=0, atol=1e-9):
        raise RuntimeError("the innovations differ between the two policies' episodes")

    def value(x: Array, a: Array) -> Array:
        return problem.cost(x, a) - problem.penalty(x, ref.innovation)

    diff = value(x_hat, action) - value(ref.x_hat, ref.action)
    controls, means = saturation_controls(
        scenario, ref.x_hat[0, 0], ref.action[0, 0], ref.innovation
    )
    return LookaheadComparison(
        difference=control_variate_mean(diff, controls, means),
        changed=changed / (episodes * steps),
        episodes=episodes,
    )
