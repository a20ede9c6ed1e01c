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

A weave scenario (the fourth action, ``DirectionalGyroWeave-v0``) has its own ends: 0 = ``lqg``
without a weave, 100 = the planned weave (the open-loop heading plan that minimizes the exact
expected cost, with time-varying LQG along it: :mod:`dg_env.analysis.weave_plan`), both exact,
from the committed table ``dg_env/data/weave_plans.json`` that ``python eval/plan_weave.py``
writes. Above 100 beats the best plan found (a local optimum, not a bound).
"""

from __future__ import annotations

import functools
import hashlib
import math
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from dg_env.files.package_data import DATA_DIR
from dg_env.files.strict_json import content_digest, read_json_object
from dg_env.params import Scenario
from dg_env.scenarios import load_scenario

REFERENCE_COSTS = DATA_DIR / "reference_costs.json"
"""The committed table of reference costs (``python eval/reference_costs.py`` writes it)."""
SCHEMA = "dg-env/reference-costs/v4"
"""The table's version: v3 added the dual bound, the score's top where the filter is exact; v4
a digest of each row (:func:`row_digest`)."""
REGENERATE = "regenerate it with `python eval/reference_costs.py`"
WEAVE_PLANS = DATA_DIR / "weave_plans.json"
"""The committed table of the weave scenarios' planned weaves and their exact costs
(``python eval/plan_weave.py`` writes it): the weave score's two ends, and the plans of the
``planned-weave`` agent."""
WEAVE_SCHEMA = "dg-env/weave-plans/v1"
REGENERATE_WEAVE = (
    "regenerate it with `python eval/plan_weave.py --table dg_env/data/weave_plans.json`"
)


class ScoreReference(NamedTuple):
    """The two ends of a scenario's score."""

    fixed_gain_cost: float
    """J at score 0: the paper's fixed gains (a weave scenario: ``lqg`` without a weave)."""
    top_cost: float
    """J of the proven bound or the best reference (score 100)."""
    top: str
    """What the top is: ``dual bound`` or the best reference's name."""
    span: float
    """J_fixed − J_top, measured paired (the score's unit: 100 points)."""


def scenario_fingerprint(scenario: Scenario) -> str:
    """A digest of the scenario's content (its frozen dataclass repr): a reference-table row is
    never used for a different scenario that shares its name."""
    return hashlib.sha256(repr(scenario).encode()).hexdigest()[:16]


def weave_fingerprint(scenario: Scenario) -> str:
    """:func:`scenario_fingerprint` with the ``weave`` section too (which the scenario's repr
    leaves out, so that the three-action envs' rows do not depend on it): a weave-plan row is
    never used for a scenario with another rate limit or route cost."""
    text = repr(scenario) + repr(scenario.weave)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def row_digest(row: dict[str, Any]) -> str:
    """The SHA-256 of a row's content without its own ``digest`` (the row as the file holds it):
    ``eval/reference_costs.py`` records it, the reader refuses a row that no longer matches, so
    a row edited by hand is an error, not a silently different score."""
    return content_digest({k: v for k, v in row.items() if k != "digest"})


def reference_costs(path: Path = REFERENCE_COSTS) -> dict[str, Any]:
    """The reference-cost table's rows by scenario name (``docs/reference_costs.json``), the
    file checked for its schema, each row for its digest (a ValueError naming the file and the
    row otherwise)."""
    return _table(path, _REFERENCE_TABLE)


class _Table(NamedTuple):
    # a committed table of rows by scenario: what it is called, its schema, how to remake it
    what: str
    noun: str
    schema: str
    script: str
    regenerate: str


_REFERENCE_TABLE = _Table(
    "reference costs", "reference-cost table", SCHEMA, "eval/reference_costs.py", REGENERATE
)
_WEAVE_TABLE = _Table(
    "weave plans", "weave-plan table", WEAVE_SCHEMA, "eval/plan_weave.py", REGENERATE_WEAVE
)


def _table(path: Path, kind: _Table) -> dict[str, Any]:
    path = Path(path)
    return _read_table(path.resolve(), path.stat().st_mtime_ns if path.exists() else 0, kind)


@functools.lru_cache(maxsize=8)
def _read_table(path: Path, mtime_ns: int, kind: _Table) -> dict[str, Any]:
    # cached per file and modification time, so a regenerated table is read again
    what, regenerate = kind.what, kind.regenerate
    try:
        table = read_json_object(path, kind.noun)
    except FileNotFoundError as exc:
        raise FileNotFoundError(f"{what} {exc}; {regenerate}") from exc
    except ValueError as exc:
        raise ValueError(f"{what} {exc}; {regenerate}") from exc
    if table.get("schema") != kind.schema:
        raise ValueError(
            f"{what} {path}: table version {table.get('schema')!r} is not the one this "
            f"dg_env reads ({kind.schema}); {regenerate}"
        )
    scenarios = table.get("scenarios")
    if not isinstance(scenarios, dict):
        raise ValueError(f"{what} {path}: 'scenarios' must be an object; {regenerate}")
    for name, row in scenarios.items():
        if not isinstance(row, dict) or row.get("digest") != row_digest(row):
            raise ValueError(
                f"{what} {path}: scenarios.{name} does not match its digest (the row "
                f"was edited after {kind.script} wrote it); {regenerate}"
            )
    return scenarios


def _field(row: dict[str, Any], dotted: str, where: str) -> Any:
    # row["a"]["b"] for "a.b", a ValueError naming the file and the field where it is missing
    node: Any = row
    for key in dotted.split("."):
        if not isinstance(node, dict) or key not in node:
            raise ValueError(f"{where}.{dotted}: missing; {REGENERATE}")
        node = node[key]
    return node


def _finite(row: dict[str, Any], dotted: str, where: str) -> float:
    value = _field(row, dotted, where)
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"{where}.{dotted}: must be a finite number, got {value!r:.40}")
    return float(value)


def checked_row(scenario: Scenario, path: Path = REFERENCE_COSTS) -> dict[str, Any] | None:
    """The table's row of this very scenario: None if the table has no row of its name; a
    ValueError naming the file and the field if the row's fingerprint is not the scenario's
    (a different scenario under the same name) or a number the score uses is missing, not
    finite, or a span that is not positive."""
    row = reference_costs(path).get(scenario.name)
    if row is None:
        return None
    where = f"reference costs {path}: scenarios.{scenario.name}"
    if row.get("fingerprint") != scenario_fingerprint(scenario):
        raise ValueError(
            f"{where}.fingerprint: {row.get('fingerprint')!r} is not the scenario's "
            f"({scenario_fingerprint(scenario)}): the row was computed for another scenario "
            f"named {scenario.name!r}; score it with a table of its own ({REGENERATE} "
            "--scenarios <its file> --table <file>)"
        )
    if not isinstance(_field(row, "scored", where), bool):
        raise ValueError(f"{where}.scored: must be true or false")
    if not isinstance(_field(row, "top.what", where), str):
        raise ValueError(f"{where}.top.what: must be a string")
    fixed, top = _finite(row, "fixed_gain.cost", where), _finite(row, "top.cost", where)
    low, high = (
        _finite(row, "score_range.ci_low", where),
        _finite(row, "score_range.ci_high", where),
    )
    span = _finite(row, "score_range.value", where)
    if row["scored"] and span <= 0:
        raise ValueError(f"{where}.score_range.value: a scored row's span must be > 0, got {span}")
    if not low <= span <= high:
        raise ValueError(f"{where}.score_range: value {span} is outside [ci_low, ci_high]")
    # the span is J_fixed − J_top, as eval/reference_costs.py measures both ends
    if abs(fixed - span - top) > 1e-9 * max(1.0, abs(fixed)):
        raise ValueError(
            f"{where}: fixed_gain.cost − score_range.value = {fixed - span} is not top.cost "
            f"({top}): the row's numbers disagree; {REGENERATE}"
        )
    return row


def score_reference(
    scenario: str | Path | Scenario, path: Path = REFERENCE_COSTS
) -> ScoreReference:
    """J at score 0 and at score 100 for a scenario of the table (by name, file or Scenario
    object), from its checked row (:func:`checked_row`)."""
    sc = load_scenario(scenario)
    row = checked_row(sc, path)
    if row is None:
        raise KeyError(
            f"no reference costs for scenario {sc.name!r} in {path}; scored scenarios: "
            f"{', '.join(sorted(reference_costs(path)))}"
        )
    span = row["score_range"]
    if not row["scored"]:
        raise ValueError(
            f"scenario {sc.name!r} has no normalized score: its references are not resolved "
            f"apart (J_fixed − J_top = {span['value']:.3g} [{span['ci_low']:.3g}, "
            f"{span['ci_high']:.3g}], paired); compare expected costs there instead"
        )
    return ScoreReference(
        fixed_gain_cost=float(row["fixed_gain"]["cost"]),
        top_cost=float(row["fixed_gain"]["cost"]) - float(span["value"]),
        top=str(row["top"]["what"]),
        span=float(span["value"]),
    )


def planned_weave_scenarios(path: Path = WEAVE_PLANS) -> tuple[str, ...]:
    """The names of the scenarios the weave-plan table has a planned weave for."""
    return tuple(sorted(_table(path, _WEAVE_TABLE)))


def weave_row(scenario: Scenario, path: Path = WEAVE_PLANS) -> dict[str, Any]:
    """The weave-plan table's row of this very scenario (``dg_env/data/weave_plans.json``,
    checked for its schema, digest and the scenario's fingerprint, weave section included:
    :func:`weave_fingerprint`); a KeyError naming the
    scenarios it has if it has no row of this name, a ValueError naming the file and the field
    otherwise."""
    rows = _table(path, _WEAVE_TABLE)
    row = rows.get(scenario.name)
    if row is None:
        raise KeyError(
            f"no planned weave for scenario {scenario.name!r} in {path}; planned: "
            f"{', '.join(sorted(rows)) or 'none'} ({REGENERATE_WEAVE} --scenarios <it>)"
        )
    where = f"weave plans {path}: scenarios.{scenario.name}"
    if row.get("fingerprint") != weave_fingerprint(scenario):
        raise ValueError(
            f"{where}.fingerprint: {row.get('fingerprint')!r} is not the scenario's "
            f"({weave_fingerprint(scenario)}): the plan was made for another scenario named "
            f"{scenario.name!r}; {REGENERATE_WEAVE}"
        )
    return row


def weave_score_reference(
    scenario: str | Path | Scenario, path: Path = WEAVE_PLANS
) -> ScoreReference:
    """A weave scenario's score ends (:func:`weave_row`): 0 = ``lqg`` without a weave, 100 = the
    planned weave, both exact expected costs (:mod:`dg_env.analysis.weave_plan`)."""
    sc = load_scenario(scenario)
    row = weave_row(sc, path)
    where = f"weave plans {path}: scenarios.{sc.name}"
    low = _finite(row, "no_weave.cost", where)
    top = _finite(row, "planned.cost", where)
    if not low > top:
        raise ValueError(
            f"{where}: the planned weave's cost ({top}) must be below no weave's ({low})"
        )
    return ScoreReference(fixed_gain_cost=low, top_cost=top, top="planned weave", span=low - top)


def score(
    scenario: str | Path | Scenario, mean_return: float, path: Path = REFERENCE_COSTS
) -> float:
    """The normalized score of a policy's mean return on a bundled scenario (module docstring);
    on a weave scenario, 0 = ``lqg`` without a weave and 100 = the planned weave
    (:func:`weave_score_reference`). ``path``: the table (for a weave scenario, of weave plans;
    by default each kind's committed one).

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
    sc = load_scenario(scenario)
    if sc.weave.is_set:
        ref = weave_score_reference(sc, WEAVE_PLANS if path == REFERENCE_COSTS else path)
    else:
        ref = score_reference(sc, path)
    # score = 100 (J_fixed − J) / (J_fixed − J_top), J = −mean return
    return 100.0 * (ref.fixed_gain_cost + float(mean_return)) / (ref.fixed_gain_cost - ref.top_cost)
