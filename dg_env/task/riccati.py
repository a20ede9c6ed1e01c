"""The finite-horizon LQ problem of the env's cost on a scenario's nominal model: the backward
Riccati recursion (:func:`riccati_recursion`) and its solution per scenario
(:func:`lqg_solution`), the gains of the ``lqg`` agent and the value matrices of the dual bound.
Derivation: ``docs/optimum.md``, "The finite-horizon Riccati gains".
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from dg_env.params import ControlLimits, Scenario
from dg_env.physics.discretize import model_sequence
from dg_env.task.cost import cost_matrices
from dg_env.task.spaces import control_limits_vector

Array = NDArray[np.float64]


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
