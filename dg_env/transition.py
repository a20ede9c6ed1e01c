"""One env transition for a batch: action checks, clipping, the step, reward and episode end.

The single env (a batch of one) and the native vector env both call :func:`transition`, so
the action → correction → truth → measurement → filter → observation → reward chain exists
once.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from dg_env.model import S
from dg_env.params import ARCMIN
from dg_env.simulator import (
    BatchState,
    RewardTerms,
    ScenarioCore,
    StepResult,
    beyond_limit,
    cost_terms,
    diverged,
    filter_sigma,
    observe,
    reward_terms,
    step_batch,
)
from dg_env.spaces import ACTION_DIM

Array = NDArray[np.float64]


def check_action(action: Any, n_envs: int, single: bool = False) -> Array:
    """The action as a float64 (N, 3) array; raises ValueError for a wrong shape, NaN or inf.

    A single env (``single``) takes shape (3,); a vector env (N, 3).
    """
    a = np.asarray(action, dtype=np.float64)
    expected = (ACTION_DIM,) if single else (n_envs, ACTION_DIM)
    if a.shape != expected:
        raise ValueError(f"action must have shape {expected}, got {a.shape}")
    if not np.isfinite(a).all():
        bad = ~np.isfinite(a)
        where = [tuple(int(i) for i in idx) for idx in np.argwhere(bad)]
        raise ValueError(
            f"action has non-finite entries at index {where[:8]}: {a[bad][:8].tolist()} "
            "(actions must be finite; values outside [-1, 1] are clipped)"
        )
    return a.reshape(n_envs, ACTION_DIM)


class Transition(NamedTuple):
    """Batched result of one env step (every array has leading axis N; reward, terminated,
    truncated and terms are Python numbers in a single env's transition)."""

    obs: NDArray[np.float32]
    reward: Any
    terminated: Any
    truncated: Any
    action: Array
    """(N, 3) clipped action."""
    n_clipped: NDArray[np.int64]
    """(N,) action entries clipped this step."""
    control: Array
    """(N, 3) applied corrections [rad/s, rad/s, m/s²]."""
    terms: RewardTerms
    result: StepResult


_ONES = np.ones(ACTION_DIM, dtype=np.int64)


def transition(
    core: ScenarioCore, state: BatchState, raw_action: Array, single: bool = False
) -> Transition:
    """Clip, map to corrections, step truth and filter, then reward and episode end.

    With ``single`` (one env, the single env's call), the reward terms and the episode-end
    flags are Python numbers, from the same formulas (:func:`dg_env.simulator.cost_terms`).
    """
    a = np.minimum(np.maximum(raw_action, -1.0), 1.0)
    # entries clipped: a product with ones (numpy reduces a 3-long last axis far slower)
    n_clipped = (a != raw_action) @ _ONES
    # u = a ∘ u_max (dg_env.spaces.action_to_control)
    u = a * core.u_max
    state, result = step_batch(core, state, u)
    terminated: Any
    truncated: Any
    if single:
        x = state.x[0].tolist()
        beta, gamma = x[S.BETA], x[S.GAMMA]
        terms = cost_terms(core, beta, gamma, *a[0].tolist())
        terminated = beyond_limit(core, beta, gamma)
        truncated = int(state.k[0]) >= core.n_steps and not terminated
    else:
        terms = reward_terms(core, state.x, a)
        terminated = diverged(core, state.x)
        truncated = (state.k >= core.n_steps) & ~terminated
    return Transition(
        obs=observe(core, state),
        reward=terms.reward,
        terminated=terminated,
        truncated=truncated,
        action=a,
        n_clipped=n_clipped,
        control=u,
        terms=terms,
        result=result,
    )


SCALAR_INFO = (
    "beta_arcmin",
    "gamma_arcmin",
    "dv_n_mps",
    "sigma_beta_arcmin",
    "sigma_gamma_arcmin",
    "step",
)
"""Scalar info keys present after reset and after every step."""
STEP_SCALAR_INFO = ("nis", "n_clipped", "cost_heading", "cost_tilt", "cost_action")
"""Scalar info keys present after a step only. Scenarios with an innovation gate add
``n_rejected`` (updates rejected this episode, also after reset) and ``rejected`` (this step);
scenarios with GNSS outliers add ``gnss_outlier`` (the truth's y2 had a spike this step);
randomized scenarios add ``randomized``: the episode's (latitude [rad], heading [rad], speed
[m/s], drift scale, noise scale)."""
_PER_ARCMIN = 1 / ARCMIN


def _scalar_info(x_head: Any, sigma: Any, k: Any, step: tuple[Any, ...] | None) -> dict[str, Any]:
    # the scalar entries, written once for both callers: (N,) arrays (batch_info) or Python
    # numbers (single_info; the same IEEE arithmetic, without numpy's cost per call).
    # x_head: true β, γ [rad], δV_N [m/s]; sigma: filter σ_β, σ_γ [arcmin]; k: step;
    # step: this step's (NIS, clipped entries, heading, tilt and action cost), None after reset
    beta, gamma, dv_n = x_head
    info = {
        "beta_arcmin": beta * _PER_ARCMIN,
        "gamma_arcmin": gamma * _PER_ARCMIN,
        "dv_n_mps": dv_n,
        "sigma_beta_arcmin": sigma[0],
        "sigma_gamma_arcmin": sigma[1],
        "step": k,
    }
    if step is not None:
        info.update(zip(STEP_SCALAR_INFO, step, strict=True))
    return info


def _step_scalars(tr: Transition | None) -> tuple[NDArray[Any], ...] | None:
    # (N,) arrays of this step's scalar entries, in STEP_SCALAR_INFO's order
    if tr is None:
        return None
    t = tr.terms
    return (tr.result.nis, tr.n_clipped, t.heading, t.tilt, t.action)


def _number(value: Any) -> Any:
    # a one-element array's Python number; a Python number as it is
    return value.item() if isinstance(value, np.ndarray) else value


def _sigma_arcmin(core: ScenarioCore, state: BatchState) -> Array:
    # (N, 2) filter σ_β, σ_γ [arcmin]: the shared sequence's, or each env's own P's (a gate)
    if state.P is None:
        return core.sigma_info.take(state.k, axis=0)
    return filter_sigma(core, state)[:, : S.GAMMA + 1] / ARCMIN


def _vector_info(state: BatchState, tr: Transition | None) -> dict[str, Array]:
    info = {"true_state": state.x.copy()}
    if tr is not None:
        info.update(innovation=tr.result.innovation, control=tr.control)
    return info


def _fault_info(state: BatchState, tr: Transition | None) -> dict[str, NDArray[Any]]:
    # gate and GNSS-fault diagnostics, only in scenarios that have them
    info: dict[str, NDArray[Any]] = {}
    if state.n_rejected is not None:
        info["n_rejected"] = state.n_rejected.copy()
    if tr is not None and tr.result.rejected is not None:
        info["rejected"] = tr.result.rejected
    if tr is not None and tr.result.outlier is not None:
        info["gnss_outlier"] = tr.result.outlier
    if state.episode is not None:
        info["randomized"] = state.episode.values.copy()
    return info


def batch_info(core: ScenarioCore, state: BatchState, tr: Transition | None) -> dict[str, Any]:
    """Per-step diagnostics as arrays (N, …): true errors, filter σ, innovation, corrections.

    The true error state is here and never in the observation. Every array is fresh (no later
    step writes into it).
    """
    x = state.x
    sigma = _sigma_arcmin(core, state)
    x_head = (x[:, S.BETA], x[:, S.GAMMA], x[:, S.DV_N].copy())
    sigma_cols = (sigma[:, 0], sigma[:, 1])
    info = _scalar_info(x_head, sigma_cols, state.k.copy(), _step_scalars(tr))
    info.update(_vector_info(state, tr))
    info.update(_fault_info(state, tr))
    return info


def single_info(core: ScenarioCore, state: BatchState, tr: Transition | None) -> dict[str, Any]:
    """:func:`batch_info` of a batch of one, as Python floats/ints and (n,) arrays."""
    sigma = core.sigma_info[int(state.k[0])] if state.P is None else _sigma_arcmin(core, state)[0]
    step = _step_scalars(tr)
    info = _scalar_info(
        state.x[0, : S.DV_N + 1].tolist(),
        sigma.tolist(),
        int(state.k[0]),
        None if step is None else tuple(_number(a) for a in step),
    )
    info["true_state"] = state.x[0].copy()
    if tr is not None:
        info["innovation"] = tr.result.innovation[0]
        info["control"] = tr.control[0]
    for key, value in _fault_info(state, tr).items():
        info[key] = value[0].item() if value.ndim == 1 else value[0]
    return info
