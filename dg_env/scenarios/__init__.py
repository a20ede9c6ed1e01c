"""Scenarios: the strict YAML loader (:func:`load_scenario`), ``extends``, trajectory CSVs and
the typed builder; a bad file is a :class:`ScenarioError` that names the key and the file.

>>> from dg_env.scenarios import load_scenario
>>> load_scenario("paper").n_steps
300
"""

from dg_env.scenarios.builder import field_bounds
from dg_env.scenarios.extends import MAX_EXTENDS_DEPTH
from dg_env.scenarios.loader import load_scenario, scenario_from_dict
from dg_env.scenarios.paths import bundled_scenarios, resolve_scenario_path, weave_scenarios
from dg_env.scenarios.scenario_error import ScenarioError
from dg_env.scenarios.trajectory_csv import CSV_COLUMNS, MAX_CSV_BYTES, read_trajectory_csv

__all__ = [
    "CSV_COLUMNS",
    "MAX_CSV_BYTES",
    "MAX_EXTENDS_DEPTH",
    "ScenarioError",
    "bundled_scenarios",
    "field_bounds",
    "load_scenario",
    "read_trajectory_csv",
    "resolve_scenario_path",
    "scenario_from_dict",
    "weave_scenarios",
]
