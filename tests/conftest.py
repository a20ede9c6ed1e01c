"""Shared fixtures: bundled scenarios, their cores, scenario files written in tmp_path; the
Hypothesis profiles."""

from __future__ import annotations

import os
import signal
import tracemalloc
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import settings

from dg_env.params import Scenario
from dg_env.scenarios import ScenarioError, load_scenario
from dg_env.sim.plan import compile_scenario
from dg_env.sim.state import CompiledScenario

# The property tests (tests/scenarios/test_scenario_properties.py) draw max_examples examples:
# 300 by default ("full"), 30 in the fast tier (tools/test.sh --fast passes
# --hypothesis-profile=fast, which the Hypothesis plugin loads after this file).
settings.register_profile("full", max_examples=300)
settings.register_profile("fast", max_examples=30)
settings.load_profile("full")

# A suite started in the background of a shell without job control (`bash tools/test.sh &`,
# nohup) inherits SIGINT ignored (POSIX), and so would every script the tests interrupt with
# Ctrl-C (tests/training, tests/scripts/test_output_folders.py): they would run to the end and
# exit 0. Give SIGINT back Python's own handler, which the interpreters the tests start inherit
# as the default.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.hookimpl(trylast=True)  # after pytest's own reordering by fixture
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The tests marked ``slow`` first, the others after them, each in their order (a stable
    sort): pytest-xdist hands out the tests in this order, so the long ones start early and the
    quick ones fill in the end of a run on every worker."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)


@pytest.fixture(scope="session", autouse=True)
def _sb3_logs_in_the_session_folder(tmp_path_factory: pytest.TempPathFactory) -> None:
    # SB3's learn() without a logger of its own makes a folder /tmp/SB3-<time> (its configure
    # reads SB3_LOGDIR first): the tests' go to pytest's temporary folder, which it prunes
    os.environ["SB3_LOGDIR"] = str(tmp_path_factory.mktemp("sb3-logs"))


@pytest.fixture(scope="session")
def paper() -> Scenario:
    return load_scenario("paper")


@pytest.fixture(scope="session")
def paper_core(paper: Scenario) -> CompiledScenario:
    return compile_scenario(paper)


@pytest.fixture(scope="session")
def nominal_core() -> CompiledScenario:
    return compile_scenario(load_scenario("nominal"))


@pytest.fixture
def write_yaml(tmp_path: Path) -> Callable[[str, str], Path]:
    """Write ``text`` to ``tmp_path / name`` and return the path."""

    def write(text: str, name: str = "scenario.yaml") -> Path:
        path = tmp_path / name
        path.write_text(text)
        return path

    return write


@pytest.fixture
def loader_error(write_yaml: Callable[[str, str], Path]) -> Callable[[str, str], None]:
    """Check that ``extends: paper`` plus ``body`` fails to load with a ScenarioError that
    matches ``message`` and names the file."""

    def check(body: str, message: str) -> None:
        path = write_yaml("extends: paper\n" + body, "scenario.yaml")
        with pytest.raises(ScenarioError, match=message) as err:
            load_scenario(path)
        assert str(path) in str(err.value)

    return check


@pytest.fixture
def turn_scenario(write_yaml: Callable[[str, str], Path]) -> Scenario:
    """The paper scenario turning at 1 deg/s: V_E changes in time."""
    return load_scenario(
        write_yaml("extends: paper\nvehicle:\n  turn_rate_dps: 1.0\n", "turn.yaml")
    )


def seeded_rngs(seed: int, n: int) -> list[np.random.Generator]:
    """n independent generators, children of SeedSequence(seed)."""
    return [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(n)]


def scaled_cov(P: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """D⁻¹ P D⁻¹ for P (..., n, n): P's entries span 1e-13..1e-3, so compare it scaled."""
    return P / np.multiply.outer(scale, scale)


def prior_scale(scenario: Scenario) -> np.ndarray:
    """D: the prior σ of each state (all nonzero in the bundled scenarios)."""
    from dg_env.physics.truth import initial_law

    return np.sqrt(np.diag(initial_law(scenario).P0))


CASE_SECONDS = 30
"""Time limit of one fuzz case (SIGALRM): a case that takes longer is a hang."""
CASE_MIB = 512
"""Memory limit of one fuzz case: the peak of what it allocates (traced)."""


@pytest.fixture
def bounded() -> Iterator[None]:
    """Run a fuzz case under a time limit (:data:`CASE_SECONDS`) and a memory limit
    (:data:`CASE_MIB` MiB of traced allocations: numpy reports its buffers to tracemalloc)."""

    def hang(_signum: int, _frame: Any) -> None:
        raise TimeoutError(f"the case ran past {CASE_SECONDS} s (a hang)")

    previous = signal.signal(signal.SIGALRM, hang)
    signal.alarm(CASE_SECONDS)
    tracemalloc.start()
    try:
        yield
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    assert peak <= CASE_MIB * 2**20, f"the case allocated {peak / 2**20:.0f} MiB at its peak"
