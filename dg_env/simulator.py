"""The batched closed-loop step shared by the single env, the vector env and evaluation.

A batch of N episodes of one scenario advances together. The covariance recursion does not
depend on the data, so it is computed once per scenario (:func:`scenario_core`) and every env
at step k uses its P_k, K_k; only states, estimates and noise are per env. The single env is the
batch of one: no dynamics are written twice.

Matrix-vector products go through ``einsum`` rather than BLAS ``matmul``: BLAS picks kernels by
batch size, so rows of a batched product would differ in the last bit from the same rows
computed alone; einsum's per-row arithmetic is the same for any N, which is what makes N envs
equal N single envs bit for bit.

One step k → k+1, for the correction u_k held over the step:

1. truth: x_{k+1} = Φ x_k + Γ u_k + L z_k;   y_{k+1} = H x_{k+1} + σ_y e_{k+1}
2. filter: x̂⁻ = Φ x̂_k + Γ u_k;   ν = y_{k+1} − H x̂⁻;   x̂_{k+1} = x̂⁻ + K_k ν
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from dg_env import kalman, truth
from dg_env.discretize import ModelSequence, model_sequence
from dg_env.model import S
from dg_env.params import Scenario
from dg_env.spaces import (
    OBS_DIM,
    OBS_STATE_SCALE,
    VELOCITY_OBS_SCALE,
)

Array = NDArray[np.float64]


class ScenarioCore(NamedTuple):
    """Everything about a scenario that all its episodes share (computed once, cached)."""

    scenario: Scenario
    model: ModelSequence
    law: truth.InitialLaw
    cov: kalman.CovarianceSequence
    static_obs: NDArray[np.float32]
    """(T + 1, 16) observation entries 9–24 at each step (log σ and context)."""
    n_steps: int


@functools.lru_cache(maxsize=64)
def scenario_core(scenario: Scenario) -> ScenarioCore:
    """Model sequence, initial law, covariance recursion and static observations of a scenario."""
    model = model_sequence(scenario)
    law = truth.initial_law(scenario)
    cov = kalman.covariance_sequence(
        law.P0, model.Phi, model.Qd, model.H, model.R, time_invariant=model.time_invariant
    )
    T = scenario.n_steps
    static = np.empty((T + 1, OBS_DIM - 9))
    # log10 σ in observation units
    static[:, 0:9] = np.log10(cov.sigma_post * OBS_STATE_SCALE)
    static[:, 9] = model.v_north_mps * VELOCITY_OBS_SCALE
    static[:, 10] = model.v_east_mps * VELOCITY_OBS_SCALE
    static[:, 11] = model.latitude_rad
    static[:, 12] = np.sin(model.heading_rad)
    static[:, 13] = np.cos(model.heading_rad)
    static[:, 14] = 1.0  # GNSS available at every step in these scenarios
    static[:, 15] = np.arange(T + 1) / T
    static32 = static.astype(np.float32)
    static32.setflags(write=False)
    return ScenarioCore(scenario, model, law, cov, static32, T)


class BatchState(NamedTuple):
    """Per-env state of a batch of N episodes."""

    k: NDArray[np.int64]
    """(N,) steps taken in the current episode."""
    x: Array
    """(N, 9) true error state [SI]."""
    x_hat: Array
    """(N, 9) filter estimate [SI]."""
    noise: Array
    """(N, T, 11) the episodes' standard normals (9 process, 2 measurement per step)."""


class StepResult(NamedTuple):
    """What one batched step produced, besides the new state."""

    y: Array
    """(N, 2) measurements at t_{k+1}."""
    innovation: Array
    """(N, 2) ν = y − H x̂⁻."""
    nis: Array
    """(N,) νᵀ S⁻¹ ν."""


def reset_batch(
    core: ScenarioCore,
    rngs: Sequence[np.random.Generator],
    state: BatchState | None = None,
    which: NDArray[np.bool_] | None = None,
) -> BatchState:
    """Start new episodes: all N (``state`` None) or the envs where ``which`` is True.

    Each env draws from its own generator: its initial state, then its episode's noise.
    """
    N = len(rngs)
    T = core.n_steps
    if state is None:
        state = BatchState(
            k=np.zeros(N, dtype=np.int64),
            x=np.empty((N, 9)),
            x_hat=np.empty((N, 9)),
            noise=np.empty((N, T, truth.NOISE_PER_STEP)),
        )
        which = np.ones(N, dtype=bool)
    assert which is not None
    for i in np.flatnonzero(which):
        state.x[i] = truth.draw_episode(rngs[i], core.law, state.noise[i])
    state.x_hat[which] = core.law.x0_filter
    state.k[which] = 0
    return state


def _at_step(a: Array, k: NDArray[np.int64], shared_k: int | None, invariant: bool) -> Array:
    """Matrices of step k: one shared (T-invariant model, or all envs at one k) or per env."""
    if invariant:
        return a[0]
    if shared_k is not None:
        return a[shared_k]
    return a[k]


def step_batch(core: ScenarioCore, state: BatchState, u: Array) -> tuple[BatchState, StepResult]:
    """Advance every env one step under corrections ``u`` (N, 3) [SI]; updates ``state`` in place.

    The caller must not step an env whose k has reached T (its episode is over).
    """
    m = core.model
    k = state.k
    k0 = int(k[0])
    shared_k = k0 if bool(np.all(k == k0)) else None
    inv = m.time_invariant
    Phi = _at_step(m.Phi, k, shared_k, inv)
    Gamma = _at_step(m.Gamma, k, shared_k, inv)
    L = _at_step(m.L, k, shared_k, inv)
    H = _at_step(m.H, k, shared_k, inv)
    K = _at_step(core.cov.K, k, shared_k, False)
    S_inv = _at_step(core.cov.S_inv, k, shared_k, False)
    if shared_k is not None:
        z = state.noise[:, k0]
    else:
        z = state.noise[np.arange(len(k)), k]
    # 1. truth: x⁺ = Φ x + Γ u + L z;  y = H x⁺ + σ_y e
    x_next = truth.propagate(state.x, u, z[:, :9], Phi, Gamma, L)
    y = truth.measure(x_next, z[:, 9:], H, m.R_sqrt)
    # 2. filter: x̂⁻ = Φ x̂ + Γ u;  ν = y − H x̂⁻;  x̂ = x̂⁻ + K ν
    x_prior = kalman.predict_state(state.x_hat, u, Phi, Gamma)
    nu, nis = kalman.innovation_stats(y, x_prior, H, S_inv)
    x_post = kalman.correct_state(x_prior, nu, K)
    state.x[:] = x_next
    state.x_hat[:] = x_post
    state.k[:] += 1
    return state, StepResult(y=y, innovation=nu, nis=nis)


def observe(core: ScenarioCore, state: BatchState) -> NDArray[np.float32]:
    """Observations (N, 25) float32: scaled estimates, then log σ and context at step k."""
    obs = np.empty((len(state.k), OBS_DIM), dtype=np.float32)
    obs[:, :9] = state.x_hat * OBS_STATE_SCALE
    obs[:, 9:] = core.static_obs[state.k]
    return obs


class RewardTerms(NamedTuple):
    """Terms of r = −[(γ/γ_ref)² + w_β (β/β_ref)² + w_u ‖a‖²] (each (N,), positive costs)."""

    heading: Array
    tilt: Array
    action: Array
    reward: Array


def reward_terms(scenario: Scenario, x: Array, action: Array) -> RewardTerms:
    """The quadratic cost on the true errors ``x`` (N, 9) and clipped actions (N, 3)."""
    rw = scenario.reward
    # (γ/γ_ref)²
    heading = (x[:, S.GAMMA] / rw.heading_ref_rad) ** 2
    # w_β (β/β_ref)²
    tilt = rw.tilt_weight * (x[:, S.BETA] / rw.tilt_ref_rad) ** 2
    # w_u ‖a‖²
    act = rw.action_weight * np.einsum("ni,ni->n", action, action)
    return RewardTerms(heading, tilt, act, -(heading + tilt + act))


def diverged(scenario: Scenario, x: Array) -> NDArray[np.bool_]:
    """(N,) True where the true |γ| or |β| exceeds the scenario's divergence limit."""
    lim = scenario.episode.divergence_limit_rad
    return (np.abs(x[:, S.GAMMA]) > lim) | (np.abs(x[:, S.BETA]) > lim)
