"""The observation: one builder of the whole 25-entry layout (:mod:`dg_env.task.spaces`), on arrays.

Entries 0–8 are the filter's estimate, scaled and clipped; 9–17 log10 of its σ; 18–22 the
vehicle's motion (V_N, V_E ÷ 10 m/s, φ, sin ψ, cos ψ); 23 the GNSS flag; 24 the elapsed
fraction k/T. Everything but the estimate is known before the episode runs when the scenario
shares one covariance and one trajectory among its episodes (:func:`static_columns`); a gated
filter has its own σ per env, and a randomized episode its own motion, which
:func:`observation` writes over the static columns.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from dg_env.params import ARCMIN
from dg_env.physics.model import StateIndex
from dg_env.task.spaces import (
    ESTIMATE_BOUND,
    OBS_CONTEXT,
    OBS_DIM,
    OBS_ELAPSED,
    OBS_ESTIMATE,
    OBS_GNSS,
    OBS_LOG_SIGMA,
    OBS_LOW,
    OBS_MOTION,
    OBS_STATE_SCALE,
    VELOCITY_OBS_SCALE,
)

Array = NDArray[np.float64]
STATIC = slice(OBS_LOG_SIGMA.start, OBS_DIM)
"""The entries :func:`static_columns` gives (log σ and the context)."""
SIGMA_FLOOR = 10.0 ** float(OBS_LOW[OBS_LOG_SIGMA.start])
"""Smallest σ (observation units) that enters log10: 1e-20, the Box's low (a σ of 0, from a
prior σ of 0, would give −inf)."""


def log_sigma(sigma: Array) -> Array:
    """log10 of the filter's σ (..., 9) [SI] in the estimate's observation units, floored at
    the Box's low (−20); identical to log10 above the floor."""
    return np.log10(np.maximum(sigma * OBS_STATE_SCALE, SIGMA_FLOOR))


def tilt_heading_sigma_arcmin(sigma: Array) -> Array:
    """(..., 2) the filter's σ of β and γ in arcmin, from its σ (..., 9) [SI] (for ``info``)."""
    return sigma[..., : StateIndex.GAMMA + 1] / ARCMIN


def motion_columns(v_north_mps: Any, v_east_mps: Any, latitude_rad: Any, heading_rad: Any) -> Array:
    """(..., 5) entries 18–22: V_N, V_E (÷ 10 m/s), φ [rad], sin ψ, cos ψ."""
    columns = (
        np.asarray(v_north_mps) * VELOCITY_OBS_SCALE,
        np.asarray(v_east_mps) * VELOCITY_OBS_SCALE,
        np.asarray(latitude_rad, dtype=float),
        np.sin(heading_rad),
        np.cos(heading_rad),
    )
    return np.stack(columns, axis=-1)


def static_columns(
    sigma_post: Array,
    v_north_mps: Array,
    v_east_mps: Array,
    latitude_rad: Array,
    heading_rad: Array,
    gnss_available: NDArray[np.bool_],
) -> NDArray[np.float32]:
    """(T + 1, 16) entries 9–24 at steps 0 … T, from the filter's shared σ (T + 1, 9) and the
    trajectory (each (T + 1,))."""
    n = len(sigma_post)
    static = np.empty((n, OBS_DIM - STATIC.start))
    at = STATIC.start
    static[:, OBS_LOG_SIGMA.start - at : OBS_LOG_SIGMA.stop - at] = log_sigma(sigma_post)
    static[:, OBS_MOTION.start - at : OBS_MOTION.stop - at] = motion_columns(
        v_north_mps, v_east_mps, latitude_rad, heading_rad
    )
    # GNSS available at t_k
    static[:, OBS_GNSS - at] = gnss_available
    # elapsed fraction k / T
    static[:, OBS_ELAPSED - at] = np.arange(n) / (n - 1)
    assert OBS_CONTEXT.stop == OBS_DIM
    return static.astype(np.float32)


def observation(
    x_hat: Array,
    static: NDArray[np.float32],
    sigma: Array | None = None,
    motion: NDArray[np.float32] | None = None,
    gnss: NDArray[np.bool_] | None = None,
) -> NDArray[np.float32]:
    """Observations (N, 25) float32 from the estimates ``x_hat`` (N, 9) [SI].

    Parameters
    ----------
    static : (N, 16) or (16,)
        Entries 9–24 at each env's step (rows of :func:`static_columns`).
    sigma : (N, 9), optional
        Each env's own filter σ [SI], replacing the static log σ (a gated filter).
    motion : (N, 5), optional
        Each env's own motion entries 18–22 (a randomized episode).
    gnss : (N,) bool, optional
        False where the env's own drawn outage hides the GNSS (a randomized episode); the
        flag is the static one and this.
    """
    obs = np.empty((len(x_hat), OBS_DIM), dtype=np.float32)
    # scaled and clipped in float64 (contiguous, fast), then cast into the float32 rows
    est = x_hat * OBS_STATE_SCALE
    obs[:, OBS_ESTIMATE] = np.minimum(
        np.maximum(est, -ESTIMATE_BOUND, out=est), ESTIMATE_BOUND, out=est
    )
    obs[:, STATIC] = static
    if sigma is not None:
        obs[:, OBS_LOG_SIGMA] = log_sigma(sigma)
    if motion is not None:
        obs[:, OBS_MOTION] = motion
    if gnss is not None:
        obs[:, OBS_GNSS] *= gnss
    return obs
