"""Where the package's data files live: found with :mod:`importlib.resources`.

The scenarios, the training hyperparameters, the agents' settings and the reference-cost table
ship inside the ``dg_env`` package (``pyproject.toml``'s package-data), so a wheel installed
anywhere finds them, as does a clone or an editable install.

=========================  ===================================================================
path                       holds
=========================  ===================================================================
``configs/scenarios/``     the bundled scenarios (``<name>.yaml``, and any trajectory CSV)
``configs/weave/``         the weave scenarios of the four-action env
(:mod:`dg_env.sim.weave_route`)
``configs/train/``         default hyperparameters of the training scripts (``ppo.yaml``, …)
``configs/agents/``        agent settings (``mpc.yaml``)
``configs/rl_zoo3/``       hyperparameters in rl-zoo3's layout
``data/``                  generated tables the code reads (``reference_costs.json``)
=========================  ===================================================================

Examples
--------
>>> (SCENARIO_DIR / "paper.yaml").is_file(), (TRAIN_CONFIG_DIR / "ppo.yaml").is_file()
(True, True)
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

PACKAGE_DIR = Path(str(files("dg_env")))
"""The installed ``dg_env`` folder (a real folder: pip unpacks wheels)."""
CONFIG_DIR = PACKAGE_DIR / "configs"
"""The bundled YAML configuration."""
SCENARIO_DIR = CONFIG_DIR / "scenarios"
"""Folder of the bundled scenario files."""
WEAVE_SCENARIO_DIR = CONFIG_DIR / "weave"
"""Folder of the weave scenarios (a ``weave`` section: the four-action env's suite)."""
TRAIN_CONFIG_DIR = CONFIG_DIR / "train"
"""Folder of the training scripts' default hyperparameter files."""
AGENT_CONFIG_DIR = CONFIG_DIR / "agents"
"""Folder of the agents' settings files."""
DATA_DIR = PACKAGE_DIR / "data"
"""Generated tables that the code reads."""
TRAINED_AGENT_DIR = DATA_DIR / "agents"
"""The trained policies shipped with the package, one folder per named agent: ``model.zip``,
``vecnormalize.json`` and ``agent.json`` (how it was trained)."""
