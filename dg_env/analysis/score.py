"""The normalized score: 0 = the paper's fixed gains, 100 = the best reference or the proven bound.

One number per scenario that other codebases can quote, as D4RL's normalized score is:

.. math::

    \\text{score} = 100\\,\\frac{J_{\\text{fixed}} - J}{J_{\\text{fixed}} - J_{\\text{top}}},
    \\qquad J = -\\text{mean return},

with :math:`J_{\\text{fixed}}` the expected cost of the paper's fixed-gain agent and
:math:`J_{\\text{top}}` the dual bound where the filter's model is exact (the information
relaxation of ``dg_env.analysis.dual_bound``, which knows the action box: no admissible policy
beats it, and on ``nominal`` the clipped ``lqg`` law meets it), elsewhere the best reference
(the better of ``lqg`` and ``mpc``). A negative score is worse than the paper; 100 is the
optimum where it is proven. The
unit J_fixed − J_top is measured paired; a scenario whose references are not resolved apart
(its 95 % half-width above 10 % of it: ``torquer-limited``, where every law saturates) has no
score, and :func:`score` says so rather than return noise.

The reference values come from the committed table ``docs/reference_costs.json``, written by
``python eval/reference_costs.py`` (each value says how it was obtained: exact moment
propagation, or Monte Carlo with its interval).
"""

from __future__ import annotations

import functools
import json
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from dg_env.files.package_data import DATA_DIR
from dg_env.params import Scenario
from dg_env.scenarios import load_scenario

REFERENCE_COSTS = DATA_DIR / "reference_costs.json"
"""The committed table of reference costs (``python eval/reference_costs.py`` writes it)."""
SCHEMA = "dg-env/reference-costs/v3"
"""The table's version: v3 adds the dual bound, the score's top where the filter is exact."""


class ScoreReference(NamedTuple):
    """The two ends of a scenario's score."""

    fixed_gain_cost: float
    """J of the paper's fixed gains (score 0)."""
    top_cost: float
    """J of the proven bound or the best reference (score 100)."""
    top: str
    """What the top is: ``dual bound`` or the best reference's name."""
    span: float
    """J_fixed − J_top, measured paired (the score's unit: 100 points)."""


def reference_costs(path: Path = REFERENCE_COSTS) -> dict[str, Any]:
    """The reference-cost table (``docs/reference_costs.json``), checked for its schema."""
    return _read_table(
        Path(path).resolve(), Path(path).stat().st_mtime_ns if Path(path).exists() else 0
    )


@functools.lru_cache(maxsize=4)
def _read_table(path: Path, mtime_ns: int) -> dict[str, Any]:
    # cached per file and modification time, so a regenerated table is read again
    try:
        table = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise FileNotFoundError(
            f"reference costs {path}: cannot read it ({exc}); regenerate it with "
            "`python eval/reference_costs.py`"
        ) from exc
    if table.get("schema") != SCHEMA:
        raise ValueError(
            f"reference costs {path}: table version {table.get('schema')!r} is not the one this "
            f"dg_env reads ({SCHEMA}); regenerate it with `python eval/reference_costs.py`"
        )
    scenarios: dict[str, Any] = table["scenarios"]
    return scenarios


def score_reference(
    scenario: str | Path | Scenario, path: Path = REFERENCE_COSTS
) -> ScoreReference:
    """J at score 0 and at score 100 for a bundled scenario (by name or Scenario object)."""
    name = load_scenario(scenario).name
    table = reference_costs(path)
    if name not in table:
        raise KeyError(
            f"no reference costs for scenario {name!r} in {path}; scored scenarios: "
            f"{', '.join(sorted(table))}"
        )
    row = table[name]
    span = row["score_range"]
    if not row["scored"]:
        raise ValueError(
            f"scenario {name!r} has no normalized score: its references are not resolved "
            f"apart (J_fixed − J_top = {span['value']:.3g} [{span['ci_low']:.3g}, "
            f"{span['ci_high']:.3g}], paired); compare expected costs there instead"
        )
    return ScoreReference(
        fixed_gain_cost=float(row["fixed_gain"]["cost"]),
        top_cost=float(row["fixed_gain"]["cost"]) - float(span["value"]),
        top=str(row["top"]["what"]),
        span=float(span["value"]),
    )


def score(
    scenario: str | Path | Scenario, mean_return: float, path: Path = REFERENCE_COSTS
) -> float:
    """The normalized score of a policy's mean return on a bundled scenario (module docstring).

    Examples
    --------
    >>> ref = score_reference("nominal")
    >>> score("nominal", -ref.fixed_gain_cost), round(score("nominal", -ref.top_cost), 9)
    (0.0, 100.0)
    """
    if isinstance(mean_return, bool) or not isinstance(mean_return, int | float | np.floating):
        raise ValueError(f"mean_return must be a number, got {type(mean_return).__name__}")
    if not np.isfinite(mean_return):
        raise ValueError(f"mean_return must be finite, got {mean_return}")
    ref = score_reference(scenario, path)
    # score = 100 (J_fixed − J) / (J_fixed − J_top), J = −mean return
    return 100.0 * (ref.fixed_gain_cost + float(mean_return)) / (ref.fixed_gain_cost - ref.top_cost)
