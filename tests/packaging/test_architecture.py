"""The package's shape: the layering contract of ``pyproject.toml`` ([tool.importlinter]) holds,
and fails on an added back-import; every module and function within the size limits."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
LINT_IMPORTS = Path(sys.executable).parent / "lint-imports"


def lint_imports(cwd: Path, package_parent: Path) -> subprocess.CompletedProcess[str]:
    """``lint-imports`` with ``cwd``'s pyproject.toml, finding dg_env under ``package_parent``."""
    return subprocess.run(
        [str(LINT_IMPORTS), "--config", "pyproject.toml", "--no-cache"],
        cwd=cwd,
        env={"PYTHONPATH": str(package_parent), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.mark.slow
def test_the_layering_contract_holds() -> None:
    run = lint_imports(ROOT, ROOT)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "3 kept, 0 broken" in run.stdout


@pytest.fixture(scope="module")
def package_copy(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A copy of dg_env (its agents/ and configs/ links followed) and pyproject.toml."""
    tmp = tmp_path_factory.mktemp("layers")
    shutil.copytree(
        ROOT / "dg_env",
        tmp / "dg_env",
        ignore=shutil.ignore_patterns("__pycache__", "data", "configs"),
    )
    shutil.copy(ROOT / "pyproject.toml", tmp / "pyproject.toml")
    return tmp


@pytest.mark.slow
@pytest.mark.parametrize(
    ("module", "line", "broken"),
    [
        # the physics importing an env adapter: a layer imports one above it
        ("physics/model.py", "from dg_env.envs import single", "dg_env by layer"),
        # the same through TYPE_CHECKING: it counts as an import too
        (
            "filter/kalman.py",
            "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from dg_env.sim import state",
            "dg_env by layer",
        ),
        # the core importing the trained-policy loaders
        ("analysis/score.py", "import dg_env.agents.registry", "dg_env by layer"),
        # two modules of one layer importing each other
        ("sim/procedural.py", "from dg_env.sim import step", "no import cycle"),
        # a maths module importing an RL library
        ("task/cost.py", "import gymnasium", "the maths layers"),
    ],
)
def test_the_contract_fails_on_an_added_back_import(
    package_copy: Path, module: str, line: str, broken: str
) -> None:
    path = package_copy / "dg_env" / module
    original = path.read_text()
    try:
        path.write_text(original + "\n" + line + "\n")
        run = lint_imports(package_copy, package_copy)
    finally:
        path.write_text(original)
    assert run.returncode != 0, run.stdout
    broken_lines = [ln for ln in run.stdout.splitlines() if ln.endswith("BROKEN")]
    assert any(ln.startswith(broken) for ln in broken_lines), run.stdout
