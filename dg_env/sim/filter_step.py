"""The filter's update of a step, x̂ = x̂⁻ + K ν, on each of its covariance paths (one chosen
per scenario by :func:`dg_env.sim.plan.compile_scenario`):

- :func:`shared`: P does not depend on the data, so every env at step k uses the scenario's K_k
  and S_k⁻¹ (:func:`dg_env.filter.covariance.covariance_sequence`); envs out of step gather
  only those.
- :func:`per_env`: a randomized scenario; each env steps its own P online (the predict of
  :func:`dg_env.filter.kalman.predict_covariance` and the Joseph update of
  :func:`dg_env.filter.kalman.gain_two_measurements` on the rows taken,
  :func:`dg_env.filter.kalman.masked_measurements`), all envs in one compiled loop.
- :func:`gated`: an innovation gate (``filter.gate_probability``) makes P depend on the data;
  each env steps its own P with :func:`dg_env.filter.kalman.gated_update`.

Each writes the new per-env covariance (and the gate's counters) into ``state`` in place.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from dg_env.filter import covariance_loop, kalman
from dg_env.numerics.row_products import take_rows
from dg_env.sim import randomize
from dg_env.sim.state import BatchState, CompiledScenario, FilterUpdate

Array = NDArray[np.float64]


def measurements_taken(
    compiled: CompiledScenario, state: BatchState, k: int | NDArray[np.int64]
) -> Array | None:
    """Which measurements step k's update takes: (2,) or (N, 2) of 1.0 (taken) and 0.0 (a GNSS
    outage leaves y2 out: the scenario's schedule, and each env's drawn outage at t_{k+1}), or
    None when every update takes both."""
    mask = None if compiled.nu_mask is None else take_rows(compiled.nu_mask, k)
    if state.episode is None or compiled.scenario.randomize.outage_probability == 0.0:
        return mask
    N = len(state.k)
    taken = np.ones((N, 2)) if mask is None else np.array(np.broadcast_to(mask, (N, 2)))
    # the update of step k is at t_{k+1}
    t_next = (state.k + 1) * compiled.scenario.episode.dt_s
    taken[:, 1] *= randomize.gnss_available(state.episode.values, t_next)
    return taken


def shared(
    compiled: CompiledScenario,
    state: BatchState,
    x_prior: Array,
    nu: Array,
    k: int | NDArray[np.int64],
    taken: Array | None,
) -> FilterUpdate:
    """x̂ = x̂⁻ + K_k ν with the scenario's shared gains: only the gain differs between steps."""
    x_post = kalman.correct_state_rows(x_prior, nu, take_rows(compiled.gain_rows, k))
    return FilterUpdate(x_post, kalman.nis_packed(nu, take_rows(compiled.nis_weights, k)))


def per_env(
    compiled: CompiledScenario,
    state: BatchState,
    x_prior: Array,
    nu: Array,
    k: int | NDArray[np.int64],
    taken: Array | None,
) -> FilterUpdate:
    """Each env's own matrices and P (a randomized scenario; it forbids a gate), predicted and
    Joseph-updated on the rows taken in one compiled loop
    (:func:`dg_env.filter.covariance_loop.covariance_step`)."""
    em, P = state.episode, state.P
    assert em is not None and P is not None
    N = len(P)
    K = np.empty((N, P.shape[-1], 2))
    S_inv = np.empty((N, 2, 2))
    rows_taken = (
        _ALL_TAKEN if taken is None else np.ascontiguousarray(np.broadcast_to(taken, nu.shape))
    )
    covariance_loop.covariance_step(P, em.Phi, em.Qd, em.H, em.R, rows_taken, K, S_inv)
    return FilterUpdate(kalman.correct_state(x_prior, nu, K), kalman.nis(nu, S_inv))


_ALL_TAKEN = np.ones((1, 2))


def gated(
    compiled: CompiledScenario,
    state: BatchState,
    x_prior: Array,
    nu: Array,
    k: int | NDArray[np.int64],
    taken: Array | None,
) -> FilterUpdate:
    """Each env's own P behind the innovation gate, which counts its rejections."""
    P, n_rejected, n_consecutive = state.P, state.n_rejected, state.n_consecutive
    assert P is not None and n_rejected is not None and n_consecutive is not None
    assert compiled.gate is not None
    m = compiled.model
    # per-env covariance: P⁻ = Φ P Φᵀ + Q_d, then the Joseph update behind the gate
    P_prior = kalman.predict_covariance(P, m.Phi[k], m.Qd[k])
    taken = np.broadcast_to(np.ones(2) if taken is None else taken, nu.shape)
    threshold = compiled.gate[k]
    max_run = compiled.scenario.filter_options.gate_max_consecutive
    if max_run is not None:
        # after max_run rejections in a row the update is taken whatever its NIS
        threshold = np.where(n_consecutive >= max_run, np.inf, threshold)
    g = kalman.gated_update(x_prior, P_prior, nu, m.H[k], m.R, taken, threshold)
    P[:] = g.P
    n_rejected[:] += g.rejected
    n_consecutive[:] = np.where(g.rejected, n_consecutive + 1, 0)
    return FilterUpdate(g.x, g.nis, g.rejected)
