"""Exact: ``eval/time_to_target.py``'s reading of a learning curve (the first point at or below
the target, the last point, or "not reached"), and its table row for each case."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from dg_env.distributed.grid import load_script

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = load_script(ROOT / "eval" / "time_to_target.py")


def _point(steps: int, gap: float, wall: float) -> dict[str, Any]:
    return {
        "timesteps": steps,
        "gap_to_lqg": gap,
        "gap_to_lqg_ci_low": gap - 0.005,
        "gap_to_lqg_ci_high": gap + 0.005,
        "wall_s": wall,
    }


def test_the_first_point_at_or_below_the_target_is_the_time_to_it() -> None:
    gaps = [(0, 3.0, 1.0), (1000, 0.011, 9.0), (2000, 0.01, 17.0), (3000, 0.002, 25.0)]
    gaps += [(4000, 0.02, 33.0)]
    curve = {"scenario": "nominal", "points": [_point(*g) for g in gaps]}
    found = SCRIPT.reached(curve, 0.01)
    assert found["first"]["timesteps"] == 2000 and found["last"]["timesteps"] == 4000
    row = SCRIPT._row("ppo-s0", found)
    assert row == "| ppo-s0 | nominal | 2,000 | 17 | 1.00 % [0.50, 1.50] | 2.00 % [1.50, 2.50] |"
    never = SCRIPT.reached(curve, 0.001)
    assert never["first"] is None
    assert SCRIPT._row("ppo-s1", never).startswith("| ppo-s1 | nominal | not reached | — | — |")


def test_a_curve_written_before_the_interval_and_the_clock_reads_without_them() -> None:
    old = {"scenario": "nominal", "points": [{"timesteps": 500, "gap_to_lqg": 0.0}]}
    row = SCRIPT._row("old", SCRIPT.reached(old, 0.01))
    assert row == "| old | nominal | 500 | — | 0.00 % [no interval] | 0.00 % [no interval] |"
