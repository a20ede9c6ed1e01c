"""Compile the numba kernels into their on-disk cache, once, after set-up.

The kernels (``dg_env.filter.covariance_loop``, ``dg_env.sim.model_loops``,
``dg_env.sim.route_loops``) are ``@njit(cache=True)``: the first process that calls one with a
given signature compiles it (about 15 s for all of them on this 2-core machine) and writes it to
``__pycache__`` beside its source; every later process loads it. Without this step, each of the
test suite's two workers, and each script a test starts before the cache is written, compiles
them again. This script steps every bundled scenario's single env and native vector env twice,
which calls every kernel with every signature the envs use; numba recompiles by itself whenever
a kernel's source changes, so a stale cache is never used.

Usage: ``python tools/compile_kernels.py`` (``bash tools/setup.sh`` runs it after an install).
"""

from __future__ import annotations

import argparse
import time
import warnings

import gymnasium as gym

import dg_env
from dg_env.cli import run_script


def main() -> None:
    argparse.ArgumentParser(description=__doc__.split("\n\n")[0]).parse_args()
    t0 = time.perf_counter()
    ids = [
        *dg_env.SCENARIO_IDS.values(),
        *dg_env.SCENARIO_IDS_V1.values(),
        *dg_env.WEAVE_SCENARIO_IDS.values(),
    ]
    warnings.simplefilter("ignore", DeprecationWarning)  # the v0 ids' "out of date" notice
    for env_id in ids:
        single = gym.make(env_id)
        single.reset(seed=0)
        for _ in range(2):
            single.step(single.action_space.sample())
        vector = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
        vector.reset(seed=0)
        for _ in range(2):
            vector.step(vector.action_space.sample())
        vector.close()
    print(f"compile_kernels: {len(ids)} envs stepped, {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    run_script(lambda: main())
