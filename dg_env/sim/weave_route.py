r"""Active sensing: the vehicle leaves its route to make the heading error observable.

The heading error γ is seen only through −V_E γ in the GNSS velocity measurement y2, so on a
route near north or south (V_E ≈ 0) the filter learns little about it. A scenario with a
``weave`` section (:class:`dg_env.params.Weave`) lets the weave env
(:mod:`dg_env.envs.weave`) command, besides the three corrections, a heading rate r relative to
the route, |r| ≤ r_max; a heading excursion δψ creates V_E = V sin(ψ_route + δψ) and with it
information about γ, at a cost in cross-track distance e.

Per env the state is δψ (the heading off the route) [rad], δφ (the latitude off the route's)
[rad] and e [m]; the route (its heading, speed and latitude on the half-step grid) is the
episode's procedural trajectory (:func:`dg_env.sim.procedural.route_kinematics`). Step k holds r
over [t_k, t_k + h]:

.. math::

    \delta\psi(t_k + \tau) = \delta\psi_k + r\tau, \qquad
    \psi = \psi_{route} + \delta\psi,

    \delta\varphi_{k+1} = \delta\varphi_k + \frac{h}{R}\,V_m(\cos\psi_m - \cos\psi_{route,m}),
    \qquad e_{k+1} = e_k + h\,V_m \sin\delta\psi_m

(subscript m: the step's midpoint t_k + h/2; the midpoint rule, whose error over a step is
O(h³ V r²), enters only ω_η through cos φ and the cost). The model of step k then has
ω_η = U cos φ_m + V_{E,m}/R at the midpoint and H with V_E(t_{k+1}) at its end, the rule of
:mod:`dg_env.sim.procedural`: :func:`steer` writes them into the episode's tables (with the
observation's motion entries at t_{k+1}) before the step, and the step runs unchanged. The
filter uses the same V_E, as a navigation system that knows its commanded heading would.
|V_E| ≤ V, so the interpolant in ω_η covers every weave.

Where an env has not left its route (δψ_k = δφ_k = 0 and r = 0) its tables are not written:
with the fourth action at zero the weave env is the three-action env bit for bit.

Not modelled: a slew limit on the heading rate, and the turn's centripetal acceleration in the
accelerometer (the mismatch machinery, :mod:`dg_env.physics.mismatch`, is not available to
randomized
scenarios, which the route needs).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from dg_env.params import DEG_PER_S, Scenario
from dg_env.physics.kinematics import velocity_components
from dg_env.sim import procedural, route_loops
from dg_env.sim.state import BatchState, CompiledScenario
from dg_env.task.observation import motion_columns

Array = NDArray[np.float64]
OBS_DIM = 3
"""Observation entries the weave adds after v1's 28: δψ [rad, wrapped to [−π, π)], e [km] and
log10(r_max ÷ 1 deg/s)."""
CROSS_TRACK_OBS_SCALE = 1e-3
"""e [m] × this in the observation (km)."""
CROSS_TRACK_OBS_BOUND = 1e4
"""The observation's e is clipped to ±this [km]."""


class WeaveState(NamedTuple):
    """Per-env weave state of a batch of N episodes (updated in place)."""

    heading_offset: Array
    """(N,) δψ_k [rad]."""
    latitude_offset: Array
    """(N,) δφ_k [rad]."""
    cross_track: Array
    """(N,) e_k [m]."""


def check_scenario(scenario: Scenario) -> None:
    """Raise ValueError unless the scenario has a ``weave`` section (the four-action env)."""
    if not scenario.weave.is_set:
        raise ValueError(
            f"scenario {scenario.name!r} has no weave section (weave.heading_rate_limit_dps): "
            "the weave env needs one (bundled: dg_env.scenarios.weave_scenarios())"
        )


def new_state(scenario: Scenario, n: int) -> WeaveState:
    """Buffers for n envs (contents undefined until :func:`reset_rows`)."""
    return WeaveState(np.zeros(n), np.zeros(n), np.zeros(n))


def reset_rows(
    compiled: CompiledScenario, state: BatchState, ws: WeaveState, rows: NDArray[np.int64]
) -> None:
    """Start the weave of the envs ``rows`` that were just reset: on their new route (the
    episode's ``route``, :class:`dg_env.sim.randomize.EpisodeModels`), δψ = δφ = e = 0."""
    assert state.episode is not None, "a weave scenario is randomized (its route is drawn)"
    ws.heading_offset[rows] = 0.0
    ws.latitude_offset[rows] = 0.0
    ws.cross_track[rows] = 0.0


def steer(compiled: CompiledScenario, state: BatchState, ws: WeaveState, rate: Array) -> None:
    """Hold heading rates ``rate`` (N,) [rad/s] over each env's next step k: write that step's
    ω_η, V_E(t_{k+1}) and motion entries into the episode's tables where the env is off its
    route, and advance δψ, δφ and e to t_{k+1} (module docstring)."""
    em = state.episode
    assert em is not None
    h = compiled.scenario.episode.dt_s
    k = state.k
    n = len(k)
    lat_mid, east_mid, moved = np.empty(n), np.empty(n), np.empty(n, dtype=bool)
    route_loops.weave_step(
        k,
        np.ascontiguousarray(rate, dtype=float),
        h,
        em.route,
        ws.heading_offset,
        ws.latitude_offset,
        ws.cross_track,
        lat_mid,
        east_mid,
        moved,
    )
    i = np.flatnonzero(moved)
    if len(i):
        # the moved envs' step tables: ω_η at the midpoint, V_E and the motion entries at the end
        ki, end = k[i], 2 * k[i] + 2
        em.omega_mid[i, ki] = procedural.omega_eta(lat_mid[i], east_mid[i])
        psi_end = em.route[i, 0, end] + ws.heading_offset[i]
        vel_e = velocity_components(em.route[i, 1, end], psi_end)
        em.v_east_next[i, ki] = vel_e.east_mps
        em.motion_table[i, ki + 1] = motion_columns(
            vel_e.north_mps, vel_e.east_mps, em.route[i, 2, end] + ws.latitude_offset[i], psi_end
        )


def route_cost(scenario: Scenario, ws: WeaveState) -> Array:
    """(N,) w_route (e / e_ref)², the cost of each env's cross-track distance now."""
    wv = scenario.weave
    e = ws.cross_track / wv.route_ref_m
    result: Array = wv.route_weight * (e * e)
    return result


def observation_columns(scenario: Scenario, ws: WeaveState) -> NDArray[np.float32]:
    """(N, 3) the weave's observation entries (:data:`OBS_DIM`)."""
    assert scenario.weave.heading_rate_limit_rad is not None
    offset = (ws.heading_offset + np.pi) % (2.0 * np.pi) - np.pi
    bound = CROSS_TRACK_OBS_BOUND
    e = np.clip(ws.cross_track * CROSS_TRACK_OBS_SCALE, -bound, bound)
    # the loader keeps the limit in [MIN_WEAVE_RATE_DPS, MAX_TURN_RATE_DPS], this inside the
    # Box's [−2, 2]; the clip only absorbs the rounding of the unit conversion at the floor
    log_limit = np.log10(scenario.weave.heading_rate_limit_rad / DEG_PER_S)
    limit = np.full_like(e, np.clip(log_limit, -2.0, 2.0))
    return np.stack([offset, e, limit], axis=1).astype(np.float32)
