"""One env transition for a batch: the action's checks and clipping, the step, the observation;
then the diagnostics (``info``) of a step or a reset.

The single env (a batch of one) and the native vector env both call :func:`transition`, so
the action → correction → truth → measurement → filter → observation chain exists once; the
reward and the episode's end are the cost's (:mod:`dg_env.task.cost`), which each adapter
evaluates on what it holds (arrays, or the single env's Python numbers).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from dg_env.params import ARCMIN
from dg_env.physics.model import StateIndex
from dg_env.sim.state import BatchState, CompiledScenario, StepResult
from dg_env.sim.step import filter_sigma, observe, step_batch
from dg_env.task.cost import RewardTerms
from dg_env.task.observation import tilt_heading_sigma_arcmin
from dg_env.task.spaces import ACTION_DIM, action_to_control

Array = NDArray[np.float64]


def check_action(action: Any, shape: tuple[int, ...]) -> Array:
    """The action as a float64 (N, width) array (width = ``shape[-1]``); raises ValueError unless
    it has ``shape`` and is finite (the single env's actions are (3,), a vector env's (N, 3);
    the weave env's have a fourth entry). A masked array is refused if any entry is masked
    (``np.asarray`` would use the value under the mask), else taken as its data."""
    if isinstance(action, np.ma.MaskedArray):
        masked = np.ma.getmaskarray(action)
        if masked.any():
            where = [tuple(int(i) for i in idx) for idx in np.argwhere(masked)]
            raise ValueError(
                f"action has masked entries at index {where[:8]}; pass a plain array "
                "(e.g. np.ma.filled(action, 0.0))"
            )
        action = np.ma.getdata(action)
    try:
        raw = np.asarray(action)
    except ValueError as exc:  # a ragged nested list
        raise ValueError(f"action must be a real numeric array of shape {shape} ({exc})") from None
    if raw.dtype.kind not in "biuf":  # bool, int, float; not complex, str or object
        raise ValueError(
            f"action must be a real numeric array of shape {shape}, got dtype {raw.dtype}"
        )
    a = raw.astype(np.float64)
    if a.shape != shape:
        raise ValueError(f"action must have shape {shape}, got {a.shape}")
    if not np.isfinite(a).all():
        bad = ~np.isfinite(a)
        where = [tuple(int(i) for i in idx) for idx in np.argwhere(bad)]
        raise ValueError(
            f"action has non-finite entries at index {where[:8]}: {a[bad][:8].tolist()} "
            "(actions must be finite; values outside [-1, 1] are clipped)"
        )
    return a.reshape(-1, shape[-1])


def check_flag(value: Any, name: str) -> bool:
    """``value`` as a bool, refusing anything but a Python or numpy bool (naming ``name``)."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {value!r:.80}")
    return bool(value)


def check_options(options: Any) -> None:
    """The envs' ``reset`` takes no options: None or an empty mapping, else a ValueError (an
    option the env would silently ignore is a bug in the caller)."""
    if options is not None and (not isinstance(options, dict) or options):
        raise ValueError(f"reset takes no options (None or {{}}), got {options!r:.80}")


class Transition(NamedTuple):
    """Batched result of one env step (every array has leading axis N)."""

    obs: NDArray[np.float32]
    action: Array
    """(N, 3) clipped action."""
    n_clipped: NDArray[np.int64]
    """(N,) action entries clipped this step."""
    control: Array
    """(N, 3) applied corrections [rad/s, rad/s, m/s²]."""
    result: StepResult


_ONES = np.ones(ACTION_DIM, dtype=np.int64)


def transition(
    compiled: CompiledScenario, state: BatchState, raw_action: Array, limits: bool = False
) -> Transition:
    """Clip the actions (N, 3) to [−1, 1], map them to corrections, step truth and filter,
    observe (with ``limits``, the v1 observation: :func:`dg_env.sim.step.observe`)."""
    a = np.minimum(np.maximum(raw_action, -1.0), 1.0)
    # entries clipped: a product with ones (numpy reduces a 3-long last axis far slower)
    n_clipped = (a != raw_action) @ _ONES
    # the scenario's limits, or each randomized episode's own
    u_max = compiled.u_max if state.episode is None else state.episode.u_max
    u = action_to_control(a, u_max)
    state, result = step_batch(compiled, state, u)
    return Transition(
        obs=observe(compiled, state, limits=limits),
        action=a,
        n_clipped=n_clipped,
        control=u,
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
randomized scenarios add ``randomized``: the episode's 11 drawn values
(:data:`dg_env.sim.randomize.VALUE_NAMES`: latitude [rad], heading [rad], speed [m/s], drift
scale, noise scale, the three limit factors, the outage's start and end [s], and whether the
filter knows the levels)."""
_PER_ARCMIN = 1 / ARCMIN


def _scalar_info(x_head: Any, sigma: Any, k: Any, step: tuple[Any, ...] | None) -> dict[str, Any]:
    # the scalar entries, written once for both callers: (N,) arrays (batch_info) or Python
    # numbers (env_info; the same IEEE arithmetic, without numpy's cost per call).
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


def _step_scalars(tr: Transition | None, terms: RewardTerms | None) -> tuple[Any, ...] | None:
    # this step's scalar entries, in STEP_SCALAR_INFO's order
    if tr is None or terms is None:
        return None
    return (tr.result.nis, tr.n_clipped, terms.heading, terms.tilt, terms.action)


def _sigma_arcmin(compiled: CompiledScenario, state: BatchState) -> Array:
    # (N, 2) filter σ_β, σ_γ [arcmin]: the shared sequence's, or each env's own P's (a gate)
    if state.P is None:
        return compiled.sigma_arcmin.take(state.k, axis=0)
    return tilt_heading_sigma_arcmin(filter_sigma(compiled, state))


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


def batch_info(
    compiled: CompiledScenario,
    state: BatchState,
    tr: Transition | None = None,
    terms: RewardTerms | None = None,
) -> dict[str, Any]:
    """Diagnostics as arrays (N, …) after a reset (``tr`` None) or a step with its cost
    ``terms``: true errors, filter σ, innovation, corrections.

    The true error state is here and never in the observation. Every array is fresh (no later
    step writes into it).
    """
    x = state.x
    sigma = _sigma_arcmin(compiled, state)
    x_head = (x[:, StateIndex.BETA], x[:, StateIndex.GAMMA], x[:, StateIndex.DV_N].copy())
    info = _scalar_info(
        x_head, (sigma[:, 0], sigma[:, 1]), state.k.copy(), _step_scalars(tr, terms)
    )
    info["true_state"] = x.copy()
    if tr is not None:
        info.update(innovation=tr.result.innovation, control=tr.control)
    info.update(_fault_info(state, tr))
    return info


def env_info(
    compiled: CompiledScenario,
    state: BatchState,
    tr: Transition | None = None,
    terms: RewardTerms | None = None,
) -> dict[str, Any]:
    """:func:`batch_info` of a batch of one, with Python numbers for the scalars and (n,) arrays
    (``terms`` as Python numbers or one-element arrays)."""
    sigma = (
        compiled.sigma_arcmin[int(state.k[0])]
        if state.P is None
        else _sigma_arcmin(compiled, state)[0]
    )
    step = _step_scalars(tr, terms)
    info = _scalar_info(
        state.x[0, : StateIndex.DV_N + 1].tolist(),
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


def _number(value: Any) -> Any:
    # a one-element array's Python number; a Python number as it is
    return value.item() if isinstance(value, np.ndarray) else value
