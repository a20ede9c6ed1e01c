"""Output folders like run folders: a script's ``--out-dir`` is locked while it writes (a second
run into it exits at once, naming the holder), its files are written atomically with a
completion marker last, an empty path is refused, and SIGINT (SIGTERM) at a random point, drawn
from a seed, ends it with one line and exit 130 (143), the folder visibly partial and every
file in it whole."""

from __future__ import annotations

import contextlib
import io
import json
import os
import random
import runpy
import signal
import sys
import time
from pathlib import Path
from typing import Any

import pytest
import warm_python

from dg_env.cli import COMPLETE_MARKER, output_folder
from dg_env.files.folder_lock import LOCK_FILE, FolderLock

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


INTERRUPTED = {
    "eval/evaluate.py": (["--episodes", "5"], SLOW_EVALUATE[1:], 4),
    "eval/reproduce_paper.py": (["--runs", "8"], ["--runs", "200"], 1),
    "eval/sweep.py": (
        ["--episodes", "2", "--heading-step-deg", "180"],
        ["--episodes", "20", "--heading-step-deg", "90"],
        1,
    ),
}
"""Script → (tiny arguments of the first, complete run; arguments of a run of a few seconds, the
one interrupted; seeded interruptions)."""


@pytest.mark.slow
@pytest.mark.parametrize(
    ("script", "case"),
    [(script, case) for script, (_, _, n) in INTERRUPTED.items() for case in range(n)],
)
def test_an_interrupted_run_in_a_reused_folder_leaves_it_visibly_partial(
    tmp_path: Path, script: str, case: int
) -> None:
    tiny, slow, _ = INTERRUPTED[script]
    rng = random.Random(20261225 + case + (0 if script == EVALUATE[0] else len(script)))
    out = tmp_path / "out"
    done = warm_python.run(
        [str(ROOT / script), *tiny, "--out-dir", str(out)], cwd=tmp_path, env=ENV, timeout=120
    )
    assert done.returncode == 0 and (out / COMPLETE_MARKER).is_file(), done.stderr[-2000:]
    sig, code, word = rng.choice(
        [(signal.SIGINT, 130, "interrupted (Ctrl-C)"), (signal.SIGTERM, 143, "terminated")]
    )
    log = tmp_path / "again.log"
    proc: Any = warm_python.popen(
        [str(ROOT / script), *slow, "--out-dir", str(out)],
        cwd=tmp_path,
        env=ENV,
        stdout=log,
        stderr=log.with_suffix(".err"),
    )
    _wait_locked(out, proc)
    time.sleep(rng.uniform(0.0, 2.0))
    if proc.poll() is not None:
        pytest.skip("the run ended before the signal (a fast host): nothing to interrupt")
    os.kill(proc.pid, sig)
    assert proc.wait(timeout=120) == code
    err = (tmp_path / "again.err").read_text()
    name = Path(script).name
    lines = [line for line in err.splitlines() if line.strip() and f"{name}:" in line]
    assert lines == [f"{name}: {word}; {out} is partial (no {COMPLETE_MARKER})"], err
    assert "Traceback" not in err
    assert not (out / COMPLETE_MARKER).exists()  # visibly partial
    _whole(out)


OWNED_FOLDERS = {
    "eval/evaluate.py": [*EVALUATE[1:], "--episodes", "5"],
    "eval/dual_bound.py": ["--episodes", "10", "--scenarios", "nominal"],
    "eval/evaluate_weave.py": ["--grid-episodes", "4", "--episodes", "4"],
    "eval/reference_costs.py": ["--scenarios", "paper", "--episodes", "10"],
    "eval/reproduce_paper.py": ["--runs", "8"],
    "eval/sweep.py": ["--episodes", "2", "--heading-step-deg", "180"],
    "eval/results.py": ["--algos", "ppo", "--seeds", "0", "--scenarios", "paper"],
    "train/rllib_ppo.py": ["--iterations", "1"],
    "train/search.py": ["--trials", "1", "--budget", "4096"],
    "eval/time_to_target.py": ["--recipes", "ppo", "--seeds", "0", "--total-timesteps", "2048"],
    "eval/plan_weave.py": [
        *("--scenarios", "weave-heading-1deg", "--spacing", "60", "--episodes", "4"),
    ],
}
"""Every script that owns its ``--out-dir`` (:func:`dg_env.cli.output_folder`), with valid tiny
arguments."""


def test_every_script_with_an_output_folder_is_covered() -> None:
    owners = {
        str(p.relative_to(ROOT))
        for folder in ("train", "eval", "tools")
        for p in (ROOT / folder).glob("*.py")
        if "output_folder(args.out_dir)" in p.read_text()
    }
    assert owners == set(OWNED_FOLDERS)


FAST_OWNERS = {"eval/evaluate.py", "eval/reproduce_paper.py"}
"""The fast tier's sample of the scripts above (the others import more: Ray, RLlib, the weave)."""


@pytest.mark.parametrize(
    "script",
    [
        s if s in FAST_OWNERS else pytest.param(s, marks=pytest.mark.slow)
        for s in sorted(OWNED_FOLDERS)
    ],
)
def test_every_script_refuses_a_folder_in_use_before_any_work(
    script: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # the folder locked by this process (flock: a second open file conflicts in one process
    # too); the script, run in-process, must stop at its output folder, naming the holder
    out = tmp_path / "out"
    out.mkdir()
    (out / "kept.json").write_text("{}")
    lock = FolderLock(out)
    held = (out / LOCK_FILE).read_text()
    try:
        monkeypatch.chdir(tmp_path)
        monkeypatch.setattr(sys, "argv", [script, *OWNED_FOLDERS[script], "--out-dir", str(out)])
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            with pytest.raises(SystemExit) as stop:
                runpy.run_path(str(ROOT / script), run_name="__main__")
        assert (out / LOCK_FILE).read_text() == held  # the holder's record untouched
    finally:
        lock.release()
    code = stop.value.code
    message = code if isinstance(code, str) else err.getvalue()
    assert code not in (0, None), script
    assert f"--out-dir: {out} is in use by pid {os.getpid()}" in str(message), message
    assert "Traceback" not in err.getvalue()
    assert sorted(p.name for p in out.iterdir()) == sorted([LOCK_FILE, "kept.json"])
    assert (out / "kept.json").read_text() == "{}"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # nothing written beside it
