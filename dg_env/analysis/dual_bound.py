"""The information-relaxation (dual) lower bound on the cost of every policy inside the action
box, where the filter is exact (``scenario.filter_is_exact``). Derivation: ``docs/optimum.md``,
"The dual bound".

The estimate evolves as x̂_{k+1} = Φ_k x̂_k + B_k a_k + e_{k+1}, its innovations e_{k+1} white
and the same under every policy. The relaxation reveals an episode's innovations e_2 … e_T once
the first action is taken (``first_step="fixed"``: a_0, which only knows x̂_0, is one vector for
every episode, optimized) or all of them before it (``"relaxed"``), and subtracts the penalty
π = Σ_k [2 (Φ_k x̂_k + B_k a_k)ᵀ S_{k+1} e_{k+1} + e_{k+1}ᵀ S_{k+1} e_{k+1} − tr(S_{k+1} Σ^e_{k+1})],
zero-mean under every non-anticipative policy; S = the LQG value matrices by default. What is
left per episode is a box-constrained QP (:class:`~dg_env.analysis.relaxed_qp.RelaxedProblem`);
the mean of its optimal values bounds every admissible policy's E J from below.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.integrate
import scipy.optimize
import scipy.stats
from numpy.typing import ArrayLike, NDArray

from dg_env.analysis.moments import episode_generators
from dg_env.analysis.relaxed_qp import RelaxedProblem
from dg_env.analysis.statistics import ControlVariateEstimate, control_variate_mean
from dg_env.params import Scenario
from dg_env.progress import Progress
from dg_env.sim.plan import compile_scenario
from dg_env.sim.step import reset_batch, step_batch
from dg_env.task.cost import cost_matrices, reward_terms
from dg_env.task.riccati import action_input_matrix, lqg_solution

Array = NDArray[np.float64]


class Paths(NamedTuple):
    """Episodes of a clipped linear law on the env's batched step (:func:`clipped_law_paths`)."""

    x_hat: Array
    """(N, T + 1, 9) the filter's estimates x̂_0 … x̂_T [SI]."""
    action: Array
    """(N, T, 3) the actions a_0 … a_{T−1} (action units)."""
    innovation: Array
    """(N, T, 9) e_{k+1} = x̂_{k+1} − Φ_k x̂_k − B_k a_k."""
    cost: Array
    """(N,) the env's cost Σ_k x_{k+1}ᵀ Q x_{k+1} + a_kᵀ R a_k on the true state."""


def clipped_law_paths(
    scenario: Scenario, gains: ArrayLike, episodes: int, seed: int, box: float = 1.0
) -> Paths:
    """Run a_k = clip(−G_k x̂_k, −box, box) (G (T, 3, 9) or (3, 9) in action units per SI state)
    for ``episodes`` episodes, episode i on :func:`~dg_env.analysis.moments.episode_generators`
    ``(seed, episodes)[i]`` (the vector env's sub-env i after ``reset(seed=seed)``), without the
    divergence termination; a ValueError if ``episodes`` < 1."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    compiled = compile_scenario(scenario)
    T = scenario.n_steps
    G = np.broadcast_to(np.asarray(gains, float), (T, 3, 9))
    B = action_input_matrix(compiled.model.Gamma, scenario.limits)
    state = reset_batch(compiled, episode_generators(seed, episodes))
    x_hat = np.empty((episodes, T + 1, 9))
    action = np.empty((episodes, T, 3))
    cost = np.zeros(episodes)
    x_hat[:, 0] = state.x_hat
    for k in range(T):
        a = np.clip(-state.x_hat @ G[k].T, -box, box)
        state, _ = step_batch(compiled, state, a * compiled.u_max)
        x_hat[:, k + 1], action[:, k] = state.x_hat, a
        cost -= reward_terms(compiled.cost, state.x, a).reward
    Phi = np.broadcast_to(compiled.model.Phi, (T, 9, 9))
    innovation = (
        x_hat[:, 1:]
        - np.einsum("tij,ntj->nti", Phi, x_hat[:, :-1])
        - np.einsum("tij,ntj->nti", np.broadcast_to(B, (T, 9, 3)), action)
    )
    return Paths(x_hat=x_hat, action=action, innovation=innovation, cost=cost)


class DualBound(NamedTuple):
    """Per-episode values of the dual bound and of the reference law on the same episodes."""

    relaxed: Array
    """(N,) L_i: the relaxed problem's optimum plus Σ tr(Q P_{k+1}); mean: the lower bound."""
    reference: Array
    """(N,) the reference law's J̃_i − π_i, its cost on the estimate (plus Σ tr(Q P_{k+1})) less
    its penalty: mean E J_ref, and ≥ L_i on every episode (the law's path is feasible)."""
    reference_cost: Array
    """(N,) the reference law's cost on the true state, as the env charges it."""
    first_action: Array | None
    """(3,) the common a_0 of the ``first_step="fixed"`` relaxation; None for ``"relaxed"``."""
    controls: Array
    """(N, c) control variates of every episode (:func:`saturation_controls`)."""
    control_means: Array
    """(c,) their exact means."""

    def bound(self) -> ControlVariateEstimate:
        """The lower bound E L with its standard error (control variates)."""
        return control_variate_mean(self.relaxed, self.controls, self.control_means)

    def reference_mean(self) -> ControlVariateEstimate:
        """The clipped LQG law's E J from J̃ − π, with its standard error (control variates)."""
        return control_variate_mean(self.reference, self.controls, self.control_means)

    def gap(self) -> ControlVariateEstimate:
        """E[J̃ − π − L]: the paired bracket between the clipped LQG law and the bound."""
        return control_variate_mean(
            self.reference - self.relaxed, self.controls, self.control_means
        )


def scenario_problem(
    scenario: Scenario, penalty: str | ArrayLike = "lqg", box: float = 1.0
) -> tuple[RelaxedProblem, float]:
    """The :class:`RelaxedProblem` of a scenario whose filter is exact, and Σ_k tr(Q P_{k+1})
    (the estimation error's cost). ``penalty``: ``"lqg"`` (S = the LQG value matrices
    P_1 … P_T), ``"none"``, or the matrices S (T, 9, 9). A ValueError if the filter is not
    exact there (``scenario.filter_is_exact``) or ``penalty`` is unknown."""
    if not scenario.filter_is_exact:
        raise ValueError(
            f"scenario {scenario.name!r}: the dual bound needs a filter that is exact (every error "
            "drawn from its prior, no mismatch, no gate, no faults, no randomization)"
        )
    compiled = compile_scenario(scenario)
    T = scenario.n_steps
    Phi = np.broadcast_to(compiled.model.Phi, (T, 9, 9))
    B = np.broadcast_to(action_input_matrix(compiled.model.Gamma, scenario.limits), (T, 9, 3))
    weights = cost_matrices(scenario.reward)
    cov = compiled.cov
    e_cov = cov.K @ cov.S @ cov.K.transpose(0, 2, 1)
    if isinstance(penalty, str):
        if penalty not in ("lqg", "none"):
            raise ValueError(
                f"penalty must be 'lqg', 'none' or (T, 9, 9) matrices, got {penalty!r}"
            )
        S = lqg_solution(scenario).P[1:] if penalty == "lqg" else np.zeros((T, 9, 9))
    else:
        S = np.asarray(penalty, float)
    problem = RelaxedProblem(Phi, B, weights.Q, weights.R, S, e_cov, box)
    error_cost = float(np.einsum("ij,tji->", weights.Q, cov.P_post[1 : T + 1]))
    return problem, error_cost


def dual_bound(
    scenario: Scenario,
    episodes: int,
    seed: int,
    penalty: str | ArrayLike = "lqg",
    box: float = 1.0,
    first_step: str = "fixed",
    show_progress: bool = True,
) -> DualBound:
    """The dual bound's per-episode values on ``episodes`` episodes from ``seed`` (the env's
    seeds: episode i is the vector env's sub-env i), paired with the clipped LQG law's.

    Parameters
    ----------
    scenario : Scenario
        One whose filter is exact.
    penalty : "lqg", "none" or ndarray (T, 9, 9)
        The value matrices S_{k+1} of the penalty (:func:`scenario_problem`).
    box : float
        The action bound (1 in the env; wider for the sanity check without the box).
    first_step : "fixed" or "relaxed"
        Whether a_0 stays non-anticipative (one optimized vector for all episodes) or sees
        the whole path as the later actions do (the plain relaxation: a lower, looser bound).

    Raises
    ------
    ValueError
        As :func:`scenario_problem`; an unknown ``first_step``.
    """
    if first_step not in ("fixed", "relaxed"):
        raise ValueError(f"first_step must be 'fixed' or 'relaxed', got {first_step!r}")
    problem, error_cost = scenario_problem(scenario, penalty, box)
    law = lqg_solution(scenario).K
    paths = clipped_law_paths(scenario, law, episodes, seed, box)
    x0 = paths.x_hat[0, 0]
    if first_step == "fixed":
        a0, values = first_action_bound(problem, x0, paths.innovation, paths.action[0, 0])
    else:
        with Progress(episodes, "dual bound", "episode", enabled=show_progress) as bar:
            values = problem.values(x0, paths.innovation, bar)
        a0 = None
    reference = (
        problem.cost(paths.x_hat, paths.action)
        + error_cost
        - problem.penalty(paths.x_hat, paths.innovation)
    )
    controls, means = saturation_controls(scenario, x0, paths.action[0, 0], paths.innovation, box)
    return DualBound(
        relaxed=values + error_cost,
        reference=reference,
        reference_cost=paths.cost,
        first_action=a0,
        controls=controls,
        control_means=means,
    )


def first_action_bound(
    problem: RelaxedProblem, x0: ArrayLike, e: ArrayLike, start: ArrayLike
) -> tuple[Array, Array]:
    """The relaxation that keeps a_0 non-anticipative: min over one a_0 in the box (from
    ``start``) of the mean over episodes of the relaxed optimum with that a_0 (a convex,
    continuously differentiable function of a_0; L-BFGS-B with the envelope gradient). Returns
    a_0 (m,) and each episode's relaxed value (N,) at it. The minimum of a sample mean is biased
    low, which keeps the bound valid."""
    e = np.asarray(e, float)

    def mean_value(a0: Array) -> tuple[float, Array]:
        a = problem.solve(x0, e, first_action=a0)
        grad = problem.gradient(x0, e, a)[:, 0].mean(axis=0)
        return float(problem.objective(x0, e, a).mean()), grad

    box = problem.box
    found = scipy.optimize.minimize(
        mean_value,
        np.clip(np.asarray(start, float), -box, box),
        jac=True,
        method="L-BFGS-B",
        bounds=list(zip(-box, box, strict=True)),
        options={"ftol": 1e-12, "gtol": 1e-9},
    )
    a0 = np.asarray(found.x, float)
    return a0, problem.objective(x0, e, problem.solve(x0, e, first_action=a0))


def _tail_moment(mean: float, sd: float, edge: float, power: int) -> float:
    # E[(|z| − edge)_+^power] for z ~ N(mean, sd²), both tails by quadrature
    def tail(sign: float) -> float:
        def integrand(t: float) -> float:
            return float(t**power * scipy.stats.norm.pdf(sign * (edge + t), mean, sd))

        return float(scipy.integrate.quad(integrand, 0.0, np.inf, epsabs=0, epsrel=1e-12)[0])

    return tail(1.0) + tail(-1.0)


def saturation_controls(
    scenario: Scenario, x0: ArrayLike, a0: ArrayLike, e: ArrayLike, box: float = 1.0
) -> tuple[Array, Array]:
    """Control variates for the bound and the clipped law's cost: how far the unclipped LQG
    action at step 1, z = −K_1 (Φ_0 x̂_0 + B_0 a_0 + e_1) (Gaussian), lies outside the box,
    (|z_j| − box)_+^p for p = 2, 3, 4 on each action j that can leave it; returns the (N, c)
    controls of the innovation paths e (N, T, 9) and their exact (c,) means. The box binds most
    right after the first update, so these carry most of the episodes' spread
    (``docs/optimum.md``, "The dual bound")."""
    compiled = compile_scenario(scenario)
    T = scenario.n_steps
    e = np.asarray(e, float)
    K1 = lqg_solution(scenario).K[1]
    B0 = np.broadcast_to(action_input_matrix(compiled.model.Gamma, scenario.limits), (T, 9, 3))[0]
    Phi0 = np.broadcast_to(compiled.model.Phi, (T, 9, 9))[0]
    shift = -K1 @ (Phi0 @ np.asarray(x0, float) + B0 @ np.asarray(a0, float))
    z = shift - e[:, 0] @ K1.T
    cov = compiled.cov
    e_cov = cov.K[0] @ cov.S[0] @ cov.K[0].T
    sd = np.sqrt(np.einsum("ai,ij,aj->a", K1, e_cov, K1))
    columns, means = [], []
    for j in np.flatnonzero(sd * 8 > box - np.abs(shift)).tolist():
        for power in (2, 3, 4):
            columns.append(np.maximum(np.abs(z[:, j]) - box, 0.0) ** power)
            means.append(_tail_moment(float(shift[j]), float(sd[j]), box, power))
    return np.array(columns).T.reshape(len(e), -1), np.array(means)
