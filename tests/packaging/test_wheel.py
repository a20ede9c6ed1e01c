"""The installed package: a wheel built from this tree, installed without dependencies into a
temporary folder, used from outside the repository (no network: the test environment's
installed dependencies serve the wheel's).

Its data (scenarios, hyperparameters, agent settings, the reference-cost table) must come from
the wheel, and the distribution must own only the ``dg_env`` namespace.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SKIP = {".git", ".venv", "runs", "logs", "build", "__pycache__", ".pytest_cache", ".mypy_cache"}

USE_INSTALLED = r"""
import json, pathlib, subprocess, sys, tempfile
import gymnasium as gym
import numpy as np
site = pathlib.Path(sys.argv[1])
import dg_env
assert pathlib.Path(dg_env.__file__).is_relative_to(site), dg_env.__file__
try:
    import agents
except ModuleNotFoundError:
    pass
else:
    raise AssertionError(f"import agents found {agents.__file__}")
import dg_env.agents
from dg_env.agents import AGENT_NAMES, make_agent
from dg_env.scenarios import bundled_scenarios, load_scenario
from dg_env.analysis.evaluation import evaluate
from dg_env.envs.sb3 import DirectionalGyroSB3VecEnv
names = sorted(bundled_scenarios())
assert len(names) == 19, names
for name in names:
    for env in (gym.make(dg_env.SCENARIO_IDS[name]), gym.make(dg_env.ENV_ID, scenario=name)):
        obs, _ = env.reset(seed=0)
        obs, reward, *_ = env.step(env.action_space.sample())
        assert env.unwrapped.scenario.name == name and np.isfinite(reward)
    for agent in AGENT_NAMES:
        if not agent.endswith(":PATH"):  # sb3:PATH, rllib:PATH stand for saved files' paths
            make_agent(agent, name)
DirectionalGyroSB3VecEnv(num_envs=4).reset()
copied = pathlib.Path(tempfile.mkdtemp()) / "mine.yaml"
copied.write_text("extends: paper\nvehicle:\n  heading_deg: 30.0\n")
assert load_scenario(copied).vehicle.heading_rad > 0.5
results = evaluate(make_agent, ["fixed-gain", "lqg"], [load_scenario("nominal")], 2, 1000, 10)
print(json.dumps(sorted(results)))
print(dg_env.score("nominal", -1.0))
done = subprocess.run([sys.executable, "-m", "dg_env.analysis.observability", "--scenario",
"paper"],
                      capture_output=True, text=True)
assert done.returncode == 0, done.stderr
print("installed ok")
"""


# every test here needs the wheel built and installed: slow, and on one xdist worker (built once)
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("wheel")]


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(the wheel, the folder it is installed into)."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    shutil.copytree(ROOT, src, ignore=lambda _d, names: [n for n in names if n in SKIP])
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "--no-input"]
    done = subprocess.run(
        [*pip, "wheel", "--no-deps", "--no-build-isolation", "--wheel-dir", str(tmp / "dist"), "."],
        cwd=src,
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    (wheel,) = (tmp / "dist").glob("dg_env-*.whl")
    site = tmp / "site"
    done = subprocess.run(
        [*pip, "install", "--no-deps", "--no-index", "--target", str(site), str(wheel)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return wheel, site


def test_wheel_owns_only_the_dg_env_namespace(installed: tuple[Path, Path]) -> None:
    wheel, site = installed
    with zipfile.ZipFile(wheel) as zf:
        top = {name.split("/")[0] for name in zf.namelist()}
    assert {t for t in top if not t.endswith(".dist-info")} == {"dg_env"}
    assert {p.name for p in site.iterdir() if not p.name.endswith(".dist-info")} == {"dg_env"}


def test_wheel_carries_the_package_data(installed: tuple[Path, Path]) -> None:
    wheel, _ = installed
    with zipfile.ZipFile(wheel) as zf:
        names = set(zf.namelist())
    shipped = {
        str(p.relative_to(ROOT))
        for pattern in ("configs/*/*.yaml", "configs/*/*.yml", "configs/*/*.csv", "data/*.json")
        for p in (ROOT / "dg_env").glob(pattern)
    }
    assert shipped and shipped <= names, sorted(shipped - names)
    assert "dg_env/py.typed" in names


def test_installed_wheel_works_outside_the_repository(
    installed: tuple[Path, Path], tmp_path: Path
) -> None:
    _, site = installed
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env.update(PYTHONPATH=str(site), OPENBLAS_NUM_THREADS="1", MPLBACKEND="Agg")
    done = subprocess.run(
        [sys.executable, "-c", USE_INSTALLED, str(site)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-5000:]
    assert done.stdout.strip().endswith("installed ok")
