"""Compiled per-env loops (numba) for the batches whose envs each have their own matrices.

A randomized scenario steps every env's own covariance P, and a procedural trajectory (or a
weave) rewrites every env's matrices at every step. In numpy those are batched 9 × 9 products
of a few hundred flops each, whose cost is the memory they stream and the calls that launch
them; here each env is one pass of a loop that keeps its small matrices in registers and
cache, and skips what the model's structure makes zero. Every env goes through the same
arithmetic whatever N is and wherever it sits in the batch, so N envs still equal N single
envs bit for bit.

The loops are compiled on first use and cached beside this file (``cache=True``; numba falls
back to a per-user folder where that one cannot be written). No ``fastmath``: the IEEE
operations are the ones written, in the order written, so the results are reproducible and
agree with the numpy formulas of :mod:`dg_env.filter.kalman` to rounding
(``tests/test_6c_randomized.py``).

Notes
-----
**Block structure.** The error states (gyro drifts and accelerometer errors, indices 3–8) are
constants or first-order Gauss-Markov processes that nothing else drives
(:mod:`dg_env.physics.model`),
so every step's transition is

.. math::

    \\Phi = \\begin{bmatrix} F & C \\\\ 0 & D \\end{bmatrix}, \\qquad D = \\operatorname{diag}(d),

with F 3 × 3 on (β, γ, δV_N) and C 3 × 6. :func:`check_block_structure` checks it where the
matrices are made. With P = [[P₁₁, P₁₂], [P₁₂ᵀ, P₂₂]] the prediction P⁻ = Φ P Φᵀ + Q_d is

.. math::

    M = F P_{12} + C P_{22}, \\quad
    P^-_{11} = (F P_{11} + C P_{12}^T) F^T + M C^T + Q_{11}, \\quad
    P^-_{12} = M D + Q_{12}, \\quad
    (P^-_{22})_{ij} = d_i (P_{22})_{ij} d_j + (Q_{22})_{ij},

about 400 multiply-adds instead of 1458, its upper triangle computed and mirrored.

**Update.** With the measurements taken (a missing one's row of H zeroed and its R entry set to
1, as :func:`dg_env.filter.kalman.masked_measurements`), S = H P⁻ Hᵀ + R, S⁻¹ in closed form (as
:func:`dg_env.filter.kalman.gain_two_measurements`), K = P⁻ Hᵀ S⁻¹, and the Joseph form evaluated
factor by factor,

.. math::

    A = (I - K H) P^- = P^- - K (P^- H^T)^T, \\qquad
    P = A (I - K H)^T + K R K^T = A - (A H^T) K^T + (K R) K^T,

symmetrized as (P + Pᵀ)/2: the same formula as :func:`dg_env.filter.kalman.gain_two_measurements`,
about 700 multiply-adds instead of 3000.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

from dg_env.params.earth import EARTH_RADIUS_M
from dg_env.physics.model import N_CONTROLS, N_STATES, StateIndex

Array = NDArray[np.float64]
N_DYNAMIC = 3
N_ERROR = N_STATES - N_DYNAMIC
# the states the measurement rows combine (H = [[g, 0, …, 1, 1], [0, −V_E, 1, 0, …]]), and the
# offsets of Φ, Γ, Q_d^gyro, Q_d^acc in a flattened step model (dg_env.sim.procedural)
_BETA, _GAMMA, _DV_N = int(StateIndex.BETA), int(StateIndex.GAMMA), int(StateIndex.DV_N)
_DA_S, _DA_R = int(StateIndex.DA_S), int(StateIndex.DA_R)
_AT_GAMMA = N_STATES * N_STATES
_AT_GYRO = _AT_GAMMA + N_STATES * N_CONTROLS
_AT_ACC = _AT_GYRO + N_STATES * N_STATES
"""β, γ, δV_N: the states whose block F of Φ is full; the rest have a diagonal block D."""


def check_block_structure(Phi: Array, what: str) -> None:
    """Raise ``ValueError`` unless every Φ (..., 9, 9) has the module's block structure (its
    error-state rows zero off the diagonal), which :func:`covariance_step` relies on."""
    lower = Phi[..., N_DYNAMIC:, :]
    off = lower.copy()
    idx = np.arange(N_DYNAMIC, Phi.shape[-1])
    off[..., idx - N_DYNAMIC, idx] = 0.0
    if np.any(off != 0.0):
        raise ValueError(
            f"{what}: the error states of Φ are coupled (rows {N_DYNAMIC}.. must be zero off "
            "the diagonal); dg_env.sim.kernels.covariance_step assumes they are not"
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
    """One predict and Joseph update of each env's own covariance, in place (module Notes).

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


@numba.njit(cache=True, nogil=True)
def _interpolate(  # pragma: no cover - compiled
    x: float,
    varying_coefficients: Array,
    varying: NDArray[np.int64],
    T: Array,
    acc: Array,
    flat: Array,
) -> None:
    # the varying entries of flat at x: Σ_k c_k T_k(x), k = 0, 1, …, T_k by the recurrence (as
    # numpy's chebvander), from their coefficients held contiguously (DEGREE + 1, m); the other
    # entries of flat are left as they are (their constant term); T (DEGREE + 1,) and acc
    # (m,) are scratch
    deg = varying_coefficients.shape[0] - 1
    m = varying.shape[0]
    T[0] = 1.0
    if deg > 0:
        T[1] = x
    for k in range(2, deg + 1):
        T[k] = 2.0 * x * T[k - 1] - T[k - 2]
    for v in range(m):
        acc[v] = 0.0
    for k in range(deg + 1):
        tk = T[k]
        for v in range(m):
            acc[v] += tk * varying_coefficients[k, v]
    for v in range(m):
        flat[varying[v]] = acc[v]


@numba.njit(cache=True, nogil=True)
def step_model(  # pragma: no cover - compiled
    x: Array, coefficients: Array, varying: NDArray[np.int64], out: Array
) -> None:
    """The flattened step models (n, 270) at ``x`` = ω_η / ω_max (n,) into ``out``
    (:meth:`dg_env.sim.procedural.MovingModel.at`): each entry in ``varying`` is
    Σ_k c_k T_k(x), the others their constant term c_0 (what the full sum gives, its other
    terms being 0 · T_k)."""
    T = np.empty(coefficients.shape[0])
    compact = np.ascontiguousarray(coefficients[:, varying])
    acc = np.empty(varying.shape[0])
    for e in range(x.shape[0]):
        for c in range(coefficients.shape[1]):
            out[e, c] = coefficients[0, c]
        _interpolate(x[e], compact, varying, T, acc, out[e])


@numba.njit(cache=True, nogil=True)
def _cholesky(  # pragma: no cover - compiled
    Q: Array, states: NDArray[np.int64], L: Array
) -> None:
    # lower-triangular L (m, m) with L Lᵀ = Q[states][:, states]: L_jj = sqrt(Q_jj − Σ_k L_jk²),
    # then column j below it; a pivot that rounds to ≤ 0 (a state with no noise) gives a zero
    # column (only L's lower triangle is written)
    m = states.shape[0]
    for j in range(m):
        d = Q[states[j], states[j]]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        ljj = np.sqrt(max(d, 0.0))
        L[j, j] = ljj
        for i in range(j + 1, m):
            b = Q[states[i], states[j]]
            for k in range(j):
                b -= L[i, k] * L[j, k]
            L[i, j] = b / ljj if ljj > 0.0 else 0.0


@numba.njit(cache=True, nogil=True)
def noise_factors(  # pragma: no cover - compiled
    Qd: Array, states: NDArray[np.int64], out: Array
) -> None:
    """``out`` (n, 9, 9): the Cholesky factor of each Q_d (n, 9, 9) on ``states``, zero
    elsewhere (:func:`dg_env.sim.procedural.noise_factor_rows`; :func:`refresh_step` uses the
    same factorization)."""
    m = states.shape[0]
    L = np.empty((m, m))
    for e in range(Qd.shape[0]):
        out[e] = 0.0
        _cholesky(Qd[e], states, L)
        for i in range(m):
            for j in range(i + 1):
                out[e, states[i], states[j]] = L[i, j]


@numba.njit(cache=True, nogil=True)
def refresh_step(  # pragma: no cover - compiled
    x: Array,
    v_east: Array,
    drift: Array,
    knows: NDArray[np.bool_],
    coefficients: Array,
    varying: NDArray[np.int64],
    noise_states: NDArray[np.int64],
    gravity: float,
    truth_map: Array,
    Qd: Array,
    H: Array,
) -> None:
    """Write each env's step model and step maps in place (:func:`dg_env.sim.randomize.refresh_step`
    says what goes where; this is its loop).

    Parameters
    ----------
    x : (N,)
        ω_η / ω_max of each env's step, in [−1, 1] (the interpolant's variable).
    v_east : (N,)
        V_E at the step's end (H) [m/s].
    drift : (N,)
        s_d: the truth's gyro part of Q_d is scaled by s_d².
    knows : (N,)
        True where the filter uses the drawn levels (its Q_d the truth's), else the nominal.
    coefficients : (DEGREE + 1, 270)
        The Chebyshev coefficients of [Φ | Γ | Q_d^gyro | Q_d^acc]
        (:class:`dg_env.sim.procedural.MovingModel`).
    varying : (m,)
        The entries that vary with ω_η (:func:`step_model`).
    noise_states : (6,)
        The states on which the truth's noise factor is the Cholesky factor of Q_d
        (:data:`dg_env.sim.procedural.NOISE_STATES`).
    truth_map, Qd, H
        The buffers of :class:`dg_env.sim.randomize.EpisodeModels`, overwritten (the σ_y block of
        the truth map is left as it is; Φ is the truth map's first block).
    """
    N = x.shape[0]
    n = N_STATES
    nu = N_CONTROLS
    width = coefficients.shape[1]
    m = noise_states.shape[0]
    T = np.empty(coefficients.shape[0])
    flat = np.empty(width)
    Qt = np.empty((n, n))
    L = np.empty((m, m))
    # the constant entries once (every env has them)
    for c in range(width):
        flat[c] = coefficients[0, c]
    compact = np.ascontiguousarray(coefficients[:, varying])
    scratch = np.empty(varying.shape[0])
    for e in range(N):
        _interpolate(x[e], compact, varying, T, scratch, flat)
        # every entry of Φ and Γ (writing only the varying ones is slower: their scatter)
        for i in range(n):
            for j in range(n):
                truth_map[e, i, j] = flat[i * n + j]
            for j in range(nu):
                truth_map[e, i, n + j] = flat[_AT_GAMMA + i * nu + j]
            for j in range(n):
                truth_map[e, i, n + nu + j] = 0.0
        # Q_d = s_d² Q_d^gyro + Q_d^acc (the filter's unless it keeps the nominal levels)
        s2 = drift[e] * drift[e]
        for i in range(n):
            for j in range(n):
                gyro = flat[_AT_GYRO + i * n + j]
                acc = flat[_AT_ACC + i * n + j]
                q = s2 * gyro + acc
                Qt[i, j] = q
                Qd[e, i, j] = q if knows[e] else gyro + acc
        # the truth's noise factor: Cholesky of Q_d on the noise states, zero elsewhere
        _cholesky(Qt, noise_states, L)
        for i in range(m):
            for j in range(i + 1):
                truth_map[e, noise_states[i], n + nu + noise_states[j]] = L[i, j]
        # y rows: H [Φ | Γ | L], H = [[g, 0, …, 1, 1], [0, −V_E, 1, 0, …]]
        ve = v_east[e]
        for c in range(2 * n + nu):
            y1 = gravity * truth_map[e, _BETA, c] + truth_map[e, _DA_S, c] + truth_map[e, _DA_R, c]
            y2 = truth_map[e, _DV_N, c] - ve * truth_map[e, _GAMMA, c]
            truth_map[e, n, c] = y1
            truth_map[e, n + 1, c] = y2
        H[e, 1, _GAMMA] = -ve


@numba.njit(cache=True, nogil=True)
def propagate(  # pragma: no cover - compiled
    truth_map: Array,
    x: Array,
    u: Array,
    noise: Array,
    x_hat: Array,
    x_next: Array,
    y: Array,
    x_prior: Array,
    nu: Array,
) -> None:
    """The data part of a step with each env's own step map (:func:`dg_env.sim.propagate.per_env`).

    With M = :func:`dg_env.physics.truth.step_matrix` (N, 11, 23) of each env: [x⁺; y] = M [x; u;
    z; e]
    (the truth), then x̂⁻ = [Φ | Γ] [x̂; u] and ν = y − H [Φ | Γ] [x̂; u] (the filter), where
    [Φ | Γ] and H [Φ | Γ] are M's first 12 columns, of its state and measurement rows: the
    filter's innovation map (:func:`dg_env.filter.kalman.innovation_matrix`) is read from M, not
    stored beside it.

    Parameters
    ----------
    truth_map : (N, 11, 23)
    x, x_hat : (N, 9)
    u : (N, 3)
    noise : (N, 11)
        The step's standard normals [z; e].
    x_next, y, x_prior, nu : (N, 9), (N, 2), (N, 9), (N, 2)
        Outputs.
    """
    n = N_STATES
    nu_ = N_CONTROLS
    p = truth_map.shape[1] - n
    n_noise = noise.shape[1]
    for e in range(x.shape[0]):
        for i in range(n + p):
            s = 0.0
            t = 0.0
            for c in range(n):
                s += truth_map[e, i, c] * x[e, c]
                t += truth_map[e, i, c] * x_hat[e, c]
            for c in range(nu_):
                s += truth_map[e, i, n + c] * u[e, c]
                t += truth_map[e, i, n + c] * u[e, c]
            for c in range(n_noise):
                s += truth_map[e, i, n + nu_ + c] * noise[e, c]
            if i < n:
                x_next[e, i] = s
                x_prior[e, i] = t
            else:
                y[e, i - n] = s
                nu[e, i - n] = s - t


@numba.njit(cache=True, nogil=True)
def weave_step(  # pragma: no cover - compiled
    k: NDArray[np.int64],
    rate: Array,
    h: float,
    route: Array,
    heading_offset: Array,
    latitude_offset: Array,
    cross_track: Array,
    latitude_mid: Array,
    east_mid: Array,
    moved: NDArray[np.bool_],
) -> None:
    """Advance each env's weave over its step k under the held heading rate (the per-env part
    of :func:`dg_env.sim.weave_route.steer`, whose docstring has the maths).

    Parameters
    ----------
    k : (N,)
        Each env's step.
    rate : (N,)
        The heading rate off the route [rad/s].
    h : float
        The step [s].
    route : (N, 3, 2T + 1)
        Heading, speed and latitude of each env's route on the half-step grid.
    heading_offset, latitude_offset, cross_track : (N,)
        δψ, δφ, e; advanced to t_{k+1} in place.
    latitude_mid, east_mid : (N,)
        Output: φ and V_E at the step's midpoint (for ω_η).
    moved : (N,)
        Output: True where the env is off its route during the step (δψ_k, δφ_k or r not 0).
    """
    for e in range(k.shape[0]):
        mid = 2 * k[e] + 1
        psi_route, v = route[e, 0, mid], route[e, 1, mid]
        d = heading_offset[e]
        d_mid = d + 0.5 * h * rate[e]
        # V_N, V_E at the midpoint: V cos ψ, V sin ψ (kinematics.velocity_components)
        psi = psi_route + d_mid
        north = v * np.cos(psi)
        # δφ by the midpoint rule on the north velocity's change
        dlat = latitude_offset[e]
        dlat_next = dlat + h * (north - v * np.cos(psi_route)) / EARTH_RADIUS_M
        moved[e] = d != 0.0 or rate[e] != 0.0 or dlat != 0.0
        latitude_mid[e] = route[e, 2, mid] + 0.5 * (dlat + dlat_next)
        east_mid[e] = v * np.sin(psi)
        cross_track[e] += h * v * np.sin(d_mid)
        heading_offset[e] = d + h * rate[e]
        latitude_offset[e] = dlat_next


def _north_distance(h: float, v: float, w: float, a: float, tau: float) -> float:
    # ∫₀^τ V cos ψ dt over a leg (dg_env.physics.kinematics.north_distance has the formula's
    # statement)
    if w == 0.0:
        return (v * tau + 0.5 * a * tau * tau) * np.cos(h)
    return v * (np.sin(h + w * tau) - np.sin(h)) / w


_F8_5 = "float64(float64, float64, float64, float64, float64)"
north_distance = numba.vectorize([_F8_5], cache=True)(_north_distance)
"""The ufunc of :func:`dg_env.physics.kinematics.north_distance` (broadcast over its five
arguments)."""
_north_distance_jit = numba.njit(cache=True)(_north_distance)


@numba.njit(cache=True, nogil=True)
def route(  # pragma: no cover - compiled
    start: Array, legs: Array, h: float, heading: Array, speed: Array, latitude: Array
) -> None:
    """Heading, speed and latitude of n procedural routes on the half-step grid t = i h / 2,
    i = 0 … 2T (:func:`dg_env.sim.procedural.route_kinematics`, whose docstring has the rules).

    Parameters
    ----------
    start : (n, 3)
        Each route's initial latitude, heading and speed.
    legs : (n, L, 3)
        Duration, heading rate, acceleration of each leg (length-0 legs are skipped).
    h : float
        The step [s].
    heading, speed, latitude : (n, 2T + 1)
        Outputs.
    """
    n, n_legs = legs.shape[0], legs.shape[1]
    starts = np.empty(n_legs + 1)
    psi = np.empty(n_legs + 1)
    vel = np.empty(n_legs + 1)
    lat = np.empty(n_legs + 1)
    rates = np.zeros(n_legs + 1)
    accels = np.zeros(n_legs + 1)
    for e in range(n):
        starts[0], lat[0], psi[0], vel[0] = 0.0, start[e, 0], start[e, 1], start[e, 2]
        for j in range(n_legs):
            d, w, a = legs[e, j, 0], legs[e, j, 1], legs[e, j, 2]
            rates[j], accels[j] = w, a
            starts[j + 1] = starts[j] + d
            psi[j + 1] = psi[j] + w * d
            # a stop ends at 0 exactly (the ramp's end speed, not its rounding)
            vel[j + 1] = max(vel[j] + a * d, 0.0)
            # φ_{j+1} = φ_j + ∫ V cos ψ dτ / R
            lat[j + 1] = lat[j] + _north_distance_jit(psi[j], vel[j], w, a, d) / EARTH_RADIUS_M
        j = 0
        for i in range(heading.shape[1]):
            t = i * (0.5 * h)
            # the leg t falls in: past every leg that has ended by t
            while j < n_legs and t >= starts[j + 1]:
                j += 1
            tau = t - starts[j]
            heading[e, i] = psi[j] + rates[j] * tau
            speed[e, i] = max(vel[j] + accels[j] * tau, 0.0)
            dist = _north_distance_jit(psi[j], vel[j], rates[j], accels[j], tau)
            latitude[e, i] = lat[j] + dist / EARTH_RADIUS_M
