"""The batched closed-loop step shared by the single env, the vector env and evaluation.

A batch of N episodes of one scenario advances together. The covariance recursion does not
depend on the data, so it is computed once per scenario (:func:`scenario_core`) and every env
at step k uses its P_k, K_k; only states, estimates and noise are per env. The single env is the
batch of one: no dynamics are written twice.

Every product keeps each row's arithmetic independent of N and of the row's place in the batch
(:mod:`dg_env.rows`), which is what makes N envs equal N single envs bit for bit: a matrix
shared by all envs goes through BLAS in fixed blocks of 16 rows, per-step or per-env matrices
through ``einsum``; the rest is elementwise, column by column.

One step k → k+1, for the correction u_k held over the step:

1. truth: x_{k+1} = Φ x_k + Γ u_k + L z_k;   y_{k+1} = H x_{k+1} + σ_y e_{k+1}
2. filter: x̂⁻ = Φ x̂_k + Γ u_k;   ν = y_{k+1} − H x̂⁻;   x̂_{k+1} = x̂⁻ + K_k ν

Each is one matrix product on the stacked vectors (:func:`dg_env.truth.step_matrix`,
:func:`dg_env.kalman.innovation_matrix`); in a time-invariant scenario both are one matrix for
every env and step, so 1 and 2 are a single product (:func:`closed_loop_matrix`). Only the gain
K_k and S_k⁻¹ depend on the step, so envs that fall out of step (an episode ended early and
restarted) gather just those. Each env draws its noise in a few blocks per episode, one
generator call each.

Scenarios with an innovation gate (``filter.gate_probability``) leave this fast path for the
filter: a rejected update makes P depend on the data, so each env carries its own P (N, 9, 9)
and steps it with :func:`dg_env.kalman.predict_covariance` and
:func:`dg_env.kalman.gated_update` (Joseph form). GNSS faults (a Gauss-Markov velocity error
and outliers on y2, ``gnss.markov_rms_mps``, ``gnss.outlier_probability``) are the truth's:
they add two standard normals a step, drawn from a child generator that each episode spawns
from the env's generator (``Generator.spawn``, which does not advance the parent's stream): a
scenario without faults draws exactly what it drew before, and one with faults has the same
truth and y1 noise as the same scenario without them (common random numbers).

Randomized scenarios (a ``randomize`` section, :mod:`dg_env.randomize`) have matrices of their
own per env: at a reset each env draws its values, the envs reset together are discretized in
one batch (``BatchState.episode``), and each env's P is stepped online with
:func:`dg_env.kalman.predict_covariance` and :func:`dg_env.kalman.gain_2` (Joseph form).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy import stats

from dg_env import kalman, mismatch, randomize, rows, truth
from dg_env.discretize import ModelSequence, model_sequence
from dg_env.model import N_CONTROLS, N_MEASUREMENTS, N_STATES, S
from dg_env.params import ARCMIN, Scenario
from dg_env.spaces import (
    ESTIMATE_BOUND,
    OBS_DIM,
    OBS_STATE_SCALE,
    VELOCITY_OBS_SCALE,
    control_limits_vector,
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
    truth_M: Array
    """(T or 1, 11, 23) :func:`dg_env.truth.step_matrix` of each step (1 if time-invariant)."""
    filter_G: Array
    """(T or 1, 11, 14) :func:`dg_env.kalman.innovation_matrix` of each step (1 if
    time-invariant); the gains are ``cov.K``."""
    gain_rows: Array
    """(T, 18) ``cov.K`` as :func:`dg_env.kalman.gain_rows` (for the shared-covariance path)."""
    nu_mask: Array | None
    """(T, 2) 1 where a measurement is taken at step k's update, 0 in a GNSS outage (ν is
    reported as 0 there); None when every measurement is always taken."""
    noise_block: int
    """Steps of noise an env draws per generator call (the episode in a few blocks)."""
    u_max: Array
    """(3,) correction limits: action ±1 ↦ ±u_max."""
    cost_weights: tuple[float, float, float]
    """w_β/β_ref², 1/γ_ref², w_u: the weights of β², γ², ‖a‖² in the cost."""
    divergence_limit: float
    """The divergence limit on |β|, |γ| [rad]."""
    nis_weights: Array
    """(T, 3) [s₀₀, 2 s₀₁, s₁₁] of each step's S⁻¹ (:func:`dg_env.kalman.nis_weights`)."""
    sigma_info: Array
    """(T + 1, 2) filter σ of β and γ [arcmin] at each step (for ``info``)."""
    nis_dof: NDArray[np.int64]
    """(T,) measurements in step k's update (2; 1 during a GNSS outage): the NIS's χ² dof."""
    truth_offset: Array | None
    """(T, 11) deterministic input added to the truth's [x_{k+1}; y_{k+1}] (mismatch), or None."""
    faults: GnssFaults | None = None
    """The truth's GNSS velocity faults in y2, or None."""
    gate: Array | None = None
    """(T,) NIS threshold of step k's update (χ² quantile at ``filter.gate_probability`` with
    ``nis_dof[k]`` degrees of freedom), or None: no gate, the shared covariance path."""
    closed_loop_T: Array | None = None
    """(32, 22) :func:`closed_loop_matrix` transposed, for :func:`dg_env.rows.block_matvec`,
    if both the truth and the filter model are time-invariant; else None (the per-step
    matrices ``truth_M`` and ``filter_G`` go through ``einsum``)."""


class GnssFaults(NamedTuple):
    r"""The truth's GNSS velocity error beyond white noise, per step (``gnss`` section).

    Notes
    -----
    The Gauss-Markov error b (RMS σ_m, correlation time τ) discretized exactly, and a spike s
    of magnitude A with probability p, from two standard normals w₀, w₁ a step:

    .. math::

        b_{k+1} = a\,b_k + \sigma_m\sqrt{1 - a^2}\,w_0, \quad a = e^{-h/\tau}, \quad
        b_0 \sim N(0, \sigma_m^2); \qquad
        s_{k+1} = A\,\operatorname{sign}(w_1)\,[\,|w_1| > c\,], \quad
        P(|w_1| > c) = p;

    both are part of δV^GNSS, so y2 = δV_N − V_E γ − σ_y2 e − b − s.
    """

    a: float
    """e^{−h/τ}."""
    q: float
    """σ_m √(1 − a²) [m/s]."""
    sigma: float
    """σ_m [m/s], the stationary RMS (law of b_0)."""
    outlier_c: float
    """c with P(|w| > c) = p (inf: no outliers)."""
    outlier_mps: float
    """Spike magnitude A [m/s]."""


FAULT_NORMALS_PER_STEP = 2
"""Extra standard normals per step in a scenario with GNSS faults (Gauss-Markov, outlier)."""


def gnss_faults(scenario: Scenario) -> GnssFaults | None:
    """The per-step constants of the scenario's GNSS faults, or None if it has none."""
    g = scenario.gnss
    if not g.has_faults:
        return None
    a = float(np.exp(-scenario.episode.dt_s / g.markov_tau_s))
    spikes = g.outlier_probability > 0.0 and g.outlier_mps > 0.0
    return GnssFaults(
        a=a,
        q=g.markov_rms_mps * float(np.sqrt(1.0 - a * a)),
        sigma=g.markov_rms_mps,
        outlier_c=float(stats.norm.isf(g.outlier_probability / 2)) if spikes else np.inf,
        outlier_mps=g.outlier_mps,
    )


@functools.lru_cache(maxsize=64)
def scenario_core(scenario: Scenario) -> ScenarioCore:
    """Model sequence, initial law, covariance recursion and static observations of a scenario."""
    model = model_sequence(scenario)
    # the truth's model: the filter's own object unless the scenario has a mismatch section
    truth_side = mismatch.truth_model(scenario)
    law = truth_side.law
    T = scenario.n_steps
    gnss = model.gnss_available
    # step k's update at t_{k+1}: y1 always, y2 when the GNSS is available
    available = None if gnss.all() else np.stack([np.ones(T, dtype=bool), gnss[1:]], axis=-1)
    cov = kalman.covariance_sequence(
        law.P0,
        model.Phi,
        model.Qd,
        model.H,
        model.R,
        time_invariant=model.time_invariant,
        available=available,
    )
    static = np.empty((T + 1, OBS_DIM - 9))
    # log10 σ in observation units
    static[:, 0:9] = np.log10(cov.sigma_post * OBS_STATE_SCALE)
    static[:, 9] = model.v_north_mps * VELOCITY_OBS_SCALE
    static[:, 10] = model.v_east_mps * VELOCITY_OBS_SCALE
    static[:, 11] = model.latitude_rad
    static[:, 12] = np.sin(model.heading_rad)
    static[:, 13] = np.cos(model.heading_rad)
    static[:, 14] = gnss  # GNSS available at t_k
    static[:, 15] = np.arange(T + 1) / T
    static32 = static.astype(np.float32)
    tm = truth_side.model
    n_mat = 1 if tm.time_invariant else T
    truth_M = truth.step_matrix(
        tm.Phi[:n_mat], tm.Gamma[:n_mat], tm.L[:n_mat], tm.H[:n_mat], tm.R_sqrt
    )
    n_f = n_mat_filter(model)
    filter_G = kalman.innovation_matrix(model.Phi[:n_f], model.Gamma[:n_f], model.H[:n_f])
    nis_dof = np.full(T, 2)
    nu_mask = None
    if available is not None:
        # no GNSS: K's y2 column is 0 (kalman.covariance_sequence) and ν2 is reported as 0
        nu_mask = available.astype(float)
        nis_dof = available.sum(axis=-1)
    rw = scenario.reward
    sigma_info = cov.sigma_post[:, : S.GAMMA + 1] / ARCMIN
    gate = None
    if scenario.filter_options.gating:
        # threshold of the NIS: χ²(measurements taken) quantile; probability 1 gives inf
        gate = stats.chi2.ppf(scenario.filter_options.gate_probability, nis_dof).astype(float)
        gate.setflags(write=False)
    # time-invariant: one matrix for the whole step, transposed for the blocked BLAS product
    closed_loop_T = None
    if n_mat == 1 and n_f == 1:
        closed_loop_T = np.ascontiguousarray(closed_loop_matrix(truth_M[0], filter_G[0]).T)
    gain_rows = kalman.gain_rows(cov.K)
    nis_weights = kalman.nis_weights(cov.S_inv)
    arrays: list[NDArray[Any]] = [static32, truth_M, filter_G, sigma_info, nis_dof]
    arrays += [gain_rows, nis_weights] + ([closed_loop_T] if closed_loop_T is not None else [])
    for a in arrays:
        a.setflags(write=False)
    return ScenarioCore(
        scenario=scenario,
        model=model,
        law=law,
        cov=cov,
        static_obs=static32,
        n_steps=T,
        truth_M=truth_M,
        filter_G=filter_G,
        gain_rows=gain_rows,
        nu_mask=nu_mask,
        noise_block=-(-T // -(-T // NOISE_BLOCK_MAX)),
        u_max=control_limits_vector(scenario.limits),
        cost_weights=(
            rw.tilt_weight / rw.tilt_ref_rad**2,
            1.0 / rw.heading_ref_rad**2,
            rw.action_weight,
        ),
        divergence_limit=float(scenario.episode.divergence_limit_rad),
        nis_weights=nis_weights,
        sigma_info=sigma_info,
        nis_dof=nis_dof,
        truth_offset=truth_side.offset,
        faults=gnss_faults(scenario),
        gate=gate,
        closed_loop_T=closed_loop_T,
    )


NOISE_BLOCK_MAX = 64
"""Largest block of steps drawn per call: the episode is split into ⌈T/64⌉ equal blocks, so an
episode that ends early (a divergence) has not drawn noise for the steps it never runs."""


def closed_loop_matrix(truth_M: Array, filter_G: Array) -> Array:
    r"""The (22, 32) matrix of a whole step, truth and filter: [x; u; z; e; x̂] ↦ [x⁺; y; x̂⁻; ν].

    From :func:`dg_env.truth.step_matrix` M (rows [x⁺; y] on [x; u; z; e]) and
    :func:`dg_env.kalman.innovation_matrix` G = [G_x̂ | G_u | G_y] (rows [x̂⁻; ν] on [x̂; u; y]).

    Notes
    -----
    The filter's input y is itself M_y [x; u; z; e], so both are one linear map:

    .. math::

        \begin{bmatrix} x_{k+1} \\ y_{k+1} \\ \hat x^-_{k+1} \\ \nu_{k+1} \end{bmatrix} =
        \begin{bmatrix} M & 0 \\ G_y M_y + [\,0 \;|\; G_u \;|\; 0\,] & G_{\hat x} \end{bmatrix}
        \begin{bmatrix} x_k \\ u_k \\ z_k \\ e_{k+1} \\ \hat x_k \end{bmatrix}

    (G_y is 0 on the x̂⁻ rows and I on the ν rows, so those products are exact). One product
    a step instead of two; what the truth adds beyond it (mismatch input, GNSS faults) moves
    y and ν alike.
    """
    n_xy, n_in = truth_M.shape
    n, m = N_STATES, N_CONTROLS
    C = np.zeros((n_xy + filter_G.shape[0], n_in + n))
    C[:n_xy, :n_in] = truth_M
    # the filter's rows: G_y M_y on [x; u; z; e], G_u on u, G_x̂ on x̂
    C[n_xy:, :n_in] = filter_G[:, n + m :] @ truth_M[n:]
    C[n_xy:, n : n + m] += filter_G[:, n : n + m]
    C[n_xy:, n_in:] = filter_G[:, :n]
    return C


def n_mat_filter(model: ModelSequence) -> int:
    """How many steps' filter matrices differ: 1 for a time-invariant model, else T."""
    return 1 if model.time_invariant else len(model.Phi)


class BatchState(NamedTuple):
    """Per-env state of a batch of N episodes."""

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
    """(N, 9, 9) each env's filter covariance (scenarios with a gate), else None: ``cov``."""
    n_rejected: NDArray[np.int64] | None = None
    """(N,) updates rejected by the gate in the current episode (scenarios with a gate)."""
    n_consecutive: NDArray[np.int64] | None = None
    """(N,) rejections in a row up to now (scenarios with a gate)."""
    gnss_error: Array | None = None
    """(N,) the truth's Gauss-Markov GNSS velocity error b_k [m/s] (scenarios with faults)."""
    fault_noise: Array | None = None
    """(N, B, 2) the current block of the fault normals (w₀, w₁ of :class:`GnssFaults`)."""
    fault_rngs: list[np.random.Generator] | None = None
    """Each env's generator of the fault normals, spawned from its own at every reset."""
    episode: randomize.EpisodeModels | None = None
    """(N, …) each env's own matrices in a randomized scenario (drawn at its reset), else None."""
    step_in: Array | None = None
    """(N_pad, 32) scratch rows [x; u; z; e; x̂] of the blocked closed-loop product (a
    time-invariant scenario, :func:`closed_loop_matrix`), zero-padded; else None. Rewritten
    every step."""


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
    faults = core.faults
    randomized = core.scenario.randomize.is_set
    if state is None:
        gated = core.gate is not None
        per_env_P = gated or randomized
        state = BatchState(
            k=np.zeros(N, dtype=np.int64),
            x=np.empty((N, 9)),
            x_hat=np.empty((N, 9)),
            noise=np.empty((N, core.noise_block, truth.NOISE_PER_STEP)),
            rngs=list(rngs),
            P=np.empty((N, N_STATES, N_STATES)) if per_env_P else None,
            n_rejected=np.zeros(N, dtype=np.int64) if gated else None,
            n_consecutive=np.zeros(N, dtype=np.int64) if gated else None,
            gnss_error=np.empty(N) if faults is not None else None,
            fault_noise=(
                np.empty((N, core.noise_block, FAULT_NORMALS_PER_STEP))
                if faults is not None
                else None
            ),
            fault_rngs=list(rngs) if faults is not None else None,
            episode=_empty_episode_models(N) if randomized else None,
            step_in=(
                np.zeros((rows.padded_rows(N), core.closed_loop_T.shape[0]))
                if core.closed_loop_T is not None and not randomized
                else None
            ),
        )
    else:
        state.rngs[:] = rngs
    if which is None:
        which = np.ones(N, dtype=bool)
    reset = np.flatnonzero(which)
    # law of x0 for each env reset here: the scenario's, or its episode's own (randomized)
    mean, std = core.law.truth_mean, core.law.truth_std
    if state.episode is not None and len(reset):
        # each episode's values first (one uniform call on its own stream), then its matrices,
        # built for all the envs reset here at once
        values = np.stack([randomize.draw_values(rngs[int(i)], core.scenario) for i in reset])
        em = randomize.episode_models(core.scenario, values)
        for name in randomize.EpisodeModels._fields:
            getattr(state.episode, name)[reset] = getattr(em, name)
        mean, std = em.truth_mean, em.truth_std
    z0 = np.empty((len(reset), N_STATES))
    for j, i in enumerate(reset):
        rng = rngs[int(i)]
        # x0's 9 normals, then the episode's first block of noise
        rng.standard_normal(out=z0[j])
        truth.draw_noise(rng, state.noise[i])
        if faults is not None and state.fault_rngs is not None:
            # a child stream: the parent's (initial state, 11-normal blocks) is not advanced
            assert state.gnss_error is not None and state.fault_noise is not None
            child = rng.spawn(1)[0]
            state.fault_rngs[int(i)] = child
            state.gnss_error[i] = faults.sigma * child.standard_normal()
            child.standard_normal(out=state.fault_noise[i])
    state.x[reset] = truth.initial_state(mean, std, z0)
    state.x_hat[which] = core.law.x0_filter
    state.k[which] = 0
    if state.P is not None:
        state.P[which] = core.law.P0 if state.episode is None else state.episode.P0[which]
    if state.n_rejected is not None and state.n_consecutive is not None:
        state.n_rejected[which] = 0
        state.n_consecutive[which] = 0
    return state


def _empty_episode_models(N: int) -> randomize.EpisodeModels:
    # buffers for N envs' randomized matrices, filled at each env's reset
    shapes = randomize.EPISODE_MODEL_SHAPES
    return randomize.EpisodeModels(
        *(
            np.empty((N, *shape), dtype=np.float32 if name == "context" else np.float64)
            for name, shape in shapes.items()
        )
    )


def _at(a: NDArray[Any], sel: int | NDArray[np.int64]) -> NDArray[Any]:
    # a[sel] for one step or one index per env; take gathers rows ~3× faster than indexing
    # (the method, not np.take: one Python call less, which a batch of one notices)
    return a[sel] if isinstance(sel, int) else a.take(sel, axis=0)


_XU = N_STATES + N_CONTROLS
"""Columns [x; u] that open the input rows of the products (then z, e or y)."""
_XUZE = _XU + truth.NOISE_PER_STEP
"""Columns [x; u; z; e] of the closed-loop product's input rows (then x̂)."""
_XY = N_STATES + N_MEASUREMENTS
"""Rows [x⁺; y] of the closed-loop product's output (then x̂⁻, ν)."""


def _flat(blocks: Array) -> Array:
    # (N, B, m) per-env blocks as (N·B, m) rows: env i's step-k row is i·B + k mod B
    return blocks.reshape(-1, blocks.shape[-1])


def _block_rows(k: NDArray[np.int64], B: int) -> NDArray[np.int64]:
    # flat row of env i's noise for its step k_i: i·B + k_i mod B
    return np.arange(len(k)) * B + k % B


def step_batch(core: ScenarioCore, state: BatchState, u: Array) -> tuple[BatchState, StepResult]:
    """Advance every env one step under corrections ``u`` (N, 3) [SI]; updates ``state`` in place.

    The caller must not step an env whose k has reached T (its episode is over). When all envs
    are at the same step (the usual case) they share that step's matrices; otherwise each env
    gathers its own, with the same arithmetic per row.
    """
    k = state.k
    k0 = int(k[0])
    B = core.noise_block
    in_step = len(k) == 1 or bool((k == k0).all())
    # a new block of noise where an episode enters it (k = B, 2B, …), from the env's own stream
    due: Sequence[int] | NDArray[np.int64]
    if in_step:
        due = range(len(k)) if k0 > 0 and k0 % B == 0 else range(0)
    else:
        due = np.flatnonzero((k > 0) & (k % B == 0))
    for i in due:
        truth.draw_noise(state.rngs[int(i)], state.noise[i])
        if state.fault_noise is not None and state.fault_rngs is not None:
            state.fault_rngs[int(i)].standard_normal(out=state.fault_noise[i])
    N = len(k)
    sel: int | NDArray[np.int64] = k0 if in_step else k.copy()  # k is advanced in place below
    row: int | NDArray[np.int64] = k0 % B if in_step else _block_rows(k, B)
    em = state.episode
    # what the truth adds beyond the linear step (mismatch input, GNSS faults), or Nones
    dx, dy, outlier = _truth_extras(core, state, sel, row)
    if state.step_in is not None and core.closed_loop_T is not None:
        # 1 + 2 at once: [x⁺; y; x̂⁻; ν] = C [x; u; z; e; x̂] (closed_loop_matrix), the blocked
        # BLAS product over the rows of all envs (dg_env.rows)
        w = state.step_in
        w[:N, :N_STATES] = state.x
        w[:N, N_STATES:_XU] = u
        w[:N, _XU:_XUZE] = state.noise[:, row] if in_step else _at(_flat(state.noise), row)
        w[:N, _XUZE:] = state.x_hat
        out = rows.block_matvec(w, core.closed_loop_T)[:N]
        x_next, y = out[:, :N_STATES], out[:, N_STATES:_XY]
        x_prior, nu = out[:, _XY : _XY + N_STATES], out[:, _XY + N_STATES :]
        if dy is not None:
            # the filter's ν = y − H x̂⁻ is linear in y: it moves with it
            y, nu = y + dy, nu + dy
    else:
        # 1. truth: x⁺ = Φ x + Γ u + L z;  y = H x⁺ + σ_y e  (one product, truth.step_matrix)
        z = state.noise[:, row] if in_step else _at(_flat(state.noise), row)
        M = core.truth_M[0 if len(core.truth_M) == 1 else sel] if em is None else em.truth_M
        x_next, y = truth.propagate_and_measure(state.x, u, z, M)
        if dy is not None:
            y = y + dy
        # 2. filter: x̂⁻ = Φ x̂ + Γ u;  ν = y − H x̂⁻  (one product, kalman.innovation_matrix)
        G = core.filter_G[0 if len(core.filter_G) == 1 else sel] if em is None else em.filter_G
        x_prior, nu = kalman.innovation_step(state.x_hat, u, y, G)
    if dx is not None:
        x_next = x_next + dx
    if core.nu_mask is not None:
        nu = nu * _at(core.nu_mask, sel)
    rejected = None
    if state.P is None:
        #    x̂ = x̂⁻ + K_k ν: only the gain differs between steps, so only it is gathered
        x_post = kalman.correct_state_rows(x_prior, nu, _at(core.gain_rows, sel))
        nis = kalman.nis_packed(nu, _at(core.nis_weights, sel))
    elif em is not None:
        # randomized: each env's own matrices and P (no gate: the scenario forbids one)
        #    P⁻ = Φ P Φᵀ + Q_d, then the Joseph update
        P_prior = kalman.predict_covariance(state.P, em.Phi, em.Qd)
        if core.nu_mask is None:
            gk = kalman.gain_2(P_prior, em.H, em.R)
            nis = kalman.nis(nu, gk.S_inv)
            x_post = kalman.correct_state(x_prior, nu, gk.K)
            state.P[:] = gk.P
        else:
            taken = np.broadcast_to(core.nu_mask[sel], nu.shape)
            never = np.full(len(nu), np.inf)
            gu = kalman.gated_update(x_prior, P_prior, nu, em.H, em.R, taken, never)
            x_post, nis = gu.x, gu.nis
            state.P[:] = gu.P
    else:
        assert state.n_rejected is not None and state.n_consecutive is not None
        assert core.gate is not None
        # per-env covariance: P⁻ = Φ P Φᵀ + Q_d, then the Joseph update behind the gate
        m = core.model
        P_prior = kalman.predict_covariance(state.P, m.Phi[sel], m.Qd[sel])
        taken = np.ones(2) if core.nu_mask is None else core.nu_mask[sel]
        taken = np.broadcast_to(taken, nu.shape)
        threshold = core.gate[sel]
        max_run = core.scenario.filter_options.gate_max_consecutive
        if max_run is not None:
            # after max_run rejections in a row the update is taken whatever its NIS
            threshold = np.where(state.n_consecutive >= max_run, np.inf, threshold)
        g = kalman.gated_update(x_prior, P_prior, nu, m.H[sel], m.R, taken, threshold)
        x_post, nis, rejected = g.x, g.nis, g.rejected
        state.P[:] = g.P
        state.n_rejected[:] += rejected
        state.n_consecutive[:] = np.where(rejected, state.n_consecutive + 1, 0)
    state.x[:] = x_next
    state.x_hat[:] = x_post
    np.add(state.k, 1, out=state.k)
    return state, StepResult(y=y, innovation=nu, nis=nis, rejected=rejected, outlier=outlier)


def _truth_extras(
    core: ScenarioCore,
    state: BatchState,
    sel: int | NDArray[np.int64],
    row: int | NDArray[np.int64],
) -> tuple[Array | None, Array | None, NDArray[np.bool_] | None]:
    """What the truth adds to [x⁺; y] beyond the linear step: (Δx, Δy, outlier) or Nones.

    Model mismatch adds its deterministic input (:mod:`dg_env.mismatch`) to both; GNSS faults
    add −(b + s) to y2 (:class:`GnssFaults`, which advances b in ``state``).
    """
    dx = dy = outlier = None
    if core.truth_offset is not None:
        offset = _at(core.truth_offset, sel)
        dx, dy = offset[..., :N_STATES], offset[..., N_STATES:]
    if core.faults is not None and state.gnss_error is not None:
        fault_dy, outlier = _gnss_faults(core.faults, state, row)
        dy = fault_dy if dy is None else dy + fault_dy
    return dx, dy, outlier


def _gnss_faults(
    faults: GnssFaults, state: BatchState, row: int | NDArray[np.int64]
) -> tuple[Array, NDArray[np.bool_]]:
    # the step's two fault normals of each env (its current block: row k mod B in step, else
    # the flat row i·B + k_i mod B)
    assert state.gnss_error is not None and state.fault_noise is not None
    w = state.fault_noise[:, row] if isinstance(row, int) else _at(_flat(state.fault_noise), row)
    # b_{k+1} = a b_k + σ_m √(1 − a²) w₀
    b = faults.a * state.gnss_error + faults.q * w[:, 0]
    state.gnss_error[:] = b
    # s = A sign(w₁) where |w₁| > c (probability p)
    outlier = np.abs(w[:, 1]) > faults.outlier_c
    spike = np.where(outlier, np.copysign(faults.outlier_mps, w[:, 1]), 0.0)
    # y2 = δV_N − V_E γ − δV^GNSS, with b and s part of δV^GNSS: Δy = (0, −(b + s))
    dy = np.zeros((len(b), 2))
    dy[:, 1] = -(b + spike)
    return dy, outlier


def observe(
    core: ScenarioCore, state: BatchState, rows: NDArray[np.int64] | None = None
) -> NDArray[np.float32]:
    """Observations (N, 25) float32: scaled estimates, then log σ and context at step k.

    With ``rows``, only those envs' observations (len(rows), 25).
    """
    k = state.k if rows is None else state.k[rows]
    x_hat = state.x_hat if rows is None else state.x_hat[rows]
    # one env: index its row (cheaper than a gather of one)
    at_k = int(k[0]) if len(k) == 1 else k
    obs = np.empty((len(k), OBS_DIM), dtype=np.float32)
    # scaled and clipped in float64 (contiguous, fast), then cast into the float32 rows
    est = x_hat * OBS_STATE_SCALE
    obs[:, :9] = np.minimum(np.maximum(est, -ESTIMATE_BOUND, out=est), ESTIMATE_BOUND, out=est)
    obs[:, 9:] = _at(core.static_obs, at_k)
    if state.P is not None:
        # log10 σ from each env's own P (a gate makes it data-dependent)
        P = state.P if rows is None else state.P[rows]
        obs[:, 9:18] = np.log10(np.sqrt(np.einsum("nii->ni", P)) * OBS_STATE_SCALE)
    if state.episode is not None:
        # each env's own V_N, V_E, φ, sin ψ, cos ψ (a randomized straight run)
        context = state.episode.context
        obs[:, 18:23] = context if rows is None else context[rows]
    return obs


def filter_sigma(core: ScenarioCore, state: BatchState) -> Array:
    """(N, 9) the filter's posterior σ of each env: √diag of its own P, or the shared one."""
    if state.P is None:
        return _at(core.cov.sigma_post, state.k)
    return np.sqrt(np.einsum("nii->ni", state.P))


class RewardTerms(NamedTuple):
    """Terms of r = −[(γ/γ_ref)² + w_β (β/β_ref)² + w_u ‖a‖²] (positive costs): each (N,), or
    a Python float for one env (:func:`cost_terms`)."""

    heading: Any
    tilt: Any
    action: Any
    reward: Any


def reward_terms(core: ScenarioCore, x: Array, action: Array) -> RewardTerms:
    """The quadratic cost on the true errors ``x`` (N, 9) and clipped actions (N, 3)."""
    a = action
    return cost_terms(core, x[:, S.BETA], x[:, S.GAMMA], a[:, 0], a[:, 1], a[:, 2])


def cost_terms(core: ScenarioCore, beta: Any, gamma: Any, a0: Any, a1: Any, a2: Any) -> RewardTerms:
    """The cost's terms from the true β, γ [rad] and the clipped action's three entries.

    The arguments are (N,) arrays (a batch) or Python floats (one env) alike: the same IEEE
    arithmetic either way, so a single env gets the bits of a batch of one, without numpy's
    cost of about 0.4 µs an operation on one-element arrays.
    """
    # w_β (β/β_ref)², (γ/γ_ref)², w_u ‖a‖², column by column (numpy reduces a 2- or 3-long
    # last axis several times slower than it adds columns)
    w_tilt, w_heading, w_action = core.cost_weights
    tilt = w_tilt * (beta * beta)
    heading = w_heading * (gamma * gamma)
    act = w_action * (a0 * a0 + a1 * a1 + a2 * a2)
    return RewardTerms(heading, tilt, act, -(heading + tilt + act))


def diverged(core: ScenarioCore, x: Array) -> NDArray[np.bool_]:
    """(N,) True where the true |γ| or |β| exceeds the scenario's divergence limit."""
    result: NDArray[np.bool_] = beyond_limit(core, x[:, S.BETA], x[:, S.GAMMA])
    return result


def beyond_limit(core: ScenarioCore, beta: Any, gamma: Any) -> Any:
    """|β| or |γ| past the divergence limit, for (N,) arrays or Python floats (as cost_terms)."""
    limit = core.divergence_limit
    return (abs(beta) > limit) | (abs(gamma) > limit)
