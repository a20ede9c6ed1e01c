"""The exact expected cost of an unclipped linear law a_k = −G_k x̂_k, from the closed loop's
moments (:func:`expected_cost`: no sampling, no linearization), and the same law simulated
episode by episode on the env's seeds (:func:`per_episode_costs`: a control variate).

The LQG gains are ``dg_env.task.riccati.lqg_solution(scenario).K`` (action units); the paper's
SI gains ``dg_env.agents.fixed_gain.PAPER_GAINS_PER_S`` convert with :func:`law_gains_from_si`.

Derivation: ``docs/optimum.md``, "The exact cost of a linear law".
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from gymnasium.utils import seeding
from numpy.typing import ArrayLike, NDArray

from dg_env.params import Scenario
from dg_env.physics.mismatch import truth_model
from dg_env.physics.model import N_CONTROLS, N_STATES
from dg_env.sim.plan import compile_scenario
from dg_env.sim.step import reset_batch, step_batch
from dg_env.task.cost import cost_matrices, reward_terms

Array = NDArray[np.float64]
N_JOINT = 2 * N_STATES
"""Entries of the joint vector z = [x; x̂]: the truth's 9 states, then the filter's 9."""


class ExpectedCost(NamedTuple):
    """The exact expected cost of a linear law, step by step, and the moments behind it."""

    total: float
    """E[Σ_k cost_k] = −E[return] over the T steps (without the divergence termination)."""
    state_cost: Array
    """(T,) E[x_{k+1}ᵀ Q x_{k+1}] of step k."""
    action_cost: Array
    """(T,) E[a_kᵀ R a_k] of step k."""
    mean: Array
    """(T + 1, 18) E[z_k], z = [x; x̂] [SI], k = 0 … T."""
    covariance: Array
    """(T + 1, 18, 18) Cov[z_k]."""


def linearity_error(scenario: Scenario) -> str | None:
    """Why the scenario's closed loop under a linear law is not linear (an innovation gate, GNSS
    faults, randomization), or None if it is."""
    reasons = [
        why
        for bad, why in (
            (scenario.filter_options.gating, "an innovation gate (filter.gate_probability)"),
            (scenario.gnss.has_faults, "GNSS faults (gnss.markov_*/outlier_*)"),
            (scenario.randomize.is_set, "randomization (a randomize section)"),
        )
        if bad
    ]
    if not reasons:
        return None
    return (
        f"scenario {scenario.name!r} is not linear: it has {', '.join(reasons)}; the exact "
        "expected cost of a linear law exists only without these"
    )


def law_gains_from_si(G_si: ArrayLike, u_max: ArrayLike) -> Array:
    """Gains in action units, G = diag(u_max)⁻¹ G_si (..., 3, 9), for a law u = −G_si x̂ with u
    in [rad/s, rad/s, m/s²], x̂ in SI, and ``u_max`` (3,) the correction limits
    (``compile_scenario(s).u_max``).

    Examples
    --------
    The paper's ω_x^k = k1 β̂ with k1 = −0.2 1/s and ω_x,max = 1 deg/s:

    >>> from dg_env.params import DEG
    >>> G_si = np.zeros((3, 9))
    >>> G_si[0, 0] = 0.2
    >>> G = law_gains_from_si(G_si, [DEG, DEG, 0.1])
    >>> round(float(G[0, 0] * DEG), 12)  # a_x per radian of β̂, times 1 deg
    0.2
    """
    # a = u / u_max = −diag(u_max)⁻¹ G_si x̂
    return np.asarray(G_si, dtype=float) / np.asarray(u_max, dtype=float)[:, None]


def law_gains(scenario: Scenario, gains: ArrayLike) -> Array:
    """(T, 3, 9) gains, one per step, from ``gains`` (T, 3, 9) or (3, 9) (held at every step);
    a ValueError naming the shape if it is neither, or if they are not finite."""
    T = scenario.n_steps
    G = np.asarray(gains, dtype=float)
    if G.shape not in ((N_CONTROLS, N_STATES), (T, N_CONTROLS, N_STATES)):
        raise ValueError(
            f"gains must have shape ({T}, {N_CONTROLS}, {N_STATES}) or "
            f"({N_CONTROLS}, {N_STATES}) for scenario {scenario.name!r}, got {G.shape}"
        )
    if not np.isfinite(G).all():
        raise ValueError("gains must be finite")
    return np.broadcast_to(G, (T, N_CONTROLS, N_STATES))


class LinearLoop(NamedTuple):
    """A linear truth and its filter, step by step: all the closed loop of a linear law needs.

    Matrices have a leading step axis of T (or 1 where they do not change); the truth's step is
    x_{k+1} = Φt x_k + Γt u_k + w_k (+ dx_k), y_{k+1} = Ht x_{k+1} + v_{k+1} (+ dy_k), the
    filter's x̂_{k+1} = x̂⁻ + K_k (y_{k+1} − H x̂⁻), x̂⁻ = Φ x̂_k + Γ u_k, u_k = diag(u_max) a_k.
    """

    truth_Phi: Array
    truth_Gamma: Array
    truth_Qd: Array
    """Cov[w_k]."""
    truth_H: Array
    truth_R: Array
    """Cov[v_{k+1}]."""
    Phi: Array
    Gamma: Array
    H: Array
    K: Array
    """(T, 9, 2) the filter's gains (zero columns for measurements not taken)."""
    offset: Array | None
    """(T, 11) the truth's known input [dx_k; dy_k], or None."""
    u_max: Array
    """(3,) action ±1 ↦ ±u_max."""
    truth_mean: Array
    """(9,) E[x_0]."""
    truth_std: Array
    """(9,) the standard deviations of the independent entries of x_0."""
    x0_filter: Array
    """(9,) x̂_0."""


def scenario_loop(scenario: Scenario) -> LinearLoop:
    """The :class:`LinearLoop` of a linear scenario (:func:`linearity_error` None): the
    compiled filter, its shared gains, and :func:`dg_env.physics.mismatch.truth_model`."""
    compiled = compile_scenario(scenario)
    filt, truth = compiled.model, truth_model(scenario)
    tm, law = truth.model, compiled.law
    return LinearLoop(
        truth_Phi=tm.Phi,
        truth_Gamma=tm.Gamma,
        truth_Qd=tm.Qd,
        truth_H=tm.H,
        truth_R=tm.R,
        Phi=filt.Phi,
        Gamma=filt.Gamma,
        H=filt.H,
        K=compiled.cov.K,
        offset=truth.offset,
        u_max=compiled.u_max,
        truth_mean=law.truth_mean,
        truth_std=law.truth_std,
        x0_filter=law.x0_filter,
    )


class _ClosedLoop(NamedTuple):
    # z_{k+1} = A_k z_k + c_k + noise of covariance W_k, for all k at once
    A: Array
    """(T, 18, 18)"""
    W: Array
    """(T, 18, 18)"""
    c: Array
    """(T, 18)"""


def _closed_loop(loop: LinearLoop, G: Array) -> _ClosedLoop:
    # the closed loop's matrices, for every step at once (docs/optimum.md, "The exact cost of
    # a linear law")
    T, n = len(G), N_STATES
    K = loop.K
    # u_k = diag(u_max) a_k = −G^u_k x̂_k
    Gu = loop.u_max[:, None] * G
    # x_{k+1} = Φt x_k − Γt G^u x̂_k + w_k (+ dx_k)
    truth_xhat = -loop.truth_Gamma @ Gu
    # x̂⁻ = (Φ − Γ G^u) x̂_k
    prior = loop.Phi - loop.Gamma @ Gu
    # x̂_{k+1} = (I − K H) x̂⁻ + K y,  y = Ht (x_{k+1} − dx_k) + v + dy_k
    KHt = K @ loop.truth_H
    A = np.empty((T, 2 * n, 2 * n))
    A[:, :n, :n] = loop.truth_Phi
    A[:, :n, n:] = truth_xhat
    A[:, n:, :n] = KHt @ loop.truth_Phi
    A[:, n:, n:] = (np.eye(n) - K @ loop.H) @ prior + KHt @ truth_xhat
    # noise [w; K Ht w + K v]: W = M Qd_t Mᵀ + [0; K] R_t [0; K]ᵀ, with M = [I; K Ht]
    M = np.concatenate([np.broadcast_to(np.eye(n), (T, n, n)), KHt], axis=1)
    W = M @ loop.truth_Qd @ M.transpose(0, 2, 1)
    W[:, n:, n:] += K @ loop.truth_R @ K.transpose(0, 2, 1)
    c = np.zeros((T, 2 * n))
    if loop.offset is not None:
        # the truth's known input: dx_k on x_{k+1}, dy_k on y (so K dy_k on x̂_{k+1})
        dx, dy = loop.offset[:, :n], loop.offset[:, n:]
        c[:, :n] = dx
        c[:, n:] = np.einsum("tij,tj->ti", K, dy)
    return _ClosedLoop(A=A, W=W, c=c)


def loop_cost(loop: LinearLoop, G: Array, Q: Array, R: Array) -> ExpectedCost:
    """The exact :class:`ExpectedCost` of the unclipped law a_k = −G_k x̂_k, G (T, 3, 9), on
    ``loop`` with the cost x_{k+1}ᵀ Q x_{k+1} + a_kᵀ R a_k per step: the moments of
    z = [x; x̂] propagated step by step (:func:`expected_cost` on a scenario's loop)."""
    T, n = len(G), N_STATES
    A, W, c = _closed_loop(loop, G)
    m = np.empty((T + 1, 2 * n))
    S = np.empty((T + 1, 2 * n, 2 * n))
    # m_0 = [μ0; x̂0], Σ0 = blkdiag(diag σ0², 0)
    m[0, :n], m[0, n:] = loop.truth_mean, loop.x0_filter
    S[0] = 0.0
    S[0, :n, :n] = np.diag(loop.truth_std**2)
    for k in range(T):
        # m_{k+1} = A m_k + c_k
        m[k + 1] = A[k] @ m[k] + c[k]
        # Σ_{k+1} = A Σ_k Aᵀ + W_k, symmetrized against rounding
        Sk = A[k] @ S[k] @ A[k].T + W[k]
        S[k + 1] = 0.5 * (Sk + Sk.T)
    # E[z zᵀ] = Σ + m mᵀ
    second = S + m[:, :, None] * m[:, None, :]
    # tr(Q E[x_{k+1} x_{k+1}ᵀ])
    state_cost = np.einsum("ij,tji->t", Q, second[1:, :n, :n])
    # tr(G_kᵀ R G_k E[x̂_k x̂_kᵀ])
    action_weight = np.einsum("tai,ab,tbj->tij", G, R, G)
    action_cost = np.einsum("tij,tji->t", action_weight, second[:-1, n:, n:])
    return ExpectedCost(
        total=float(state_cost.sum() + action_cost.sum()),
        state_cost=state_cost,
        action_cost=action_cost,
        mean=m,
        covariance=S,
    )


def expected_cost(scenario: Scenario, gains: ArrayLike) -> ExpectedCost:
    r"""The exact E[Σ cost] of the unclipped law a_k = −G_k x̂_k over all T steps (no divergence
    termination) on a linear scenario; time-varying trajectories, GNSS outages and a mismatched
    truth are exact.

    Parameters
    ----------
    scenario : Scenario
        Without an innovation gate, GNSS faults or randomization.
    gains : ndarray, shape (T, 3, 9) or (3, 9)
        G_k in action units per SI state (a (3, 9) gain is held at every step).

    Returns
    -------
    ExpectedCost
        The total, the state and action costs of each step, and the moments of z = [x; x̂].

    Raises
    ------
    ValueError
        If the scenario is not linear (:func:`linearity_error`), or the gains are not finite
        or have the wrong shape.

    Derivation: ``docs/optimum.md``, "The exact cost of a linear law".

    Examples
    --------
    >>> from dg_env.scenarios import load_scenario
    >>> zero = expected_cost(load_scenario("nominal"), np.zeros((3, 9)))
    >>> zero.state_cost.shape, bool(zero.action_cost.any())
    ((300,), False)
    """
    why = linearity_error(scenario)
    if why is not None:
        raise ValueError(why)
    G = law_gains(scenario, gains)
    Q, R = cost_matrices(scenario.reward)
    return loop_cost(scenario_loop(scenario), G, Q, R)


def episode_generators(seed: int, episodes: int) -> list[np.random.Generator]:
    """The generators of a vector env's sub-envs 0 … episodes − 1 after ``reset(seed=seed)``:
    ``gymnasium.utils.seeding.np_random(seed + i)``, as
    :class:`dg_env.envs.vector.DirectionalGyroVectorEnv` makes them."""
    return [seeding.np_random(int(seed) + i)[0] for i in range(episodes)]


def per_episode_costs(
    scenario: Scenario, gains: ArrayLike, episodes: int, seed: int
) -> NDArray[np.float64]:
    """(episodes,) the env's cost Σ_k cost_k of each episode of the unclipped law a_k = −G_k x̂_k
    (``gains`` as for :func:`expected_cost`), divergence termination ignored.

    Run by :func:`dg_env.sim.step.step_batch`; episode i draws from
    :func:`episode_generators` ``(seed, episodes)[i]``, so it has the initial state and noise of
    the vector env's sub-env i after ``reset(seed=seed)`` (common random numbers). On a linear
    scenario the mean is :func:`expected_cost`'s total; any scenario runs.

    Raises
    ------
    ValueError
        If ``episodes`` < 1, or the gains are not finite or have the wrong shape.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    G = law_gains(scenario, gains)
    compiled = compile_scenario(scenario)
    state = reset_batch(compiled, episode_generators(seed, episodes))
    total = np.zeros(episodes)
    for k in range(scenario.n_steps):
        # a_k = −G_k x̂_k, unclipped; u_k = a_k ∘ u_max
        a = -state.x_hat @ G[k].T
        state, _ = step_batch(compiled, state, a * compiled.u_max)
        # cost_k = x_{k+1}ᵀ Q x_{k+1} + a_kᵀ R a_k = −r_k
        total -= reward_terms(compiled.cost, state.x, a).reward
    return total
