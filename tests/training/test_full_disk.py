"""A full disk is survivable: under a file-size limit (``ulimit -f``: every write past it fails
with EFBIG, as ENOSPC does on a full device), training and evaluation end with one clear line
and no traceback, leave no partial file, and the same run goes on once there is room
(``--resume`` for training; the evaluation's folder stays visibly partial until a run
completes it)."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest
import warm_python

from dg_env.cli import COMPLETE_MARKER

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "MPLBACKEND": "Agg"}
ENV.update(OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
LIMIT_BYTES = 16 * 1024
"""Each file's size limit: above the run's small files (run.json, the scenario, the statistics,
the first curve points), below a model zip and an evaluation's figure."""
TRAIN = ["train/ppo.py", "--total-timesteps", "4096", "--n-envs", "4", "--checkpoint-freq", "1024"]
TRAIN += ["--eval-freq", "100000", "--eval-episodes", "2", "--final-episodes", "2"]
TRAIN += ["--final-scenarios", "nominal"]


def _limited(argv: list[str], cwd: Path, limit: int | None) -> subprocess.CompletedProcess[str]:
    # a warm start (tests/warm_python.py) with the file-size limit set in the child
    return warm_python.run(
        [str(ROOT / argv[0]), *argv[1:]], cwd=cwd, env=ENV, timeout=300, file_size_limit=limit
    )


def _no_partial_file(folder: Path) -> None:
    assert not [p for p in folder.rglob("*") if ".tmp-" in p.name]
    for path in folder.rglob("*.json"):
        json.loads(path.read_text())


@pytest.mark.slow
def test_training_on_a_full_disk_stops_clearly_and_resumes(tmp_path: Path) -> None:
    runs = tmp_path / "runs"
    full = _limited([*TRAIN, "--runs-dir", str(runs)], tmp_path, LIMIT_BYTES)
    out = full.stdout + full.stderr
    assert full.returncode == 1, out[-3000:]
    assert "Traceback" not in out, out[-3000:]
    (line,) = [x for x in out.splitlines() if x.startswith("error:")]
    (run,) = runs.iterdir()
    assert "no room to write" in line and "File too large" in line
    assert f"{run} keeps no checkpoint yet" in line and f"--resume {run}" in line
    _no_partial_file(run)
    again = _limited(["train/ppo.py", "--resume", str(run)], tmp_path, None)
    assert again.returncode == 0, (again.stdout + again.stderr)[-3000:]
    assert "holds no checkpoint yet: training starts again from step 0" in again.stdout
    assert f"saved {run / 'model.zip'}" in again.stdout
    meta = json.loads((run / "run.json").read_text())
    assert meta["training"]["timesteps"] >= 4096
    _no_partial_file(run)


@pytest.mark.slow
def test_an_evaluation_on_a_full_disk_stops_clearly_its_folder_partial(tmp_path: Path) -> None:
    out = tmp_path / "out"
    argv = ["eval/evaluate.py", "--agents", "fixed-gain,lqg", "--scenarios", "nominal"]
    argv += ["--episodes", "5", "--out-dir", str(out)]
    full = _limited(argv, tmp_path, LIMIT_BYTES)
    assert full.returncode == 1, full.stderr[-3000:]
    assert "Traceback" not in full.stderr
    lines = [x for x in full.stderr.splitlines() if x.startswith("evaluate.py:")]
    assert len(lines) == 1 and "no room to write" in lines[0], full.stderr[-2000:]
    assert f"{out} is partial (no {COMPLETE_MARKER})" in lines[0]
    assert not (out / COMPLETE_MARKER).exists()
    _no_partial_file(out)
    again = _limited(argv, tmp_path, None)  # room again: the same command completes it
    assert again.returncode == 0 and (out / COMPLETE_MARKER).is_file(), again.stderr[-2000:]
