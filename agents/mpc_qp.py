"""The ``mpc`` agent's quadratic program: the horizon condensed onto the actions, per step.

For the decision vector a = (a_k, …, a_{k+H_k−1}) (3 H_k,) the cost is
aᵀHa + 2aᵀFx̂_k + x̂_kᵀCx̂_k (:class:`CondensedQP`), and its unconstrained minimizer is
a* = 𝒢_k x̂_k, the Riccati closed loop run forward (:func:`unconstrained_sequence_gain`).
Derivation: ``docs/agents.md``, "The condensed QP and its exact shortcut".
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np

from dg_env.agents.base import Array
from dg_env.params import Scenario
from dg_env.physics.discretize import model_sequence
from dg_env.task.cost import cost_matrices
from dg_env.task.riccati import RiccatiSolution, action_input_matrix, lqg_solution


class Prediction(NamedTuple):
    """The stacked prediction x_{k+i} = S^x_i x̂_k + S^u_i a, i = 1 … H_k."""

    Sx: Array
    """(H_k, 9, 9)"""
    Su: Array
    """(H_k, 9, 3 H_k)"""


def prediction_matrices(Phi: Array, B: Array) -> Prediction:
    """S^x, S^u of the horizon whose steps' Φ (H_k, 9, 9) and B (H_k, 9, 3) are given. A scalar
    x_{j+1} = 2 x_j + a_j over two steps: x_2 = 4 x_0 + 2 a_0 + a_1.

    >>> pred = prediction_matrices(np.full((2, 1, 1), 2.0), np.ones((2, 1, 1)))
    >>> pred.Sx[:, 0, 0].tolist(), pred.Su[1, 0].tolist()
    ([2.0, 4.0], [2.0, 1.0])
    """
    horizon, n, m = B.shape
    Sx = np.empty((horizon, n, n))
    Su = np.empty((horizon, n, m * horizon))
    sx, su = np.eye(n), np.zeros((n, m * horizon))
    for i in range(horizon):
        # S^x_{i+1} = Φ_{k+i} S^x_i;  S^u_{i+1} = Φ_{k+i} S^u_i + E_i B_{k+i}
        sx = Phi[i] @ sx
        su = Phi[i] @ su
        su[:, m * i : m * (i + 1)] += B[i]
        Sx[i], Su[i] = sx, su
    return Prediction(Sx=Sx, Su=Su)


class CondensedQP(NamedTuple):
    """The cost a^T H a + 2 a^T F x̂ + x̂^T C x̂ of the decision vector a (3 H_k,)."""

    H: Array
    """(3 H_k, 3 H_k) Hessian, symmetric PD."""
    F: Array
    """(3 H_k, 9) linear term's matrix."""
    C: Array
    """(9, 9) constant term's matrix."""


def condensed_qp(Phi: Array, B: Array, Q: Array, R: Array, P_terminal: Array) -> CondensedQP:
    """The condensed cost of the horizon: state weight W_i = Q on x_{k+1} … x_{k+H_k−1},
    W_{H_k} = P_terminal on x_{k+H_k}, R on every action, so that H = I ⊗ R + Σ S^uᵀ_i W_i S^u_i,
    F = Σ S^uᵀ_i W_i S^x_i, C = Σ S^xᵀ_i W_i S^x_i (:func:`prediction_matrices`).

    Parameters
    ----------
    Phi, B : ndarray, shapes (H_k, 9, 9), (H_k, 9, 3)
        The horizon's steps k … k + H_k − 1.
    Q, R : the cost weights (9, 9), (3, 3)
    P_terminal : ndarray, shape (9, 9)
        The Riccati value matrix P_{k+H_k} (the terminal term adds P − Q to x_{k+H_k}'s Q).
    """
    pred = prediction_matrices(Phi, B)
    horizon = len(B)
    # W_i = Q for i < H_k, W_{H_k} = P_{k+H_k}
    W = np.broadcast_to(Q, (horizon, *Q.shape)).copy()
    W[-1] = P_terminal
    SuT_W = pred.Su.transpose(0, 2, 1) @ W
    # H = I ⊗ R + Σ S^uᵀ W S^u, symmetrized against rounding
    hess = np.kron(np.eye(horizon), R) + np.sum(SuT_W @ pred.Su, axis=0)
    # F = Σ S^uᵀ W S^x;  C = Σ S^xᵀ W S^x
    F = np.sum(SuT_W @ pred.Sx, axis=0)
    C = np.sum(pred.Sx.transpose(0, 2, 1) @ W @ pred.Sx, axis=0)
    return CondensedQP(H=0.5 * (hess + hess.T), F=F, C=C)


def unconstrained_sequence_gain(Phi: Array, B: Array, K: Array) -> Array:
    """𝒢 (3 H_k, 9): the unconstrained minimizer a* = 𝒢 x̂_k, the Riccati closed loop run forward
    (block i is −K_{k+i} Ψ_i, Ψ_0 = I, Ψ_{i+1} = (Φ_{k+i} − B_{k+i} K_{k+i}) Ψ_i).

    Parameters
    ----------
    Phi, B, K : ndarray, shapes (H_k, 9, 9), (H_k, 9, 3), (H_k, 3, 9)
        The horizon's model and Riccati gains K_k … K_{k+H_k−1}.
    """
    horizon, n, m = B.shape
    G = np.empty((m * horizon, n))
    psi = np.eye(n)
    for i in range(horizon):
        # a_{k+i} = −K_{k+i} Ψ_i x̂_k;  Ψ_{i+1} = (Φ_{k+i} − B_{k+i} K_{k+i}) Ψ_i
        G[m * i : m * (i + 1)] = -K[i] @ psi
        psi = (Phi[i] - B[i] @ K[i]) @ psi
    return G


class MPCProblem:
    """A scenario's condensed problems for every step k, from its nominal model sequence, reward,
    limits and Riccati solution, with horizon H = ``horizon_steps`` (truncated at T); built on
    first use and kept."""

    def __init__(self, scenario: Scenario, horizon_steps: int) -> None:
        model = model_sequence(scenario)
        cost = cost_matrices(scenario.reward)
        self.n_steps = scenario.n_steps
        self.horizon_steps = horizon_steps
        self.Phi = np.asarray(model.Phi)
        self.B = action_input_matrix(model.Gamma, scenario.limits)
        self.Q, self.R = cost.Q, cost.R
        self.riccati: RiccatiSolution = lqg_solution(scenario)
        self._gains: dict[int, Array] = {}
        self._qps: dict[int, CondensedQP] = {}

    def steps(self, k: int) -> slice:
        """The horizon's steps k … k + H_k − 1, H_k = min(H, T − k)."""
        return slice(k, min(k + self.horizon_steps, self.n_steps))

    def gain(self, k: int) -> Array:
        """𝒢_k (3 H_k, 9) of :func:`unconstrained_sequence_gain`."""
        if k not in self._gains:
            s = self.steps(k)
            self._gains[k] = unconstrained_sequence_gain(self.Phi[s], self.B[s], self.riccati.K[s])
        return self._gains[k]

    def qp(self, k: int) -> CondensedQP:
        """Step k's :func:`condensed_qp`, with terminal P_{k+H_k}."""
        if k not in self._qps:
            s = self.steps(k)
            self._qps[k] = condensed_qp(
                self.Phi[s], self.B[s], self.Q, self.R, self.riccati.P[s.stop]
            )
        return self._qps[k]


@functools.lru_cache(maxsize=8)
def mpc_problem(scenario: Scenario, horizon_steps: int) -> MPCProblem:
    """The :class:`MPCProblem` of a scenario and horizon, shared by the agents (cached)."""
    return MPCProblem(scenario, horizon_steps)
