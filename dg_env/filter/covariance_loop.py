"""The compiled per-env covariance step (numba): each env's own P⁻ = Φ P Φᵀ + Q_d and Joseph
update, for the batches whose envs each have their own matrices (randomized scenarios).

Its formulas are those of :func:`dg_env.filter.kalman.predict_covariance` and
:func:`dg_env.filter.kalman.gain_two_measurements` evaluated block by block (the derivation:
``docs/model.md``, "The per-env covariance loop"); the two agree to rounding
(``tests/sim/test_randomization.py``). No ``fastmath``: the IEEE operations are the ones written,
in the order written, so N envs equal N single envs bit for bit. Compiled on first use and
cached beside this file (``cache=True``).
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

from dg_env.physics.model import N_STATES

Array = NDArray[np.float64]
N_DYNAMIC = 3
N_ERROR = N_STATES - N_DYNAMIC
"""β, γ, δV_N: the states whose block F of Φ is full; the rest have a diagonal block D."""


ROUNDING = 1e-12
"""The largest |entry| off the diagonal of Φ's error-state rows taken as the matrix exponential's
rounding: the model's value there is exactly 0 (the error states are autonomous Gauss-Markov
processes, their diagonal e^{−μh} ≤ 1), but scipy's ``expm`` of the Van Loan block fills in
about 5e-15 at h = 60 s and 300 m/s, where the dynamic block reaches 2e4."""


def check_block_structure(Phi: Array, what: str) -> None:
    """Raise ``ValueError`` unless every Φ (..., 9, 9) has the module's block structure (its
    error-state rows zero off the diagonal), which :func:`covariance_step` relies on; entries
    there within :data:`ROUNDING` are set to 0 in place (where ``Phi`` is writeable), so that
    the truth's step and the filter's use the same Φ."""
    lower = Phi[..., N_DYNAMIC:, :]
    off = lower.copy()
    idx = np.arange(N_DYNAMIC, Phi.shape[-1])
    off[..., idx - N_DYNAMIC, idx] = 0.0
    if np.any(np.abs(off) <= ROUNDING) and Phi.flags.writeable:
        lower[(off != 0.0) & (np.abs(off) <= ROUNDING)] = 0.0
    if np.any(np.abs(off) > ROUNDING):
        raise ValueError(
            f"{what}: the error states of Φ are coupled (rows {N_DYNAMIC}.. must be zero off "
            "the diagonal); dg_env.filter.covariance_loop.covariance_step assumes they are not"
        )


@numba.njit(cache=True, nogil=True)
def _times_h_transpose(M: Array, H: Array, out: Array) -> None:  # pragma: no cover - compiled
    # out = M Hᵀ for M (9, 9), H (2, 9)
    for i in range(M.shape[0]):
        for a in range(H.shape[0]):
            s = 0.0
            for k in range(M.shape[1]):
                s += M[i, k] * H[a, k]
            out[i, a] = s


@numba.njit(cache=True, nogil=True)
def covariance_step(  # pragma: no cover - compiled (its Python body is not what runs)
    P: Array,
    Phi: Array,
    Qd: Array,
    H: Array,
    R: Array,
    taken: Array,
    K: Array,
    S_inv: Array,
) -> None:
    """One predict and Joseph update of each env's own covariance, in place
    (``docs/model.md``, "The per-env covariance loop").

    Parameters
    ----------
    P : (N, 9, 9)
        Each env's posterior covariance; overwritten with the next one.
    Phi, Qd : (N, 9, 9)
        Each env's step transition (block structure) and process-noise covariance.
    H : (N, 2, 9)
    R : (N, 2, 2)
    taken : (N, 2) or (1, 2)
        1.0 where the measurement is taken, 0.0 where it is missing (a GNSS outage).
    K : (N, 9, 2)
        Output: the gains.
    S_inv : (N, 2, 2)
        Output: the inverse innovation covariances.
    """
    N = P.shape[0]
    # the sizes as compile-time constants, so that the short loops unroll
    n = N_STATES
    nd = N_DYNAMIC
    ne = N_ERROR
    Pp = np.empty((n, n))
    M = np.empty((nd, ne))
    W = np.empty((nd, nd))
    PHt = np.empty((n, 2))
    A = np.empty((n, n))
    AHt = np.empty((n, 2))
    KR = np.empty((n, 2))
    Hm = np.empty((2, n))
    Rm = np.empty((2, 2))
    for e in range(N):
        # --- predict: P⁻ = Φ P Φᵀ + Q_d on the blocks
        # M = F P₁₂ + C P₂₂
        for i in range(nd):
            for j in range(ne):
                s = 0.0
                for k in range(nd):
                    s += Phi[e, i, k] * P[e, k, nd + j]
                for k in range(ne):
                    s += Phi[e, i, nd + k] * P[e, nd + k, nd + j]
                M[i, j] = s
        # W = F P₁₁ + C P₁₂ᵀ
        for i in range(nd):
            for j in range(nd):
                s = 0.0
                for k in range(nd):
                    s += Phi[e, i, k] * P[e, k, j]
                for k in range(ne):
                    s += Phi[e, i, nd + k] * P[e, j, nd + k]
                W[i, j] = s
        # P⁻₁₁ = W Fᵀ + M Cᵀ + Q₁₁ (upper triangle, mirrored)
        for i in range(nd):
            for j in range(i, nd):
                s = 0.0
                for k in range(nd):
                    s += W[i, k] * Phi[e, j, k]
                for k in range(ne):
                    s += M[i, k] * Phi[e, j, nd + k]
                s += Qd[e, i, j]
                Pp[i, j] = s
                Pp[j, i] = s
        # P⁻₁₂ = M D + Q₁₂
        for i in range(nd):
            for j in range(ne):
                s = M[i, j] * Phi[e, nd + j, nd + j] + Qd[e, i, nd + j]
                Pp[i, nd + j] = s
                Pp[nd + j, i] = s
        # (P⁻₂₂)ᵢⱼ = dᵢ (P₂₂)ᵢⱼ dⱼ + (Q₂₂)ᵢⱼ
        for i in range(ne):
            di = Phi[e, nd + i, nd + i]
            for j in range(i, ne):
                s = di * P[e, nd + i, nd + j] * Phi[e, nd + j, nd + j] + Qd[e, nd + i, nd + j]
                Pp[nd + i, nd + j] = s
                Pp[nd + j, nd + i] = s
        # --- the measurements taken: a missing row of H zeroed, its R entry 1
        te = taken[e] if taken.shape[0] > 1 else taken[0]
        for a in range(2):
            for k in range(n):
                Hm[a, k] = H[e, a, k] * te[a]
            for b in range(2):
                Rm[a, b] = R[e, a, b] * (te[a] * te[b]) + ((1.0 - te[a]) if a == b else 0.0)
        # --- update: S = H P⁻ Hᵀ + R, S⁻¹, K = P⁻ Hᵀ S⁻¹
        _times_h_transpose(Pp, Hm, PHt)
        s00 = Rm[0, 0]
        s01 = Rm[0, 1]
        s10 = Rm[1, 0]
        s11 = Rm[1, 1]
        h00 = 0.0
        h01 = 0.0
        h10 = 0.0
        h11 = 0.0
        for k in range(n):
            h00 += Hm[0, k] * PHt[k, 0]
            h01 += Hm[0, k] * PHt[k, 1]
            h10 += Hm[1, k] * PHt[k, 0]
            h11 += Hm[1, k] * PHt[k, 1]
        s00 += h00
        s01 += h01
        s10 += h10
        s11 += h11
        b = 0.5 * (s01 + s10)
        det = s00 * s11 - b * b
        i00 = s11 / det
        i11 = s00 / det
        i01 = -b / det
        S_inv[e, 0, 0] = i00
        S_inv[e, 1, 1] = i11
        S_inv[e, 0, 1] = i01
        S_inv[e, 1, 0] = i01
        for i in range(n):
            K[e, i, 0] = PHt[i, 0] * i00 + PHt[i, 1] * i01
            K[e, i, 1] = PHt[i, 0] * i01 + PHt[i, 1] * i11
        # --- Joseph form: A = P⁻ − K (P⁻Hᵀ)ᵀ, P = A − (A Hᵀ) Kᵀ + (K R) Kᵀ
        for i in range(n):
            k0 = K[e, i, 0]
            k1 = K[e, i, 1]
            for j in range(n):
                A[i, j] = Pp[i, j] - (k0 * PHt[j, 0] + k1 * PHt[j, 1])
            KR[i, 0] = k0 * Rm[0, 0] + k1 * Rm[1, 0]
            KR[i, 1] = k0 * Rm[0, 1] + k1 * Rm[1, 1]
        _times_h_transpose(A, Hm, AHt)
        for i in range(n):
            for j in range(i, n):
                kj0 = K[e, j, 0]
                kj1 = K[e, j, 1]
                ki0 = K[e, i, 0]
                ki1 = K[e, i, 1]
                pij = (
                    A[i, j]
                    - (AHt[i, 0] * kj0 + AHt[i, 1] * kj1)
                    + (KR[i, 0] * kj0 + KR[i, 1] * kj1)
                )
                pji = (
                    A[j, i]
                    - (AHt[j, 0] * ki0 + AHt[j, 1] * ki1)
                    + (KR[j, 0] * ki0 + KR[j, 1] * ki1)
                )
                v = 0.5 * (pij + pji)
                P[e, i, j] = v
                P[e, j, i] = v
