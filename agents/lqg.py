"""The LQG optimum for the env's quadratic reward: finite-horizon Riccati gains on the estimate.

The env's reward at step k is :math:`r_k = -[(\\gamma_{k+1}/\\gamma_{ref})^2 + w_\\beta
(\\beta_{k+1}/\\beta_{ref})^2 + w_u \\lVert a_k \\rVert^2]` on the true state after the step
(:mod:`dg_env.task.cost`), so an episode's return is −J with

.. math::

    J = \\sum_{k=1}^{T} x_k^T Q x_k + \\sum_{k=0}^{T-1} a_k^T R a_k, \\qquad
    Q = \\operatorname{diag}(w_\\beta/\\beta_{ref}^2,\\ 1/\\gamma_{ref}^2,\\ 0, \\dots, 0),
    \\quad R = w_u I_3,

for the dynamics :math:`x_{k+1} = \\Phi_k x_k + B_k a_k + w_k`, :math:`w_k \\sim N(0, W_k)`,
with the action input :math:`B_k = \\Gamma_k \\operatorname{diag}(u_{\\max})`
(:func:`dg_env.physics.discretize.model_sequence`, :func:`dg_env.task.spaces.action_to_control`) and
:math:`W_k = Q_{d,k}`.

Notes
-----
The 9-state infinite-horizon DARE has no solution: the systematic drifts are uncontrollable
with eigenvalue 1. The episode is finite, so the gains come from the time-varying Riccati
recursion over it, backwards from :math:`P_T = Q`, :math:`c_T = 0`:

.. math::

    K_k = (R + B_k^T P_{k+1} B_k)^{-1} B_k^T P_{k+1} \\Phi_k,

    P_k = Q + (\\Phi_k - B_k K_k)^T P_{k+1} (\\Phi_k - B_k K_k) + K_k^T R K_k,

    c_k = c_{k+1} + \\operatorname{tr}(P_{k+1} W_k).

With full state information, :math:`V_k(x) = x^T P_k x + c_k` is the optimal expected cost
from step k counting its own state cost :math:`x^T Q x`, and it solves the Bellman equation

.. math::

    V_k(x) = x^T Q x + \\min_a \\left[a^T R a + E\\, V_{k+1}(\\Phi_k x + B_k a + w_k)\\right],

whose minimizer is :math:`a = -K_k x`; the optimal :math:`E J` from a known :math:`x_0` is
:math:`V_0(x_0) - x_0^T Q x_0`. The disturbance states (drifts, bias) enter through
:math:`\\Phi_k`, so their columns of :math:`K_k` feed them forward exactly.

The filter's estimate :math:`\\hat x_k` is the conditional mean of :math:`x_k` when its model is
right (scenario ``nominal``), and then the certainty-equivalent law
:math:`a_k = -K_k \\hat x_k` is the optimal LQG controller for :math:`E J` (separation
principle). Its expected cost is the full-information one plus the price of the estimation
error :math:`e_k = x_k - \\hat x_k`, whose covariance :math:`P^f_k` is the filter's posterior:

.. math::

    E J = E[x_0^T (P_0 - Q) x_0] + c_0
        + \\sum_{k=0}^{T-1} \\operatorname{tr}
          \\left(K_k^T (R + B_k^T P_{k+1} B_k) K_k P^f_k\\right).

The agent clips :math:`a_k` to [−1, 1] (the action limits); where that binds, the law is no
longer exactly optimal. It reads k from the observation's elapsed fraction k/T.

References
----------
D. P. Bertsekas, *Dynamic Programming and Optimal Control*, vol. 1, ch. 4 (finite-horizon
LQ, certainty equivalence). ``docs/model.md``, "Results the paper reports" (6): the paper expects
optimal control to improve on its gains.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from dg_env.agents.base import Agent, Array
from dg_env.analysis.moments import expected_cost
from dg_env.params import ControlLimits, Scenario
from dg_env.physics.discretize import model_sequence
from dg_env.task.cost import cost_matrices
from dg_env.task.spaces import OBS_ELAPSED, control_limits_vector, estimate_from_observation


def action_input_matrix(Gamma: Array, limits: ControlLimits) -> Array:
    """B = Γ diag(u_max): the action's input matrix, for Γ (..., 9, 3) acting on u in SI."""
    # B = Γ diag(u_max), since u = diag(u_max) a
    return np.asarray(Gamma) * control_limits_vector(limits)


class RiccatiSolution(NamedTuple):
    """The finite-horizon recursion's gains, value matrices and constants."""

    K: Array
    """(T, m, n) gains K_k: a_k = −K_k x_k."""
    P: Array
    """(T + 1, n, n) value matrices, P_T = Q."""
    c: Array
    """(T + 1,) value constants, c_T = 0 (zero when no noise covariance is given)."""


def riccati_recursion(
    Phi: Array, B: Array, Q: Array, R: Array, W: Array | None = None
) -> RiccatiSolution:
    """Backward Riccati recursion of the finite-horizon LQ problem (see the module Notes).

    Parameters
    ----------
    Phi : ndarray, shape (T, n, n)
        State transition of each step.
    B : ndarray, shape (T, n, m)
        Input matrix of each step.
    Q : ndarray, shape (n, n)
        State weight, on x_1 … x_T (symmetric PSD).
    R : ndarray, shape (m, m)
        Input weight (symmetric PD).
    W : ndarray, shape (T, n, n), optional
        Process-noise covariance of each step; gives the constants c_k (not the gains).

    Returns
    -------
    RiccatiSolution
        K_0 … K_{T−1}, P_0 … P_T, c_0 … c_T.

    Examples
    --------
    A scalar x_{k+1} = x_k + a_k with q = r = 1 over one step: P_1 = 1, K_0 = 1/2, P_0 = 3/2.

    >>> one = np.ones((1, 1, 1))
    >>> sol = riccati_recursion(one, one, np.eye(1), np.eye(1))
    >>> float(sol.K[0, 0, 0]), float(sol.P[0, 0, 0])
    (0.5, 1.5)
    """
    Phi = np.asarray(Phi, dtype=float)
    B = np.asarray(B, dtype=float)
    T, n, m = B.shape
    if Phi.shape != (T, n, n) or Q.shape != (n, n) or R.shape != (m, m):
        raise ValueError(
            f"shapes do not fit: Phi {Phi.shape}, B {B.shape}, Q {Q.shape}, R {R.shape}"
        )
    K = np.empty((T, m, n))
    P = np.empty((T + 1, n, n))
    c = np.zeros(T + 1)
    # P_T = Q, c_T = 0
    P[T] = Q
    for k in range(T - 1, -1, -1):
        Pn, Phi_k, B_k = P[k + 1], Phi[k], B[k]
        PB = Pn @ B_k
        # K_k = (R + Bᵀ P_{k+1} B)⁻¹ Bᵀ P_{k+1} Φ, by solve, never inv
        K[k] = np.linalg.solve(R + B_k.T @ PB, PB.T @ Phi_k)
        closed = Phi_k - B_k @ K[k]
        # P_k = Q + (Φ − B K)ᵀ P_{k+1} (Φ − B K) + Kᵀ R K: the Joseph-like form stays
        # symmetric PSD under rounding (equal to Q + Φᵀ P (Φ − B K) at the optimal K)
        Pk = Q + closed.T @ Pn @ closed + K[k].T @ R @ K[k]
        P[k] = 0.5 * (Pk + Pk.T)
        # c_k = c_{k+1} + tr(P_{k+1} W_k)
        c[k] = c[k + 1] + (0.0 if W is None else float(np.einsum("ij,ji->", Pn, W[k])))
    return RiccatiSolution(K=K, P=P, c=c)


@functools.lru_cache(maxsize=32)
def lqg_solution(scenario: Scenario) -> RiccatiSolution:
    """The Riccati solution for a scenario's nominal model and reward (cached per scenario)."""
    model = model_sequence(scenario)
    cost = cost_matrices(scenario.reward)
    B = action_input_matrix(model.Gamma, scenario.limits)
    return riccati_recursion(model.Phi, B, cost.Q, cost.R, model.Qd)


def expected_lqg_cost(
    solution: RiccatiSolution,
    B: Array,
    Q: Array,
    R: Array,
    x0_mean: Array,
    x0_cov: Array,
    P_filter: Array,
) -> float:
    """E J of the unclipped certainty-equivalent law a_k = −K_k x̂_k, where the filter is exact.

    The closed form of the module Notes: it holds only where the filter's estimate is the
    conditional mean and ``P_filter`` is the covariance of its error, that is where
    ``scenario.filter_is_exact`` (every initial state drawn from the filter's own prior, no
    mismatch, faults, gate or randomization). Elsewhere it is not the law's cost: on
    ``paper`` (systematic errors fixed at their values, not drawn from P0) it returns
    nominal's 226.85 while the law's exact cost is 227.72. The cost on any linear scenario is
    :func:`unclipped_lqg_cost` (moment propagation, :func:`dg_env.analysis.moments.expected_cost`);
    this closed form is kept as the independent check of it where both hold.

    Parameters
    ----------
    solution : RiccatiSolution
        From :func:`riccati_recursion` with the noise covariances W given.
    B : ndarray, shape (T, n, m)
    Q, R : the cost weights
    x0_mean, x0_cov : mean (n,) and covariance (n, n) of the true initial state
    P_filter : ndarray, shape (T + 1, n, n) or more
        The filter's posterior covariance at steps 0 … T−1 (only the first T are used).
    """
    K, P, c = solution
    T = len(K)
    # E[x0ᵀ M x0] = mᵀ M m + tr(M Σ0), M = P_0 − Q
    M = P[0] - Q
    cost = float(x0_mean @ M @ x0_mean + np.einsum("ij,ji->", M, x0_cov)) + float(c[0])
    for k in range(T):
        # tr(K_kᵀ (R + B_kᵀ P_{k+1} B_k) K_k P^f_k): the price of the estimation error
        weight = K[k].T @ (R + B[k].T @ P[k + 1] @ B[k]) @ K[k]
        cost += float(np.einsum("ij,ji->", weight, P_filter[k]))
    return cost


def unclipped_lqg_cost(scenario: Scenario) -> float:
    """Exact E J of the unclipped law a_k = −K_k x̂_k on any linear scenario.

    By moment propagation of truth and filter (:func:`dg_env.analysis.moments.expected_cost`), with
    the gains of :func:`lqg_solution`; equal to :func:`expected_lqg_cost` where the filter is
    exact, and right also where it is not (fixed systematic values, a mismatched truth).

    Raises
    ------
    ValueError
        If the scenario is not linear (:func:`dg_env.analysis.moments.linearity_error`).

    Examples
    --------
    >>> from dg_env.scenarios.loader import load_scenario
    >>> round(unclipped_lqg_cost(load_scenario("paper")), 2)
    227.72
    """
    return expected_cost(scenario, lqg_solution(scenario).K).total


def lower_bound(scenario: Scenario) -> float | None:
    r"""A proven lower bound on every admissible policy's E J where the filter is exact, else
    None: the exact cost of the unclipped LQG law (:func:`unclipped_lqg_cost`).

    Notes
    -----
    Where ``scenario.filter_is_exact``, the Kalman filter's x̂_k is the conditional mean of
    x_k given the measurements, and by the separation principle the law a_k = −K_k x̂_k
    minimizes E J over every causal policy, a_k any function (randomized or not) of
    y_1 … y_k and a_0 … a_{k−1}, with a_k unbounded. An admissible policy of the env is one
    of these: it sees observations that are functions of that history, and the env applies
    its action clipped to the box [−1, 1]³, which only removes policies. So

    .. math::

        \min_{\pi\ \text{causal}} E J \;\le\;
        \min_{\pi\ \text{causal},\ |a_k| \le 1} E J \;\le\; E J(\pi)
        \quad \text{for every admissible } \pi .

    J counts all T steps (as :func:`dg_env.analysis.moments.expected_cost` does). The env ends an
    episode whose |β| or |γ| passes the divergence limit and charges nothing after it, so the
    bound covers the env's cost of policies whose episodes run to T; one that diverges is not
    covered by this argument, though on ``nominal`` the step that crosses the limit alone
    costs (10 deg / 10 arcmin)² = 3600, sixteen times the bound. Where the filter is not
    exact (fixed systematic values, a mismatch, faults, a gate, randomization) the filter's x̂
    is not the conditional mean, a better estimator could beat this law, and there is no
    bound: None.

    Examples
    --------
    >>> from dg_env.scenarios.loader import load_scenario
    >>> round(lower_bound(load_scenario("nominal")), 2), lower_bound(load_scenario("paper"))
    (226.85, None)
    """
    if not scenario.filter_is_exact:
        return None
    return unclipped_lqg_cost(scenario)


def elapsed_steps(obs: Array, n_steps: int) -> NDArray[np.int64]:
    """Step k (N,) from the observations' elapsed fraction k/T (index 24).

    Raises
    ------
    ValueError
        If k/T · T is not an integer to within 1e-3 (an observation from a scenario with a
        different episode length), or k is outside 0 … T.
    """
    steps = obs[:, OBS_ELAPSED] * n_steps
    k = np.rint(steps)
    if np.any(np.abs(steps - k) > 1e-3) or np.any(k < 0) or np.any(k > n_steps):
        raise ValueError(
            f"observation index {OBS_ELAPSED} (elapsed fraction k/T) does not give a step "
            f"k in 0..{n_steps} for this scenario's T = {n_steps}: got k/T · T = "
            f"{steps[:4].tolist()}"
        )
    return k.astype(np.int64)


class LQGAgent(Agent):
    """a_k = −K_k x̂_k, clipped: the LQG optimum of the env's expected cost (module Notes).

    Parameters
    ----------
    scenario : Scenario
        Its nominal model gives Φ_k, Γ_k; its reward Q, R; its limits B_k; its T the horizon.

    Examples
    --------
    >>> from dg_env.scenarios.loader import load_scenario
    >>> agent = LQGAgent(load_scenario("nominal"))
    >>> agent.gains.shape
    (300, 3, 9)
    """

    name = "lqg"

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.limits_vector = control_limits_vector(scenario.limits)
        self.n_steps = scenario.n_steps
        self.gains = lqg_solution(scenario).K

    def control_gains_si(self, k: int = 0) -> Array:
        """(3, 9) gain of step k in SI, u = −G x̂ with G = diag(u_max) K_k [1/s on β, γ]."""
        # u = diag(u_max) a = −diag(u_max) K_k x̂
        return control_limits_vector(self.scenario.limits)[:, None] * self.gains[k]

    def linear_gains(self, n_steps: int) -> Array:
        """G_k = K_k (T, 3, 9): the unclipped law a_k = −K_k x̂_k."""
        if n_steps != self.n_steps:
            raise ValueError(f"lqg gains are for T = {self.n_steps} steps, asked for {n_steps}")
        return np.array(self.gains)

    def act(self, obs: Array) -> Array:
        """a = −K_k x̂ (unclipped), k read from the observation; at k = T, K_{T−1}."""
        k = np.minimum(elapsed_steps(obs, self.n_steps), self.n_steps - 1)
        x_hat = estimate_from_observation(obs)
        # a_k = −K_k x̂_k
        return -np.einsum("nij,nj->ni", self.gains[k], x_hat)
