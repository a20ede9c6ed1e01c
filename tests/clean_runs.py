"""Run a script as a user would and check that it leaves the repository clean (shared by
``tests/scripts/test_script_outputs.py`` and ``tests/distributed/test_distributed.py``)."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import warm_python

ROOT = Path(__file__).resolve().parents[1]


def git_status() -> str:
    """The repository's ``git status --porcelain``, untracked files included."""
    done = subprocess.run(
        ["git", "status", "--porcelain", "--untracked-files=all"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    )
    return done.stdout


PRINT_ONLY = {
    "tools/regenerate_docs.py",
    "tools/check_size.py",
    "tools/compile_kernels.py",
    "eval/bench_randomized.py",
    "eval/bench_memory.py",
}
"""Scripts that only print: they write no file at all."""


def run_cleanly(script: str, args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    """Run ``script`` from ``cwd`` (not the repository: scripts work from any directory) and
    assert that it exits 0, leaves the repository's git status as it was and writes only under
    ``cwd/runs`` (nothing at all for the scripts that only print)."""
    before = git_status()
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    done = warm_python.run([str(ROOT / script), *args], cwd=cwd, env=env, timeout=300)
    assert done.returncode == 0, f"{script}:\n{done.stdout[-2000:]}\n{done.stderr[-4000:]}"
    assert git_status() == before, f"{script} changed the repository's files"
    written = [p for p in cwd.rglob("*") if p.is_file()]
    if script not in PRINT_ONLY:
        assert written and all(p.relative_to(cwd).parts[0] == "runs" for p in written), (
            script,
            [str(p.relative_to(cwd)) for p in written][:10],
        )
    else:  # these only print
        assert not written, [str(p) for p in written]
    return done
