"""The normalized score: 0 = the paper's fixed gains, 100 = the best reference or the proven bound.

One number per scenario that other codebases can quote, as D4RL's normalized score is:

.. math::

    \\text{score} = 100\\,\\frac{J_{\\text{fixed}} - J}{J_{\\text{fixed}} - J_{\\text{top}}},
    \\qquad J = -\\text{mean return},

with :math:`J_{\\text{fixed}}` the expected cost of the paper's fixed-gain agent and
:math:`J_{\\text{top}}` the proven lower bound where the filter's model is exact (the exact cost
of unconstrained LQG, which no admissible policy beats), elsewhere the best reference (the
better of ``lqg`` and ``mpc``). A negative score is worse than the paper; 100 is the optimum
where it is proven (a policy that respects the action box gets close to it, not above).

The reference values come from the committed table ``docs/reference_costs.json``, written by
``python eval/reference_costs.py`` (each value says how it was obtained: exact moment
propagation, or Monte Carlo with its interval).
"""

from __future__ import annotations

import functools
import json
from pathlib import Path
from typing import Any, NamedTuple

from dg_env.config import load_scenario
from dg_env.params import Scenario

REFERENCE_COSTS = Path(__file__).resolve().parent.parent / "docs" / "reference_costs.json"
"""The committed table of reference costs (``python eval/reference_costs.py`` writes it)."""
SCHEMA = "dg-env/reference-costs/v1"


class ScoreReference(NamedTuple):
    """The two ends of a scenario's score."""

    fixed_gain_cost: float
    """J of the paper's fixed gains (score 0)."""
    top_cost: float
    """J of the proven bound or the best reference (score 100)."""
    top: str
    """What the top is: ``lower bound`` or the best reference's name."""


@functools.lru_cache(maxsize=4)
def reference_costs(path: Path = REFERENCE_COSTS) -> dict[str, Any]:
    """The reference-cost table (``docs/reference_costs.json``), checked for its schema."""
    try:
        table = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise FileNotFoundError(
            f"reference costs {path}: cannot read it ({exc}); regenerate it with "
            "`python eval/reference_costs.py`"
        ) from exc
    if table.get("schema") != SCHEMA:
        raise ValueError(f"reference costs {path}: schema {table.get('schema')!r}, not {SCHEMA}")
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
    return ScoreReference(
        fixed_gain_cost=float(row["fixed_gain"]["cost"]),
        top_cost=float(row["top"]["cost"]),
        top=str(row["top"]["what"]),
    )


def score(
    scenario: str | Path | Scenario, mean_return: float, path: Path = REFERENCE_COSTS
) -> float:
    """The normalized score of a policy's mean return on a bundled scenario (module docstring).

    Examples
    --------
    >>> ref = score_reference("nominal")
    >>> score("nominal", -ref.fixed_gain_cost), score("nominal", -ref.top_cost)
    (0.0, 100.0)
    """
    ref = score_reference(scenario, path)
    # score = 100 (J_fixed − J) / (J_fixed − J_top), J = −mean return
    return 100.0 * (ref.fixed_gain_cost + float(mean_return)) / (ref.fixed_gain_cost - ref.top_cost)
