"""The filter's covariance recursion over a whole episode, computed once per scenario: P⁻ =
Φ P Φᵀ + Q_d and the Joseph update (:mod:`dg_env.filter.kalman`) do not depend on the data, so
every env of a scenario without a gate or randomization shares one sequence of P_k, K_k, S_k⁻¹.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from dg_env.filter.kalman import gain, predict_covariance, spd_inverse

Array = NDArray[Any]


class CovarianceSequence(NamedTuple):
    """The filter's covariance recursion over an episode, computed once (data-independent)."""

    P_post: Array
    """(T + 1, n, n): P_0 = P0, then the posterior after each step's update."""
    P_prior: Array
    """(T, n, n) prior before step k's update."""
    K: Array
    """(T, n, m) gain of step k."""
    S: Array
    """(T, m, m) innovation covariance of step k."""
    S_inv: Array
    """(T, m, m) its inverse."""
    sigma_post: Array
    """(T + 1, n) √diag(P_post)."""


def covariance_sequence(
    P0: Array,
    Phi: Array,
    Qd: Array,
    H: Array,
    R: Array,
    time_invariant: bool = False,
    available: Array | None = None,
) -> CovarianceSequence:
    """Run P⁻ = Φ P Φᵀ + Q_d and the Joseph update over T steps from P0 (n, n), with Phi, Qd
    (T, n, n), H (T, m, n), R (m, m); ``time_invariant``: step 0's matrices for every step.

    ``available`` (T, m) bool, optional (all, if None): the measurements of step k's update. A
    step missing some updates with the rows it has: K has zero columns and S⁻¹ zero rows and
    columns for the others (the NIS counts only the measurements taken), S holds their R.
    """
    T, n = Phi.shape[0], Phi.shape[-1]
    m = H.shape[-2]
    P_post = np.empty((T + 1, n, n))
    P_prior = np.empty((T, n, n))
    K = np.empty((T, n, m))
    S = np.empty((T, m, m))
    P_post[0] = P0
    partial: list[tuple[int, Array]] = []
    for k in range(T):
        j = 0 if time_invariant else k
        P_prior[k] = predict_covariance(P_post[k], Phi[j], Qd[j])
        if available is None or available[k].all():
            g = gain(P_prior[k], H[j], R)
            P_post[k + 1], K[k], S[k] = g.P, g.K, g.S
            continue
        # update with the measurements taken only: rows `have` of H and R
        have = np.flatnonzero(available[k])
        K[k] = 0.0
        S[k] = R
        if len(have):
            g = gain(P_prior[k], H[j][have], R[np.ix_(have, have)])
            P_post[k + 1] = g.P
            K[k][:, have] = g.K
            S[k][np.ix_(have, have)] = g.S
        else:
            P_post[k + 1] = P_prior[k]
        partial.append((k, have))
    # diagonals clamped at 0 (a prior σ of 0 can round to −1e-44): identical where ≥ 0
    sigma = np.sqrt(np.maximum(np.einsum("tii->ti", P_post), 0.0))
    S_inv = spd_inverse(S)
    for k, have in partial:
        # S⁻¹ of the measurements taken, zero rows and columns for the missing ones
        S_inv[k] = 0.0
        if len(have):
            S_inv[k][np.ix_(have, have)] = spd_inverse(S[k][np.ix_(have, have)])
    return CovarianceSequence(
        P_post=P_post, P_prior=P_prior, K=K, S=S, S_inv=S_inv, sigma_post=sigma
    )
