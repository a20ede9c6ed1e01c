"""The data part of a step, truth and filter: [x_k; u_k; noise; x̂_k] ↦ [x_{k+1}; y_{k+1}; x̂⁻; ν].

1. truth: x_{k+1} = Φ x_k + Γ u_k + L z_k;   y_{k+1} = H x_{k+1} + σ_y e_{k+1}
2. filter: x̂⁻ = Φ x̂_k + Γ u_k;   ν = y_{k+1} − H x̂⁻

Three paths, one chosen per scenario by :func:`dg_env.sim.plan.compile_scenario`: :func:`fused`
(time-invariant: one closed-loop product, blocked BLAS), :func:`per_step` (matrices that change
with the step, gathered per env) and :func:`per_env` (a randomized scenario's own matrices).
A mismatch input or GNSS faults enter as ``dy`` on y, and ν moves with it. Derivation:
``docs/model.md``, "The step as matrix products".
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from dg_env.filter import kalman
from dg_env.numerics.row_products import block_matvec, take_rows
from dg_env.physics import truth
from dg_env.physics.model import N_CONTROLS, N_MEASUREMENTS, N_STATES
from dg_env.sim import model_loops
from dg_env.sim.state import BatchState, CompiledScenario, Propagation, StepIndex

Array = NDArray[np.float64]

X_U = N_STATES + N_CONTROLS
"""Columns [x; u] that open the input rows of the products (then z, e or y)."""
X_U_NOISE = X_U + truth.NOISE_PER_STEP
"""Columns [x; u; z; e] of the fused product's input rows (then x̂)."""
X_Y = N_STATES + N_MEASUREMENTS
"""Rows [x⁺; y] of the fused product's output (then x̂⁻, ν)."""


def noise_rows(blocks: Array, row: int | NDArray[np.int64]) -> Array:
    """(N, m) each env's row of its current block (N, B, m) of normals (:class:`StepIndex`)."""
    if isinstance(row, int):
        return blocks[:, row]
    # (N, B, m) as (N·B, m) rows: env i's step-k row is i·B + k mod B
    return take_rows(blocks.reshape(-1, blocks.shape[-1]), row)


def fused(
    compiled: CompiledScenario, state: BatchState, u: Array, at: StepIndex, dy: Array | None
) -> Propagation:
    """Truth and filter at once: [x⁺; y; x̂⁻; ν] = C [x; u; z; e; x̂], one blocked product."""
    assert state.step_in is not None and compiled.closed_loop_T is not None
    N = len(u)
    w = state.step_in
    w[:N, :N_STATES] = state.x
    w[:N, N_STATES:X_U] = u
    w[:N, X_U:X_U_NOISE] = noise_rows(state.noise, at.row)
    w[:N, X_U_NOISE:] = state.x_hat
    out = block_matvec(w, compiled.closed_loop_T)[:N]
    x_next, y = out[:, :N_STATES], out[:, N_STATES:X_Y]
    x_prior, nu = out[:, X_Y : X_Y + N_STATES], out[:, X_Y + N_STATES :]
    if dy is not None:
        # the filter's ν = y − H x̂⁻ is linear in y: it moves with it
        y, nu = y + dy, nu + dy
    return Propagation(x_next, y, x_prior, nu)


def _products(
    state: BatchState, u: Array, at: StepIndex, dy: Array | None, truth_map: Array, innov: Array
) -> Propagation:
    # 1. truth: x⁺ = Φ x + Γ u + L z;  y = H x⁺ + σ_y e  (one product, truth.step_matrix)
    measured = truth.propagate_and_measure(state.x, u, noise_rows(state.noise, at.row), truth_map)
    y = measured.y if dy is None else measured.y + dy
    # 2. filter: x̂⁻ = Φ x̂ + Γ u;  ν = y − H x̂⁻  (one product, kalman.innovation_matrix)
    inn = kalman.innovation_step(state.x_hat, u, y, innov)
    return Propagation(measured.x, y, inn.x_prior, inn.nu)


def per_step(
    compiled: CompiledScenario, state: BatchState, u: Array, at: StepIndex, dy: Array | None
) -> Propagation:
    """Two products with the step's matrices (each model shared or one per step)."""
    truth_map = compiled.truth_map[0 if len(compiled.truth_map) == 1 else at.k]
    innov = compiled.innovation_map[0 if len(compiled.innovation_map) == 1 else at.k]
    return _products(state, u, at, dy, truth_map, innov)


def per_env(
    compiled: CompiledScenario, state: BatchState, u: Array, at: StepIndex, dy: Array | None
) -> Propagation:
    """Each env's own step map (a randomized scenario), truth and filter in one compiled loop
    (:func:`dg_env.sim.model_loops.propagate`)."""
    em = state.episode
    assert em is not None
    N = len(u)
    x_next, x_prior = np.empty((N, N_STATES)), np.empty((N, N_STATES))
    y, nu = np.empty((N, N_MEASUREMENTS)), np.empty((N, N_MEASUREMENTS))
    noise = np.ascontiguousarray(noise_rows(state.noise, at.row))
    model_loops.propagate(
        em.truth_map,
        state.x,
        np.ascontiguousarray(u, dtype=float),
        noise,
        state.x_hat,
        x_next,
        y,
        x_prior,
        nu,
    )
    if dy is not None:
        # the filter's ν = y − H x̂⁻ is linear in y: it moves with it
        y, nu = y + dy, nu + dy
    return Propagation(x_next, y, x_prior, nu)
