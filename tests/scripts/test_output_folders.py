"""Output folders like run folders: a script's ``--out-dir`` is locked while it writes (a second
run into it exits at once, naming the holder), its files are written atomically with a
completion marker last, an empty path is refused, and SIGINT (SIGTERM) at a random point, drawn
from a seed, ends it with one line and exit 130 (143), the folder visibly partial and every
file in it whole."""

from __future__ import annotations

import json
import os
import random
import signal
import time
from pathlib import Path

import pytest
import warm_python

from dg_env.cli import COMPLETE_MARKER, output_folder
from dg_env.files.folder_lock import LOCK_FILE

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "MPLBACKEND": "Agg"}
ENV.update(OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
EVALUATE = ["eval/evaluate.py", "--agents", "fixed-gain,lqg", "--scenarios", "nominal,paper"]
SLOW_EVALUATE = [*EVALUATE, "--episodes", "400", "--n-boot", "20000"]
"""An evaluation of a few seconds, long enough to be interrupted or raced."""


def _evaluate(out: Path, log: Path, *extra: str) -> warm_python.WarmProcess | object:
    argv = [str(ROOT / SLOW_EVALUATE[0]), *SLOW_EVALUATE[1:], "--out-dir", str(out), *extra]
    return warm_python.popen(
        argv, cwd=out.parent, env=ENV, stdout=log, stderr=log.with_suffix(".err")
    )


def _wait_locked(out: Path, proc: object) -> None:
    # the process has written its pid into the lock: it holds the folder (an earlier run's
    # pid may still be there: the kernel frees a lock at exit without clearing the file)
    deadline = time.monotonic() + 120
    mine = f"pid {proc.pid} "  # type: ignore[attr-defined]
    while not ((out / LOCK_FILE).is_file() and mine in (out / LOCK_FILE).read_text()):
        assert proc.poll() is None and time.monotonic() < deadline  # type: ignore[attr-defined]
        time.sleep(0.02)


def _whole(out: Path) -> None:
    # every file there is whole: the JSON parses, no temporary is left
    for path in out.iterdir():
        assert ".tmp-" not in path.name, path
        if path.suffix == ".json":
            json.loads(path.read_text())


@pytest.mark.parametrize("empty", ["", ".", " "])
def test_an_empty_output_folder_is_refused(empty: str) -> None:
    with pytest.raises(SystemExit, match=r"--out-dir: give a folder"):
        output_folder(Path(empty))


@pytest.mark.slow
def test_a_second_run_into_a_folder_in_use_refuses_naming_the_holder(tmp_path: Path) -> None:
    out = tmp_path / "out"
    first = _evaluate(out, tmp_path / "first.log")
    _wait_locked(out, first)
    second = warm_python.run(
        [str(ROOT / EVALUATE[0]), *EVALUATE[1:], "--episodes", "5", "--out-dir", str(out)],
        cwd=tmp_path,
        env=ENV,
        timeout=120,
    )
    assert second.returncode != 0
    assert f"--out-dir: {out} is in use by pid {first.pid}" in second.stderr, second.stderr  # type: ignore[attr-defined]
    assert "Traceback" not in second.stderr
    assert first.wait(timeout=300) == 0  # type: ignore[attr-defined]
    assert (out / COMPLETE_MARKER).is_file()  # the first run's files are its own, whole
    _whole(out)
    results = json.loads((out / "evaluation.json").read_text())
    assert results["scenarios"]["nominal"]["episodes"] == 400


N_INTERRUPTS = 4


@pytest.mark.slow
@pytest.mark.parametrize("case", range(N_INTERRUPTS))
def test_an_interrupted_run_in_a_reused_folder_leaves_it_visibly_partial(
    tmp_path: Path, case: int
) -> None:
    rng = random.Random(20261225 + case)
    out = tmp_path / "out"
    done = warm_python.run(
        [str(ROOT / EVALUATE[0]), *EVALUATE[1:], "--episodes", "5", "--out-dir", str(out)],
        cwd=tmp_path,
        env=ENV,
        timeout=120,
    )
    assert done.returncode == 0 and (out / COMPLETE_MARKER).is_file(), done.stderr[-2000:]
    sig, code, word = rng.choice(
        [(signal.SIGINT, 130, "interrupted (Ctrl-C)"), (signal.SIGTERM, 143, "terminated")]
    )
    proc = _evaluate(out, tmp_path / "again.log")
    _wait_locked(out, proc)
    time.sleep(rng.uniform(0.0, 2.0))
    if proc.poll() is not None:  # type: ignore[attr-defined]
        pytest.skip("the run ended before the signal (a fast host): nothing to interrupt")
    os.kill(proc.pid, sig)  # type: ignore[attr-defined]
    assert proc.wait(timeout=120) == code  # type: ignore[attr-defined]
    err = (tmp_path / "again.err").read_text()
    lines = [line for line in err.splitlines() if line.strip() and "evaluate.py:" in line]
    assert lines == [f"evaluate.py: {word}; {out} is partial (no {COMPLETE_MARKER})"], err
    assert "Traceback" not in err
    assert not (out / COMPLETE_MARKER).exists()  # visibly partial
    _whole(out)
