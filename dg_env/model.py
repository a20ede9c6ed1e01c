"""The paper's continuous 9-state error model of the GNSS-corrected directional gyro.

State vector (SI units), in this order everywhere in the package:

=====  ===========  ======  ==================================================
index  name         unit    meaning
=====  ===========  ======  ==================================================
0      beta         rad     tilt β of the spin axis out of the horizontal
1      gamma        rad     azimuth (heading) error γ of the spin axis
2      dV_N         m/s     north-velocity error δV_N of the integrator
3      omega_x_s    rad/s   systematic gyro drift about X, ω_x^s
4      omega_x_r    rad/s   random (Gauss-Markov) gyro drift about X, ω_x^r
5      omega_z_s    rad/s   systematic gyro drift about Z, ω_z^s
6      omega_z_r    rad/s   random (Gauss-Markov) gyro drift about Z, ω_z^r
7      da_s         m/s²    systematic accelerometer error δa^s
8      da_r         m/s²    random (Gauss-Markov) accelerometer error δa^r
=====  ===========  ======  ==================================================

Control u (3,): the correction rates ω_x^k, ω_z^k [rad/s] added to β̇ and γ̇, and the
integrator correction [m/s²] added to δV̇_N; the paper's law is u = [k1 β̂, k2 γ̂, k3 δV̂_N].
Measurements y (2,): y1 = g β + δa^s + δa^r [m/s²] (accelerometer), y2 = δV_N − V_E γ − δV^GNSS
[m/s] (integrated velocity minus GNSS north velocity).

Every function broadcasts over leading axes of its array arguments.

Notes
-----
The paper's eq. (2) in vector form:

.. math::

    \\dot X = A X + B u + G w, \\qquad Y = H X + V

with :math:`\\omega_\\eta = U\\cos\\varphi + V_E/R` and, nonzero entries only,
:math:`A_{\\beta\\gamma} = -\\omega_\\eta`, :math:`A_{\\beta,\\delta V} = -1/R`,
:math:`A_{\\beta,\\omega_x^s} = A_{\\beta,\\omega_x^r} = 1`,
:math:`A_{\\gamma\\beta} = \\omega_\\eta`,
:math:`A_{\\gamma,\\omega_z^s} = A_{\\gamma,\\omega_z^r} = 1`,
:math:`A_{\\delta V,\\beta} = g`, :math:`A_{\\delta V,\\delta a^s} = A_{\\delta V,\\delta a^r} = 1`,
:math:`A_{ii} = -\\mu_i` for the three Gauss-Markov states, and
:math:`G_{ii} = \\sqrt{2\\sigma_i^2\\mu_i}` for unit-intensity white noises :math:`w`.
:math:`H = [[g,0,0,0,0,0,0,1,1],[0,-V_E,1,0,0,0,0,0,0]]`.

References
----------
``../shared/paper/MODEL.md``, "Full system (paper's eq. 2)", "Vector-matrix form",
"Measurements", and "Frames and kinematics" (trihedron rates).
"""

from __future__ import annotations

from enum import IntEnum
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dg_env.params import G0, Scenario

EARTH_RATE_RADPS = 7.292115e-5
"""Earth rotation rate U [rad/s]."""
EARTH_RADIUS_M = 6_371_000.0
"""Earth radius R [m] (spherical Earth, as in the paper)."""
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


S = StateIndex  # transitional alias, removed once every caller says StateIndex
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
RANDOM_STATES = (S.OMEGA_X_R, S.OMEGA_Z_R, S.DA_R)
"""Gauss-Markov states, in the order of the error sources (gyro X, gyro Z, accelerometer)."""
SYSTEMATIC_STATES = (S.OMEGA_X_S, S.OMEGA_Z_S, S.DA_S)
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
    """Angular rates of the accompanying trihedron from latitude and velocity.

    Parameters
    ----------
    latitude_rad, v_north_mps, v_east_mps : array_like, broadcastable
        Latitude φ [rad] and north/east velocity [m/s].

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


class Velocity(NamedTuple):
    """North and east velocity [m/s] (each broadcast to the input shape)."""

    north_mps: NDArray[np.float64]
    east_mps: NDArray[np.float64]


def velocity_components(speed_mps: ArrayLike, heading_rad: ArrayLike) -> Velocity:
    """V_N = V cos ψ, V_E = V sin ψ: the vehicle's velocity in the navigation frame.

    Examples
    --------
    >>> v = velocity_components(20.0, np.pi / 2)
    >>> round(float(v.north_mps), 12), float(v.east_mps)
    (0.0, 20.0)
    """
    speed = np.asarray(speed_mps, dtype=float)
    heading = np.asarray(heading_rad, dtype=float)
    # V_N = V cos ψ, V_E = V sin ψ
    return Velocity(speed * np.cos(heading), speed * np.sin(heading))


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
    """The paper's A (9×9) for latitude φ, east velocity V_E and damping μ1..μ3.

    Parameters
    ----------
    latitude_rad, v_east_mps : array_like, broadcastable, shape (...)
    mu_per_s : array_like, shape (3,)
        Damping of the Gauss-Markov drifts X, Z and the accelerometer error [1/s].

    Returns
    -------
    A : ndarray, shape (..., 9, 9)
    """
    rates = trihedron_rates(latitude_rad, 0.0, v_east_mps)
    omega_eta = rates.omega_eta
    mu = np.asarray(mu_per_s, dtype=float)
    A = np.zeros((*omega_eta.shape, N_STATES, N_STATES))
    # β̇ = −ω_η γ − δV_N / R + ω_x^s + ω_x^r  (+ ω_x^k from u)
    A[..., S.BETA, S.GAMMA] = -omega_eta
    A[..., S.BETA, S.DV_N] = -1.0 / EARTH_RADIUS_M
    A[..., S.BETA, S.OMEGA_X_S] = 1.0
    A[..., S.BETA, S.OMEGA_X_R] = 1.0
    # γ̇ = ω_η β + ω_z^s + ω_z^r  (+ ω_z^k from u)
    A[..., S.GAMMA, S.BETA] = omega_eta
    A[..., S.GAMMA, S.OMEGA_Z_S] = 1.0
    A[..., S.GAMMA, S.OMEGA_Z_R] = 1.0
    # δV̇_N = g β + δa^s + δa^r  (+ integrator correction from u)
    A[..., S.DV_N, S.BETA] = GRAVITY_MPS2
    A[..., S.DV_N, S.DA_S] = 1.0
    A[..., S.DV_N, S.DA_R] = 1.0
    # Gauss-Markov shaping filters: ẋ = −μ x + sqrt(2 σ² μ) w
    for i, state in enumerate(RANDOM_STATES):
        A[..., state, state] = -mu[i]
    return A


def control_matrix() -> NDArray[np.float64]:
    """B (9×3): u = [ω_x^k, ω_z^k, integrator correction] enters β̇, γ̇, δV̇_N directly.

    The paper's B (9×4) acting on [β̂, γ̂, δV̂_N, ω̂_z^s] is this B times a gain matrix.
    """
    B = np.zeros((N_STATES, N_CONTROLS))
    B[S.BETA, 0] = 1.0
    B[S.GAMMA, 1] = 1.0
    B[S.DV_N, 2] = 1.0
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
    H[..., 0, S.BETA] = GRAVITY_MPS2
    H[..., 0, S.DA_S] = 1.0
    H[..., 0, S.DA_R] = 1.0
    H[..., 1, S.GAMMA] = -ve
    H[..., 1, S.DV_N] = 1.0
    return H


class Kinematics(NamedTuple):
    """Vehicle kinematics sampled at given times (arrays of the times' shape)."""

    latitude_rad: NDArray[np.float64]
    heading_rad: NDArray[np.float64]
    v_north_mps: NDArray[np.float64]
    v_east_mps: NDArray[np.float64]


class _Motion(NamedTuple):
    heading_rad: NDArray[np.float64]
    speed_mps: NDArray[np.float64]
    latitude_rad: NDArray[np.float64]
    heading_rate_radps: NDArray[np.float64]
    speed_rate_mps2: NDArray[np.float64]


def _leg_motion(scenario: Scenario, t: NDArray[np.float64]) -> _Motion:
    # legs flown one after the other from the vehicle's initial state, then straight on
    veh = scenario.vehicle
    starts, psi0, v0, lat0, rate, accel = [0.0], [veh.heading_rad], [veh.speed_mps], [], [], []
    lat0.append(veh.latitude_rad)
    for leg in scenario.trajectory.legs:
        h, v, lat, dur = psi0[-1], v0[-1], lat0[-1], leg.duration_s
        w = leg.turn_rate_radps
        a = 0.0 if leg.speed_mps is None else (leg.speed_mps - v) / dur
        rate.append(w)
        accel.append(a)
        # φ(τ) = φ_j + ∫ V cos ψ dτ / R, in closed form for each kind of leg
        lat0.append(lat + _north_distance(h, v, w, a, dur) / EARTH_RADIUS_M)
        psi0.append(h + w * dur)
        v0.append(v + a * dur)
        starts.append(starts[-1] + dur)
    rate.append(0.0)
    accel.append(0.0)
    j = np.clip(np.searchsorted(np.asarray(starts), t, side="right") - 1, 0, len(starts) - 1)
    tau = t - np.asarray(starts)[j]
    h0, vj, lat_j = np.asarray(psi0)[j], np.asarray(v0)[j], np.asarray(lat0)[j]
    wj, aj = np.asarray(rate)[j], np.asarray(accel)[j]
    return _Motion(
        heading_rad=h0 + wj * tau,
        speed_mps=vj + aj * tau,
        latitude_rad=lat_j + _north_distance(h0, vj, wj, aj, tau) / EARTH_RADIUS_M,
        heading_rate_radps=wj,
        speed_rate_mps2=aj,
    )


def _north_distance(h: ArrayLike, v: ArrayLike, w: ArrayLike, a: ArrayLike, tau: ArrayLike) -> Any:
    # ∫₀^τ V cos ψ: a turn (w ≠ 0, a = 0) gives V (sin(ψ + wτ) − sin ψ) / w; a straight
    # leg (w = 0) with V = V_j + a τ gives (V_j τ + a τ² / 2) cos ψ
    h, v, w, a, tau = (np.asarray(q, dtype=float) for q in (h, v, w, a, tau))
    safe_w = np.where(w == 0.0, 1.0, w)
    turning = v * (np.sin(h + w * tau) - np.sin(h)) / safe_w
    straight = (v * tau + 0.5 * a * tau * tau) * np.cos(h)
    return np.where(w == 0.0, straight, turning)


def _table_motion(scenario: Scenario, t: NDArray[np.float64]) -> _Motion:
    # linear interpolation of the CSV table (heading unwrapped), slopes piecewise constant
    tab = np.asarray(scenario.trajectory.table)
    ts, psi, v, lat = tab[:, 0], np.unwrap(tab[:, 1]), tab[:, 2], tab[:, 3]
    j = np.clip(np.searchsorted(ts, t, side="right") - 1, 0, len(ts) - 2)
    dt = ts[j + 1] - ts[j]
    return _Motion(
        heading_rad=np.interp(t, ts, psi),
        speed_mps=np.interp(t, ts, v),
        latitude_rad=np.interp(t, ts, lat),
        heading_rate_radps=(psi[j + 1] - psi[j]) / dt,
        speed_rate_mps2=(v[j + 1] - v[j]) / dt,
    )


def _motion(scenario: Scenario, t: NDArray[np.float64]) -> _Motion:
    traj = scenario.trajectory
    if traj.legs:
        return _leg_motion(scenario, t)
    if traj.table:
        return _table_motion(scenario, t)
    veh = scenario.vehicle
    # ψ(t) = ψ0 + ψ̇ t; latitude held (see kinematics)
    return _Motion(
        heading_rad=veh.heading_rad + veh.turn_rate_radps * t,
        speed_mps=np.full_like(t, veh.speed_mps),
        latitude_rad=np.full_like(t, veh.latitude_rad),
        heading_rate_radps=np.full_like(t, veh.turn_rate_radps),
        speed_rate_mps2=np.zeros_like(t),
    )


def kinematics(scenario: Scenario, t_s: ArrayLike) -> Kinematics:
    """Heading, velocity and latitude of the scenario's vehicle at times ``t_s``.

    Without a trajectory section: ψ(t) = ψ0 + ψ̇ t (ψ̇ = 0 on a straight run), and the
    latitude is held at its initial value: at 20 m/s it moves by less than 0.05 deg in a
    300 s episode, and holding it keeps a straight run time-invariant (its matrices cached).
    With legs (:class:`dg_env.params.Leg`), heading and speed follow each leg and the latitude
    integrates φ̇ = V_N / R in closed form; with a CSV table, all three are interpolated.
    Always V_N = V cos ψ, V_E = V sin ψ.
    """
    t = np.asarray(t_s, dtype=float)
    m = _motion(scenario, t)
    v = velocity_components(m.speed_mps, m.heading_rad)
    return Kinematics(
        latitude_rad=m.latitude_rad,
        heading_rad=m.heading_rad,
        v_north_mps=v.north_mps,
        v_east_mps=v.east_mps,
    )


class Acceleration(NamedTuple):
    """Horizontal acceleration of the vehicle [m/s²] (arrays of the times' shape)."""

    a_north_mps2: NDArray[np.float64]
    a_east_mps2: NDArray[np.float64]


def vehicle_acceleration(scenario: Scenario, t_s: ArrayLike) -> Acceleration:
    r"""dV_N/dt and dV_E/dt at times ``t_s`` (from the trajectory's heading and speed rates).

    .. math::

        \dot V_N = \dot V \cos\psi - V \dot\psi \sin\psi, \qquad
        \dot V_E = \dot V \sin\psi + V \dot\psi \cos\psi .
    """
    t = np.asarray(t_s, dtype=float)
    m = _motion(scenario, t)
    c, s = np.cos(m.heading_rad), np.sin(m.heading_rad)
    turn = m.speed_mps * m.heading_rate_radps
    return Acceleration(
        a_north_mps2=m.speed_rate_mps2 * c - turn * s,
        a_east_mps2=m.speed_rate_mps2 * s + turn * c,
    )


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
