"""The per-env state of a batch of N episodes, and what one step of it produces (types only).

Fields a scenario does not need are None: per-env covariances only with a gate or
randomization, fault buffers only with GNSS faults, the scratch rows only on the fused path.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from dg_env.sim import randomize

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
