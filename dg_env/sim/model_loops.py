"""Compiled per-env loops (numba) for batches whose envs each have their own matrices: the step
model interpolated and refreshed (procedural routes, the weave), and truth and filter propagated
with it (randomized scenarios).

One pass per env keeps its small matrices in cache and skips what the model's structure makes
zero; every env goes through the same arithmetic whatever N is, so N envs equal N single envs
bit for bit. No ``fastmath``; compiled on first use and cached beside this file.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

from dg_env.physics.model import N_CONTROLS, N_STATES, StateIndex

Array = NDArray[np.float64]
# the states the measurement rows combine (H = [[g, 0, …, 1, 1], [0, −V_E, 1, 0, …]]), and the
# offsets of Φ, Γ, Q_d^gyro, Q_d^acc in a flattened step model (dg_env.sim.procedural)
_BETA, _GAMMA, _DV_N = int(StateIndex.BETA), int(StateIndex.GAMMA), int(StateIndex.DV_N)
_DA_S, _DA_R = int(StateIndex.DA_S), int(StateIndex.DA_R)
_AT_GAMMA = N_STATES * N_STATES
_AT_GYRO = _AT_GAMMA + N_STATES * N_CONTROLS
_AT_ACC = _AT_GYRO + N_STATES * N_STATES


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
    (:meth:`dg_env.sim.procedural.MovingModel.at`): Σ_k c_k T_k(x) for the entries in
    ``varying``, c_0 (what the full sum gives) for the others."""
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
    """``out`` (n, 9, 9): the Cholesky factor of each Q_d (n, 9, 9) on ``states``, zero elsewhere
    (the factorization :func:`refresh_step` uses)."""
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
    """Write each env's step model and step map in place: the loop of
    :func:`dg_env.sim.randomize.refresh_step`.

    Parameters
    ----------
    x, v_east, drift, knows : (N,)
        ω_η / ω_max in [−1, 1] (the interpolant's variable); V_E at the step's end [m/s]; s_d
        (the truth's gyro Q_d scales by s_d²); True where the filter uses the drawn levels.
    coefficients, varying : (DEGREE + 1, 270), (m,)
        The :class:`dg_env.sim.procedural.MovingModel`'s coefficients of
        [Φ | Γ | Q_d^gyro | Q_d^acc] and the entries that vary with ω_η.
    noise_states : (6,)
        Where the truth's noise factor is the Cholesky factor of Q_d.
    truth_map, Qd, H
        The :class:`dg_env.sim.randomize.EpisodeModels` buffers, overwritten (but the truth
        map's σ_y block).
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
    """The data part of a step with each env's own step map M = ``truth_map`` (N, 11, 23):
    [x⁺; y] = M [x; u; z; e], then x̂⁻ and ν = y − H x̂⁻ from M's first 12 columns
    (``docs/model.md``, "The step as matrix products"); ``x``, ``x_hat`` (N, 9), ``u`` (N, 3),
    ``noise`` (N, 11) [z; e] in, ``x_next``, ``y``, ``x_prior``, ``nu`` (N, 9), (N, 2), (N, 9),
    (N, 2) out."""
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
