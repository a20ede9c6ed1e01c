"""The exact expected cost of a weave plan, and the plan that minimizes it.

A plan is the weave env's fourth action as a function of the step, a_4,k ∈ [−1, 1] (the heading
rate a_4,k · r_max off the route). On a weave scenario whose episodes share one route and one
model (:func:`fixed_episode_error` None: ``weave-heading-1deg``, ``weave-heading-179deg``), a
plan fixes everything but the noise: the heading, hence V_N, V_E and each step's Φ_k, Γ_k, H_k
(:func:`dg_env.sim.weave_route.steer`); the filter's covariance and gains K_k, which depend on
the model and not on the data; and the cross-track distance, hence the route cost. Truth and
filter then form a linear time-varying Gaussian system (:class:`~dg_env.analysis.moments.
LinearLoop`), and the expected cost of any linear torque law a_k = −G_k x̂_k along the plan is
exact by moment propagation (:func:`~dg_env.analysis.moments.loop_cost`), the route cost added.
The torque law by default is time-varying LQG along it (:func:`plan_gains`: the Riccati gains
on the plan's Φ_k, Γ_k), the best for the plan where the filter is exact (the separation
principle). The steering laws of
:mod:`dg_env.agents.weave_agents` (periodic, σ_γ heuristic) are plans too: their rate depends on
the heading offset, the cross-track distance and σ_γ, none of which depends on the noise
(:func:`recorded_plan`).

:func:`optimize_plan` minimizes the exact cost over plans that hold the rate for blocks of steps,
from a starting plan, by L-BFGS-B on the box [−1, 1]. Derivation: ``docs/optimum.md``, "The
exact cost of a weave plan".
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dg_env.analysis.moments import (
    ExpectedCost,
    LinearLoop,
    episode_generators,
    law_gains,
    loop_cost,
)
from dg_env.analysis.rollout import Predictor
from dg_env.analysis.score import WEAVE_PLANS, weave_row
from dg_env.filter import covariance_loop
from dg_env.params import Scenario
from dg_env.physics.model import N_CONTROLS, N_MEASUREMENTS, N_STATES, StateIndex
from dg_env.sim import weave_route
from dg_env.sim.filter_step import measurements_taken
from dg_env.sim.plan import compile_scenario
from dg_env.sim.step import reset_batch, step_batch
from dg_env.task.cost import cost_matrices
from dg_env.task.riccati import riccati_recursion

Array = NDArray[np.float64]
_X_U = N_STATES + N_CONTROLS


def fixed_episode_error(scenario: Scenario) -> str | None:
    """Why the episodes of a weave scenario do not all share one route and one model (a drawn
    latitude, heading, speed, level, limit, outage, stop or turn), or None if they do."""
    rz = scenario.randomize
    if not scenario.weave.is_set:
        return f"scenario {scenario.name!r} has no weave section"
    tr = rz.trajectory
    # a range that is set, or a probability above 0
    drawn = [
        f"randomize.{name}"
        for name, value in (
            ("latitude_rad", rz.latitude_rad),
            ("heading_rad", rz.heading_rad),
            ("speed_mps", rz.speed_mps),
            ("drift_scale", rz.drift_scale),
            ("noise_scale", rz.noise_scale),
            ("control_limit_scale", rz.control_limit_scale),
            ("mismatch_probability", rz.mismatch_probability),
            ("stop_probability", rz.stop_probability),
            ("heading_axis_probability", rz.heading_axis_probability),
            ("outage_probability", rz.outage_probability),
            ("trajectory.turn_probability", tr.turn_probability),
            ("trajectory.speed_probability", tr.speed_probability),
            ("trajectory.stop_probability", tr.stop_probability),
        )
        if value is not None and value != 0.0
    ]
    if not drawn:
        return None
    return (
        f"scenario {scenario.name!r} draws its episodes' route or model ({', '.join(drawn)}): "
        "one plan's exact cost is an episode's, given its draw (plan_loop's seed)"
    )


class PlanLoop(NamedTuple):
    """A plan's linear closed loop and what the plan alone decides."""

    loop: LinearLoop
    """The truth's and the filter's matrices along the plan."""
    actions: NDArray[np.float32]
    """(T,) the plan: the fourth action of each step, as the env reads it."""
    route_cost: Array
    """(T,) w_route (e_{k+1} / e_ref)² of each step."""
    heading_offset: Array
    """(T + 1,) δψ_k [rad]."""
    cross_track: Array
    """(T + 1,) e_k [m]."""
    sigma_gamma: Array
    """(T + 1,) the filter's posterior σ_γ [rad] at each step."""


def plan_actions(scenario: Scenario, actions: ArrayLike) -> NDArray[np.float32]:
    """The plan as the env reads it: float32 (T,), finite, in [−1, 1]; a ValueError naming
    the shape or the value otherwise."""
    a = np.asarray(actions)
    T = scenario.n_steps
    if a.shape != (T,):
        raise ValueError(f"a plan of scenario {scenario.name!r} has shape ({T},), got {a.shape}")
    if a.dtype.kind not in "iuf" or not np.all(np.isfinite(a)):
        raise ValueError("a plan's actions must be finite real numbers")
    if np.any(np.abs(a) > 1.0):
        raise ValueError(f"a plan's actions must lie in [-1, 1], got {float(np.abs(a).max())}")
    return a.astype(np.float32)


def plan_loop(scenario: Scenario, actions: ArrayLike, seed: int = 0) -> PlanLoop:
    """The :class:`PlanLoop` of the plan ``actions`` (T,) on the weave scenario's episode of
    ``seed`` (every episode's, where :func:`fixed_episode_error` is None), made by the env's
    own step: :func:`dg_env.sim.weave_route.steer`, then :func:`dg_env.sim.step.step_batch`
    (whose per-env matrices are then the step's), and the filter's gains of that step by
    :func:`dg_env.filter.covariance_loop.covariance_step` on the covariance before it.

    Raises
    ------
    ValueError
        If the scenario has no weave section, or the plan is not (T,) in [−1, 1]
        (:func:`plan_actions`).
    """
    weave_route.check_scenario(scenario)
    plan = plan_actions(scenario, actions)
    compiled = compile_scenario(scenario)
    state = reset_batch(compiled, episode_generators(seed, 1))
    ws = weave_route.new_state(scenario, 1)
    weave_route.reset_rows(compiled, state, ws, np.array([0]))
    em, P = state.episode, state.P
    assert em is not None and P is not None
    T, n, p = scenario.n_steps, N_STATES, N_MEASUREMENTS
    r_max = scenario.weave.heading_rate_limit_rad
    assert r_max is not None
    Phi, Gamma, Qd = np.empty((T, n, n)), np.empty((T, n, N_CONTROLS)), np.empty((T, n, n))
    H, R, K = np.empty((T, p, n)), np.empty((T, p, p)), np.empty((T, n, p))
    route = np.empty(T)
    offset, cross, sigma = np.zeros(T + 1), np.zeros(T + 1), np.empty(T + 1)
    sigma[0] = np.sqrt(P[0, StateIndex.GAMMA, StateIndex.GAMMA])
    u = np.zeros((1, N_CONTROLS))
    gain, s_inv = np.empty((1, n, p)), np.empty((1, p, p))
    for k in range(T):
        # the env's order: steer (the rate as the env reads a float32 action), then the step
        weave_route.steer(compiled, state, ws, np.array([float(plan[k]) * r_max]))
        route[k] = weave_route.route_cost(scenario, ws)[0]
        offset[k + 1], cross[k + 1] = ws.heading_offset[0], ws.cross_track[0]
        taken = measurements_taken(compiled, state, state.k)
        P_before = P.copy()
        step_batch(compiled, state, u)
        # step k's matrices (truth and filter share Φ, Γ, H: docs/model.md)
        step_map = em.truth_map[0]
        Phi[k], Gamma[k] = step_map[:n, :n], step_map[:n, n:_X_U]
        L = step_map[:n, _X_U : _X_U + n]
        Qd[k] = L @ L.T
        R[k] = np.diag(np.diag(step_map[n:, _X_U + n :]) ** 2)
        H[k] = em.H[0]
        rows = np.ones((1, p)) if taken is None else np.broadcast_to(taken, (1, p)).copy()
        covariance_loop.covariance_step(P_before, em.Phi, em.Qd, em.H, em.R, rows, gain, s_inv)
        # ν enters the update times the taken mask
        K[k] = gain[0] * rows[0]
        sigma[k + 1] = np.sqrt(P[0, StateIndex.GAMMA, StateIndex.GAMMA])
    loop = LinearLoop(
        truth_Phi=Phi,
        truth_Gamma=Gamma,
        truth_Qd=Qd,
        truth_H=H,
        truth_R=R,
        Phi=Phi,
        Gamma=Gamma,
        H=H,
        K=K,
        offset=None,
        u_max=em.u_max[0].copy(),
        truth_mean=em.truth_mean[0].copy(),
        truth_std=em.truth_std[0].copy(),
        x0_filter=compiled.law.x0_filter,
    )
    return PlanLoop(loop, plan, route, offset, cross, sigma)


def _riccati(scenario: Scenario, pl: PlanLoop):  # type: ignore[no-untyped-def]
    # the env's LQ problem on the plan's Φ_k and B_k = Γ_k diag(u_max)
    Q, R = cost_matrices(scenario.reward)
    return riccati_recursion(pl.loop.Phi, pl.loop.Gamma * pl.loop.u_max, Q, R)


def plan_gains(scenario: Scenario, pl: PlanLoop) -> Array:
    """(T, 3, 9) time-varying LQG along the plan: the Riccati gains of the env's cost on the
    plan's Φ_k and B_k = Γ_k diag(u_max) (a_k = −G_k x̂_k, unclipped). The best linear law for
    the plan where the filter is exact (the separation principle); on the bundled weave
    scenarios, whose truth has the paper's fixed errors, its cost is lqg's gains' to 1e-9."""
    return _riccati(scenario, pl).K


def estimate_weight(scenario: Scenario, plan: ArrayLike, other: ArrayLike) -> float:
    """max_k |E[x̂_kᵀ (S_k − S'_k) x̂_k]| along ``plan`` (time-varying LQG), with S_k and S'_k
    the Riccati value matrices along ``plan`` and ``other``: how much the part of the cost to
    go that depends on the estimate, x̂_kᵀ S_k x̂_k, changes between the two plans (the rest of
    it depends on the plan alone). ``docs/optimum.md``, "Closed loop against open loop"."""
    pl, po = plan_loop(scenario, plan), plan_loop(scenario, other)
    S, S_other = _riccati(scenario, pl).P, _riccati(scenario, po).P
    moments_along = plan_cost(scenario, pl.actions).corrections
    n = N_STATES
    m, C = moments_along.mean[:, n:], moments_along.covariance[:, n:, n:]
    # E[x̂ x̂ᵀ] = Σ_x̂ + m mᵀ
    second = C + m[:, :, None] * m[:, None, :]
    return float(np.abs(np.einsum("kij,kji->k", S - S_other, second)).max())


class PlanCost(NamedTuple):
    """The exact expected episode cost of a plan and a torque law."""

    total: float
    """E[Σ_k cost_k], route cost included (= −E[return], no divergence termination)."""
    route: float
    """Σ_k w_route (e_{k+1} / e_ref)²: the plan's alone (not random)."""
    corrections: ExpectedCost
    """The state and action costs of the torque law along the plan, with their moments."""
    plan: PlanLoop


def plan_cost(
    scenario: Scenario, actions: ArrayLike, gains: ArrayLike | None = None, seed: int = 0
) -> PlanCost:
    """The exact expected cost of the plan ``actions`` (T,) with the unclipped torque law
    a_k = −G_k x̂_k, ``gains`` (T, 3, 9) or (3, 9) in action units (default: :func:`plan_gains`,
    the best for the plan), on the episode of ``seed`` (:func:`plan_loop`).

    Raises
    ------
    ValueError
        As :func:`plan_loop`; if the gains are not finite or of the wrong shape.
    """
    pl = plan_loop(scenario, actions, seed)
    G = plan_gains(scenario, pl) if gains is None else law_gains(scenario, gains)
    Q, R = cost_matrices(scenario.reward)
    corrections = loop_cost(pl.loop, G, Q, R)
    route = float(pl.route_cost.sum())
    return PlanCost(corrections.total + route, route, corrections, pl)


def recorded_plan(agent: Predictor, scenario: Scenario, seed: int = 0) -> NDArray[np.float32]:
    """(T,) the fourth action ``agent`` takes at each step of the weave env's episode of
    ``seed``: the plan of a steering law whose rate does not depend on the noise (the periodic
    weave, the σ_γ heuristic), run to the end whatever the episode's termination."""
    from dg_env.envs.weave import WeaveEnv

    env = WeaveEnv(scenario)
    obs, _ = env.reset(seed=seed)
    plan = np.empty(scenario.n_steps, dtype=np.float32)
    for k in range(scenario.n_steps):
        action, _ = agent.predict(obs, deterministic=True)
        plan[k] = np.clip(np.asarray(action, dtype=np.float32).reshape(-1)[-1], -1.0, 1.0)
        obs, _, terminated, _, _ = env.step(action)
        if terminated:
            raise ValueError(
                f"episode {seed} of {scenario.name!r} ended at step {k + 1} under "
                f"{getattr(agent, 'name', agent)!r}: its plan is not defined past it"
            )
    env.close()
    return plan


def offset_plan(scenario: Scenario, knots: ArrayLike, spacing: int) -> NDArray[np.float32]:
    """(T,) the plan that steers toward the heading offset δψ*(t), linear between ``knots``
    [rad] at steps 0, ``spacing``, 2 ``spacing``, … (held after the last): at each step the
    rate that reaches δψ*(t_{k+1}) from δψ_k, clipped to the limit (the rule of
    :class:`dg_env.agents.weave_agents.Steering`)."""
    T = scenario.n_steps
    r_max = scenario.weave.heading_rate_limit_rad
    assert r_max is not None
    h = scenario.episode.dt_s
    knots = np.asarray(knots, dtype=float)
    target = np.interp(np.arange(1, T + 1), spacing * np.arange(len(knots)), knots)
    plan = np.empty(T, dtype=np.float32)
    offset = 0.0
    for k in range(T):
        plan[k] = np.clip((target[k] - offset) / (h * r_max), -1.0, 1.0)
        # δψ_{k+1} = δψ_k + r h, the rate as the env reads the float32 action
        offset += float(plan[k]) * r_max * h
    return plan


class OptimizedPlan(NamedTuple):
    """:func:`optimize_plan`'s result."""

    actions: NDArray[np.float32]
    """(T,) the plan."""
    knots: Array
    """The optimized heading offsets δψ* [rad] (:func:`offset_plan`)."""
    cost: float
    """Its exact expected cost with time-varying LQG along it."""
    start_cost: float
    """The starting plan's exact cost, as knots."""
    evaluations: int
    seconds: float
    iterations: int
    """L-BFGS-B's iterations."""
    message: str
    """Why it stopped (scipy's message: the iteration limit, or convergence)."""
    trace: list[float]
    """The exact cost after each iteration."""


MAX_OFFSET_RAD = 0.5 * np.pi
"""The knots' bound: the weave stays within ±90° of the route."""


def optimize_plan(
    scenario: Scenario,
    start: ArrayLike,
    spacing: int = 5,
    max_iterations: int = 200,
    seed: int = 0,
    callback: Callable[[int, float], None] | None = None,
) -> OptimizedPlan:
    """The plan that minimizes :func:`plan_cost` (time-varying LQG along it) over the plans of
    :func:`offset_plan` with knots every ``spacing`` steps, from the plan ``start`` (T,) (its
    heading offsets at the knots), or ``start`` itself where that costs less: L-BFGS-B on
    |δψ*| ≤ :data:`MAX_OFFSET_RAD` with forward-difference gradients (scipy);
    ``callback(iteration, cost)`` after each iteration.

    A local optimum: the cost is not convex in the plan (the information a weave buys depends
    on the whole heading history).
    """
    from scipy.optimize import minimize

    T = scenario.n_steps
    if not 1 <= spacing <= T:
        raise ValueError(f"spacing must be in 1..{T}, got {spacing}")
    start_plan = plan_actions(scenario, start)
    start_offsets = plan_loop(scenario, start_plan, seed).heading_offset
    x0 = np.clip(start_offsets[::spacing], -MAX_OFFSET_RAD, MAX_OFFSET_RAD)
    count = [0]
    t0 = time.perf_counter()

    def cost(knots: Array) -> float:
        count[0] += 1
        return plan_cost(scenario, offset_plan(scenario, knots, spacing), seed=seed).total

    start_cost = cost(x0)
    trace: list[float] = []

    def report(knots: Array) -> None:
        # the cost at the iterate (scipy evaluated it last, before its gradient's steps)
        trace.append(plan_cost(scenario, offset_plan(scenario, knots, spacing), seed=seed).total)
        if callback is not None:
            callback(len(trace), trace[-1])

    result = minimize(
        cost,
        x0,
        method="L-BFGS-B",
        bounds=[(-MAX_OFFSET_RAD, MAX_OFFSET_RAD)] * len(x0),
        options={"maxiter": max_iterations, "eps": 1e-5},
        callback=report,
    )
    best = offset_plan(scenario, result.x, spacing)
    final = plan_cost(scenario, best, seed=seed).total
    given = plan_cost(scenario, start_plan, seed=seed).total
    if given < final:
        # the start itself is a plan too: never return a worse one
        best, final = start_plan, given
    seconds = time.perf_counter() - t0
    return OptimizedPlan(
        best,
        result.x,
        final,
        start_cost,
        count[0],
        seconds,
        int(result.nit),
        str(result.message),
        trace,
    )


def shipped_plan(scenario: Scenario, path: Path = WEAVE_PLANS) -> NDArray[np.float32]:
    """(T,) the planned weave of ``scenario`` from the committed table
    (:func:`dg_env.analysis.score.weave_row`: schema, digest and fingerprint checked); a
    KeyError if it has none, a ValueError naming the file and the field if its plan is not the
    scenario's (T,) in [−1, 1]."""
    row = weave_row(scenario, path)
    try:
        return plan_actions(scenario, np.asarray(row.get("actions"), dtype=float))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"weave plans {path}: scenarios.{scenario.name}.actions: {exc}") from exc
