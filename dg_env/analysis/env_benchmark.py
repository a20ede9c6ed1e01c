"""The env benchmark's timed runs and its tables (``eval/bench_env.py``, ``docs/performance.md``).

Each run is a callable that steps an env through actions drawn beforehand and returns the
env-steps (or frames) it made; :func:`best_rate` times it. The env through ``gym.make`` (its
wrappers included) and unwrapped, Gymnasium's ``SyncVectorEnv``, the native vector env (and
the weave env), and their rendering; then the table of the figures against the reference loop
(:mod:`dg_env.analysis.reference_loop`) and the targets met or not.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from dg_env.envs.vector import DirectionalGyroVectorEnv
from dg_env.envs.weave import WEAVE_ACTION_DIM, WeaveVectorEnv

RANDOMIZED_PREFIX = "native vector env, scenario randomized"
"""Name of the run on ``randomized``: per-env matrices drawn and discretized at every reset."""
WIDE_PREFIX = "native vector env, scenario randomized-wide (v1)"
"""Name of the run on the generalist's training distribution: legs, outages and limits drawn
per episode, the matrices rewritten every step."""
WEAVE_PREFIX = "native weave env, scenario weave-randomized"
"""Name of the run of the weave env (a fourth action, the heading rate, moving every env off
its route: the per-step matrices written online)."""


class Figure(NamedTuple):
    """One measured configuration."""

    name: str
    steps_per_s: float
    env_steps: int
    """env-steps per timed run"""


def best_rate(run: Callable[[], int], repeats: int) -> tuple[float, int]:
    """Best env-steps/s of ``repeats`` timed calls of ``run`` (which returns its env-steps)."""
    run()  # warm-up: caches, allocation, first-touch of the noise buffers
    best = 0.0
    n = 0
    for _ in range(repeats):
        start = time.perf_counter()
        n = run()
        elapsed = time.perf_counter() - start
        best = max(best, n / elapsed)
    return best, n


# ------------------------------------------------------------------ the envs under test


def single_env_run(
    env_id: str, scenario: str, seed: int, actions: NDArray[np.float32], unwrapped: bool = False
) -> Callable[[], int]:
    """Steps ``gym.make(env_id)`` (or the env under its wrappers) through ``actions``
    (steps, 3), resetting when an episode ends."""
    made = gym.make(env_id, scenario=scenario)
    env = made.unwrapped if unwrapped else made

    def run() -> int:
        env.reset(seed=seed)
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
        return len(actions)

    return run


def sync_vector_run(
    env_id: str, scenario: str, seed: int, actions: NDArray[np.float32]
) -> Callable[[], int]:
    """Steps a SyncVectorEnv of single ``gym.make(env_id)`` envs through ``actions``
    (steps, N, 3)."""
    n_envs = actions.shape[1]
    envs = gym.vector.SyncVectorEnv(
        [lambda: gym.make(env_id, scenario=scenario) for _ in range(n_envs)]
    )

    def run() -> int:
        envs.reset(seed=seed)
        for a in actions:
            envs.step(a)
        return actions.shape[0] * n_envs

    return run


def native_vector_run(
    scenario: str, seed: int, actions: NDArray[np.float32], observe_limits: bool = False
) -> Callable[[], int]:
    """Steps the native vector env through ``actions`` (steps, N, 3), its reset included; the
    weave env (:class:`dg_env.envs.weave.WeaveVectorEnv`) for actions (steps, N, 4)."""
    venv: DirectionalGyroVectorEnv
    if actions.shape[2] == WEAVE_ACTION_DIM:
        venv = WeaveVectorEnv(num_envs=actions.shape[1], scenario=scenario)
    else:
        venv = DirectionalGyroVectorEnv(
            num_envs=actions.shape[1], scenario=scenario, observe_limits=observe_limits
        )

    def run() -> int:
        venv.reset(seed=seed)
        for a in actions:
            venv.step(a)
        return actions.shape[0] * actions.shape[1]

    return run


def render_single_run(
    env_id: str, scenario: str, seed: int, actions: NDArray[np.float32]
) -> Callable[[], int]:
    """A fresh ``gym.make(env_id)`` env with ``render_mode="rgb_array"``: a step and a frame
    for each of ``actions`` (frames, 3), reset when an episode ends; returns the frames
    drawn."""

    def run() -> int:
        env = gym.make(env_id, scenario=scenario, render_mode="rgb_array")
        env.reset(seed=seed)
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            env.render()
            if terminated or truncated:
                env.reset()
        env.close()
        return len(actions)

    return run


def render_vector_run(
    env_id: str, scenario: str, seed: int, actions: NDArray[np.float32]
) -> Callable[[], int]:
    """A fresh native vector env (``gym.make_vec(env_id)``, ``render_mode="rgb_array"``): a
    step and N frames for each of ``actions`` (steps, N, 3); returns the frames drawn."""
    n_envs = actions.shape[1]

    def run() -> int:
        envs = gym.make_vec(
            env_id,
            num_envs=n_envs,
            vectorization_mode="vector_entry_point",
            scenario=scenario,
            render_mode="rgb_array",
        )
        envs.reset(seed=seed)
        for a in actions:
            envs.step(a)
            frames: tuple[Any, ...] | None = envs.render()
            assert frames is not None and len(frames) == n_envs
        envs.close()
        return actions.shape[0] * n_envs

    return run


# ------------------------------------------------------------------ tables


def table(figures: list[Figure], reference: float) -> str:
    """Markdown table of the figures with their ratio to the reference."""
    lines = [
        "| configuration | env-steps/s | × reference | env-steps per timed run |",
        "|---|---:|---:|---:|",
    ]
    for f in figures:
        lines.append(
            f"| {f.name} | {f.steps_per_s:,.0f} | {f.steps_per_s / reference:,.1f} "
            f"| {f.env_steps:,} |"
        )
    return "\n".join(lines)


def targets(figures: dict[str, Figure]) -> list[str]:
    """The issue's targets, met or not, against each measured figure they apply to."""
    goals = (
        ("single env, gym.make", "single env ≥ 20 000 steps/s", 20_000),
        ("native vector env, N = 4096", "native vector env at N = 4096 ≥ 1 500 000", 1_500_000),
        (f"{RANDOMIZED_PREFIX}, N = 4096", "randomized scenario at N = 4096 ≥ 300 000", 300_000),
        (
            f"{WIDE_PREFIX}, N = 4096",
            "training distribution (legs and outages drawn) at N = 4096 ≥ 300 000",
            300_000,
        ),
        (
            f"{WEAVE_PREFIX}, N = 4096",
            "weave env (every env weaving) at N = 4096 ≥ 300 000",
            300_000,
        ),
    )
    out = []
    for prefix, goal, threshold in goals:
        for name, fig in figures.items():
            if name.startswith(prefix):
                verdict = "met" if fig.steps_per_s >= threshold else "NOT met"
                out.append(f"- {goal}: {fig.steps_per_s:,.0f} ({name}) — {verdict}")
    return out
