"""A finished run folder as a shipped named agent (``dg_env/data/agents/<name>/``).

The folder gets the run's ``model.zip`` with its optimizer state emptied (a policy to act
with, not to resume training from: the weights are unchanged and the file a third of the
size), its ``vecnormalize.json`` and ``policy.json`` (what its actions mean), and
``agent.json``: the command, seed, budget and wall time
that trained it, and the headline figures of its final paired evaluation, read from the run's
own files.

Exporting the same model again writes the same bytes: ``agent.json`` is a generated file
(:func:`dg_env.files.generated.write_json`), and ``model.zip`` is normalized
(:func:`model_zip`: fixed member order and dates, the memory addresses SB3 writes into the
readable copy of its ``data`` entry zeroed).
"""

from __future__ import annotations

import io
import json
import re
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from dg_env.agents.agent_file import AGENT_FILE, METADATA_FILES, file_digests
from dg_env.agents.policy_file import POLICY_FILE, policy_file_text
from dg_env.agents.sb3_agent import SB3Agent
from dg_env.agents.vecnormalize_stats import VECNORMALIZE_FILE
from dg_env.files.atomic import Writer, atomic_write_many
from dg_env.files.generated import normalized_zip, write_json
from dg_env.files.package_data import PACKAGE_DIR
from dg_env.training.errors import TrainingError
from dg_env.training.run_folder import MODEL_FILE, read_run_json


def export_agent(
    run_dir: Path, folder: Path, name: str, command: str, validated_on: Sequence[str] = ()
) -> Path:
    """Write run ``run_dir``'s policy into ``folder`` as agent ``name``; returns the folder.

    ``command`` is the training command to record (as a user would type it); ``validated_on``
    the scenarios evaluated beside the run's own final evaluation (the results page's), which
    with the training scenario make the agent's ``domain``
    (:func:`dg_env.agents.agent_file.domain_warning`).

    Raises
    ------
    TrainingError
        If the run has no final model, statistics or evaluation.
    """
    model_path, stats = run_dir / MODEL_FILE, run_dir / VECNORMALIZE_FILE
    evaluation = run_dir / "evaluation.json"
    for p in (model_path, stats, evaluation):
        if not p.is_file():
            raise TrainingError(f"{run_dir}: no {p.name}: not a finished run")
    agent = SB3Agent(model_path)  # the safe loader: nothing of the run is unpickled
    files = _write_policy(agent.model, stats, folder, (agent.action_limits, agent.action_mapping))
    meta = read_run_json(run_dir)
    final = _summary(json.loads(evaluation.read_text()))
    trained_on = str(meta.get("args", {}).get("scenario", ""))
    info: dict[str, Any] = {
        "name": name,
        "command": command,
        "algorithm": agent.algorithm,
        "observation_dim": agent.observation_dim,
        "run": run_dir.name,
        "args": {k: _portable(v) for k, v in meta.get("args", {}).items()},
        "training": meta.get("training", {}),
        "versions": meta.get("versions", {}),
        "final_evaluation": final,
        "files": file_digests(folder, files),
        "domain": {
            "trained_on": [trained_on] if trained_on else [],
            "validated_on": list(dict.fromkeys([*final["scenarios"], *validated_on])),
        },
    }
    write_json(folder / AGENT_FILE, info)
    return folder


_ADDRESS = re.compile(rb" at 0x[0-9a-f]+>")
"""A memory address in a repr (``<function ActorCriticPolicy.__init__ at 0x7f59…>``)."""


def _without_addresses(name: str, content: bytes) -> bytes:
    # SB3's ``data`` entry keeps, beside each pickled object, the reprs of its attributes:
    # their addresses change from one process to the next (nothing reads them but as names)
    return _ADDRESS.sub(b" at 0x0>", content) if name == "data" else content


def model_zip(model: Any) -> bytes:
    """``model``'s SB3 zip, byte-stable (:func:`~dg_env.files.generated.normalized_zip`, its
    ``data`` entry's addresses zeroed): the same model gives the same bytes."""
    buffer = io.BytesIO()
    model.save(buffer)
    return normalized_zip(buffer.getvalue(), _without_addresses)


def _write_policy(
    model: Any, stats: Path, folder: Path, actions: tuple[str, str] | None = None
) -> list[str]:
    # model.zip with the weights only (Adam's moments are what training would resume from),
    # the statistics file and (for a three-action policy) what its actions mean, atomically;
    # the names written
    model.policy.optimizer.state = defaultdict(dict)
    folder.mkdir(parents=True, exist_ok=True)
    stats_text = stats.read_bytes()
    zipped = model_zip(model)
    files: list[tuple[Path, Writer]] = [
        (folder / MODEL_FILE, lambda f: f.write(zipped)),
        (folder / VECNORMALIZE_FILE, lambda f: f.write(stats_text)),
    ]
    if actions is not None:  # action_limits, action_mapping
        policy_text = policy_file_text(*actions).encode()
        files.append((folder / POLICY_FILE, lambda f: f.write(policy_text)))
    for leftover in METADATA_FILES:  # a file of an earlier export that this one does not write
        if leftover not in {p.name for p, _ in files}:
            (folder / leftover).unlink(missing_ok=True)
    atomic_write_many(files)
    return [p.name for p, _ in files]


SUMMARY_KEYS = ("return", "return_minus_reference", "gap_to_lqg", "gap_to_best_reference", "score")
"""The figures of the run's final evaluation kept in ``agent.json``, per scenario and agent."""


def _summary(results: dict[str, Any]) -> dict[str, Any]:
    # the headline figures (value and 95 % interval), not the per-episode arrays
    return {
        "seed": results.get("seed"),
        "scenarios": {
            sc: {
                "episodes": v.get("episodes"),
                "agents": {
                    name: {k: row[k] for k in SUMMARY_KEYS if k in row}
                    for name, row in v["agents"].items()
                },
            }
            for sc, v in results["scenarios"].items()
        },
    }


def _portable(value: Any) -> Any:
    # an absolute path as the repository sees it (relative to it), or only its name: the
    # file names no folder of the machine that trained it
    if not isinstance(value, str) or not value.startswith("/"):
        return value
    path = Path(value)
    root = PACKAGE_DIR.parent
    return str(path.relative_to(root)) if path.is_relative_to(root) else path.name


def export_weave_agent(run_dir: Path, folder: Path, command: str) -> Path:
    """Write a ``train/ppo_weave.py`` run's policy into ``folder`` (``model.zip`` without its
    optimizer state, ``vecnormalize.json``, and ``agent.json`` from the run's ``run.json``,
    which holds its final comparison); returns the folder.

    Raises
    ------
    TrainingError
        If the run has no model, statistics or ``run.json``.
    """
    from dg_env.agents.weave_agents import WeavePolicy

    model_path, stats, record = (
        run_dir / MODEL_FILE,
        run_dir / VECNORMALIZE_FILE,
        run_dir / "run.json",
    )
    for p in (model_path, stats, record):
        if not p.is_file():
            raise TrainingError(f"{run_dir}: no {p.name}: not a finished weave run")
    # the safe loader: nothing of the run is unpickled
    files = _write_policy(WeavePolicy(model_path).model, stats, folder)
    meta = json.loads(record.read_text())
    info = {"name": folder.name, "run": run_dir.name, **meta, "command": command}
    info["args"] = {k: _portable(v) for k, v in meta.get("args", {}).items()}
    info["files"] = file_digests(folder, files)
    write_json(folder / AGENT_FILE, info)
    return folder
