"""The memory a native vector env of N envs will peak at, measured on small batches before the
large one is allocated.

What an env class holds per env (the batch state, its own buffers, the weave's state) and the
temporaries of its reset and its step are measured once per (class, scenario, render mode) with
:mod:`tracemalloc` (numpy reports its buffers to it): each env class is built at
:data:`MEASURED_BATCHES` envs (after one unmeasured build), reset and stepped once, and the
slopes between the two sizes are its bytes per env. A reset builds randomized episodes'
matrices :data:`dg_env.sim.step.RESET_CHUNK` at a time, so its temporaries stop growing past
that many envs; a step's grow with N. The plan is the larger of the two peaks:

    N · held + max(N · step temporaries, min(N, RESET_CHUNK) · reset temporaries)

``eval/bench_memory.py`` prints it beside the peak resident memory it measures for every env
class.
"""

from __future__ import annotations

import functools
import tracemalloc
from typing import Any, NamedTuple

import numpy as np

from dg_env.params import Scenario
from dg_env.sim.step import RESET_CHUNK

MEASURED_BATCHES = (32, 96)
"""The two batch sizes the measurement builds; batches up to the larger are not checked."""


class EnvBytes(NamedTuple):
    """Bytes per env of a vector env class on a scenario (module docstring)."""

    held: float
    """What each env holds after a reset and a step."""
    reset_temporaries: float
    """A reset's peak above what it leaves held, per env reset in one chunk."""
    step_temporaries: float
    """A step's peak above what the batch held before it."""

    def planned(self, num_envs: int) -> float:
        """The peak bytes of ``num_envs`` envs: reset or step, whichever is larger."""
        return num_envs * self.held + max(
            num_envs * self.step_temporaries, min(num_envs, RESET_CHUNK) * self.reset_temporaries
        )


def env_bytes(env_class: type, scenario: Scenario, render_mode: str | None = None) -> EnvBytes:
    """Measure :class:`EnvBytes` of ``env_class(num_envs, scenario, render_mode=...)``.

    ``env_class`` is a native vector env class (``DirectionalGyroVectorEnv`` or a subclass); it
    is built at each of :data:`MEASURED_BATCHES`, reset with seed 0 and stepped once with zero
    actions.

    >>> from dg_env.envs.vector import DirectionalGyroVectorEnv
    >>> from dg_env.scenarios import load_scenario
    >>> b = env_bytes(DirectionalGyroVectorEnv, load_scenario("paper"))
    >>> 1e3 < b.held < 1e5, b.planned(1000) >= 1000 * b.held
    (True, True)
    """
    return _env_bytes(env_class, scenario, render_mode)


@functools.lru_cache(maxsize=64)
def _env_bytes(env_class: Any, scenario: Scenario, render_mode: str | None) -> EnvBytes:
    # one unmeasured build first: the scenario's compiled form and other first-use caches are
    # allocated once, not per env
    _measure(env_class, scenario, render_mode, MEASURED_BATCHES[0])
    started = not tracemalloc.is_tracing()  # a caller may be tracing already: keep its session
    if started:
        tracemalloc.start()
    try:
        rows = np.array([_measure(env_class, scenario, render_mode, n) for n in MEASURED_BATCHES])
    finally:
        if started:
            tracemalloc.stop()
    slope = (rows[1] - rows[0]) / (MEASURED_BATCHES[1] - MEASURED_BATCHES[0])
    return EnvBytes(*(max(float(v), 0.0) for v in slope))


def _measure(env_class: type, scenario: Scenario, render_mode: str | None, n: int) -> list[float]:
    # bytes held after a reset and a step; the reset's and the step's peaks above their start
    base = tracemalloc.get_traced_memory()[0]
    env: Any = env_class(num_envs=n, scenario=scenario, render_mode=render_mode)
    try:
        tracemalloc.reset_peak()
        env.reset(seed=0)
        after_reset, reset_peak = tracemalloc.get_traced_memory()
        actions = np.zeros(env.action_space.shape, dtype=np.float32)
        tracemalloc.reset_peak()
        env.step(actions)
        held, step_peak = tracemalloc.get_traced_memory()
        return [held - base, reset_peak - after_reset, step_peak - after_reset]
    finally:
        env.close()
