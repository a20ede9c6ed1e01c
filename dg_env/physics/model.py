"""The paper's continuous 9-state error model of the GNSS-corrected directional gyro:
Ẋ = A X + B u + G w, Y = H X + V. Every function broadcasts over leading axes of its arrays.
The state, in SI and in this order everywhere in the package:

=====  ====================  ======  ==================================================
index  name                  unit    meaning
=====  ====================  ======  ==================================================
0      beta                  rad     tilt β of the spin axis out of the horizontal
1      gamma                 rad     azimuth (heading) error γ of the spin axis
2      dv_n                  m/s     north-velocity error δV_N of the integrator
3, 4   omega_x_s, omega_x_r  rad/s   systematic, random (Gauss-Markov) gyro drift about X
5, 6   omega_z_s, omega_z_r  rad/s   systematic, random (Gauss-Markov) gyro drift about Z
7, 8   da_s, da_r            m/s²    systematic, random (Gauss-Markov) accelerometer error
=====  ====================  ======  ==================================================

Control u (3,): the correction rates ω_x^k, ω_z^k [rad/s] on β̇, γ̇ and the integrator
correction [m/s²] on δV̇_N. Measurements y (2,): y1 = g β + δa^s + δa^r [m/s²]
(accelerometer), y2 = δV_N − V_E γ − δV^GNSS [m/s] (integrated minus GNSS north velocity).

Derivation: ``docs/model.md``, "Frames and trihedron rates", "Continuous-time equations",
"Measurements" and "Vector-matrix form".
"""

from __future__ import annotations

from enum import IntEnum
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dg_env.params import G0, Scenario
from dg_env.params.earth import EARTH_RADIUS_M, EARTH_RATE_RADPS
from dg_env.physics.kinematics import kinematics

GRAVITY_MPS2 = G0
"""Gravity g [m/s²]."""

N_STATES = 9
N_MEASUREMENTS = 2
N_CONTROLS = 3


class StateIndex(IntEnum):
    """Index of each state in the state vector."""

    BETA = 0
    GAMMA = 1
    DV_N = 2
    OMEGA_X_S = 3
    OMEGA_X_R = 4
    OMEGA_Z_S = 5
    OMEGA_Z_R = 6
    DA_S = 7
    DA_R = 8


STATE_NAMES: tuple[str, ...] = tuple(s.name.lower() for s in StateIndex)
"""State names in state order: ``beta, gamma, dv_n, omega_x_s, …``."""
STATE_SYMBOLS: tuple[str, ...] = (
    "β",
    "γ",
    "δV_N",
    "ω_x^s",
    "ω_x^r",
    "ω_z^s",
    "ω_z^r",
    "δa^s",
    "δa^r",
)
"""The paper's symbols in state order."""
RANDOM_STATES = (StateIndex.OMEGA_X_R, StateIndex.OMEGA_Z_R, StateIndex.DA_R)
"""Gauss-Markov states, in the order of the error sources (gyro X, gyro Z, accelerometer)."""
SYSTEMATIC_STATES = (StateIndex.OMEGA_X_S, StateIndex.OMEGA_Z_S, StateIndex.DA_S)
"""Constant (systematic) states, same order."""


class TrihedronRates(NamedTuple):
    """Angular rates of the navigation trihedron [rad/s] (each broadcast to the input shape)."""

    omega_xi: NDArray[np.float64]
    """ω_ξ = −V_N / R (about east)."""
    omega_eta: NDArray[np.float64]
    """ω_η = U cos φ + V_E / R (about north)."""
    omega_zeta: NDArray[np.float64]
    """ω_ζ = U sin φ + (V_E / R) tan φ (about up)."""
    lambda_dot: NDArray[np.float64]
    """λ̇ = V_E / (R cos φ), longitude rate."""


def trihedron_rates(
    latitude_rad: ArrayLike, v_north_mps: ArrayLike, v_east_mps: ArrayLike
) -> TrihedronRates:
    """Angular rates of the accompanying trihedron from latitude φ [rad] and north and east
    velocity [m/s] (broadcastable).

    Examples
    --------
    >>> r = trihedron_rates(0.0, 0.0, 0.0)
    >>> float(r.omega_eta) == EARTH_RATE_RADPS
    True
    """
    lat = np.asarray(latitude_rad, dtype=float)
    vn = np.asarray(v_north_mps, dtype=float)
    ve = np.asarray(v_east_mps, dtype=float)
    # λ̇ = V_E / (R cos φ)
    lambda_dot = ve / (EARTH_RADIUS_M * np.cos(lat))
    return TrihedronRates(
        omega_xi=-vn / EARTH_RADIUS_M + 0.0 * lat,
        omega_eta=(EARTH_RATE_RADPS + lambda_dot) * np.cos(lat),
        omega_zeta=(EARTH_RATE_RADPS + lambda_dot) * np.sin(lat),
        lambda_dot=lambda_dot + 0.0 * vn,
    )


def heading_coupling_rate(omega_eta: Any, v_east_mps: Any, inv_radius: Any = None) -> Any:
    """ω′ = ω_η + V_E / R, the rate that couples a constant X drift to the heading error.

    Works on floats, arrays and exact fractions alike (``inv_radius`` defaults to 1/R).

    Examples
    --------
    >>> heading_coupling_rate(1.0, 0.0)
    1.0
    """
    if inv_radius is None:
        inv_radius = 1.0 / EARTH_RADIUS_M
    # ω′ = ω_η + V_E / R
    return omega_eta + v_east_mps * inv_radius


class ContinuousModel(NamedTuple):
    """Continuous-time matrices of Ẋ = A X + B u + G w, Y = H X + V."""

    A: NDArray[np.float64]
    """(..., 9, 9) system matrix."""
    B: NDArray[np.float64]
    """(9, 3) control input matrix (u = correction rates and integrator correction)."""
    G: NDArray[np.float64]
    """(9, 3) noise input matrix for unit-intensity white noises w1..w3."""
    H: NDArray[np.float64]
    """(..., 2, 9) measurement matrix."""


def system_matrix(
    latitude_rad: ArrayLike,
    v_east_mps: ArrayLike,
    mu_per_s: ArrayLike,
) -> NDArray[np.float64]:
    """The paper's A (..., 9, 9) for latitude φ [rad] and east velocity V_E [m/s] (broadcastable,
    (...)) and the dampings μ (3,) [1/s] of the Gauss-Markov X drift, Z drift and accelerometer
    error."""
    rates = trihedron_rates(latitude_rad, 0.0, v_east_mps)
    omega_eta = rates.omega_eta
    mu = np.asarray(mu_per_s, dtype=float)
    A = np.zeros((*omega_eta.shape, N_STATES, N_STATES))
    # β̇ = −ω_η γ − δV_N / R + ω_x^s + ω_x^r  (+ ω_x^k from u)
    A[..., StateIndex.BETA, StateIndex.GAMMA] = -omega_eta
    A[..., StateIndex.BETA, StateIndex.DV_N] = -1.0 / EARTH_RADIUS_M
    A[..., StateIndex.BETA, StateIndex.OMEGA_X_S] = 1.0
    A[..., StateIndex.BETA, StateIndex.OMEGA_X_R] = 1.0
    # γ̇ = ω_η β + ω_z^s + ω_z^r  (+ ω_z^k from u)
    A[..., StateIndex.GAMMA, StateIndex.BETA] = omega_eta
    A[..., StateIndex.GAMMA, StateIndex.OMEGA_Z_S] = 1.0
    A[..., StateIndex.GAMMA, StateIndex.OMEGA_Z_R] = 1.0
    # δV̇_N = g β + δa^s + δa^r  (+ integrator correction from u)
    A[..., StateIndex.DV_N, StateIndex.BETA] = GRAVITY_MPS2
    A[..., StateIndex.DV_N, StateIndex.DA_S] = 1.0
    A[..., StateIndex.DV_N, StateIndex.DA_R] = 1.0
    # Gauss-Markov shaping filters: ẋ = −μ x + sqrt(2 σ² μ) w
    for i, state in enumerate(RANDOM_STATES):
        A[..., state, state] = -mu[i]
    return A


def control_matrix() -> NDArray[np.float64]:
    """B (9×3): u = [ω_x^k, ω_z^k, integrator correction] enters β̇, γ̇, δV̇_N directly (the
    paper's 9×4 B on [β̂, γ̂, δV̂_N, ω̂_z^s] is this B times a gain matrix)."""
    B = np.zeros((N_STATES, N_CONTROLS))
    B[StateIndex.BETA, 0] = 1.0
    B[StateIndex.GAMMA, 1] = 1.0
    B[StateIndex.DV_N, 2] = 1.0
    return B


def noise_matrix(sigma: ArrayLike, mu_per_s: ArrayLike) -> NDArray[np.float64]:
    """G (9×3): G[ω_x^r, w1] = sqrt(2 σ1² μ1), G[ω_z^r, w2] = …, G[δa^r, w3] = …."""
    sig = np.asarray(sigma, dtype=float)
    mu = np.asarray(mu_per_s, dtype=float)
    G = np.zeros((N_STATES, N_CONTROLS))
    for i, state in enumerate(RANDOM_STATES):
        # stationary variance σ² of ẋ = −μ x + q w requires q² = 2 σ² μ
        G[state, i] = np.sqrt(2.0 * sig[i] ** 2 * mu[i])
    return G


def measurement_matrix(v_east_mps: ArrayLike) -> NDArray[np.float64]:
    """H (2×9): y1 = g β + δa^s + δa^r, y2 = δV_N − V_E γ (broadcast over V_E's shape)."""
    ve = np.asarray(v_east_mps, dtype=float)
    H = np.zeros((*ve.shape, N_MEASUREMENTS, N_STATES))
    H[..., 0, StateIndex.BETA] = GRAVITY_MPS2
    H[..., 0, StateIndex.DA_S] = 1.0
    H[..., 0, StateIndex.DA_R] = 1.0
    H[..., 1, StateIndex.GAMMA] = -ve
    H[..., 1, StateIndex.DV_N] = 1.0
    return H


def continuous_model(scenario: Scenario, t_s: ArrayLike = 0.0) -> ContinuousModel:
    """A, B, G, H of the scenario at time(s) ``t_s`` (A and H gain the times' leading shape)."""
    kin = kinematics(scenario, t_s)
    sources = scenario.error_sources
    mu = [s.random_mu_per_s for s in sources]
    sigma = [s.random_rms for s in sources]
    return ContinuousModel(
        A=system_matrix(kin.latitude_rad, kin.v_east_mps, mu),
        B=control_matrix(),
        G=noise_matrix(sigma, mu),
        H=measurement_matrix(kin.v_east_mps),
    )
