"""The batched step shared by the single env, the vector env and evaluation: reset, step, observe.

N episodes of one compiled scenario (:mod:`dg_env.sim.plan`) advance together, the single env
being the batch of one; state is updated in place (:class:`dg_env.sim.state.BatchState`). The
pieces: propagation (:mod:`dg_env.sim.propagate`), the truth's faults
(:mod:`dg_env.physics.gnss_faults`), the filter's update (:mod:`dg_env.sim.filter_step`), the
observation (:mod:`dg_env.task.observation`) and the cost (:mod:`dg_env.task.cost`).

Each row's arithmetic is independent of N and of the row's place in the batch
(:mod:`dg_env.numerics.row_products`), so N envs equal N single envs bit for bit. Envs at the
same step share its matrices; envs out of step (an episode ended early and restarted) gather
only their step's gain and S⁻¹. Each env draws its noise in a few blocks per episode.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dg_env.numerics.row_products import padded_rows, take_rows
from dg_env.params import Scenario
from dg_env.physics import truth
from dg_env.physics.gnss_faults import NORMALS_PER_STEP, fault_step
from dg_env.physics.model import N_STATES
from dg_env.sim import procedural, randomize
from dg_env.sim.filter_step import measurements_taken
from dg_env.sim.propagate import noise_rows
from dg_env.sim.state import BatchState, CompiledScenario, StepIndex, StepResult
from dg_env.task.observation import observation
from dg_env.task.spaces import limit_columns

Array = NDArray[np.float64]


def new_batch_state(compiled: CompiledScenario, rngs: Sequence[np.random.Generator]) -> BatchState:
    """Buffers for N = len(rngs) envs of the scenario (contents undefined until a reset)."""
    N = len(rngs)
    faults = compiled.faults is not None
    gated = compiled.gate is not None
    return BatchState(
        k=np.zeros(N, dtype=np.int64),
        x=np.empty((N, N_STATES)),
        x_hat=np.empty((N, N_STATES)),
        noise=np.empty((N, compiled.noise_block, truth.NOISE_PER_STEP)),
        rngs=list(rngs),
        P=np.empty((N, N_STATES, N_STATES)) if compiled.per_env_covariance else None,
        n_rejected=np.zeros(N, dtype=np.int64) if gated else None,
        n_consecutive=np.zeros(N, dtype=np.int64) if gated else None,
        gnss_error=np.empty(N) if faults else None,
        fault_noise=np.empty((N, compiled.noise_block, NORMALS_PER_STEP)) if faults else None,
        fault_rngs=list(rngs) if faults else None,
        episode=(
            _empty_episode_models(compiled.scenario, N)
            if compiled.scenario.randomize.is_set
            else None
        ),
        step_in=(
            np.zeros((padded_rows(N), compiled.closed_loop_T.shape[0]))
            if compiled.closed_loop_T is not None
            else None
        ),
    )


def _empty_episode_models(scenario: Scenario, N: int) -> randomize.EpisodeModels:
    # buffers for N envs' randomized matrices, filled at each env's reset
    shapes = randomize.episode_model_shapes(scenario)
    return randomize.EpisodeModels(
        *(
            np.empty(
                (N, *shape),
                dtype=np.float32 if name in randomize.FLOAT32_FIELDS else np.float64,
            )
            for name, shape in shapes.items()
        )
    )


def reset_batch(
    compiled: CompiledScenario,
    rngs: Sequence[np.random.Generator],
    state: BatchState | None = None,
    which: NDArray[np.bool_] | None = None,
) -> BatchState:
    """Start new episodes: all N (``state`` None: new buffers) or the envs where ``which`` is
    True. Each env draws from its own generator: a randomized episode's values (and legs) first,
    then its initial state, then its first block of noise; GNSS faults from a child stream."""
    if state is None:
        state = new_batch_state(compiled, rngs)
    else:
        state.rngs[:] = rngs
    if which is None:
        which = np.ones(len(rngs), dtype=bool)
    reset = np.flatnonzero(which)
    # law of x0 for each env reset here: the scenario's, or its episode's own (randomized)
    mean, std = compiled.law.truth_mean, compiled.law.truth_std
    if state.episode is not None and len(reset):
        # each episode's values first (one uniform call on its own stream), then its matrices,
        # built for all the envs reset here at once
        values = np.stack([randomize.draw_values(rngs[int(i)], compiled.scenario) for i in reset])
        legs = None
        if compiled.moving is not None:
            # a procedural trajectory: its legs next, one more call on each env's stream
            legs = np.stack(
                [
                    procedural.draw_legs(rngs[int(i)], compiled.scenario, float(values[j, 2]))
                    for j, i in enumerate(reset)
                ]
            )
        _episode_models_into(compiled, state.episode, reset, values, legs)
        mean, std = state.episode.truth_mean[reset], state.episode.truth_std[reset]
    z0 = np.empty((len(reset), N_STATES))
    for j, i in enumerate(reset):
        rng = rngs[int(i)]
        # x0's 9 normals, then the episode's first block of noise
        rng.standard_normal(out=z0[j])
        truth.draw_noise(rng, state.noise[i])
        if compiled.faults is not None:
            _reset_faults(compiled, state, int(i), rng)
    state.x[reset] = truth.initial_state(mean, std, z0)
    state.x_hat[which] = compiled.law.x0_filter
    state.k[which] = 0
    if state.P is not None:
        state.P[which] = compiled.law.P0 if state.episode is None else state.episode.P0[which]
    if state.n_rejected is not None and state.n_consecutive is not None:
        state.n_rejected[which] = 0
        state.n_consecutive[which] = 0
    return state


RESET_CHUNK = 256
"""Episodes whose matrices one call of :func:`randomize.episode_models` builds: their
discretization's temporaries (about 50 KiB an episode) are held for one chunk at a time, so a
reset of N envs peaks near what N envs hold afterwards (:mod:`dg_env.sim.memory`). Every
episode's matrices are its own (a batched ``expm`` works matrix by matrix), so the chunk size
changes no number."""


def _episode_models_into(
    compiled: CompiledScenario,
    episode: randomize.EpisodeModels,
    rows: NDArray[np.int64],
    values: Array,
    legs: Array | None,
) -> None:
    # the drawn episodes' matrices, written into their rows of the batch, RESET_CHUNK at a time
    for start in range(0, len(rows), RESET_CHUNK):
        part = slice(start, start + RESET_CHUNK)
        em = randomize.episode_models(
            compiled.scenario, values[part], None if legs is None else legs[part], compiled.moving
        )
        for name in randomize.EpisodeModels._fields:
            getattr(episode, name)[rows[part]] = getattr(em, name)


def _reset_faults(
    compiled: CompiledScenario, state: BatchState, i: int, rng: np.random.Generator
) -> None:
    # a child stream: the parent's (initial state, 11-normal blocks) is not advanced
    assert compiled.faults is not None and state.fault_rngs is not None
    assert state.gnss_error is not None and state.fault_noise is not None
    child = rng.spawn(1)[0]
    state.fault_rngs[i] = child
    state.gnss_error[i] = compiled.faults.sigma * child.standard_normal()
    child.standard_normal(out=state.fault_noise[i])


def _step_index(compiled: CompiledScenario, state: BatchState) -> StepIndex:
    # where the envs are; draws a new block of noise where an episode enters it (k = B, 2B, …)
    k = state.k
    k0 = int(k[0])
    B = compiled.noise_block
    if len(k) == 1 or bool((k == k0).all()):
        if k0 > 0 and k0 % B == 0:
            _draw_blocks(state, range(len(k)))
        return StepIndex(k0, k0 % B)
    _draw_blocks(state, np.flatnonzero((k > 0) & (k % B == 0)))
    # flat row of env i's noise for its step k_i: i·B + k_i mod B (k is advanced in place later)
    return StepIndex(k.copy(), np.arange(len(k)) * B + k % B)


def _draw_blocks(state: BatchState, envs: Sequence[int] | NDArray[np.int64]) -> None:
    # the next block of each env's normals, from its own stream (and its faults' child stream)
    for i in envs:
        truth.draw_noise(state.rngs[int(i)], state.noise[i])
        if state.fault_noise is not None and state.fault_rngs is not None:
            state.fault_rngs[int(i)].standard_normal(out=state.fault_noise[i])


def step_batch(
    compiled: CompiledScenario, state: BatchState, u: Array
) -> tuple[BatchState, StepResult]:
    """Advance every env one step under corrections ``u`` (N, 3) [SI], updating ``state`` in
    place; the caller must not step an env whose k has reached T (its episode is over)."""
    at = _step_index(compiled, state)
    if compiled.moving is not None:
        # a procedural trajectory: each env's matrices of its step
        assert state.episode is not None
        randomize.refresh_step(compiled.scenario, compiled.moving, state.episode, at.k)
    # what the truth adds beyond the linear step: the mismatch input on [x⁺; y], the faults on y
    dx = dy = outlier = None
    if compiled.truth_offset is not None:
        offset = take_rows(compiled.truth_offset, at.k)
        dx, dy = offset[..., :N_STATES], offset[..., N_STATES:]
    if compiled.faults is not None:
        assert state.gnss_error is not None and state.fault_noise is not None
        f = fault_step(compiled.faults, state.gnss_error, noise_rows(state.fault_noise, at.row))
        state.gnss_error[:] = f.error
        dy, outlier = (f.dy if dy is None else dy + f.dy), f.outlier
    p = compiled.propagate(compiled, state, u, at, dy)
    taken = measurements_taken(compiled, state, at.k)
    nu = p.nu if taken is None else p.nu * taken
    upd = compiled.update(compiled, state, p.x_prior, nu, at.k, taken)
    state.x[:] = p.x_next if dx is None else p.x_next + dx
    state.x_hat[:] = upd.x
    np.add(state.k, 1, out=state.k)
    if compiled.moving is not None:
        assert state.episode is not None
        randomize.update_motion(state.episode, state.k)
    return state, StepResult(
        y=p.y, innovation=nu, nis=upd.nis, rejected=upd.rejected, outlier=outlier
    )


def observe(
    compiled: CompiledScenario,
    state: BatchState,
    rows: NDArray[np.int64] | None = None,
    limits: bool = False,
) -> NDArray[np.float32]:
    """Observations (N, 25) float32 at each env's step, or with ``limits`` the v1 observations
    (N, 28) that end with the correction limits; with ``rows``, only those envs'."""
    k = state.k if rows is None else state.k[rows]
    x_hat = state.x_hat if rows is None else state.x_hat[rows]
    # one env: index its row (cheaper than a gather of one)
    static = take_rows(compiled.static_obs, int(k[0]) if len(k) == 1 else k)
    sigma = None
    if state.P is not None:
        # σ from each env's own P (a gate makes it data-dependent)
        P = state.P if rows is None else state.P[rows]
        # diagonals clamped at 0 (a prior σ of 0 can round to −1e-44): identical where ≥ 0
        sigma = np.sqrt(np.maximum(np.einsum("nii->ni", P), 0.0))
    motion = gnss = None
    em = state.episode
    if em is not None:
        # each env's own V_N, V_E, φ, sin ψ, cos ψ (a randomized straight run)
        motion = em.motion if rows is None else em.motion[rows]
        if compiled.scenario.randomize.outage_probability > 0.0:
            # the GNSS flag at t_k: the schedule's, and outside the env's drawn outage
            values = em.values if rows is None else em.values[rows]
            h = compiled.scenario.episode.dt_s
            gnss = randomize.gnss_available(values, k * h)
    obs = observation(x_hat, static, sigma, motion, gnss)
    if not limits:
        return obs
    u_max = compiled.u_max if em is None else (em.u_max if rows is None else em.u_max[rows])
    columns = np.broadcast_to(limit_columns(u_max), (len(obs), 3))
    return np.concatenate([obs, columns], axis=1)


def filter_sigma(compiled: CompiledScenario, state: BatchState) -> Array:
    """(N, 9) the filter's posterior σ of each env: √diag of its own P, or the shared one."""
    if state.P is None:
        return take_rows(compiled.cov.sigma_post, state.k)
    return np.sqrt(np.maximum(np.einsum("nii->ni", state.P), 0.0))


RowSnapshot = list[Any]
"""What :func:`save_rows` keeps of a batch state's rows, in the order of its fields."""


def save_rows(state: BatchState, rows: NDArray[np.int64]) -> RowSnapshot:
    """A copy of ``rows`` of every per-env part of ``state``: its (N, …) arrays (the episodes'
    randomized matrices among them) and its generators' states; :func:`restore_rows` puts them
    back. The native vector env's ``NEXT_STEP`` autoreset keeps the envs it resets out of the
    batch's step this way."""
    n = len(state.k)
    return [_save_part(part, rows, n) for part in state]


def restore_rows(state: BatchState, rows: NDArray[np.int64], saved: RowSnapshot) -> None:
    """Write ``saved`` (from :func:`save_rows` with the same ``rows``) back into ``state``."""
    for part, kept in zip(state, saved, strict=True):
        _restore_part(part, rows, kept)


def _save_part(part: Any, rows: NDArray[np.int64], n: int) -> Any:
    if isinstance(part, np.ndarray):
        # (N, …) arrays; the padded scratch rows (step_in) are rewritten by every step
        return part[rows].copy() if part.shape[:1] == (n,) else None
    if isinstance(part, randomize.EpisodeModels):
        return [_save_part(field, rows, n) for field in part]
    if isinstance(part, list):  # generators, one per env
        return [part[int(i)].bit_generator.state for i in rows]
    return None


def _restore_part(part: Any, rows: NDArray[np.int64], kept: Any) -> None:
    if kept is None:
        return
    if isinstance(part, np.ndarray):
        part[rows] = kept
    elif isinstance(part, randomize.EpisodeModels):
        for field, field_kept in zip(part, kept, strict=True):
            _restore_part(field, rows, field_kept)
    else:
        for i, bit_state in zip(rows, kept, strict=True):
            part[int(i)].bit_generator.state = bit_state
