"""``agent.json``, beside an exported model (``dg_env.training.export``): what trained it, its
final evaluation, the files that make the agent with their SHA-256 (``files``), and the
scenarios its figures cover (``domain``).

Read strictly (:func:`read_agent_file`): a listed file that is missing or whose content changed,
or a metadata file beside the model that the export did not write, is an error naming it, so a
copy of a model without its statistics, or with another model's, never loads as a different
policy. :func:`domain_warning` is the one warning a loaded agent gives when it is asked to act
on a scenario outside the ones it was trained and validated on.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any, NamedTuple

from dg_env.agents.policy_file import POLICY_FILE
from dg_env.files.strict_json import content_digest, read_json_object

AGENT_FILE = "agent.json"
"""Name of the export's record beside the model."""
METADATA_FILES = ("vecnormalize.json", "vecnormalize.pkl", POLICY_FILE)
"""The files beside a model that change what it does (its statistics, its actions' meaning):
each one present must be listed in ``agent.json``'s ``files``."""


class AgentRecord(NamedTuple):
    """What a loaded agent knows of itself from its ``agent.json``."""

    name: str
    trained_on: tuple[str, ...]
    """The scenarios it was trained on."""
    validated_on: tuple[str, ...]
    """The scenarios its recorded evaluations cover (the final evaluation's, and any the
    export added)."""


def file_digests(folder: Path, names: list[str]) -> dict[str, str]:
    """The SHA-256 of each file ``names`` in ``folder`` (what the export records)."""
    return {name: content_digest((folder / name).read_bytes()) for name in names}


def _names(names: tuple[str, ...]) -> str:
    return ", ".join(names) if names else "(none recorded)"


def _strings(value: Any, where: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
        raise ValueError(f"{where}: must be a list of scenario names, got {value!r:.80}")
    return tuple(value)


def agent_document(model: Path) -> dict[str, Any] | None:
    """The ``agent.json`` beside the model zip ``model`` (None if there is none), with every
    file it lists checked against its digest and every metadata file beside the model required
    to be listed.

    Raises
    ------
    ValueError
        Naming ``agent.json`` and the field, or the file: an unreadable or malformed record, a
        listed file missing or changed since the export, a metadata file not listed.
    """
    path = model.with_name(AGENT_FILE)
    if not path.is_file():
        return None
    doc = read_json_object(path, "agent record")
    name = doc.get("name")
    if not isinstance(name, str) or not name:
        raise ValueError(f"{path}: name must be a non-empty string, got {name!r:.80}")
    files = doc.get("files")
    if not isinstance(files, dict) or not all(isinstance(v, str) for v in files.values()):
        raise ValueError(f"{path}: files must map each file of the agent to its SHA-256")
    if model.name not in files:
        raise ValueError(f"{path}: files does not list {model.name}: not this model's record")
    for file, digest in files.items():
        target = model.with_name(file)
        if Path(file).name != file:
            raise ValueError(f"{path}: files: {file!r} is not a name in the agent's folder")
        if not target.is_file():
            raise ValueError(
                f"{target}: missing; {path} lists it as part of this agent (the model needs it)"
            )
        if content_digest(target.read_bytes()) != digest:
            raise ValueError(
                f"{target}: its content is not the one {path} recorded at export (edited or "
                "swapped): restore it, or export the agent again"
            )
    for file in METADATA_FILES:
        if model.with_name(file).is_file() and file not in files:
            raise ValueError(
                f"{model.with_name(file)}: not part of this agent ({path} does not list it): "
                "remove it, or export the agent again"
            )
    return doc


def read_agent_file(model: Path) -> AgentRecord | None:
    """The record of the model zip ``model`` from its ``agent.json`` (None if there is none),
    its files checked (:func:`agent_document`); a ValueError naming the file and the field for
    a missing or malformed ``domain``."""
    doc = agent_document(model)
    if doc is None:
        return None
    path, name = model.with_name(AGENT_FILE), doc["name"]
    domain = doc.get("domain")
    if not isinstance(domain, dict) or set(domain) != {"trained_on", "validated_on"}:
        raise ValueError(
            f"{path}: domain must hold trained_on and validated_on, got {domain!r:.80}"
        )
    return AgentRecord(
        name,
        _strings(domain["trained_on"], f"{path}: domain.trained_on"),
        _strings(domain["validated_on"], f"{path}: domain.validated_on"),
    )


_warned: set[tuple[str, str]] = set()


def domain_warning(agent: str, record: AgentRecord, scenario: Any) -> None:
    """Warn (once per agent and scenario) if ``scenario`` is none of the scenarios ``record``
    says the agent was trained or validated on: by content, so that a scenario under a bundled
    name with other parameters is outside too."""
    from dg_env.analysis.score import scenario_fingerprint
    from dg_env.scenarios import load_scenario

    known = dict.fromkeys((*record.trained_on, *record.validated_on))
    mine = scenario_fingerprint(scenario)
    for name in known:
        try:
            if scenario_fingerprint(load_scenario(name)) == mine:
                return
        except (ValueError, FileNotFoundError):
            continue  # a scenario of another version of the package: not this one
    key = (agent, mine)
    if key in _warned:
        return
    _warned.add(key)
    warnings.warn(
        f"agent {agent!r} was trained on {_names(record.trained_on)} and validated on "
        f"{_names(record.validated_on)}; scenario {scenario.name!r} is none of them (by "
        "content), so how well it acts there is unknown: evaluate it there against lqg "
        "(eval/evaluate.py) before trusting it",
        UserWarning,
        stacklevel=3,
    )
