"""Memory planned before it is allocated: the batch state's size per env, measured, and the
machine's budget.

A vector env of N episodes holds each env's state (true and estimated errors, its block of
noise draws, its generator, and per-env matrices where the scenario draws them). Its size per
env is measured once per scenario with :mod:`tracemalloc` (numpy reports its buffers to it):
the slope of the memory a reset holds between batches of 32 and 96 envs. Constructors and
command lines compare what they would hold with :data:`MEMORY_FRACTION` of the physical memory
and refuse, naming the argument, instead of failing deep inside numpy or thrashing the swap.
"""

from __future__ import annotations

import functools
import os
import tracemalloc

import numpy as np

from dg_env.params import Scenario
from dg_env.sim.plan import compile_scenario
from dg_env.sim.state import CompiledScenario
from dg_env.sim.step import reset_batch

MEMORY_FRACTION = 0.5
"""The share of the physical memory one planned allocation may take."""


class MemoryBudgetError(ValueError):
    """What was asked for would not fit in the machine's memory budget."""


def physical_memory() -> int:
    """Bytes of physical memory of this machine."""
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


@functools.lru_cache(maxsize=64)
def state_bytes_per_env(scenario: Scenario) -> float:
    """Bytes one env's batch state holds (measured; module docstring).

    >>> from dg_env.scenarios import load_scenario
    >>> 1e3 < state_bytes_per_env(load_scenario("paper")) < 1e5
    True
    """
    compiled: CompiledScenario = compile_scenario(scenario)
    started = not tracemalloc.is_tracing()  # a caller may be tracing already: keep its session
    if started:
        tracemalloc.start()
    try:
        held = []
        for n in (32, 96):
            before = tracemalloc.get_traced_memory()[0]
            rngs = [np.random.default_rng(i) for i in range(n)]
            state = reset_batch(compiled, rngs, None)
            held.append(tracemalloc.get_traced_memory()[0] - before)
            del state, rngs
    finally:
        if started:
            tracemalloc.stop()
    return max(held[1] - held[0], 0) / 64


def check_memory(n_bytes: float, what: str) -> None:
    """Raise :class:`MemoryBudgetError` if ``what`` would hold more than the budget.

    >>> check_memory(1e3, "a small batch")
    >>> check_memory(1e18, "num_envs=10**14")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    dg_env.sim.memory.MemoryBudgetError: num_envs=10**14 would hold about ... GiB at once; ...
    """
    total = physical_memory()
    if n_bytes > MEMORY_FRACTION * total:
        raise MemoryBudgetError(
            f"{what} would hold about {n_bytes / 2**30:.1f} GiB at once; this machine has "
            f"{total / 2**30:.1f} GiB (at most {MEMORY_FRACTION:.0%} of it may be planned)"
        )
