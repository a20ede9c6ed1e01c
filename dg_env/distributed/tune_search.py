"""Hyperparameter search on Ray Tune: Optuna's TPE proposes, ASHA stops the weak trials early.

Each trial trains the algorithm on the scenario with the base hyperparameter file and the
trial's values (:data:`SEARCH_SPACES`), through the same training pipeline as
``train/<algo>.py`` (:func:`dg_env.distributed.grid.train_script`), and reports every point of
its learning curve: the paired return − fixed-gain on the held-out evaluation episodes
(``EVAL_SEED`` …, the same for every trial), at its env steps. ASHA
(:class:`ray.tune.schedulers.ASHAScheduler`, ``time_attr="timesteps"``) compares trials at
rungs of env steps and stops the bottom half at each; Optuna
(:class:`ray.tune.search.optuna.OptunaSearch`, seeded) proposes the next values from the
finished ones.

The best trial is the best last point among the trials that reached the full budget; its
values are written over the base file (:func:`write_searched`), with the search's provenance
in comments, and the file is read back by the strict loader. The learning curve it was picked
on is not held out from the selection; the trial's final evaluation (``FINAL_EVAL_SEED`` …,
never seen by the search) is, and the comments carry both.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import yaml

from dg_env.distributed.grid import run_metrics, train_script
from dg_env.files.yaml_mapping import read_yaml_mapping

METRIC = "minus_fixed_gain"
"""What the search maximizes: the paired return − fixed-gain on the evaluation episodes."""

SEARCH_SPACES: dict[str, dict[str, tuple[Any, ...]]] = {
    "ppo": {
        "learning_rate": ("loguniform", 5e-5, 2e-3),
        "gamma": ("uniform", 0.3, 0.95),
        "gae_lambda": ("uniform", 0.8, 0.99),
        "clip_range": ("uniform", 0.1, 0.3),
        "n_epochs": ("randint", 3, 21),
        "batch_size": ("choice", [512, 1024, 2048, 4096]),
        "policy_kwargs.log_std_init": ("uniform", -2.5, -0.5),
    },
    "sac": {
        "learning_rate": ("loguniform", 1e-4, 3e-3),
        "gamma": ("uniform", 0.3, 0.95),
        "tau": ("loguniform", 1e-3, 5e-2),
        "batch_size": ("choice", [128, 256, 512, 1024]),
        "gradient_steps": ("choice", [1, 2, 4]),
        "target_entropy": ("uniform", -12.0, -3.0),
    },
    "td3": {
        "learning_rate": ("loguniform", 1e-4, 3e-3),
        "gamma": ("uniform", 0.3, 0.95),
        "tau": ("loguniform", 1e-3, 5e-2),
        "batch_size": ("choice", [128, 256, 512, 1024]),
        "gradient_steps": ("choice", [1, 2, 4]),
        "noise_std": ("loguniform", 0.01, 0.3),
    },
}
"""Per algorithm, the keys searched (``a.b``: key ``b`` of mapping ``a``) and their
distributions: ``("loguniform", lo, hi)``, ``("uniform", lo, hi)``, ``("randint", lo, hi)``
(hi excluded) or ``("choice", values)``. ``gamma`` also sets VecNormalize's ``gamma`` where
the base file normalizes rewards with one (the return it scales is the discounted one)."""


def tune_space(algo: str) -> dict[str, Any]:
    """:data:`SEARCH_SPACES` of ``algo`` as Tune's sampling objects."""
    from ray import tune

    kinds: dict[str, Callable[..., Any]] = {
        "loguniform": tune.loguniform,
        "uniform": tune.uniform,
        "randint": tune.randint,
        "choice": tune.choice,
    }
    return {key: kinds[kind](*bounds) for key, (kind, *bounds) in SEARCH_SPACES[algo].items()}


def apply(base: Mapping[str, Any], values: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` (a hyperparameter mapping) with ``values`` set (dotted keys into mappings);
    ``gamma`` also goes into a ``normalize`` mapping that has one."""
    out = copy.deepcopy(dict(base))
    for key, value in values.items():
        *parents, leaf = key.split(".")
        node = out
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = _plain(value)
    if "gamma" in values and isinstance(out.get("normalize"), dict):
        if "gamma" in out["normalize"]:
            out["normalize"]["gamma"] = _plain(values["gamma"])
    return out


def _plain(value: Any) -> Any:
    # numpy scalars from the samplers as Python numbers (YAML-safe), floats to 4 digits
    if hasattr(value, "item"):
        value = value.item()
    if isinstance(value, float):
        return float(f"{value:.4g}")
    return value


def search_trial(values: dict[str, Any], setup: dict[str, Any]) -> None:
    """The Tune trainable: write the trial's hyperparameter file, train, report each point.

    ``setup`` holds ``base`` (the base file's mapping), ``algo``, ``script``, ``argv`` (the
    script's arguments but ``--hyperparameters`` and ``--runs-dir``), ``budget``, ``cwd`` and
    ``out`` (the folder of the trials' files: ``<out>/<trial id>/``). The learning curve's
    last point (at the budget) is reported once, with the final evaluation: ASHA stops a trial
    as soon as it reports the budget.
    """
    from ray import tune

    trial_dir = Path(setup["out"]) / tune.get_context().get_trial_id()
    trial_dir.mkdir(parents=True, exist_ok=True)
    hyper = trial_dir / "hyperparameters.yaml"
    hyper.write_text(yaml.safe_dump(apply(setup["base"], values), sort_keys=False))
    last: dict[str, float] = {}

    def report(point: dict[str, float]) -> None:
        last.update(point)
        if point["timesteps"] < setup["budget"]:
            tune.report({"timesteps": int(point["timesteps"]), METRIC: point["minus_fixed_gain"]})

    config = {
        "script": setup["script"],
        "algo": setup["algo"],
        "cwd": setup["cwd"],
        "log": str(trial_dir / "train.log"),
        "argv": [*setup["argv"], "--hyperparameters", str(hyper), "--runs-dir", str(trial_dir)],
    }
    final = run_metrics(train_script(config, report), setup["algo"])
    tune.report(
        {
            "timesteps": int(last.get("timesteps", 0)),
            METRIC: float(last.get("minus_fixed_gain", math.nan)),
            "final_minus_fixed_gain": final[METRIC],
            "final_gap_to_lqg": final["gap_to_lqg"],
            "run": final["run"],
        }
    )


def write_searched(
    path: Path, base_file: Path, values: Mapping[str, Any], provenance: list[str]
) -> dict[str, Any]:
    """Write ``base_file``'s hyperparameters with ``values`` to ``path``, ``provenance`` as the
    leading comment lines; return the mapping written."""
    mapping = apply(read_yaml_mapping(base_file, ValueError, "hyperparameter"), values)
    head = "".join(f"# {line}\n" for line in provenance)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(head + yaml.safe_dump(mapping, sort_keys=False))
    return mapping
