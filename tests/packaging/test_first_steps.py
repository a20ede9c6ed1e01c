"""A new user's first steps print no warning from this project's ids: the recommended id, the
README's environment example and ``dg_env.make`` run under ``-W error``."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

import dg_env

ROOT = Path(__file__).resolve().parents[2]


def run_strict(code: str) -> subprocess.CompletedProcess[str]:
    """``code`` in a fresh interpreter with every warning an error."""
    return subprocess.run(
        [sys.executable, "-W", "error", "-c", code],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )


def test_the_recommended_id_is_the_latest_version() -> None:
    assert dg_env.RECOMMENDED_ENV_ID == dg_env.ENV_ID_V1
    assert all(i.endswith("-v1") for i in dg_env.SCENARIO_IDS_V1.values())


@pytest.mark.slow
@pytest.mark.parametrize(
    "code",
    [
        "import gymnasium as gym, dg_env; e = gym.make(dg_env.RECOMMENDED_ENV_ID); e.reset(seed=0)",
        "import gymnasium as gym, dg_env; gym.make('dg_env/Nominal-v1').reset(seed=0)",
        "import dg_env; e = dg_env.make('nominal'); e.reset(seed=0)\n"
        "assert e.observation_space.shape == (28,)",
    ],
)
def test_recommended_ids_make_without_a_warning(code: str) -> None:
    run = run_strict(code)
    assert run.returncode == 0, run.stderr


@pytest.mark.slow
def test_the_readme_environment_example_runs_without_a_warning() -> None:
    readme = (ROOT / "README.md").read_text()
    section = readme[readme.index("## The environment") :]
    block = re.search(r"```python\n(.*?)```", section, re.S)
    assert block is not None
    run = run_strict(block.group(1))
    assert run.returncode == 0, run.stderr


@pytest.mark.slow
def test_a_v0_id_still_works_and_only_notes_that_v1_exists() -> None:
    code = "import gymnasium as gym, dg_env; gym.make('DirectionalGyro-v0').reset(seed=0)"
    run = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=ROOT
    )
    assert run.returncode == 0, run.stderr
    assert re.search(dg_env.V0_NOTICE, run.stderr), run.stderr
