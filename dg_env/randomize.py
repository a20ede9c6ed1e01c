"""Per-episode domain randomization (a scenario's ``randomize`` section): draws and matrices.

Each episode of a randomized scenario draws its latitude φ, heading ψ, speed V, drift scale
s_d and noise scale s_n from the env's own generator (one ``uniform`` call over the ranges
that are set, before the initial state: a scenario without the section draws nothing more),
and discretizes its own straight-run model. Everything here broadcasts over a leading axis of
n episodes, so the vector env builds the matrices of all the envs it resets at once (batched
``scipy.linalg.expm``).

Notes
-----
Q_d is linear in G Gᵀ, which is diagonal, so with the gyro part scaled by s_d²

.. math::

    Q_d = s_d^2\\,Q_d^{\\text{gyro}} + Q_d^{\\text{acc}}, \\qquad
    \\sigma_y = s_n\\,\\sigma_{y,\\text{nominal}},

with :math:`Q_d^{\\text{gyro}}`, :math:`Q_d^{\\text{acc}}` the Van Loan integrals of the nominal
gyro and accelerometer noise columns of G. The truth's systematic gyro values and their prior
σ scale by s_d too. The filter always uses the drawn φ, ψ, V; it uses the drawn s_d, s_n when
``filter_knows_levels`` is true, and s_d = s_n = 1 otherwise (then it is inconsistent).

References
----------
``docs/model.md``, "Vector-matrix form"; :mod:`dg_env.discretize` (Van Loan).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from dg_env import kalman, truth
from dg_env.discretize import measurement_sigma, noise_factor, van_loan
from dg_env.kinematics import velocity_components
from dg_env.model import StateIndex, control_matrix, measurement_matrix, noise_matrix, system_matrix
from dg_env.observation import motion_columns
from dg_env.params import Scenario

Array = NDArray[np.float64]
N_VALUES = 5
"""Drawn values per episode: latitude [rad], heading [rad], speed [m/s], drift and noise scale."""
GYRO_STATES = (
    StateIndex.OMEGA_X_S,
    StateIndex.OMEGA_X_R,
    StateIndex.OMEGA_Z_S,
    StateIndex.OMEGA_Z_R,
)


def nominal_values(scenario: Scenario) -> Array:
    """(5,) the values an episode has where a range is not set (the vehicle's, scales 1)."""
    veh = scenario.vehicle
    return np.array([veh.latitude_rad, veh.heading_rad, veh.speed_mps, 1.0, 1.0])


def draw_values(rng: np.random.Generator, scenario: Scenario) -> Array:
    """(5,) one episode's values: one ``rng.uniform`` call over the ranges that are set."""
    values = nominal_values(scenario)
    which = [i for i, r in enumerate(scenario.randomize.ranges) if r is not None]
    ranges = np.array([scenario.randomize.ranges[i] for i in which], dtype=float)
    values[which] = rng.uniform(ranges[:, 0], ranges[:, 1])
    return values


class EpisodeModels(NamedTuple):
    """The per-episode matrices of n randomized episodes (leading axis n)."""

    values: Array
    """(n, 5) φ [rad], ψ [rad], V [m/s], drift scale, noise scale."""
    truth_map: Array
    """(n, 11, 23) :func:`dg_env.truth.step_matrix` of the truth."""
    innovation_map: Array
    """(n, 11, 14) :func:`dg_env.kalman.innovation_matrix` of the filter."""
    Phi: Array
    """(n, 9, 9)"""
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
    """(n, 5) observation entries 18–22 (:func:`dg_env.observation.motion_columns`)."""


EPISODE_MODEL_SHAPES: dict[str, tuple[int, ...]] = {
    "values": (N_VALUES,),
    "truth_map": (11, 23),
    "innovation_map": (11, 14),
    "Phi": (9, 9),
    "Qd": (9, 9),
    "H": (2, 9),
    "R": (2, 2),
    "P0": (9, 9),
    "truth_mean": (9,),
    "truth_std": (9,),
    "motion": (5,),
}
"""Shape of each :class:`EpisodeModels` field per episode (``motion`` is float32)."""


def episode_models(scenario: Scenario, values: Array) -> EpisodeModels:
    """Discretize the straight runs of n episodes with drawn ``values`` (n, 5)."""
    from dg_env.truth import initial_law

    lat, psi, speed, drift, noise = (values[:, j] for j in range(N_VALUES))
    v_north, v_east = velocity_components(speed, psi)
    h = scenario.episode.dt_s
    sources = scenario.error_sources
    mu = [s.random_mu_per_s for s in sources]
    G = noise_matrix([s.random_rms for s in sources], mu)
    A = system_matrix(lat, v_east, mu)
    B = control_matrix()
    G_gyro, G_acc = G.copy(), G.copy()
    G_gyro[:, 2] = 0.0
    G_acc[:, :2] = 0.0
    d = van_loan(A, B, G_gyro, h)
    Qd_acc = van_loan(A, B, G_acc, h).Qd
    s2 = (drift * drift)[:, None, None]
    # Q_d = s_d² Q_d^gyro + Q_d^acc
    Qd_truth = s2 * d.Qd + Qd_acc
    knows = scenario.randomize.filter_knows_levels
    Qd_filter = Qd_truth if knows else d.Qd + Qd_acc
    H = measurement_matrix(v_east)
    r_nominal = measurement_sigma(scenario)
    r_truth = noise[:, None] * r_nominal
    r_filter = r_truth if knows else np.broadcast_to(r_nominal, r_truth.shape)
    n = len(values)
    truth_map = truth.step_matrix(d.Phi, d.Gamma, noise_factor(Qd_truth), H, r_nominal)
    # σ_y of each episode on the measurement-noise block's diagonal
    truth_map[:, 9:, 21:] = r_truth[:, :, None] * np.eye(2)
    law = initial_law(scenario)
    scale = np.ones((n, 9))
    scale[:, list(GYRO_STATES)] = drift[:, None]
    prior_std = np.sqrt(np.diag(law.P0)) * (scale if knows else np.ones_like(scale))
    return EpisodeModels(
        values=values,
        truth_map=truth_map,
        innovation_map=kalman.innovation_matrix(d.Phi, d.Gamma, H),
        Phi=d.Phi,
        Qd=Qd_filter,
        H=H,
        R=(r_filter * r_filter)[:, :, None] * np.eye(2),
        P0=(prior_std * prior_std)[:, :, None] * np.eye(9),
        truth_mean=law.truth_mean * scale,
        truth_std=law.truth_std * scale,
        motion=motion_columns(v_north, v_east, lat, psi).astype(np.float32),
    )
