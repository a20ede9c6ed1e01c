"""Truth simulation: initial error draws, propagation with process noise, and measurements.

Randomness comes only from explicit ``numpy.random.Generator`` arguments. Each episode draws
its initial state (9 standard normals), then its standard normals (11 a step: 9 process, 2
measurement) in a few blocks of steps, one generator call each, as it reaches them
(:mod:`dg_env.sim.step`); so a batch of envs with per-env generators stays fast and each env's
stream is independent of the batch it runs in.

Notes
-----
.. math::

    x_{k+1} = \\Phi x_k + \\Gamma u_k + L z_k, \\quad L L^T = Q_d, \\qquad
    y_{k+1} = H_{k+1} x_{k+1} + \\operatorname{diag}(\\sigma_{y1}, \\sigma_{y2})\\, e_{k+1}

with :math:`z_k, e_k` standard normal. Initial state: β, γ, δV_N ~ N(0, σ²) from the
scenario's initial errors; a systematic state is its fixed value, or ~ N(0, value²) when the
scenario draws it from the prior; a Gauss-Markov state ~ N(0, σ_i²), its stationary law.

References
----------
``docs/model.md``, "Initial state and prior", "Truth simulation" and "Parameters of the paper
scenario" (the values the paper leaves out).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from dg_env.params import Scenario
from dg_env.physics.model import (
    N_MEASUREMENTS,
    N_STATES,
    RANDOM_STATES,
    SYSTEMATIC_STATES,
    StateIndex,
)
from dg_env.sim.row_products import matvec

Array = NDArray[np.float64]
NOISE_PER_STEP = N_STATES + N_MEASUREMENTS
"""Standard normals drawn per step: 9 for the process, 2 for the measurements."""


class InitialLaw(NamedTuple):
    """Law of the true initial state, and the filter's prior."""

    truth_mean: Array
    """(9,) mean of x0 (fixed systematic values; zero elsewhere)."""
    truth_std: Array
    """(9,) standard deviation of x0 (zero for fixed systematic states)."""
    x0_filter: Array
    """(9,) filter's initial estimate x̂0 = 0."""
    P0: Array
    """(9, 9) filter's prior covariance, diagonal."""


def initial_law(scenario: Scenario) -> InitialLaw:
    """The truth's initial distribution and the filter's prior for a scenario.

    P0 = diag(σβ², σγ², σV², s_x², σ1², s_z², σ2², s_a², σ3²), with s the systematic values.
    """
    ini = scenario.initial
    prior_std = np.zeros(N_STATES)
    prior_std[StateIndex.BETA] = ini.tilt_rad
    prior_std[StateIndex.GAMMA] = ini.heading_rad
    prior_std[StateIndex.DV_N] = ini.velocity_mps
    truth_mean = np.zeros(N_STATES)
    truth_std = prior_std.copy()
    for src, s_idx, r_idx in zip(
        scenario.error_sources, SYSTEMATIC_STATES, RANDOM_STATES, strict=True
    ):
        prior_std[s_idx] = abs(src.systematic)
        prior_std[r_idx] = src.random_rms
        truth_std[r_idx] = src.random_rms
        if src.systematic_truth == "fixed":
            truth_mean[s_idx] = src.systematic
        else:
            truth_std[s_idx] = abs(src.systematic)
    return InitialLaw(
        truth_mean=truth_mean,
        truth_std=truth_std,
        x0_filter=np.zeros(N_STATES),
        P0=np.diag(prior_std**2),
    )


def draw_initial(rng: np.random.Generator, law: InitialLaw) -> Array:
    """The true initial state (9,): one call of ``rng`` for 9 standard normals."""
    return initial_state(law.truth_mean, law.truth_std, rng.standard_normal(N_STATES))


def initial_state(mean: Array, std: Array, z: Array) -> Array:
    """x0 = mean + std ∘ z from standard normals z (..., 9), mean and std broadcasting."""
    return mean + std * z


def draw_noise(rng: np.random.Generator, noise_out: Array) -> None:
    """Fill ``noise_out`` (steps, 11) with the next standard normals of ``rng``, in one call.

    A Generator's normals form one stream however the calls split it, so drawing an episode
    block by block gives the same numbers as drawing it whole.
    """
    rng.standard_normal(out=noise_out)


def step_matrix(Phi: Array, Gamma: Array, L: Array, H: Array, R_sqrt: Array) -> Array:
    r"""The (…, 11, 23) matrix that maps [x_k; u_k; z_k; e_{k+1}] to [x_{k+1}; y_{k+1}].

    Notes
    -----
    .. math::

        \begin{bmatrix} x_{k+1} \\ y_{k+1} \end{bmatrix} =
        \begin{bmatrix} \Phi & \Gamma & L & 0 \\
                         H\Phi & H\Gamma & H L & \operatorname{diag}\sigma_y \end{bmatrix}
        \begin{bmatrix} x_k \\ u_k \\ z_k \\ e_{k+1} \end{bmatrix}

    one product per step instead of four (the truth propagation and its measurement).
    """
    n, m = Gamma.shape[-2:]
    p = H.shape[-2]
    batch = np.broadcast_shapes(Phi.shape[:-2], Gamma.shape[:-2], L.shape[:-2], H.shape[:-2])
    step_map = np.zeros((*batch, n + p, n + m + n + p))
    # x⁺ = Φ x + Γ u + L z
    step_map[..., :n, :n] = Phi
    step_map[..., :n, n : n + m] = Gamma
    step_map[..., :n, n + m : 2 * n + m] = L
    # y = H x⁺ + σ_y ∘ e = HΦ x + HΓ u + HL z + σ_y ∘ e
    step_map[..., n:, : 2 * n + m] = H @ step_map[..., :n, : 2 * n + m]
    step_map[..., n:, 2 * n + m :] = np.diag(R_sqrt)
    return step_map


class Measured(NamedTuple):
    """The truth after a step and its measurement."""

    x: Array
    """(N, 9) x_{k+1}."""
    y: Array
    """(N, 2) y_{k+1}."""


def propagate_and_measure(x: Array, u: Array, noise: Array, step_map: Array) -> Measured:
    """x_{k+1} (N, 9) and y_{k+1} (N, 2) from x_k, u_k and the step's 11 standard normals.

    ``step_map`` is :func:`step_matrix` of the step, shared or per row;
    :func:`dg_env.sim.row_products.matvec` keeps each row's arithmetic independent of the batch,
    so N envs equal N single envs.
    """
    # [x⁺; y] = M [x; u; z; e]
    out = matvec(step_map, np.concatenate([x, u, noise], axis=-1))
    return Measured(out[..., :N_STATES], out[..., N_STATES:])
