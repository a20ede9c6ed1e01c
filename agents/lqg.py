"""The LQG optimum for the env's quadratic reward: finite-horizon Riccati gains on the estimate.

:class:`LQGAgent` acts a_k = clip(−K_k x̂_k, −1, 1), K_k from the backward Riccati recursion of
the env's cost on the scenario's nominal model, x_{k+1} = Φ_k x_k + B_k a_k + w_k with
B_k = Γ_k diag(u_max). Derivation: ``docs/optimum.md``, "The finite-horizon Riccati gains" and
"Why the LQG cost bounds every policy".
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from dg_env.agents.base import Agent, Array
from dg_env.analysis.moments import expected_cost
from dg_env.params import Scenario
from dg_env.task.riccati import (
    RiccatiSolution,
    lqg_solution,
)
from dg_env.task.spaces import OBS_ELAPSED, control_limits_vector, estimate_from_observation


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
