"""The ``mpc`` agent's quadratic program: the horizon condensed onto the actions, per step.

Notes
-----
**Condensing.** With the decision vector :math:`\\mathbf a = (a_k, \\dots, a_{k+H_k-1})`
(3H_k entries) the predicted states are :math:`x_{k+i} = S^x_i \\hat x_k + S^u_i \\mathbf a`,

.. math::

    S^x_1 = \\Phi_k, \\quad S^x_{i+1} = \\Phi_{k+i} S^x_i, \\qquad
    S^u_1 = [B_k\\ 0 \\cdots 0], \\quad S^u_{i+1} = \\Phi_{k+i} S^u_i + E_i B_{k+i},

with :math:`E_i` placing a 9 × 3 block in block column i. The cost is then
:math:`\\mathbf a^T \\mathcal H \\mathbf a + 2 \\mathbf a^T \\mathcal F \\hat x_k + \\hat x_k^T
\\mathcal C \\hat x_k` with

.. math::

    \\mathcal H = I_{H_k} \\otimes R + \\sum_{i=1}^{H_k} S^{uT}_i W_i S^u_i, \\quad
    \\mathcal F = \\sum_{i=1}^{H_k} S^{uT}_i W_i S^x_i, \\quad
    \\mathcal C = \\sum_{i=1}^{H_k} S^{xT}_i W_i S^x_i,

:math:`W_i = Q` for :math:`i < H_k` and :math:`W_{H_k} = P_{k+H_k}`. OSQP gets
:math:`\\tfrac12 \\mathbf a^T P \\mathbf a + q^T \\mathbf a` with :math:`P = \\mathcal H`,
:math:`q = \\mathcal F \\hat x_k` (the cost halved: the same minimizer), and the box
:math:`-1 \\le I \\mathbf a \\le 1`.

**The exact shortcut.** The unconstrained minimizer is
:math:`\\mathbf a^\\star = -\\mathcal H^{-1} \\mathcal F \\hat x_k = \\mathcal G_k \\hat x_k`,
with the minimum cost :math:`\\hat x_k^T (\\mathcal C - \\mathcal F^T \\mathcal H^{-1}
\\mathcal F) \\hat x_k = \\hat x_k^T (P_k - Q) \\hat x_k`, and by dynamic programming
:math:`\\mathcal G_k` is the Riccati closed loop run forward:

.. math::

    \\mathcal G_k = \\begin{bmatrix} -K_k \\Psi_0 \\\\ \\vdots \\\\
        -K_{k+H_k-1} \\Psi_{H_k-1} \\end{bmatrix}, \\qquad
    \\Psi_0 = I, \\quad \\Psi_{i+1} = (\\Phi_{k+i} - B_{k+i} K_{k+i}) \\Psi_i.

The problem is convex, so where every entry of :math:`\\mathbf a^\\star` lies in [−1, 1] it is
the constrained solution too; only the envs whose unconstrained sequence leaves the box are
given to OSQP. (On ``nominal`` that is 0.1 % of the steps, all at steps 1 and 2, where the
first updates move the estimate most.)

References
----------
F. Borrelli, A. Bemporad, M. Morari, *Predictive Control for Linear and Hybrid Systems*
(2017), ch. 8 (batch approach, condensing) and ch. 12. B. Stellato et al., "OSQP: an
operator splitting solver for quadratic programs", *Math. Prog. Comp.* 12 (2020).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np

from dg_env.agents.base import Array
from dg_env.agents.lqg import RiccatiSolution, action_input_matrix, lqg_solution
from dg_env.params import Scenario
from dg_env.physics.discretize import model_sequence
from dg_env.task.cost import cost_matrices


class Prediction(NamedTuple):
    """The stacked prediction x_{k+i} = S^x_i x̂_k + S^u_i a, i = 1 … H_k (module Notes)."""

    Sx: Array
    """(H_k, 9, 9)"""
    Su: Array
    """(H_k, 9, 3 H_k)"""


def prediction_matrices(Phi: Array, B: Array) -> Prediction:
    """S^x, S^u of the horizon whose steps' Φ (H_k, 9, 9) and B (H_k, 9, 3) are given.

    Examples
    --------
    A scalar x_{j+1} = 2 x_j + a_j over two steps: x_2 = 4 x_0 + 2 a_0 + a_1.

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
    """The condensed cost of the horizon (module Notes): state weight Q on x_{k+1} …
    x_{k+H_k−1}, P_terminal on x_{k+H_k}, R on every action.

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
    """𝒢 (3 H_k, 9): the unconstrained minimizer a* = 𝒢 x̂_k, the Riccati closed loop run forward.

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
    """A scenario's condensed problems for every step k, built on first use and kept.

    Parameters
    ----------
    scenario : Scenario
        Its nominal model sequence, reward, limits and Riccati solution.
    horizon_steps : int
        H (truncated at T).
    """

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
