"""Episodes of an agent on the native vector env, recorded for evaluation; the paper's loop.

:func:`rollout` runs N seeded episodes of one agent (SB3's ``predict``) as one batch and keeps
each step's reward, true heading error and saturation: every agent given the same seed runs the
same episodes (sub-env i gets seed + i and draws from its own stream), so differences between
agents are paired. :func:`closed_loop` runs a feedback law on the physical corrections with
every true state recorded (the paper reproduction's loop).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray

from dg_env.envs.vector import DirectionalGyroVectorEnv
from dg_env.params import Scenario
from dg_env.scenarios import load_scenario
from dg_env.sim.memory import state_bytes_per_env
from dg_env.sim.plan import compile_scenario
from dg_env.sim.step import reset_batch, step_batch
from dg_env.task.spaces import OBS_DIM, OBS_DIM_V1

Array = NDArray[np.float64]


class Predictor(Protocol):
    """SB3's ``predict`` protocol (every agent under ``agents/`` follows it)."""

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = False,
    ) -> tuple[Any, Any]: ...


class Rollout(NamedTuple):
    """Per-episode, per-step records of one agent on one scenario (E episodes, T steps)."""

    rewards: Array
    """(E, T) reward of each step; 0 after an episode ended early."""
    gamma_arcmin: Array
    """(E, T) true heading error after each step; NaN after an episode ended early."""
    saturated: NDArray[np.bool_]
    """(E, T) True where some action entry was at or beyond ±1 (clipped to the limit)."""
    alive: NDArray[np.bool_]
    """(E, T) True while the episode runs (False after a divergence)."""
    dt_s: float


RECORD_BYTES_PER_STEP = 8 + 8 + 1 + 1
"""Bytes of :class:`Rollout`'s records per episode and step (reward, γ, saturated, alive)."""


def rollout_bytes(scenario: Scenario, episodes: int, agents: int = 1) -> int:
    """About how many bytes :func:`rollout` holds at once for ``episodes`` episodes, kept for
    ``agents`` agents: the vector env's state per episode (measured:
    :func:`dg_env.sim.memory.state_bytes_per_env`) and the records.

    Examples
    --------
    >>> from dg_env.scenarios import load_scenario
    >>> 1e3 < rollout_bytes(load_scenario("paper"), 1) < 1e6
    True
    """
    per_episode = state_bytes_per_env(scenario) + agents * scenario.n_steps * RECORD_BYTES_PER_STEP
    return int(episodes * per_episode)


def rollout(
    agent: Predictor,
    scenario: Scenario,
    episodes: int,
    seed: int,
    progress: Callable[[int], None] | None = None,
) -> Rollout:
    """Run ``episodes`` seeded episodes (seeds seed, …, seed + E − 1) of ``agent`` in one batch.

    The env gives v1 observations (with the correction limits) to an agent that takes them
    (``observation_dim`` 28) and to every agent where the scenario draws its limits per
    episode; v0 otherwise.
    """
    limits = (
        getattr(agent, "observation_dim", OBS_DIM) == OBS_DIM_V1
        or scenario.randomize.control_limit_scale is not None
    )
    env = DirectionalGyroVectorEnv(num_envs=episodes, scenario=scenario, observe_limits=limits)
    n_steps = env.horizon
    obs, _ = env.reset(seed=seed)
    rewards = np.zeros((episodes, n_steps))
    gamma = np.full((episodes, n_steps), np.nan)
    saturated = np.zeros((episodes, n_steps), dtype=bool)
    alive = np.zeros((episodes, n_steps), dtype=bool)
    running = np.ones(episodes, dtype=bool)
    policy_state = None
    starts = np.ones(episodes, dtype=bool)
    for k in range(n_steps):
        action, policy_state = agent.predict(obs, policy_state, starts, deterministic=True)
        action = np.asarray(action, dtype=np.float32).reshape(episodes, -1)
        obs, reward, terminated, truncated, info = env.step(action)
        alive[:, k] = running
        rewards[running, k] = reward[running]
        g = info["gamma_arcmin"].copy()
        done = terminated | truncated
        if done.any():  # SAME_STEP autoreset: the ended episodes' last values are in final_info
            g[done] = info["final_info"]["gamma_arcmin"][done]
        gamma[running, k] = g[running]
        saturated[:, k] = running & (np.abs(action) >= 1.0).any(axis=1)
        running &= ~terminated
        starts = done
        if progress is not None:
            progress(1)
    env.close()
    return Rollout(rewards, gamma, saturated, alive, scenario.episode.dt_s)


class ClosedLoopRun(NamedTuple):
    """Per-step arrays of a batch of closed-loop runs (SI units)."""

    t_s: Array
    """(T + 1,) times t_0..t_T."""
    x: Array
    """(T + 1, N, 9) true error states."""
    x_hat: Array
    """(T + 1, N, 9) filter estimates."""
    u: Array
    """(T, N, 3) applied corrections."""
    sigma: Array
    """(T + 1, 9) filter σ (the same for every run: the covariance is data-independent)."""


def closed_loop(
    scenario: str | Scenario, control: Callable[[Array], Array], runs: int, seed: int
) -> ClosedLoopRun:
    """Run ``runs`` seeded episodes of the feedback u = control(x̂) as one batch, with the truth.

    The law maps the estimates x̂ (N, 9) [SI] to the physical corrections u (N, 3) applied as
    they are (no action clipping: the paper's loop,
    :func:`dg_env.agents.fixed_gain.FixedGainAgent`'s ``control``). Run i draws from
    ``np.random.default_rng(SeedSequence(seed).spawn(runs)[i])``, so two laws given the same seed
    see the same truth and noise (common random numbers). Unlike :func:`rollout` it records every
    state, and runs to the horizon (no divergence end).
    """
    if runs < 1:
        raise ValueError(f"runs must be >= 1, got {runs}")
    compiled = compile_scenario(load_scenario(scenario))
    n_steps = compiled.n_steps
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(runs)]
    state = reset_batch(compiled, rngs)
    x = np.empty((n_steps + 1, runs, 9))
    x_hat = np.empty((n_steps + 1, runs, 9))
    u = np.empty((n_steps, runs, 3))
    x[0], x_hat[0] = state.x, state.x_hat
    for k in range(n_steps):
        u[k] = control(state.x_hat)
        state, _ = step_batch(compiled, state, u[k])
        x[k + 1], x_hat[k + 1] = state.x, state.x_hat
    t_s = np.arange(n_steps + 1, dtype=float) * compiled.model.dt_s
    return ClosedLoopRun(t_s=t_s, x=x, x_hat=x_hat, u=u, sigma=compiled.cov.sigma_post)


class WeaveRollout(NamedTuple):
    """Per-episode, per-step records of one agent in the weave env (E episodes, T steps)."""

    rewards: Array
    """(E, T) reward of each step (the route's cost included); 0 after an early end."""
    gamma_arcmin: Array
    """(E, T) true heading error after each step; NaN after an early end."""
    sigma_gamma_arcmin: Array
    """(E, T) the filter's σ_γ after each step; NaN after an early end."""
    cross_track_m: Array
    """(E, T) cross-track distance e after each step; NaN after an early end."""
    route_cost: Array
    """(E, T) the route's cost of each step; 0 after an early end."""
    dt_s: float


def rollout_weave(agent: Predictor, scenario: Scenario, episodes: int, seed: int) -> WeaveRollout:
    """:func:`rollout` in the weave env (:class:`dg_env.envs.weave.WeaveVectorEnv`): seeds seed,
    …, seed + E − 1, so agents given one seed run the same episodes (paired)."""
    from dg_env.envs.weave import WeaveVectorEnv

    env = WeaveVectorEnv(num_envs=episodes, scenario=scenario)
    n_steps = env.horizon
    obs, _ = env.reset(seed=seed)
    shape = (episodes, n_steps)
    rewards, route = np.zeros(shape), np.zeros(shape)
    keys = ("gamma_arcmin", "sigma_gamma_arcmin", "cross_track_m")
    records = {key: np.full(shape, np.nan) for key in keys}
    running = np.ones(episodes, dtype=bool)
    starts = np.ones(episodes, dtype=bool)
    policy_state = None
    for k in range(n_steps):
        action, policy_state = agent.predict(obs, policy_state, starts, deterministic=True)
        action = np.asarray(action).reshape(episodes, -1)
        obs, reward, terminated, truncated, info = env.step(action)
        done = terminated | truncated
        # SAME_STEP autoreset: an ended episode's last values are in final_info
        step_info = info["final_info"] if done.any() else info
        rewards[running, k] = reward[running]
        route[running, k] = info["cost_route"][running]
        for key, table in records.items():
            values = np.where(done, step_info[key], info[key]) if done.any() else info[key]
            table[running, k] = values[running]
        running &= ~terminated
        starts = done
    env.close()
    return WeaveRollout(
        rewards=rewards,
        gamma_arcmin=records["gamma_arcmin"],
        sigma_gamma_arcmin=records["sigma_gamma_arcmin"],
        cross_track_m=records["cross_track_m"],
        route_cost=route,
        dt_s=scenario.episode.dt_s,
    )
