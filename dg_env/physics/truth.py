"""Truth simulation: initial error draws, propagation with process noise, and measurements,
x_{k+1} = Φ x_k + Γ u_k + L z_k (L Lᵀ = Q_d), y_{k+1} = H_{k+1} x_{k+1} + diag(σ_y) e_{k+1}.

Randomness comes only from explicit ``numpy.random.Generator`` arguments: each episode draws its
initial state (9 standard normals), then its standard normals (11 a step: 9 process, 2
measurement) in a few blocks of steps, one call each (:mod:`dg_env.sim.step`), so each env's
stream is independent of the batch it runs in.

Derivation: ``docs/model.md``, "Initial state and prior" and "Truth simulation".
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from dg_env.numerics.row_products import matvec
from dg_env.params import Scenario
from dg_env.physics.model import (
    N_MEASUREMENTS,
    N_STATES,
    RANDOM_STATES,
    SYSTEMATIC_STATES,
    StateIndex,
)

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
    """The truth's initial distribution and the filter's prior for a scenario:
    P0 = diag(σβ², σγ², σV², s_x², σ1², s_z², σ2², s_a², σ3²), with s the systematic values."""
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
    """Fill ``noise_out`` (steps, 11) with the next standard normals of ``rng``, in one call (an
    episode drawn block by block gets the numbers it would get drawn whole)."""
    rng.standard_normal(out=noise_out)


def step_matrix(Phi: Array, Gamma: Array, L: Array, H: Array, R_sqrt: Array) -> Array:
    """The (…, 11, 23) matrix [Φ Γ L 0; HΦ HΓ HL diag σ_y] that maps [x_k; u_k; z_k; e_{k+1}] to
    [x_{k+1}; y_{k+1}]: one product per step instead of four (``docs/model.md``, "The step as
    matrix products")."""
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
    """x_{k+1} (N, 9) and y_{k+1} (N, 2) from x_k, u_k and the step's 11 standard normals, with
    ``step_map`` the step's :func:`step_matrix`, shared or per row; each row's arithmetic does not
    depend on the batch (:func:`dg_env.numerics.row_products.matvec`)."""
    # [x⁺; y] = M [x; u; z; e]
    out = matvec(step_map, np.concatenate([x, u, noise], axis=-1))
    return Measured(out[..., :N_STATES], out[..., N_STATES:])
