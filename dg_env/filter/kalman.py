"""Discrete Kalman filter with a known control input, batched numpy: predict, Joseph-form
update, innovation gate, NIS.

All functions broadcast over leading axes: ``x`` (..., n), ``P`` (..., n, n); a single
covariance (n, n) may serve a batch of states (N, n), since the covariance recursion does not
depend on the data. :mod:`dg_env.filter.filterpy_oracle` builds filterpy's ``KalmanFilter`` on
the same model, the tests' oracle (not imported here: filterpy takes about a second to import).

Derivation: ``docs/model.md``, "Kalman filter" and "The step as matrix products" (Kalman, 1960;
Bucy & Joseph, 1968, for the Joseph form).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from dg_env.numerics.row_products import matvec

Array = NDArray[Any]


def _t(M: Array) -> Array:
    return np.swapaxes(M, -1, -2)


def symmetrize(P: Array) -> Array:
    """(P + Pᵀ) / 2: removes the asymmetry that rounding adds at every step."""
    return 0.5 * (P + _t(P))


class Prediction(NamedTuple):
    """Prior state and covariance."""

    x: Array
    P: Array


class Update(NamedTuple):
    """Posterior state and covariance, with the innovation statistics of the update."""

    x: Array
    """(..., n) posterior estimate."""
    P: Array
    """(..., n, n) posterior covariance."""
    innovation: Array
    """(..., m) ν = y − H x̂⁻."""
    S: Array
    """(..., m, m) innovation covariance."""
    K: Array
    """(..., n, m) gain."""
    nis: Array
    """(...,) νᵀ S⁻¹ ν."""


def predict_state(x: Array, u: Array, Phi: Array, Gamma: Array) -> Array:
    """x̂⁻ = Φ x̂ + Γ u, for x (..., n), u (..., m); Φ and Γ both shared or both per row."""
    # x̂⁻ = Φ x̂ + Γ u = [Φ | Γ] [x̂; u]
    return matvec(np.concatenate([Phi, Gamma], axis=-1), np.concatenate([x, u], axis=-1))


def predict_covariance(P: Array, Phi: Array, Qd: Array) -> Array:
    """P⁻ = Φ P Φᵀ + Q_d, symmetrized."""
    # P⁻ = Φ P Φᵀ + Q_d
    return symmetrize(Phi @ P @ _t(Phi) + Qd)


def predict(x: Array, P: Array, u: Array, Phi: Array, Gamma: Array, Qd: Array) -> Prediction:
    """Kalman predict with the known control u over one step."""
    return Prediction(predict_state(x, u, Phi, Gamma), predict_covariance(P, Phi, Qd))


class Gain(NamedTuple):
    """Data-independent part of an update: S, K and the Joseph-form posterior P."""

    P: Array
    S: Array
    K: Array


def gain(P_prior: Array, H: Array, R: Array) -> Gain:
    """S, K and the posterior covariance for prior P⁻ (no data needed)."""
    PHt = P_prior @ _t(H)
    # S = H P⁻ Hᵀ + R
    S = symmetrize(H @ PHt + R)
    # K = P⁻ Hᵀ S⁻¹, via solve (S Kᵀ = H P⁻), never inv
    K = _t(np.linalg.solve(S, _t(PHt)))
    n = P_prior.shape[-1]
    IKH = np.eye(n) - K @ H
    # P = (I − K H) P⁻ (I − K H)ᵀ + K R Kᵀ: Joseph form stays SPD under rounding
    P = symmetrize(IKH @ P_prior @ _t(IKH) + K @ R @ _t(K))
    return Gain(P=P, S=S, K=K)


class GainTwoMeasurements(NamedTuple):
    """:func:`gain_two_measurements` of a batch of filters with two measurements."""

    P: Array
    """(..., n, n) Joseph-form posterior covariance."""
    S_inv: Array
    """(..., 2, 2) inverse innovation covariance."""
    K: Array
    """(..., n, 2) gain."""


def gain_two_measurements(P_prior: Array, H: Array, R: Array) -> GainTwoMeasurements:
    """:func:`gain` for m = 2 measurements with S⁻¹ by the adjugate, no LAPACK call (faster for a
    batch of filters with their own P; ``docs/model.md``, "The step as matrix products")."""
    PHt = P_prior @ _t(H)
    # S = H P⁻ Hᵀ + R, symmetrized
    S = symmetrize(H @ PHt + R)
    a, b, d = S[..., 0, 0], S[..., 0, 1], S[..., 1, 1]
    # S⁻¹ = [S₁₁ −S₀₁; −S₀₁ S₀₀] / (S₀₀ S₁₁ − S₀₁²), det > 0 since S is SPD (R > 0)
    det = a * d - b * b
    S_inv = np.empty_like(S)
    S_inv[..., 0, 0] = d / det
    S_inv[..., 1, 1] = a / det
    S_inv[..., 0, 1] = S_inv[..., 1, 0] = -b / det
    # K = P⁻ Hᵀ S⁻¹
    K = PHt @ S_inv
    IKH = np.eye(P_prior.shape[-1]) - K @ H
    # P = (I − K H) P⁻ (I − K H)ᵀ + K R Kᵀ
    P = symmetrize(IKH @ P_prior @ _t(IKH) + K @ R @ _t(K))
    return GainTwoMeasurements(P=P, S_inv=S_inv, K=K)


def correct_state(x_prior: Array, nu: Array, K: Array) -> Array:
    """x̂ = x̂⁻ + K ν, for K shared (n, p) or per row (N, n, p): :func:`correct_state_rows` on
    :func:`gain_rows` (K), so a shared gain and gains gathered per env give the same bits."""
    return correct_state_rows(x_prior, nu, gain_rows(K))


def gain_rows(K: Array) -> Array:
    """K (..., n, p) laid out as rows (..., p·n): column j of K at [j·n, (j + 1)·n)."""
    return np.ascontiguousarray(np.swapaxes(K, -1, -2)).reshape(*K.shape[:-2], -1)


def correct_state_rows(x_prior: Array, nu: Array, K_rows: Array) -> Array:
    """x̂ = x̂⁻ + K ν, with K as :func:`gain_rows`: shared (p·n,) or per row (N, p·n); each row's
    arithmetic is the same whether K is shared or gathered per env."""
    n = x_prior.shape[-1]
    # ν_j repeated n times: numpy broadcasts along a short last axis several times slower
    # than it multiplies equal shapes
    # [K_0 ν_0 | K_1 ν_1 | …], then x̂ = (x̂⁻ + K_0 ν_0) + K_1 ν_1 + …
    terms = K_rows * nu.repeat(n, axis=-1)
    out = x_prior + terms[..., :n]
    for j in range(1, nu.shape[-1]):
        out += terms[..., j * n : (j + 1) * n]
    return out


def spd_inverse(S: Array) -> Array:
    """S⁻¹ of a small SPD matrix via solve against I, symmetrized."""
    return symmetrize(np.linalg.solve(S, np.broadcast_to(np.eye(S.shape[-1]), S.shape)))


def update(x_prior: Array, P_prior: Array, y: Array, H: Array, R: Array) -> Update:
    """Kalman update (Joseph form, symmetrized)."""
    g = gain(P_prior, H, R)
    # ν = y − H x̂⁻
    nu = y - matvec(H, x_prior)
    nis_value = nis(nu, spd_inverse(g.S))
    return Update(
        x=correct_state(x_prior, nu, g.K), P=g.P, innovation=nu, S=g.S, K=g.K, nis=nis_value
    )


class GatedUpdate(NamedTuple):
    """Result of :func:`gated_update` (every array with the batch's leading axes)."""

    x: Array
    """(..., n) posterior estimate (the prior where the update was rejected)."""
    P: Array
    """(..., n, n) posterior covariance (the prior where rejected)."""
    nis: Array
    """(...,) νᵀ S⁻¹ ν of the measurements taken, before the gate's decision."""
    rejected: Array
    """(...,) bool, True where the NIS exceeded the threshold."""


def gated_update(
    x_prior: Array,
    P_prior: Array,
    nu: Array,
    H: Array,
    R: Array,
    taken: Array,
    threshold: Array,
) -> GatedUpdate:
    """Joseph-form update of a batch of filters, each with its own P, behind an innovation gate:
    where NIS = νᵀ S⁻¹ ν > threshold the whole update (y1 and y2) is rejected and (x̂⁻, P⁻)
    kept, else (x̂⁻ + K ν, P_Joseph).

    Parameters
    ----------
    x_prior, P_prior : (..., n), (..., n, n)
        Each filter's prior; P depends on the data once updates can be rejected.
    nu : (..., m)
        Innovations ν = y − H x̂⁻ (0 for a measurement not taken).
    H, R : (..., m, n), (m, m)
    taken : (..., m)
        1.0 for a measurement taken, 0.0 for one missing (a GNSS outage): the update with the
        rows taken (:func:`masked_measurements`).
    threshold : (...,)
        Reject the update where NIS > threshold (``inf``: never).
    """
    H_taken, R_taken = masked_measurements(H, R, taken)
    g = gain(P_prior, H_taken, R_taken)
    nis_value = nis(nu, spd_inverse(g.S))
    rejected = nis_value > threshold
    x_post = correct_state(x_prior, nu, g.K)
    x = np.where(rejected[..., None], x_prior, x_post)
    P = np.where(rejected[..., None, None], P_prior, g.P)
    return GatedUpdate(x=x, P=P, nis=nis_value, rejected=rejected)


def masked_measurements(H: Array, R: Array, taken: Array) -> tuple[Array, Array]:
    """H with the rows of the measurements not taken (``taken`` (..., m) 0.0) zeroed and R with
    1 on their diagonal: their K column is 0 and, with ν = 0 there, they leave the NIS alone."""
    H_taken = H * taken[..., :, None]
    R_taken = R * (taken[..., :, None] * taken[..., None, :]) + _diag(1.0 - taken)
    return H_taken, R_taken


def _diag(v: Array) -> Array:
    # (..., m) → (..., m, m) diagonal
    return v[..., :, None] * np.eye(v.shape[-1])


def innovation_matrix(Phi: Array, Gamma: Array, H: Array) -> Array:
    """The (…, n + p, n + m + p) matrix [Φ Γ 0; −HΦ −HΓ I] mapping [x̂_k; u_k; y_{k+1}] to
    [x̂⁻_{k+1}; ν_{k+1}]: the predict and innovation, with no gain in it (one matrix for a
    time-invariant episode and every env). Derivation: ``docs/model.md``, "The step as matrix
    products"."""
    n, m = Gamma.shape[-2:]
    p = H.shape[-2]
    batch = np.broadcast_shapes(Phi.shape[:-2], Gamma.shape[:-2], H.shape[:-2])
    innov = np.zeros((*batch, n + p, n + m + p))
    # x̂⁻ rows: [Φ | Γ | 0]
    innov[..., :n, :n] = Phi
    innov[..., :n, n : n + m] = Gamma
    # ν rows: −H [Φ | Γ] and I on y
    innov[..., n:, : n + m] = -(H @ innov[..., :n, : n + m])
    innov[..., n:, n + m :] = np.eye(p)
    return innov


class Innovation(NamedTuple):
    """The filter's prior estimate and innovation of a step."""

    x_prior: Array
    """(..., n) x̂⁻_{k+1}."""
    nu: Array
    """(..., p) ν_{k+1} = y_{k+1} − H x̂⁻_{k+1}."""


def innovation_step(x: Array, u: Array, y: Array, innov: Array) -> Innovation:
    """x̂⁻_{k+1} and ν_{k+1} from x̂_k, u_k, y_{k+1} with the :func:`innovation_matrix`."""
    # [x̂⁻; ν] = [Φ Γ 0; −HΦ −HΓ I] [x̂; u; y]
    out = matvec(innov, np.concatenate([x, u, y], axis=-1))
    n = x.shape[-1]
    return Innovation(out[..., :n], out[..., n:])


def nis(nu: Array, S_inv: Array) -> Array:
    """Normalized innovation squared νᵀ S⁻¹ ν, S⁻¹ (symmetric) shared (m, m) or per row (N, m, m);
    for m = 2 written out elementwise (:func:`nis_packed`), so each row's arithmetic does not
    depend on the batch."""
    if nu.shape[-1] == 2:
        # s₀₀ν₀² + 2 s₀₁ν₀ν₁ + s₁₁ν₁²: also faster than a reduction over a 2-long axis
        return nis_packed(nu, nis_weights(S_inv))
    # NIS = νᵀ (S⁻¹ ν); two-operand einsums keep rows independent of the batch size
    return np.einsum("...i,...i->...", nu, matvec(S_inv, nu))


def nis_weights(S_inv: Array) -> Array:
    """(..., 3) [s₀₀, 2 s₀₁, s₁₁] of symmetric 2 × 2 S⁻¹ (..., 2, 2), for :func:`nis_packed`."""
    return np.stack([S_inv[..., 0, 0], 2.0 * S_inv[..., 0, 1], S_inv[..., 1, 1]], axis=-1)


def nis_packed(nu: Array, w: Array) -> Array:
    """:func:`nis` for 2 measurements from :func:`nis_weights` w, shared (3,) or per row (N, 3),
    with the same bits (2s₀₁ precomputed is exact: a doubling)."""
    # (s₀₀ν₀ + 2s₀₁ν₁)ν₀ + s₁₁ν₁²
    a, b = nu[..., 0], nu[..., 1]
    return (w[..., 0] * a + w[..., 1] * b) * a + w[..., 2] * (b * b)
