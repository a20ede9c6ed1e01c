"""Procedurally generated trajectories of randomized episodes, and their exact per-step model.

A randomized scenario with ``randomize.trajectory.legs`` draws, per episode and after its
values (:func:`dg_env.sim.randomize.draw_values`), one ``rng.random(1 + 4 L)`` call (L the most
legs it may draw), whichever legs it uses:

- the number of legs n: u₀ maps uniformly onto the whole numbers of ``legs`` [lo, hi];
- leg j, from (u_kind, u_dur, u_a, u_b): its length d = d_lo + u_dur (d_hi − d_lo); its kind a
  turn if u_kind < p_turn, a speed change if < p_turn + p_speed, a stop if < p_turn + p_speed
  + p_stop, else straight; a turn's rate ±(r_lo + u_a (r_hi − r_lo)), + if u_b < ½; a speed
  change's target V* = V_lo + u_a (V_hi − V_lo) over the ``speed_mps`` range (the vehicle's
  speed × [½, 3⁄2] without one), a stop's V* = 0; the speed then ramps at
  a = clip((V* − V)/d, ±a_max), so it stays in [0, max V*].

Legs fly one after the other from the drawn latitude, heading and speed, then the vehicle goes
straight on; heading, speed and latitude follow in closed form, as for fixed legs. Each step's
Φ, Γ and Q_d come from a Chebyshev interpolant in ω_η (:class:`MovingModel`). Derivation:
``docs/model.md``, "Exact discretization".
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from dg_env.filter import covariance_loop
from dg_env.params import Scenario
from dg_env.params.earth import EARTH_RADIUS_M, EARTH_RATE_RADPS
from dg_env.physics.discretize import van_loan
from dg_env.physics.kinematics import velocity_components
from dg_env.physics.model import (
    N_CONTROLS,
    N_STATES,
    RANDOM_STATES,
    StateIndex,
    control_matrix,
    noise_matrix,
    system_matrix,
)
from dg_env.sim import model_loops, route_loops
from dg_env.task.observation import motion_columns

Array = NDArray[np.float64]
LEG_FIELDS = 3
"""Per drawn leg: duration [s], heading rate [rad/s], acceleration [m/s²]."""
UNIFORMS_PER_LEG = 4
DEGREE = 8
"""Degree of the Chebyshev interpolant in ω_η."""
NOISE_STATES = (StateIndex.BETA, StateIndex.GAMMA, StateIndex.DV_N, *RANDOM_STATES)
"""The states whose Q_d rows are not zero: the truth's noise factor is computed on these."""
NOISE_STATE_INDEX = np.array(NOISE_STATES, dtype=np.int64)
_SIZES = (N_STATES * N_STATES, N_STATES * N_CONTROLS, N_STATES * N_STATES, N_STATES * N_STATES)
_EDGES = np.cumsum((0, *_SIZES))


def max_legs(scenario: Scenario) -> int:
    """L: the most legs an episode of the scenario may draw (0 without a trajectory)."""
    legs = scenario.randomize.trajectory.legs
    return 0 if legs is None else int(legs[1])


def speed_range(scenario: Scenario) -> tuple[float, float]:
    """The speeds a speed change draws its target from [m/s]."""
    r = scenario.randomize.speed_mps
    v = scenario.vehicle.speed_mps
    return (float(r[0]), float(r[1])) if r is not None else (0.5 * v, 1.5 * v)


def draw_legs(rng: np.random.Generator, scenario: Scenario, speed_mps: float) -> Array:
    """(L, 3) one episode's legs (duration, rate, acceleration; unused legs last, of length 0),
    from one ``rng.random(1 + 4 L)`` call (module docstring), starting at ``speed_mps``."""
    tr = scenario.randomize.trajectory
    L = max_legs(scenario)
    assert tr.legs is not None and tr.leg_duration_s is not None and tr.turn_rate_rad is not None
    u = rng.random(1 + UNIFORMS_PER_LEG * L)
    lo, hi = int(tr.legs[0]), int(tr.legs[1])
    n = min(lo + int(u[0] * (hi - lo + 1)), hi)
    legs = np.zeros((L, LEG_FIELDS))
    v = speed_mps
    v_lo, v_hi = speed_range(scenario)
    p_turn = tr.turn_probability
    p_speed = p_turn + tr.speed_probability
    p_stop = p_speed + tr.stop_probability
    for j in range(n):
        kind, dur, a, b = u[1 + UNIFORMS_PER_LEG * j : 1 + UNIFORMS_PER_LEG * (j + 1)]
        d = tr.leg_duration_s[0] + dur * (tr.leg_duration_s[1] - tr.leg_duration_s[0])
        rate = accel = 0.0
        if kind < p_turn:
            r_lo, r_hi = tr.turn_rate_rad
            rate = (r_lo + a * (r_hi - r_lo)) * (1.0 if b < 0.5 else -1.0)
        elif kind < p_stop:
            target = v_lo + a * (v_hi - v_lo) if kind < p_speed else 0.0
            accel = float(np.clip((target - v) / d, -tr.max_accel_mps2, tr.max_accel_mps2))
            # the leg's end speed, never below 0 (a stop that reaches 0 exactly)
            v = max(v + accel * d, 0.0)
        legs[j] = d, rate, accel
    return legs


class Motion(NamedTuple):
    """Per-env motion of n procedural episodes on the steps' grid."""

    omega_mid: Array
    """(n, T) ω_η = U cos φ + V_E / R at each step's midpoint [rad/s]."""
    v_east_next: Array
    """(n, T) V_E at each step's end t_{k+1} [m/s] (its measurement's H)."""
    motion_table: NDArray[np.float32]
    """(n, T + 1, 5) observation entries 18–22 at t_0 … t_T."""


class Route(NamedTuple):
    """Heading, speed and latitude of n procedural episodes on the half-step grid
    t = 0, h/2, h, …, T h (each (n, 2T + 1))."""

    heading: Array
    """ψ [rad]."""
    speed: Array
    """V [m/s]."""
    latitude: Array
    """φ [rad]."""


def route_kinematics(scenario: Scenario, values: Array, legs: Array) -> Route:
    """Heading, speed and latitude of n episodes with drawn ``values`` (n, 11) and ``legs``
    (n, L, 3), in closed form on the half-step grid: each leg starts where the last ended (a stop
    at 0 exactly), legs of length 0 are skipped, φ follows ∫ V cos ψ dτ / R
    (:func:`dg_env.physics.kinematics.north_distance`); one compiled loop
    (:func:`dg_env.sim.route_loops.route`)."""
    grid = (len(values), 2 * scenario.n_steps + 1)
    out = Route(np.empty(grid), np.empty(grid), np.empty(grid))
    start = np.ascontiguousarray(values[:, :3], dtype=float)
    route_loops.route(start, np.ascontiguousarray(legs, dtype=float), scenario.episode.dt_s, *out)
    return out


def omega_eta(latitude: Array, v_east: Array) -> Array:
    """ω_η = (U + λ̇) cos φ = U cos φ + V_E / R [rad/s]
    (:func:`dg_env.physics.model.trihedron_rates`)."""
    result: Array = EARTH_RATE_RADPS * np.cos(latitude) + v_east / EARTH_RADIUS_M
    return result


def episode_motion(scenario: Scenario, route: Route) -> Motion:
    """The model's motion of n episodes on the steps' grid, from :func:`route_kinematics`."""
    vel = velocity_components(route.speed, route.heading)
    omega = omega_eta(route.latitude, vel.east_mps)
    nodes = slice(0, None, 2)
    table = motion_columns(
        vel.north_mps[:, nodes],
        vel.east_mps[:, nodes],
        route.latitude[:, nodes],
        route.heading[:, nodes],
    )
    return Motion(
        omega_mid=omega[:, 1::2],
        v_east_next=vel.east_mps[:, 2::2],
        motion_table=table.astype(np.float32),
    )


class StepModel(NamedTuple):
    """Φ, Γ and the gyro and accelerometer parts of Q_d of n steps."""

    Phi: Array
    """(n, 9, 9)"""
    Gamma: Array
    """(n, 9, 3)"""
    Qd_gyro: Array
    """(n, 9, 9) Q_d of the gyro noises (scaled by s_d² in an episode)."""
    Qd_acc: Array
    """(n, 9, 9) Q_d of the accelerometer noise."""


class MovingModel(NamedTuple):
    """The Chebyshev interpolant in ω_η of a scenario's step model (``docs/model.md``, "Exact
    discretization")."""

    omega_max: float
    """The interpolant covers ω_η in [−omega_max, omega_max] [rad/s]."""
    coefficients: Array
    """(DEGREE + 1, 270) Chebyshev coefficients of [Φ | Γ | Q_d^gyro | Q_d^acc], flattened."""
    varying: NDArray[np.int64]
    """The entries of the 270 with a coefficient of degree ≥ 1 that is not 0 (those that vary
    with ω_η); the others are their constant term."""

    def at(self, omega: Array) -> StepModel:
        """The step model at rates ``omega`` (n,); each row's arithmetic does not depend on n
        (:func:`dg_env.sim.model_loops.step_model`), so N envs equal N single envs."""
        flat = np.empty((len(omega), self.coefficients.shape[1]))
        model_loops.step_model(
            np.asarray(omega, dtype=float) / self.omega_max, self.coefficients, self.varying, flat
        )
        return _unflatten(flat)


def _unflatten(flat: Array) -> StepModel:
    n = len(flat)
    parts = [flat[:, _EDGES[i] : _EDGES[i + 1]] for i in range(4)]
    return StepModel(
        Phi=parts[0].reshape(n, N_STATES, N_STATES),
        Gamma=parts[1].reshape(n, N_STATES, N_CONTROLS),
        Qd_gyro=parts[2].reshape(n, N_STATES, N_STATES),
        Qd_acc=parts[3].reshape(n, N_STATES, N_STATES),
    )


def exact_step_model(scenario: Scenario, omega: Array) -> StepModel:
    """The Van Loan step model at rates ``omega`` (n,) (the interpolant's nodes and checks)."""
    sources = scenario.error_sources
    mu = [s.random_mu_per_s for s in sources]
    G = noise_matrix([s.random_rms for s in sources], mu)
    G_gyro, G_acc = G.copy(), G.copy()
    G_gyro[:, 2] = 0.0
    G_acc[:, :2] = 0.0
    # A of ω_η: at latitude 0, ω_η = U + V_E / R
    A = system_matrix(np.zeros_like(omega), (omega - EARTH_RATE_RADPS) * EARTH_RADIUS_M, mu)
    h = scenario.episode.dt_s
    gyro = van_loan(A, control_matrix(), G_gyro, h)
    return StepModel(gyro.Phi, gyro.Gamma, gyro.Qd, van_loan(A, control_matrix(), G_acc, h).Qd)


def moving_model(scenario: Scenario) -> MovingModel:
    """Fit the interpolant on the Chebyshev nodes of [−ω_max, ω_max], with ω_max = U + V/R for
    the largest speed the episodes reach; checked against Van Loan at 16 other rates.

    Raises
    ------
    AssertionError
        If the interpolant misses an entry of the exact model by more than 1e-12 of its size
        (plus 1e-15 of the matrix's largest entry).
    """
    v_max = max(speed_range(scenario)[1], scenario.vehicle.speed_mps)
    omega_max = EARTH_RATE_RADPS + v_max / EARTH_RADIUS_M
    nodes = np.cos(np.pi * (np.arange(DEGREE + 1) + 0.5) / (DEGREE + 1))
    exact = exact_step_model(scenario, nodes * omega_max)
    flat = np.concatenate([a.reshape(DEGREE + 1, -1) for a in exact], axis=1)
    vander = np.polynomial.chebyshev.chebvander(nodes, DEGREE)
    coefficients = np.ascontiguousarray(np.linalg.solve(vander, flat))
    varying = np.flatnonzero(np.any(coefficients[1:] != 0.0, axis=0))
    model = MovingModel(omega_max, coefficients, varying)
    check = np.linspace(-1.0, 1.0, 16) * omega_max
    covariance_loop.check_block_structure(model.at(check).Phi, "the interpolated Φ")
    for fitted, ref in zip(model.at(check), exact_step_model(scenario, check), strict=True):
        # each entry to 1e-12 of its own size, plus rounding of the matrix's largest entry
        tol = 1e-12 * np.abs(ref).max(axis=0) + 1e-15 * np.abs(ref).max()
        excess = float(np.max(np.abs(fitted - ref) - tol))
        if excess > 0:
            raise ValueError(
                f"scenario {scenario.name!r}: its procedural routes' step model is not reached "
                f"to 1e-12 by the degree-{DEGREE} fit over ±{omega_max:.3g} rad/s (off by "
                f"{excess:.3g}); a smaller episode.dt_s or randomize.speed_mps narrows it"
            )
    return model


def noise_factor_rows(Qd: Array) -> Array:
    """L (n, 9, 9) with L Lᵀ = Q_d for n PSD matrices: their Cholesky factor on
    :data:`NOISE_STATES` (zero elsewhere; a pivot that rounds to ≤ 0 gives a zero column), as in
    :func:`dg_env.sim.model_loops.refresh_step`."""
    out = np.empty_like(Qd)
    model_loops.noise_factors(np.ascontiguousarray(Qd, dtype=float), NOISE_STATE_INDEX, out)
    return out
