"""Observation and action layouts: the one place that maps physical units to what a policy sees.

Observation (float32, 25 entries): 0–8 the filter estimate x̂ (β̂, γ̂ [arcmin], δV̂_N [m/s], the
drifts [deg/h], δâ [mg]; clipped to ±1e4), 9–17 log10 of the filter's σ in the same units,
18–19 V_N, V_E [m/s] ÷ 10, 20 latitude φ [rad], 21–22 sin ψ, cos ψ of the heading, 23 GNSS
available (1.0 or 0.0), 24 the elapsed fraction k/T. ``DirectionalGyro-v1`` appends 25–27:
log10 of each correction limit ÷ its default (1 deg/s, 1 deg/s, 0.1 m/s²), 0 at the defaults.

Action (float32, 3 entries in [−1, 1]): u = (a_x ω_x,max, a_z ω_z,max, a_v a_max), the
correction rates ω_x^k, ω_z^k [rad/s] and the integrator correction [m/s²], with the limits of
the scenario's ``control_limits`` (:func:`action_to_control`).

Tables: :class:`dg_env.envs.single.DirectionalGyroEnv`; ``docs/model.md``, "Observation and
action".
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dg_env.params import ARCMIN, DEG_PER_H, DEG_PER_S, MILLI_G, ControlLimits

OBS_STATE_SCALE = np.array([1 / ARCMIN, 1 / ARCMIN, 1.0] + [1 / DEG_PER_H] * 4 + [1 / MILLI_G] * 2)
"""Multiply a state in SI by this to get observation units (arcmin, m/s, deg/h, mg)."""
OBS_STATE_UNITS = ("arcmin", "arcmin", "m/s", "deg/h", "deg/h", "deg/h", "deg/h", "mg", "mg")
OBS_ESTIMATE = slice(0, 9)
"""Indices of the scaled filter estimate x̂."""
OBS_LOG_SIGMA = slice(9, 18)
"""Indices of log10 of the filter's σ, in the units of the estimate."""
OBS_MOTION = slice(18, 23)
"""Indices of the vehicle's motion: V_N, V_E (÷ 10 m/s), φ [rad], sin ψ, cos ψ."""
OBS_GNSS = 23
"""Index of the GNSS-available flag."""
OBS_ELAPSED = 24
"""Index of the elapsed fraction k/T of the episode."""
OBS_CONTEXT = slice(18, 25)
"""Indices of the context: the motion, the GNSS flag and the elapsed fraction."""
OBS_DIM = 25
"""Entries of the v0 observation (the first 25 of v1's)."""
OBS_LIMITS = slice(25, 28)
"""Indices of log10 of the correction limits ÷ their defaults (v1 only)."""
OBS_DIM_V1 = 28
"""Entries of the v1 observation."""
REFERENCE_LIMITS = np.array([DEG_PER_S, DEG_PER_S, 0.1])
"""The default correction limits (:class:`dg_env.params.ControlLimits`) [rad/s, rad/s, m/s²]:
v1 observes each limit relative to these."""
LIMIT_OBS_BOUND = 10.0
"""The v1 limit entries' Box bound: |log10(limit ÷ default)| ≤ 10."""
VELOCITY_OBS_SCALE = 0.1
"""Velocities are observed in units of 10 m/s."""
ACTION_DIM = 3
ESTIMATE_BOUND = 1e4
"""Estimates are clipped to ±this (in observation units) so the Box is finite; a true error
past the divergence limit (10 deg = 600 arcmin by default) ends the episode long before."""
OBS_LOW = np.array([-ESTIMATE_BOUND] * 9 + [-20.0] * 9 + [-100.0, -100.0, -1.6, -1, -1, 0, 0])
"""Lower bounds of the observation Box (log σ ≥ −20, |V| ≤ 1000 m/s, |φ| < 1.6 rad)."""
OBS_HIGH = -OBS_LOW
OBS_HIGH[-2:] = 1.0
OBS_LOW_V1 = np.concatenate([OBS_LOW, [-LIMIT_OBS_BOUND] * 3])
"""Lower bounds of the v1 observation Box."""
OBS_HIGH_V1 = np.concatenate([OBS_HIGH, [LIMIT_OBS_BOUND] * 3])
"""Upper bounds of the v1 observation Box."""


def limit_columns(u_max: NDArray[np.float64]) -> NDArray[np.float32]:
    """(..., 3) the v1 entries 25–27: log10(u_max ÷ :data:`REFERENCE_LIMITS`), clipped to the
    Box (``u_max`` (..., 3) [SI])."""
    logs = np.log10(u_max / REFERENCE_LIMITS)
    return np.clip(logs, -LIMIT_OBS_BOUND, LIMIT_OBS_BOUND).astype(np.float32)


def limits_from_observation(obs: ArrayLike) -> NDArray[np.float64]:
    """(..., 3) the correction limits u_max [SI] a v1 observation (..., 28) carries."""
    logs = np.asarray(obs, dtype=float)[..., OBS_LIMITS]
    return REFERENCE_LIMITS * 10.0**logs


def action_for_limits(
    action: ArrayLike, limits: NDArray[np.float64], obs: ArrayLike
) -> NDArray[np.float64]:
    """The unclipped actions (N, 3) that give, under each v1 observation's limits (N, 28), the
    corrections ``action`` gives under ``limits`` (3,) [SI]: a · u_max ÷ u_max,row (to the float32
    rounding of the observed limits).

    Examples
    --------
    >>> obs = np.zeros((1, OBS_DIM_V1)); obs[0, OBS_LIMITS] = [0.0, -1.0, 0.0]
    >>> action_for_limits([[0.5, 0.05, 0.5]], REFERENCE_LIMITS, obs).round(12).tolist()
    [[0.5, 0.5, 0.5]]
    """
    # u = a ∘ u_max = a_row ∘ u_max,row
    return np.asarray(action, dtype=float) * (limits / limits_from_observation(obs))


ACTION_MAPPINGS = ("linear", "logarithmic")
"""How a policy's output a ∈ [−1, 1]³ becomes the action the env scales by the limits:
``linear``, a itself; ``logarithmic``, g(a) of :func:`map_action`, entry by entry."""
ACTION_DECADES = 3.0
"""k of the logarithmic mapping: the decades of correction that |a| ∈ [0, 1] spans."""


def map_action(action: ArrayLike, mapping: str) -> NDArray[np.float64]:
    """The action (..., 3) for a policy's output ``action`` under ``mapping``
    (:data:`ACTION_MAPPINGS`): ``logarithmic`` is g(a) = sign(a) (10^{k|a|} − 1) / (10^k − 1),
    k = 3, one decade of correction per third of |a| (``docs/model.md``, "Observation and
    action"); another mapping raises ``ValueError``.

    Examples
    --------
    >>> map_action([1.0, -1 / 3, 0.0], "logarithmic").round(6).tolist()
    [1.0, -0.009009, 0.0]
    >>> map_action([0.5, -0.25, 0.0], "linear").tolist()
    [0.5, -0.25, 0.0]
    """
    a = np.asarray(action, dtype=float)
    if mapping == "linear":
        return a
    if mapping != "logarithmic":
        raise ValueError(f"action mapping must be one of {list(ACTION_MAPPINGS)}, got {mapping!r}")
    # g(a) = sign(a) (10^{k|a|} − 1) / (10^k − 1), with expm1 for the small |a|
    rate = ACTION_DECADES * np.log(10.0)
    return np.sign(a) * np.expm1(rate * np.abs(a)) / np.expm1(rate)


def control_limits_vector(limits: ControlLimits) -> NDArray[np.float64]:
    """(3,) largest |u|: ω_x^k [rad/s], ω_z^k [rad/s], integrator correction [m/s²]."""
    return np.array([limits.omega_x_radps, limits.omega_z_radps, limits.accel_mps2])


def action_to_control(action: ArrayLike, u_max: NDArray[np.float64]) -> NDArray[np.float64]:
    """Physical correction u = a ∘ u_max for an action a (..., 3) already clipped to [−1, 1],
    with u_max = :func:`control_limits_vector` of the scenario's limits.

    Examples
    --------
    >>> from dg_env.params import ControlLimits, DEG
    >>> u = action_to_control([1.0, -0.5, 0.0], control_limits_vector(ControlLimits()))
    >>> [round(float(v), 6) for v in u / [DEG, DEG, 1.0]]
    [1.0, -0.5, 0.0]
    """
    # u = a ∘ u_max
    return np.asarray(action, dtype=float) * u_max


def control_to_action(control: ArrayLike, limits: ControlLimits) -> NDArray[np.float64]:
    """Unclipped action a = u / u_max for a physical correction u (inverse of the above)."""
    return np.asarray(control, dtype=float) / control_limits_vector(limits)


def estimate_from_observation(obs: ArrayLike) -> NDArray[np.float64]:
    """Filter estimate x̂ (..., 9) in SI units from observations (..., 25)."""
    return np.asarray(obs, dtype=float)[..., OBS_ESTIMATE] / OBS_STATE_SCALE
