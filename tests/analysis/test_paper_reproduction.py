"""The paper's closed loop (:func:`dg_env.analysis.rollout.closed_loop` with the fixed-gain law) as
an API, and ``eval/reproduce_paper.py`` itself in a subprocess (smoke)."""

from __future__ import annotations

import json
import os
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import warm_python

from dg_env import cli as _cli
from dg_env.agents.fixed_gain import FixedGainAgent
from dg_env.analysis.rollout import ClosedLoopRun, closed_loop
from dg_env.physics.model import StateIndex
from dg_env.scenarios import load_scenario

ROOT = Path(__file__).resolve().parents[2]
ROW_IDS = [
    "heading_error",
    "observability",
    "heading_1deg",
    "heading_179deg",
    "z_compensation",
    "drift_2dph",
    "omega_x_estimate",
]
ROW_KEYS = ("id", "claim", "paper", "ours", "filter_sigma", "criterion", "agrees", "data")


def paper_loop(runs: int, seed: int, zcomp: bool = False) -> ClosedLoopRun:
    """The paper's law on ``paper``, as eval/reproduce_paper.py runs it."""
    law = FixedGainAgent(load_scenario("paper").limits, z_compensation=zcomp)
    return closed_loop("paper", law.control, runs=runs, seed=seed)


# ---------------------------------------------------------------- API


def test_closed_loop_arrays_and_control_law() -> None:
    run = paper_loop(runs=5, seed=3)
    T = 300
    assert run.t_s.shape == (T + 1,) and run.x.shape == (T + 1, 5, 9)
    assert run.x_hat.shape == (T + 1, 5, 9) and run.u.shape == (T, 5, 3)
    assert run.sigma.shape == (T + 1, 9)
    # u_k = [k1 β̂_k, k2 γ̂_k, k3 δV̂_N,k] with the paper's gains
    np.testing.assert_array_equal(run.u, np.array([-0.2, -0.2, -0.1]) * run.x_hat[:-1, :, :3])


def test_zcomp_feeds_the_z_drift_estimate_with_common_random_numbers() -> None:
    plain = paper_loop(runs=4, seed=1)
    comp = paper_loop(runs=4, seed=1, zcomp=True)
    # the same seed draws the same initial truth for both variants
    np.testing.assert_array_equal(plain.x[0], comp.x[0])
    # u_z = k2 γ̂ − ω̂_z^s
    np.testing.assert_allclose(
        comp.u[:, :, 1],
        -0.2 * comp.x_hat[:-1, :, StateIndex.GAMMA] - comp.x_hat[:-1, :, StateIndex.OMEGA_Z_S],
        rtol=1e-15,
        atol=0,
    )
    # the filter knows the control: the estimation error is the same with and without zcomp
    np.testing.assert_allclose(plain.x - plain.x_hat, comp.x - comp.x_hat, rtol=0, atol=1e-12)


def test_closed_loop_rejects_bad_arguments() -> None:
    law = FixedGainAgent(load_scenario("paper").limits).control
    with pytest.raises(ValueError, match="runs"):
        closed_loop("paper", law, runs=0, seed=0)
    with pytest.raises(ValueError, match="gains"):
        FixedGainAgent(load_scenario("paper").limits, (1.0, 2.0))  # type: ignore[arg-type]


@dataclass
class _Demo:
    """Demo arguments."""

    runs: int = 3
    """number of runs"""
    scale: float = 0.5
    """a scale factor"""
    out_dir: Path = Path("x")
    """where to write"""
    verbose: bool = False
    """talk more"""
    gains: tuple[float, ...] = (1.0, 2.0)
    """some gains"""


def test_cli_parses_dataclass_fields_with_docstrings_as_help() -> None:
    parser = _cli.build_parser(_Demo)
    text = parser.format_help()
    for flag, doc in (
        ("--runs", "number of runs"),
        ("--out-dir", "where to write"),
        ("--verbose", "talk more"),
        ("--gains", "some gains"),
    ):
        assert flag in text and doc in text
    args = _cli.parse_args(
        _Demo, ["--runs", "7", "--verbose", "--gains", "3", "4", "5", "--out-dir", "y"]
    )
    assert args == _Demo(runs=7, scale=0.5, out_dir=Path("y"), verbose=True, gains=(3.0, 4.0, 5.0))
    assert _cli.parse_args(_Demo, []) == _Demo()
    with pytest.raises(SystemExit):
        _cli.parse_args(_Demo, ["--runs", "many"])


# ---------------------------------------------------------------- smoke


def _reproduce(*argv: str) -> subprocess.CompletedProcess[str]:
    return warm_python.run(
        ["eval/reproduce_paper.py", *argv],
        cwd=ROOT,
        env={**os.environ, "MPLBACKEND": "Agg"},
        timeout=300,
    )


@pytest.mark.slow
def test_reproduce_script_writes_figures_and_table(tmp_path: Path) -> None:
    out = tmp_path / "paper"
    res = _reproduce("--runs", "8", "--seed", "5", "--out-dir", str(out))
    assert res.returncode == 0, res.stderr
    for name in ("fig4.png", "fig5.png", "reproduction.md", "reproduction.json"):
        assert (out / name).stat().st_size > 0, name
    assert (out / "fig4.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    doc = json.loads((out / "reproduction.json").read_text())
    assert doc["schema_version"] == 2
    assert doc["args"]["runs"] == 8 and doc["args"]["seed"] == 5
    assert [r["id"] for r in doc["rows"]] == ROW_IDS
    for row in doc["rows"]:
        assert tuple(row) == ROW_KEYS
        assert isinstance(row["agrees"], bool) and isinstance(row["data"], dict)
        assert all(isinstance(row[k], str) for k in ("claim", "paper", "ours", "criterion"))
    heading = doc["rows"][0]["data"]
    lo, hi = heading["ci95_arcmin"]
    assert lo <= heading["mean_arcmin"] <= hi and heading["filter_sigma_arcmin"] > 0
    # the paper's side of every row is the data file's
    assert doc["rows"][0]["paper"] == "6.7 arcmin (Fig. 4 legend: gamust = 6.64478 arcmin)"
    md = (out / "reproduction.md").read_text()
    assert md.count("\n| ") == len(ROW_IDS) + 1  # header + one row per result
    assert "Generated by `python eval/reproduce_paper.py --runs 8 --seed 5`" in md


@pytest.mark.slow
def test_reproduce_script_rejects_a_bad_paper_values_file(tmp_path: Path) -> None:
    """A result without its number is an error naming the key and the file, before any run."""
    text = (ROOT / "docs/paper/paper_values.yaml").read_text()
    bad = tmp_path / "values.yaml"
    bad.write_text(text.replace("value_dph: 0.2527811", "value_dph: about a quarter"))
    res = _reproduce("--runs", "2", "--paper-values", str(bad), "--out-dir", str(tmp_path / "o"))
    assert res.returncode != 0
    assert f"{bad}: omega_x_estimate.value_dph must be a number" in res.stderr
    assert not (tmp_path / "o" / "reproduction.json").exists()


@pytest.mark.slow
def test_reproduce_script_help() -> None:
    res = _reproduce("--help")
    assert res.returncode == 0, res.stderr
    assert "--runs" in res.stdout and "Monte Carlo runs per scenario" in res.stdout
