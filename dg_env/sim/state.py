"""The types of the batched step: a scenario compiled into its plan, the per-env state of a
batch of N episodes, and what each of the step's paths produces. Fields a scenario does not
need are None (per-env covariances without a gate or randomization, fault buffers without GNSS
faults, the scratch rows off the fused path).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from dg_env.filter import covariance
from dg_env.params import Scenario
from dg_env.physics import truth
from dg_env.physics.discretize import ModelSequence
from dg_env.physics.gnss_faults import GnssFaults
from dg_env.sim import procedural, randomize
from dg_env.task.cost import CostWeights

Array = NDArray[np.float64]


class BatchState(NamedTuple):
    """Per-env state of a batch of N episodes (updated in place by each step)."""

    k: NDArray[np.int64]
    """(N,) steps taken in the current episode."""
    x: Array
    """(N, 9) true error state [SI]."""
    x_hat: Array
    """(N, 9) filter estimate [SI]."""
    noise: Array
    """(N, B, 11) the current block of each episode's standard normals (9 process, 2
    measurement per step); step k uses row k mod B, and a new block is drawn at k = B, 2B, …"""
    rngs: list[np.random.Generator]
    """Each env's generator (initial state, then its noise blocks, in order)."""
    P: Array | None = None
    """(N, 9, 9) each env's filter covariance (scenarios with a gate or randomization), else
    None: the scenario's shared ``cov``."""
    n_rejected: NDArray[np.int64] | None = None
    """(N,) updates rejected by the gate in the current episode (scenarios with a gate)."""
    n_consecutive: NDArray[np.int64] | None = None
    """(N,) rejections in a row up to now (scenarios with a gate)."""
    gnss_error: Array | None = None
    """(N,) the truth's Gauss-Markov GNSS velocity error b_k [m/s] (scenarios with faults)."""
    fault_noise: Array | None = None
    """(N, B, 2) the current block of the fault normals (:mod:`dg_env.physics.gnss_faults`)."""
    fault_rngs: list[np.random.Generator] | None = None
    """Each env's generator of the fault normals, spawned from its own at every reset."""
    episode: randomize.EpisodeModels | None = None
    """(N, …) each env's own matrices in a randomized scenario (drawn at its reset), else None."""
    step_in: Array | None = None
    """(N_pad, 32) scratch rows [x; u; z; e; x̂] of the fused closed-loop product
    (:func:`dg_env.sim.plan.closed_loop_matrix`), zero-padded; else None. Rewritten every
    step."""


class StepResult(NamedTuple):
    """What one batched step produced, besides the new state."""

    y: Array
    """(N, 2) measurements at t_{k+1}."""
    innovation: Array
    """(N, 2) ν = y − H x̂⁻."""
    nis: Array
    """(N,) νᵀ S⁻¹ ν."""
    rejected: NDArray[np.bool_] | None = None
    """(N,) True where the gate rejected the update (scenarios with a gate), else None."""
    outlier: NDArray[np.bool_] | None = None
    """(N,) True where the truth's y2 carries a spike (scenarios with outliers), else None."""


class StepIndex(NamedTuple):
    """Where each env of a batch is in its episode for one step."""

    k: int | NDArray[np.int64]
    """The step (an int when every env is at it, else (N,) per env): gathers matrices."""
    row: int | NDArray[np.int64]
    """The noise row: k mod B (an int), or per env the flat row i·B + k_i mod B of the
    (N·B, ·) view of the noise blocks."""


class Propagation(NamedTuple):
    """The step's data part for N envs."""

    x_next: Array
    """(N, 9) x_{k+1} before any deterministic input of the truth (``dx``)."""
    y: Array
    """(N, 2) y_{k+1}, faults and mismatch included."""
    x_prior: Array
    """(N, 9) x̂⁻_{k+1}."""
    nu: Array
    """(N, 2) ν_{k+1} = y_{k+1} − H x̂⁻_{k+1} (before any outage mask)."""


class FilterUpdate(NamedTuple):
    """The posterior estimate of N envs and the step's NIS."""

    x: Array
    """(N, 9) x̂_{k+1}."""
    nis: Array
    """(N,) νᵀ S⁻¹ ν."""
    rejected: NDArray[np.bool_] | None = None
    """(N,) True where the gate rejected the update (the gated path), else None."""


Propagate = Callable[
    ["CompiledScenario", BatchState, Array, StepIndex, "Array | None"], Propagation
]
"""A propagation path of :mod:`dg_env.sim.propagate` (given to :class:`CompiledScenario`)."""
Update = Callable[
    ["CompiledScenario", BatchState, Array, Array, "int | NDArray[np.int64]", "Array | None"],
    FilterUpdate,
]
"""An update path of :mod:`dg_env.sim.filter_step`."""


class CompiledScenario(NamedTuple):
    """Everything about a scenario that all its episodes share (computed once, cached)."""

    scenario: Scenario
    model: ModelSequence
    law: truth.InitialLaw
    cov: covariance.CovarianceSequence
    static_obs: NDArray[np.float32]
    """(T + 1, 16) observation entries 9–24 at each step (:func:`static_columns`)."""
    n_steps: int
    truth_map: Array
    """(T or 1, 11, 23) :func:`dg_env.physics.truth.step_matrix` of each step (1 if
    time-invariant)."""
    innovation_map: Array
    """(T or 1, 11, 14) :func:`dg_env.filter.kalman.innovation_matrix` of each step (1 if
    time-invariant); the gains are ``cov.K``."""
    gain_rows: Array
    """(T, 18) ``cov.K`` as :func:`dg_env.filter.kalman.gain_rows` (the shared-covariance
    update)."""
    nis_weights: Array
    """(T, 3) [s₀₀, 2 s₀₁, s₁₁] of each step's S⁻¹ (:func:`dg_env.filter.kalman.nis_weights`)."""
    nu_mask: Array | None
    """(T, 2) 1 where a measurement is taken at step k's update, 0 in a GNSS outage (ν is
    reported as 0 there); None when every measurement is always taken."""
    nis_dof: NDArray[np.int64]
    """(T,) measurements in step k's update (2; 1 during a GNSS outage): the NIS's χ² dof."""
    noise_block: int
    """Steps of noise an env draws per generator call (the episode in a few blocks)."""
    u_max: Array
    """(3,) correction limits: action ±1 ↦ ±u_max (:func:`dg_env.task.spaces.action_to_control`)."""
    cost: CostWeights
    """The weights of β², γ², ‖a‖² in the cost (:mod:`dg_env.task.cost`)."""
    divergence_limit: float
    """The divergence limit on |β|, |γ| [rad]."""
    sigma_arcmin: Array
    """(T + 1, 2) the shared filter σ of β and γ [arcmin] at each step (for ``info``)."""
    truth_offset: Array | None
    """(T, 11) deterministic input added to the truth's [x_{k+1}; y_{k+1}] (mismatch), or None."""
    faults: GnssFaults | None
    """The truth's GNSS velocity faults in y2, or None."""
    gate: Array | None
    """(T,) NIS threshold of step k's update (χ² quantile at ``filter.gate_probability`` with
    ``nis_dof[k]`` degrees of freedom), or None: no gate."""
    closed_loop_T: Array | None
    """(32, 22) :func:`closed_loop_matrix` transposed, for the fused propagation, if both the
    truth and the filter model are time-invariant and not randomized; else None."""
    per_env_covariance: bool
    """True when each env steps its own P (a gate or randomization)."""
    moving: procedural.MovingModel | None
    """The interpolant of the step model in ω_η for procedural trajectories, else None."""
    propagate: Propagate
    """The propagation path (:mod:`dg_env.sim.propagate`)."""
    update: Update
    """The update path (:mod:`dg_env.sim.filter_step`)."""
