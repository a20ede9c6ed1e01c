"""A scenario compiled for the batched step: everything its episodes share, computed once.

:func:`compile_scenario` turns a :class:`dg_env.params.Scenario` into the arrays the step reads
(model sequence, initial law, covariance recursion, static observation columns, cost weights,
fault constants) and picks the step's paths once (:mod:`dg_env.sim.propagate`,
:mod:`dg_env.sim.filter_step`), so the step runs no ``if`` on the kind of scenario. Every array
is read-only and the result is cached per scenario, shared by all its envs.
"""

from __future__ import annotations

import functools
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from dg_env.filter import covariance, kalman
from dg_env.params import Scenario
from dg_env.physics import mismatch, truth
from dg_env.physics.discretize import ModelSequence, model_sequence
from dg_env.physics.gnss_faults import gnss_faults
from dg_env.physics.model import N_CONTROLS, N_STATES
from dg_env.sim import filter_step as filter_update
from dg_env.sim import procedural
from dg_env.sim import propagate as propagation
from dg_env.sim.state import CompiledScenario, Propagate, Update
from dg_env.task.cost import cost_weights
from dg_env.task.observation import static_columns, tilt_heading_sigma_arcmin
from dg_env.task.spaces import control_limits_vector

Array = NDArray[np.float64]
NOISE_BLOCK_MAX = 64
"""Largest block of steps drawn per call: the episode is split into ⌈T/64⌉ equal blocks, so an
episode that ends early (a divergence) has not drawn noise for the steps it never runs."""


def closed_loop_matrix(truth_map: Array, innovation_map: Array) -> Array:
    """The (22, 32) matrix [T 0; F_y T_y + [0 | F_u | 0] F_x̂] of a whole step, truth and filter,
    [x; u; z; e; x̂] ↦ [x⁺; y; x̂⁻; ν], from the truth's step map T
    (:func:`dg_env.physics.truth.step_matrix`, its y rows T_y) and the filter's innovation map
    F = [F_x̂ | F_u | F_y] (:func:`dg_env.filter.kalman.innovation_matrix`). Derivation:
    ``docs/model.md``, "The step as matrix products"."""
    n_xy, n_in = truth_map.shape
    n, m = N_STATES, N_CONTROLS
    C = np.zeros((n_xy + innovation_map.shape[0], n_in + n))
    C[:n_xy, :n_in] = truth_map
    # the filter's rows: F_y T_y on [x; u; z; e], F_u on u, F_x̂ on x̂
    C[n_xy:, :n_in] = innovation_map[:, n + m :] @ truth_map[n:]
    C[n_xy:, n : n + m] += innovation_map[:, n : n + m]
    C[n_xy:, n_in:] = innovation_map[:, :n]
    return C


class _Schedule(NamedTuple):
    # which measurements each update takes, and what follows for the NIS and its gate
    available: NDArray[np.bool_] | None
    nu_mask: Array | None
    nis_dof: NDArray[np.int64]
    gate: Array | None


def _schedule(scenario: Scenario, model: ModelSequence) -> _Schedule:
    T = scenario.n_steps
    gnss = model.gnss_available
    available = None
    nu_mask = None
    nis_dof = np.full(T, 2)
    if not gnss.all():
        # step k's update at t_{k+1}: y1 always, y2 when the GNSS is available; without GNSS,
        # K's y2 column is 0 (covariance.covariance_sequence) and ν2 is reported as 0
        available = np.stack([np.ones(T, dtype=bool), gnss[1:]], axis=-1)
        nu_mask = available.astype(float)
        nis_dof = available.sum(axis=-1)
    gate = None
    if scenario.filter_options.gating:
        # threshold of the NIS: χ²(measurements taken) quantile; probability 1 gives inf
        # (scipy.stats imported here: it takes about a second, which every env would pay)
        from scipy import stats

        gate = stats.chi2.ppf(scenario.filter_options.gate_probability, nis_dof).astype(float)
    return _Schedule(available, nu_mask, nis_dof, gate)


class _Paths(NamedTuple):
    propagate: Propagate
    update: Update


def _paths(scenario: Scenario, closed_loop_T: Array | None) -> _Paths:
    # the step's paths, chosen once
    if scenario.randomize.is_set:
        return _Paths(propagation.per_env, filter_update.per_env)
    propagate = propagation.fused if closed_loop_T is not None else propagation.per_step
    gated = scenario.filter_options.gating
    return _Paths(propagate, filter_update.gated if gated else filter_update.shared)


@functools.lru_cache(maxsize=64)
def compile_scenario(scenario: Scenario) -> CompiledScenario:
    """The model sequence, initial law, covariance recursion, static observations, cost and
    step paths of a scenario (cached)."""
    model = model_sequence(scenario)
    # the truth's model: the filter's own object unless the scenario has a mismatch section
    truth_side = mismatch.truth_model(scenario)
    law = truth_side.law
    T = scenario.n_steps
    sched = _schedule(scenario, model)
    cov = covariance.covariance_sequence(
        law.P0,
        model.Phi,
        model.Qd,
        model.H,
        model.R,
        time_invariant=model.time_invariant,
        available=sched.available,
    )
    static = static_columns(
        cov.sigma_post,
        model.v_north_mps,
        model.v_east_mps,
        model.latitude_rad,
        model.heading_rad,
        model.gnss_available,
    )
    tm = truth_side.model
    n_truth = 1 if tm.time_invariant else T
    truth_map = truth.step_matrix(
        tm.Phi[:n_truth], tm.Gamma[:n_truth], tm.L[:n_truth], tm.H[:n_truth], tm.R_sqrt
    )
    n_filter = 1 if model.time_invariant else T
    innov = kalman.innovation_matrix(
        model.Phi[:n_filter], model.Gamma[:n_filter], model.H[:n_filter]
    )
    randomized = scenario.randomize.is_set
    closed_loop_T = None
    if n_truth == 1 and n_filter == 1 and not randomized:
        # time-invariant: one matrix for the whole step, transposed for the blocked product
        closed_loop_T = np.ascontiguousarray(closed_loop_matrix(truth_map[0], innov[0]).T)
    paths = _paths(scenario, closed_loop_T)
    arrays: dict[str, Any] = {
        "static_obs": static,
        "truth_map": truth_map,
        "innovation_map": innov,
        "gain_rows": kalman.gain_rows(cov.K),
        "nis_weights": kalman.nis_weights(cov.S_inv),
        "sigma_arcmin": tilt_heading_sigma_arcmin(cov.sigma_post),
        "nis_dof": sched.nis_dof,
        "gate": sched.gate,
        "closed_loop_T": closed_loop_T,
    }
    for a in arrays.values():
        if a is not None:
            a.setflags(write=False)
    return CompiledScenario(
        scenario=scenario,
        model=model,
        law=law,
        cov=cov,
        n_steps=T,
        nu_mask=sched.nu_mask,
        noise_block=-(-T // -(-T // NOISE_BLOCK_MAX)),
        u_max=control_limits_vector(scenario.limits),
        cost=cost_weights(scenario.reward),
        divergence_limit=float(scenario.episode.divergence_limit_rad),
        truth_offset=truth_side.offset,
        faults=gnss_faults(scenario),
        per_env_covariance=sched.gate is not None or randomized,
        moving=(
            procedural.moving_model(scenario) if scenario.randomize.trajectory.is_set else None
        ),
        propagate=paths.propagate,
        update=paths.update,
        **arrays,
    )
