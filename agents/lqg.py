"""The LQG optimum for the env's quadratic reward: finite-horizon Riccati gains on the estimate.

:class:`LQGAgent` acts a_k = clip(−K_k x̂_k, −1, 1), K_k from the backward Riccati recursion of
the env's cost on the scenario's nominal model, x_{k+1} = Φ_k x_k + B_k a_k + w_k with
B_k = Γ_k diag(u_max). Derivation: ``docs/optimum.md``, "The finite-horizon Riccati gains" and
"Why the LQG cost bounds every policy".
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
    """Backward Riccati recursion of the finite-horizon LQ problem, from P_T = Q, c_T = 0:
    K_k = (R + B_kᵀP_{k+1}B_k)⁻¹ B_kᵀP_{k+1}Φ_k,
    P_k = Q + (Φ_k − B_kK_k)ᵀP_{k+1}(Φ_k − B_kK_k) + K_kᵀRK_k, c_k = c_{k+1} + tr(P_{k+1}W_k);
    a ValueError if the shapes do not fit one another.

    Parameters
    ----------
    Phi, B : ndarray, shapes (T, n, n), (T, n, m)
        Each step's transition and input matrix.
    Q, R : ndarray, shapes (n, n), (m, m)
        State weight on x_1 … x_T (symmetric PSD), input weight (symmetric PD).
    W : ndarray, shape (T, n, n), optional
        Each step's process-noise covariance; gives the constants c_k (not the gains).

    Returns
    -------
    RiccatiSolution
        K_0 … K_{T−1}, P_0 … P_T, c_0 … c_T.

    x_{k+1} = x_k + a_k, q = r = 1, one step: P_1 = 1, K_0 = 1/2, P_0 = 3/2.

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
    """The :func:`riccati_recursion` of a scenario's nominal model, reward and limits, with
    W_k = Q_d,k (cached per scenario)."""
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
    """E J of the unclipped law a_k = −K_k x̂_k in closed form, E[x_0ᵀ(P_0 − Q)x_0] + c_0 +
    Σ_k tr(K_kᵀ(R + B_kᵀP_{k+1}B_k)K_k P^f_k): valid only where ``scenario.filter_is_exact``
    (elsewhere :func:`unclipped_lqg_cost`; ``docs/optimum.md``, "The finite-horizon Riccati gains").

    Parameters
    ----------
    solution : RiccatiSolution
        From :func:`riccati_recursion` with the noise covariances W given.
    B, Q, R : ndarray, shapes (T, n, m), (n, n), (m, m)
        The input matrices and the cost weights.
    x0_mean, x0_cov : ndarray, shapes (n,), (n, n)
        Mean and covariance of the true initial state.
    P_filter : ndarray, shape (≥ T, n, n)
        The filter's posterior covariance P^f_k at steps 0 … T−1 (only the first T are used).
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
    """Exact E J of the unclipped law a_k = −K_k x̂_k on any linear scenario, by moment propagation
    (:func:`dg_env.analysis.moments.expected_cost`) with :func:`lqg_solution`'s gains; a
    ValueError for a scenario that is not linear (:func:`dg_env.analysis.moments.linearity_error`).

    >>> from dg_env.scenarios import load_scenario
    >>> round(unclipped_lqg_cost(load_scenario("paper")), 2)
    227.72
    """
    return expected_cost(scenario, lqg_solution(scenario).K).total


def lower_bound(scenario: Scenario) -> float | None:
    """A proven lower bound on every admissible policy's E J where ``scenario.filter_is_exact``
    (for the policies whose episodes run to T): the exact cost of the unclipped LQG law
    (:func:`unclipped_lqg_cost`); else None. Proof: ``docs/optimum.md``, "Why the LQG cost
    bounds every policy".

    >>> from dg_env.scenarios import load_scenario
    >>> round(lower_bound(load_scenario("nominal")), 2), lower_bound(load_scenario("paper"))
    (226.85, None)
    """
    if not scenario.filter_is_exact:
        return None
    return unclipped_lqg_cost(scenario)


def elapsed_steps(obs: Array, n_steps: int) -> NDArray[np.int64]:
    """Step k (N,) from the observations' (N, ≥ 25) elapsed fraction k/T (index 24).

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
    """a_k = −K_k x̂_k, clipped: the LQG optimum of the env's expected cost (module docstring).

    Parameters
    ----------
    scenario : Scenario
        Its nominal model gives Φ_k, Γ_k; its reward Q, R; its limits B_k; its T the horizon.

    >>> from dg_env.scenarios import load_scenario
    >>> LQGAgent(load_scenario("nominal")).gains.shape
    (300, 3, 9)
    """

    name = "lqg"

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.limits_vector = control_limits_vector(scenario.limits)
        self.n_steps = scenario.n_steps
        self.gains = lqg_solution(scenario).K

    def control_gains_si(self, k: int = 0) -> Array:
        """(3, 9) gain G of step k in SI, u = −G x̂ with G = diag(u_max) K_k [1/s on β, γ]."""
        # u = diag(u_max) a = −diag(u_max) K_k x̂
        return control_limits_vector(self.scenario.limits)[:, None] * self.gains[k]

    def linear_gains(self, n_steps: int) -> Array:
        """G_k = K_k (T, 3, 9) of the unclipped law a_k = −K_k x̂_k; a ValueError unless ``n_steps``
        is the scenario's T."""
        if n_steps != self.n_steps:
            raise ValueError(f"lqg gains are for T = {self.n_steps} steps, asked for {n_steps}")
        return np.array(self.gains)

    def act(self, obs: Array) -> Array:
        """a = −K_k x̂ (N, 3), unclipped, k read from the observation (at k = T, K_{T−1}); a
        ValueError if k/T gives no step of this scenario (:func:`elapsed_steps`)."""
        k = np.minimum(elapsed_steps(obs, self.n_steps), self.n_steps - 1)
        x_hat = estimate_from_observation(obs)
        # a_k = −K_k x̂_k
        return -np.einsum("nij,nj->ni", self.gains[k], x_hat)
