"""Per-episode domain randomization (a scenario's ``randomize`` section): draws and matrices.

Each episode draws its latitude φ, heading ψ, speed V, drift scale s_d and noise scale s_n in
one ``uniform`` call over the ranges that are set, before its initial state (a scenario without
the section draws nothing more). With any of ``stop_probability``,
``heading_axis_probability``, ``control_limit_scale``, ``outage_probability`` or
``mismatch_probability`` it then draws w₀…w₁₀ in one ``random(11)`` call, whichever are set:

- a stop: V = 0 if w₀ < p_stop;
- a heading near an axis: if w₁ < p_axis, ψ = (0 if w₂ < ½ else π) + (2w₃ − 1)·width;
- the limits: u_max,j × exp(ln a + w₄₊ⱼ (ln b − ln a)), j = X, Z, integrator, [a, b] =
  ``control_limit_scale``;
- a GNSS outage if w₇ < p_out: length d = d_lo + w₈ (d_hi − d_lo), start w₉·max(0, T h − d);
  no y2 and a GNSS flag of 0 for t in [start, start + d);
- a mismatch if w₁₀ < p_mismatch: the filter keeps the nominal drift and noise levels (as with
  ``filter_knows_levels: false``) while the truth has the drawn ones.

The gyro drifts scale by s_d (the truth's systematic values and Q_d = s_d² Q_d^gyro + Q_d^acc)
and σ_y by s_n; the filter uses the drawn φ, ψ, V, and s_d (its prior σ and Q_d) and s_n only
where it knows the levels. With ``randomize.trajectory`` the legs follow
(:func:`dg_env.sim.procedural.draw_legs`) and the matrices are rewritten every step
(:func:`refresh_step`). Everything broadcasts over n episodes (batched ``scipy.linalg.expm``).
See ``docs/scenarios.md``, "Domain randomization".
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from dg_env.filter import covariance_loop
from dg_env.params import Scenario
from dg_env.physics import truth
from dg_env.physics.discretize import measurement_sigma, noise_factor, van_loan
from dg_env.physics.kinematics import velocity_components
from dg_env.physics.model import (
    GRAVITY_MPS2,
    N_CONTROLS,
    N_STATES,
    StateIndex,
    control_matrix,
    measurement_matrix,
    noise_matrix,
    system_matrix,
)
from dg_env.sim import model_loops, procedural
from dg_env.task.observation import motion_columns
from dg_env.task.spaces import control_limits_vector

Array = NDArray[np.float64]
N_VALUES = 11
"""Values per episode: latitude [rad], heading [rad], speed [m/s], drift and noise scale, the
three correction-limit factors (X, Z, integrator), the outage's start and end [s] (equal: no
outage), and 1.0 where the filter knows the drift and noise levels (else 0.0)."""
VALUE_NAMES = (
    "latitude_rad",
    "heading_rad",
    "speed_mps",
    "drift_scale",
    "noise_scale",
    "limit_scale_x",
    "limit_scale_z",
    "limit_scale_accel",
    "outage_start_s",
    "outage_end_s",
    "filter_knows_levels",
)
"""Name of each entry of an episode's values, in order (``info["randomized"]``)."""
N_MORE_UNIFORMS = 11
"""Uniforms of the second draw (stop, axis heading, limits, outage, mismatch)."""
GYRO_STATES = (
    StateIndex.OMEGA_X_S,
    StateIndex.OMEGA_X_R,
    StateIndex.OMEGA_Z_S,
    StateIndex.OMEGA_Z_R,
)


def nominal_values(scenario: Scenario) -> Array:
    """(11,) the values an episode has where nothing is drawn (the vehicle's, factors 1, no
    outage, the filter knowing the levels as ``filter_knows_levels`` says)."""
    veh = scenario.vehicle
    knows = 1.0 if scenario.randomize.filter_knows_levels else 0.0
    return np.array(
        [veh.latitude_rad, veh.heading_rad, veh.speed_mps, 1.0, 1.0, 1.0, 1.0, 1.0, 0.0, 0.0, knows]
    )


def draw_values(rng: np.random.Generator, scenario: Scenario) -> Array:
    """(11,) one episode's values: one ``rng.uniform`` call over the ranges that are set, then,
    if the scenario has further options, one ``rng.random(11)`` call (module docstring)."""
    values = nominal_values(scenario)
    rz = scenario.randomize
    which = [i for i, r in enumerate(rz.ranges) if r is not None]
    if which:
        ranges = np.array([rz.ranges[i] for i in which], dtype=float)
        values[which] = rng.uniform(ranges[:, 0], ranges[:, 1])
    if not rz.draws_more:
        return values
    w = rng.random(N_MORE_UNIFORMS)
    if w[0] < rz.stop_probability:
        values[2] = 0.0
    if w[1] < rz.heading_axis_probability:
        # ψ = 0 or π, ± up to the window's half-width
        axis = 0.0 if w[2] < 0.5 else np.pi
        values[1] = axis + (2.0 * w[3] - 1.0) * rz.heading_axis_width_rad
    if rz.control_limit_scale is not None:
        # log-uniform factors on [a, b], one per axis
        lo, hi = np.log(rz.control_limit_scale[0]), np.log(rz.control_limit_scale[1])
        values[5:8] = np.exp(lo + w[4:7] * (hi - lo))
    if rz.outage_duration_s is not None and w[7] < rz.outage_probability:
        d_lo, d_hi = rz.outage_duration_s
        length = d_lo + w[8] * (d_hi - d_lo)
        start = w[9] * max(0.0, scenario.n_steps * scenario.episode.dt_s - length)
        values[8:10] = start, start + length
    if w[10] < rz.mismatch_probability:
        values[10] = 0.0
    return values


def gnss_available(values: Array, t_s: NDArray[np.floating] | float) -> NDArray[np.bool_]:
    """(n,) True where episodes ``values`` (n, 11) have the GNSS at ``t_s`` [s] ((n,) or scalar):
    outside the drawn outage [start, end)."""
    start, end = values[:, 8], values[:, 9]
    return ~((t_s >= start) & (t_s < end))


class EpisodeModels(NamedTuple):
    """The per-episode matrices of n randomized episodes (leading axis n)."""

    values: Array
    """(n, 11) the drawn values (:data:`VALUE_NAMES`)."""
    truth_map: Array
    """(n, 11, 23) :func:`dg_env.physics.truth.step_matrix` of the truth; its first 12 columns are
    also the filter's innovation map (``docs/model.md``, "The step as matrix products")."""
    Qd: Array
    """(n, 9, 9) the filter's process noise."""
    H: Array
    """(n, 2, 9)"""
    R: Array
    """(n, 2, 2) the filter's measurement noise."""
    P0: Array
    """(n, 9, 9) the filter's prior."""
    truth_mean: Array
    """(n, 9) mean of the true initial state."""
    truth_std: Array
    """(n, 9) its standard deviation."""
    motion: NDArray[np.float32]
    """(n, 5) observation entries 18–22 (:func:`dg_env.task.observation.motion_columns`)."""
    u_max: Array
    """(n, 3) the correction limits: action ±1 ↦ ±u_max."""
    legs: Array
    """(n, L, 3) the drawn legs (:func:`dg_env.sim.procedural.draw_legs`); L = 0 without."""
    omega_mid: Array
    """(n, T) ω_η at each step's midpoint of a procedural trajectory, else (n, 0)."""
    v_east_next: Array
    """(n, T) V_E at each step's end of a procedural trajectory, else (n, 0)."""
    motion_table: NDArray[np.float32]
    """(n, T + 1, 5) the motion entries at each step of a procedural trajectory, else
    (n, 0, 5); ``motion`` is its row at the env's step."""
    route: Array
    """(n, 3, 2T + 1) heading, speed and latitude of the route on the half-step grid
    (:class:`dg_env.sim.procedural.Route`) where the scenario has a weave (which steers off it),
    else (n, 3, 0)."""

    @property
    def Phi(self) -> Array:
        """(n, 9, 9) Φ of each episode's current step: a view of ``truth_map`` (truth and filter
        share it; one copy is kept)."""
        return self.truth_map[:, :N_STATES, :N_STATES]


def episode_model_shapes(scenario: Scenario) -> dict[str, tuple[int, ...]]:
    """Shape of each :class:`EpisodeModels` field per episode (``motion`` and
    ``motion_table`` are float32)."""
    L = procedural.max_legs(scenario)
    T = scenario.n_steps if L else 0
    return {
        "values": (N_VALUES,),
        "truth_map": (11, 23),
        "Qd": (9, 9),
        "H": (2, 9),
        "R": (2, 2),
        "P0": (9, 9),
        "truth_mean": (9,),
        "truth_std": (9,),
        "motion": (5,),
        "u_max": (3,),
        "legs": (L, procedural.LEG_FIELDS),
        "omega_mid": (T,),
        "v_east_next": (T,),
        "motion_table": (T + 1 if L else 0, 5),
        "route": (3, 2 * T + 1 if L and scenario.weave.is_set else 0),
    }


FLOAT32_FIELDS = ("motion", "motion_table")
"""The :class:`EpisodeModels` fields held in float32 (observation entries)."""


def episode_models(
    scenario: Scenario,
    values: Array,
    legs: Array | None = None,
    moving: procedural.MovingModel | None = None,
) -> EpisodeModels:
    """Discretize the straight runs of n episodes with drawn ``values`` (n, 11); with ``legs``
    (n, L, 3) and the interpolant ``moving``, their motion on the steps' grid and their first
    step's matrices (:func:`refresh_step`)."""
    from dg_env.physics.truth import initial_law

    lat, psi, speed, drift, noise = (values[:, j] for j in range(5))
    # the filter knows the drawn levels (1.0) or keeps the nominal ones (0.0), per episode
    knows = values[:, 10] == 1.0
    v_north, v_east = velocity_components(speed, psi)
    H = measurement_matrix(v_east)
    r_nominal = measurement_sigma(scenario)
    r_truth = noise[:, None] * r_nominal
    r_filter = np.where(knows[:, None], r_truth, r_nominal)
    n = len(values)
    motion = _motion_fields(scenario, values, legs)
    moving_run = legs is not None and legs.shape[1] > 0 and moving is not None
    if moving_run:
        # the blocks that do not change; refresh_step writes the rest below
        zeros, Qd_filter = np.zeros((n, N_STATES, N_STATES)), np.zeros((n, N_STATES, N_STATES))
        Gamma = np.zeros((n, N_STATES, N_CONTROLS))
        truth_map = truth.step_matrix(zeros, Gamma, zeros, H, r_nominal)
    else:
        Qd_filter, truth_map = _straight_run(scenario, values, H, r_nominal)
    # σ_y of each episode on the measurement-noise block's diagonal
    truth_map[:, 9:, 21:] = r_truth[:, :, None] * np.eye(2)
    law = initial_law(scenario)
    scale = np.ones((n, 9))
    scale[:, list(GYRO_STATES)] = drift[:, None]
    prior_std = np.sqrt(np.diag(law.P0)) * np.where(knows[:, None], scale, 1.0)
    em = EpisodeModels(
        values=values,
        truth_map=truth_map,
        Qd=Qd_filter,
        H=H,
        R=(r_filter * r_filter)[:, :, None] * np.eye(2),
        P0=(prior_std * prior_std)[:, :, None] * np.eye(9),
        truth_mean=law.truth_mean * scale,
        truth_std=law.truth_std * scale,
        motion=motion_columns(v_north, v_east, lat, psi).astype(np.float32),
        u_max=control_limits_vector(scenario.limits) * values[:, 5:8],
        **motion,
    )
    if moving_run:
        assert moving is not None
        refresh_step(scenario, moving, em, 0)
    return em


def _straight_run(
    scenario: Scenario, values: Array, H: Array, r_nominal: Array
) -> tuple[Array, Array]:
    # the filter's Q_d and the truth's step map of n straight runs (Van Loan, batched)
    lat, psi, speed, drift = (values[:, j] for j in range(4))
    knows = values[:, 10] == 1.0
    v_east = velocity_components(speed, psi).east_mps
    sources = scenario.error_sources
    mu = [s.random_mu_per_s for s in sources]
    G = noise_matrix([s.random_rms for s in sources], mu)
    A = system_matrix(lat, v_east, mu)
    B = control_matrix()
    G_gyro, G_acc = G.copy(), G.copy()
    G_gyro[:, 2] = 0.0
    G_acc[:, :2] = 0.0
    h = scenario.episode.dt_s
    d = van_loan(A, B, G_gyro, h)
    Qd_acc = van_loan(A, B, G_acc, h).Qd
    s2 = (drift * drift)[:, None, None]
    # Q_d = s_d² Q_d^gyro + Q_d^acc
    Qd_truth = s2 * d.Qd + Qd_acc
    Qd_filter = np.where(knows[:, None, None], Qd_truth, d.Qd + Qd_acc)
    covariance_loop.check_block_structure(d.Phi, "the straight runs' Φ")
    truth_map = truth.step_matrix(d.Phi, d.Gamma, noise_factor(Qd_truth), H, r_nominal)
    return Qd_filter, truth_map


def _motion_fields(scenario: Scenario, values: Array, legs: Array | None) -> dict[str, Any]:
    # the procedural trajectory's fields, or empty ones of the shapes episode_model_shapes says
    n = len(values)
    if legs is None or legs.shape[1] == 0:
        return {
            "legs": np.zeros((n, 0, procedural.LEG_FIELDS)),
            "omega_mid": np.zeros((n, 0)),
            "v_east_next": np.zeros((n, 0)),
            "motion_table": np.zeros((n, 0, 5), dtype=np.float32),
            "route": np.zeros((n, 3, 0)),
        }
    route = procedural.route_kinematics(scenario, values, legs)
    m = procedural.episode_motion(scenario, route)
    return {
        "legs": legs,
        "omega_mid": m.omega_mid,
        "v_east_next": m.v_east_next,
        "motion_table": m.motion_table,
        "route": np.stack(route, axis=1) if scenario.weave.is_set else np.zeros((n, 3, 0)),
    }


def refresh_step(
    scenario: Scenario,
    model: procedural.MovingModel,
    em: EpisodeModels,
    k: Any,
) -> None:
    """Rewrite the per-env matrices of ``em`` in place for each env's step ``k`` (an int or (n,))
    of a procedural trajectory: Φ, Γ, Q_d from the interpolant at ω_η (the filter's Q_d with its
    own levels), the truth's noise factor (Cholesky on
    :data:`dg_env.sim.procedural.NOISE_STATES`), H at V_E(t_{k+1}) and the step map; one
    compiled loop (:func:`dg_env.sim.model_loops.refresh_step`). Derivation: ``docs/model.md``,
    "Exact discretization"."""
    rows = np.arange(len(em.values))
    model_loops.refresh_step(
        em.omega_mid[rows, k] / model.omega_max,
        em.v_east_next[rows, k],
        em.values[:, 3],
        em.values[:, 10] == 1.0,
        model.coefficients,
        model.varying,
        procedural.NOISE_STATE_INDEX,
        GRAVITY_MPS2,
        em.truth_map,
        em.Qd,
        em.H,
    )


def update_motion(em: EpisodeModels, k: Any) -> None:
    """``em.motion`` = each env's motion entries at its step ``k`` (a procedural trajectory)."""
    em.motion[:] = em.motion_table[np.arange(len(em.values)), k]
