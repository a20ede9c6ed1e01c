r"""The quadratic cost: one definition for the reward, the divergence test and the LQG weights.

The env's reward at step k is the negative cost of the true state after the step and of the
(clipped) action held over it:

.. math::

    r_k = -\left[(\gamma_{k+1}/\gamma_{ref})^2 + w_\beta (\beta_{k+1}/\beta_{ref})^2
          + w_u \lVert a_k \rVert^2\right] = -\left[x_{k+1}^T Q x_{k+1} + a_k^T R a_k\right],

with :math:`Q = \operatorname{diag}(w_\beta/\beta_{ref}^2,\ 1/\gamma_{ref}^2,\ 0, \dots, 0)`
(x in SI) and :math:`R = w_u I_3` (a in [−1, 1]). An episode ends (``terminated``) when
:math:`|\beta|` or :math:`|\gamma|` exceeds the scenario's divergence limit.

The functions that evaluate it take (N,) arrays or Python floats alike: the same IEEE
arithmetic either way, so the single env (which passes Python numbers, sparing numpy's cost
of about 0.4 µs per operation on one-element arrays) gets the bits of a batch of one.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from dg_env.params import Reward
from dg_env.physics.model import N_STATES, StateIndex
from dg_env.task.spaces import ACTION_DIM

Array = NDArray[np.float64]


class CostWeights(NamedTuple):
    """The weights of β², γ² [1/rad²] and ‖a‖² in the cost."""

    tilt: float
    """w_β / β_ref²."""
    heading: float
    """1 / γ_ref²."""
    action: float
    """w_u."""


def cost_weights(reward: Reward) -> CostWeights:
    """The cost's weights from the scenario's ``reward`` section.

    Examples
    --------
    >>> w = cost_weights(Reward(tilt_weight=0.0, action_weight=0.5))
    >>> w.tilt, w.action
    (0.0, 0.5)
    """
    return CostWeights(
        tilt=float(reward.tilt_weight / reward.tilt_ref_rad**2),
        heading=float(1.0 / reward.heading_ref_rad**2),
        action=float(reward.action_weight),
    )


class CostMatrices(NamedTuple):
    """Weights of J = Σ x_kᵀ Q x_k + Σ a_kᵀ R a_k (x in SI, a the action in [−1, 1])."""

    Q: Array
    """(9, 9) diagonal, nonzero on β and γ only."""
    R: Array
    """(3, 3) w_u I."""


def cost_matrices(reward: Reward) -> CostMatrices:
    """Q and R of the cost (module docstring), from the same weights as the reward.

    Examples
    --------
    >>> Q, R = cost_matrices(Reward())
    >>> Q.shape, R.shape, int(np.count_nonzero(Q))
    ((9, 9), (3, 3), 2)
    """
    w = cost_weights(reward)
    Q = np.zeros((N_STATES, N_STATES))
    # (γ/γ_ref)² + w_β (β/β_ref)² = xᵀ Q x
    Q[StateIndex.BETA, StateIndex.BETA] = w.tilt
    Q[StateIndex.GAMMA, StateIndex.GAMMA] = w.heading
    # w_u ‖a‖² = aᵀ R a
    R = w.action * np.eye(ACTION_DIM)
    return CostMatrices(Q=Q, R=R)


class RewardTerms(NamedTuple):
    """Terms of r = −[(γ/γ_ref)² + w_β (β/β_ref)² + w_u ‖a‖²] (positive costs): each (N,)
    arrays or Python floats, as the arguments of :func:`cost_terms` were."""

    heading: Any
    tilt: Any
    action: Any
    reward: Any


def cost_terms(w: CostWeights, beta: Any, gamma: Any, a0: Any, a1: Any, a2: Any) -> RewardTerms:
    """The cost's terms from the true β, γ [rad] and the clipped action's three entries.

    Examples
    --------
    >>> w = CostWeights(tilt=1.0, heading=2.0, action=0.5)
    >>> cost_terms(w, 1.0, 1.0, 1.0, 0.0, 0.0).reward
    -3.5
    """
    # w_β (β/β_ref)², (γ/γ_ref)², w_u ‖a‖², column by column (numpy reduces a 2- or 3-long
    # last axis several times slower than it adds columns)
    tilt = w.tilt * (beta * beta)
    heading = w.heading * (gamma * gamma)
    act = w.action * (a0 * a0 + a1 * a1 + a2 * a2)
    return RewardTerms(heading, tilt, act, -(heading + tilt + act))


def reward_terms(w: CostWeights, x: Array, action: Array) -> RewardTerms:
    """:func:`cost_terms` of a batch: true errors ``x`` (N, 9) [SI], clipped actions (N, 3)."""
    a = action
    return cost_terms(w, x[:, StateIndex.BETA], x[:, StateIndex.GAMMA], a[:, 0], a[:, 1], a[:, 2])


def beyond_limit(limit_rad: float, beta: Any, gamma: Any) -> Any:
    """|β| or |γ| past the divergence limit, for (N,) arrays or Python floats.

    >>> bool(beyond_limit(0.1, 0.0, -0.2))
    True
    """
    return (abs(beta) > limit_rad) | (abs(gamma) > limit_rad)


def diverged(limit_rad: float, x: Array) -> NDArray[np.bool_]:
    """(N,) True where the true |γ| or |β| of ``x`` (N, 9) exceeds ``limit_rad``."""
    result: NDArray[np.bool_] = beyond_limit(
        limit_rad, x[:, StateIndex.BETA], x[:, StateIndex.GAMMA]
    )
    return result
