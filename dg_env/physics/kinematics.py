"""The vehicle's motion: heading, speed, latitude and velocity over time, and its acceleration.

A scenario's vehicle runs straight at constant speed or turns at a constant rate (``vehicle``),
or follows legs or a CSV table (``trajectory``); everything here is evaluated in closed form
at any times, so the discretization can sample it at the steps' nodes and midpoints.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from dg_env.params import Scenario
from dg_env.params.earth import EARTH_RADIUS_M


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
        lat0.append(lat + north_distance(h, v, w, a, dur) / EARTH_RADIUS_M)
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
        latitude_rad=lat_j + north_distance(h0, vj, wj, aj, tau) / EARTH_RADIUS_M,
        heading_rate_radps=wj,
        speed_rate_mps2=aj,
    )


def _north_distance(h: float, v: float, w: float, a: float, tau: float) -> float:
    # one leg's ∫₀^τ V cos ψ dt, compiled twice: a ufunc (north_distance) and a scalar function
    # for the compiled route loop (dg_env.sim.route_loops)
    if w == 0.0:
        return (v * tau + 0.5 * a * tau * tau) * np.cos(h)
    return v * (np.sin(h + w * tau) - np.sin(h)) / w


_F8_5 = "float64(float64, float64, float64, float64, float64)"
_north_distance_ufunc = numba.vectorize([_F8_5], cache=True)(_north_distance)
north_distance_jit = numba.njit(cache=True)(_north_distance)
"""The scalar north distance of :func:`north_distance`, compiled for numba loops."""


def north_distance(h: ArrayLike, v: ArrayLike, w: ArrayLike, a: ArrayLike, tau: ArrayLike) -> Any:
    """∫₀^τ V cos ψ dt [m] over a leg from heading ``h``, speed ``v``, at rate ``w`` and
    acceleration ``a`` (one of them 0), broadcast: a turn (w ≠ 0, a = 0) gives
    V (sin(ψ + wτ) − sin ψ) / w; a straight leg (w = 0) with V = V_j + a τ gives
    (V_j τ + a τ² / 2) cos ψ."""
    # the compiled ufunc, one definition for the fixed legs and the procedural routes
    return _north_distance_ufunc(*(np.asarray(q, dtype=float) for q in (h, v, w, a, tau)))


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
