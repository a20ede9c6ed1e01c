"""dg_env.progress and the training's progress callback: status lines without a terminal (on an
injected clock: nothing here sleeps or reads the wall clock), a bar on one that ends at its
total, the step count SB3 will reach, and a tiny real training run's captured output.

Order as in STYLE.md: exact (the lines on a fake clock, the SB3 totals) → API (the bar, the
environment variable, the callback on a resumed model) → smoke (train/ppo.py in a subprocess).
"""

from __future__ import annotations

import io
import os
import re
from pathlib import Path

import pytest
import torch
import warm_python
from stable_baselines3 import PPO, SAC

from dg_env.progress import INTERVAL_ENV, Progress, interval_from_env, track
from dg_env.scenarios import load_scenario
from dg_env.training import make_vec_env
from dg_env.training.callbacks import ProgressCallback, final_timesteps

ROOT = Path(__file__).resolve().parents[2]
torch.set_num_threads(1)

STATUS = re.compile(
    r"^train: (\d+)/(\d+) steps \(\d+%\), (?:[\d.]+|\?) steps/s, elapsed \d+:\d\d, "
    r"ETA (?:\d+:\d\d|\?)(?: \| .*)?$"
)
"""A training status line."""


class Clock:
    """A settable clock: ``clock.t`` seconds."""

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


class TTY(io.StringIO):
    """A stream that says it is a terminal."""

    def isatty(self) -> bool:
        return True


def lines(out: io.StringIO) -> list[str]:
    return out.getvalue().splitlines()


# --------------------------------------------------------------------------- exact: the lines


def test_status_lines_show_done_total_rate_elapsed_eta_and_a_final_line() -> None:
    out, clock = io.StringIO(), Clock()
    p = Progress(100, "demo", stream=out, interval_s=5.0, clock=clock)
    for _ in range(10):
        clock.t += 1.0
        p.update(10)
    p.close()
    assert lines(out) == [
        "demo: 50/100 steps (50%), 10 steps/s, elapsed 0:05, ETA 0:05",
        "demo: done 100/100 steps in 0:10 (10 steps/s)",
    ]


def test_status_lines_respect_the_interval() -> None:
    out, clock = io.StringIO(), Clock()
    p = Progress(1000, "demo", stream=out, interval_s=5.0, clock=clock)
    for _ in range(23):
        clock.t += 1.0
        p.update()
    # due at 5, 10, 15 and 20 s only; nothing at 1–4, 6–9, … or 21–23
    assert [line.split(" steps")[0] for line in lines(out)] == [
        f"demo: {n}/1000" for n in (5, 10, 15, 20)
    ]
    clock.t += 1.75  # 4.75 s since the last line
    p.update()
    assert len(lines(out)) == 4
    clock.t += 0.25  # 5 s
    p.update()
    assert len(lines(out)) == 5


def test_status_lines_carry_the_extra_field() -> None:
    out, clock = io.StringIO(), Clock()
    with Progress(10, "evaluate", stream=out, interval_s=0.0, clock=clock) as p:
        p.set_extra("nominal: lqg")
        clock.t = 2.0
        p.update(4)
    assert lines(out) == [
        "evaluate: 4/10 steps (40%), 2.0 steps/s, elapsed 0:02, ETA 0:03 | nominal: lqg",
        "evaluate: stopped at 4/10 steps in 0:02 (2.0 steps/s) | nominal: lqg",
    ]


def test_a_resumed_count_starts_at_initial_and_rates_only_this_session() -> None:
    out, clock = io.StringIO(), Clock()
    p = Progress(100, "train", stream=out, interval_s=0.0, clock=clock, initial=40)
    clock.t = 10.0
    p.update_to(60)
    assert lines(out) == ["train: 60/100 steps (60%), 2.0 steps/s, elapsed 0:10, ETA 0:20"]


def test_overshooting_updates_end_at_the_total() -> None:
    out, clock = io.StringIO(), Clock()
    p = Progress(100, "train", stream=out, interval_s=0.0, clock=clock)
    clock.t = 1.0
    p.update_to(150)
    p.update(7)
    p.close()
    assert p.n == 100
    assert lines(out) == ["train: done 100/100 steps in 0:01 (100 steps/s)"]


def test_rates_below_one_per_second_are_seconds_per_unit() -> None:
    out, clock = io.StringIO(), Clock()
    p = Progress(3, "Monte Carlo", "scenario", stream=out, interval_s=0.0, clock=clock)
    clock.t = 40.0
    p.update()
    assert lines(out) == [
        "Monte Carlo: 1/3 scenarios (33%), 40.0 s/scenario, elapsed 0:40, ETA 1:20"
    ]


def test_disabled_shows_nothing() -> None:
    for out in (io.StringIO(), TTY()):
        with Progress(10, "x", stream=out, enabled=False, interval_s=0.0) as p:
            p.set_extra("y")
            p.update(20)
        assert out.getvalue() == ""


def test_track_yields_every_item_and_closes() -> None:
    out = io.StringIO()
    items = list(track(["a", "b", "c"], "jobs", "job", stream=out))
    assert items == ["a", "b", "c"]
    assert lines(out)[-1].startswith("jobs: done 3/3 jobs in ")


# --------------------------------------------------------------------------- exact: SB3 totals


def test_final_timesteps_rounds_up_to_whole_rollouts() -> None:
    venv = make_vec_env(load_scenario("nominal"), 4, 0, None)
    ppo = PPO("MlpPolicy", venv, n_steps=256, batch_size=64, device="cpu")
    assert final_timesteps(ppo, 1500) == 2048  # rollouts of 4 × 256
    assert final_timesteps(ppo, 2048) == 2048
    ppo.num_timesteps = 1024  # resumed
    assert final_timesteps(ppo, 1024 + 1) == 2048
    assert final_timesteps(ppo, 1000) == 1024  # nothing left to run
    sac = SAC("MlpPolicy", venv, buffer_size=1000, train_freq=2, device="cpu")
    assert final_timesteps(sac, 1001) == 1008  # rollouts of 2 × 4
    venv.close()


# --------------------------------------------------------------------------- API


def test_the_bar_ends_at_its_total_when_updates_overshoot() -> None:
    out = TTY()
    with Progress(10, "bar", stream=out) as p:
        for _ in range(4):
            p.update(4)
    assert p.n == 10
    last = out.getvalue().replace("\r", "\n").splitlines()[-1]
    assert "10/10" in last and "100%" in last, last
    assert "16/10" not in out.getvalue() and "12/10" not in out.getvalue()


def test_interval_from_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(INTERVAL_ENV, raising=False)
    assert interval_from_env() == 5.0
    monkeypatch.setenv(INTERVAL_ENV, "0.5")
    assert interval_from_env() == 0.5
    assert Progress(1, stream=io.StringIO()).interval_s == 0.5
    for bad in ("soon", "-1", "nan"):
        monkeypatch.setenv(INTERVAL_ENV, bad)
        with pytest.raises(ValueError, match=INTERVAL_ENV):
            interval_from_env()


def test_the_callback_of_a_resumed_model_starts_at_its_step_count(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setenv(INTERVAL_ENV, "0")
    venv = make_vec_env(load_scenario("nominal"), 4, 0, None)
    model = PPO("MlpPolicy", venv, n_steps=128, batch_size=256, n_epochs=1, device="cpu")
    model.learn(512)
    out = io.StringIO()
    callback = ProgressCallback(lambda: "latest", stream=out)
    model.learn(600, callback=callback, reset_num_timesteps=False)  # rounds up to 1536
    venv.close()
    got = lines(out)
    assert model.num_timesteps == 1536
    assert got[0].startswith("train: 512/1536 steps (33%), ? steps/s"), got[0]
    assert got[-1].startswith("train: done 1536/1536 steps in "), got[-1]
    assert got[-1].endswith(" | latest")
    assert all(STATUS.match(line) for line in got[:-1]), got[:3]


# --------------------------------------------------------------------------- smoke: train/ppo.py


@pytest.mark.slow
def test_a_tiny_training_run_without_a_terminal_prints_status_lines(tmp_path: Path) -> None:
    env = {**os.environ, "MPLBACKEND": "Agg", "OMP_NUM_THREADS": "1", INTERVAL_ENV: "0"}
    argv = ["train/ppo.py", "--total-timesteps", "2048", "--n-envs", "4"]
    argv += ["--eval-freq", "512", "--eval-episodes", "4", "--checkpoint-freq", "100000"]
    argv += ["--final-episodes", "4", "--final-scenarios", "nominal"]
    argv += ["--runs-dir", str(tmp_path / "runs")]
    # output to files: not a TTY (a warm start: tests/warm_python.py)
    proc = warm_python.run(argv, cwd=ROOT, env=env, timeout=180)  # the timeout: a hung script
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    err = proc.stderr.splitlines()
    status = [m for m in map(STATUS.match, err) if m]
    assert len(status) > 10, proc.stderr[-3000:]
    assert all(m.group(2) == "2048" and int(m.group(1)) < 2048 for m in status)
    counts = [int(m.group(1)) for m in status]
    assert counts == sorted(counts)
    assert any("| eval@" in m.group(0) and "vs fixed-gain" in m.group(0) for m in status)
    finals = [line for line in err if line.startswith("train: done ")]
    assert len(finals) == 1 and finals[0].startswith("train: done 2048/2048 steps in ")
    assert any(line.startswith("evaluate: done ") for line in err), proc.stderr[-3000:]
    assert "\r" not in proc.stderr  # no bar redrawn in a log
