"""Compiled loops (numba) of the routes: each procedural route's heading, speed and latitude on
the half-step grid, and the weave's offsets from its route at every step.

No ``fastmath``; compiled on first use and cached beside this file (``cache=True``).
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

from dg_env.params.earth import EARTH_RADIUS_M
from dg_env.physics.kinematics import north_distance_jit

Array = NDArray[np.float64]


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
            lat[j + 1] = lat[j] + north_distance_jit(psi[j], vel[j], w, a, d) / EARTH_RADIUS_M
        j = 0
        for i in range(heading.shape[1]):
            t = i * (0.5 * h)
            # the leg t falls in: past every leg that has ended by t
            while j < n_legs and t >= starts[j + 1]:
                j += 1
            tau = t - starts[j]
            heading[e, i] = psi[j] + rates[j] * tau
            speed[e, i] = max(vel[j] + accels[j] * tau, 0.0)
            dist = north_distance_jit(psi[j], vel[j], rates[j], accels[j], tau)
            latitude[e, i] = lat[j] + dist / EARTH_RADIUS_M
