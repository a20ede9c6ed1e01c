"""``policy.json``, beside a model: ``{"action_limits": "episode" | "reference"}`` and, for a
mapping other than ``linear``, ``"action_mapping"``; no file means ``episode``, ``linear``.

>>> policy_file_text("reference", "logarithmic")
'{"action_limits": "reference", "action_mapping": "logarithmic"}\\n'
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from dg_env.files.strict_json import read_json_object
from dg_env.task.spaces import ACTION_MAPPINGS

POLICY_FILE = "policy.json"
"""Name of the file beside the model that says what its actions mean (module docstring)."""
POLICY_KEYS = ("action_limits", "action_mapping")
"""The keys of :data:`POLICY_FILE` (``action_mapping`` may be left out: ``linear``)."""
ACTION_LIMITS = ("episode", "reference")
"""The units a policy's action a ∈ [−1, 1]³ may be in: ``episode`` (the env's own mapping),
a ∘ u_max with each episode's limits; ``reference`` (a v1 policy only), a ∘ u_ref with the
default limits (:data:`dg_env.task.spaces.REFERENCE_LIMITS`), the same correction in SI under
every limit, which clip it."""


def _check_choice(key: str, value: Any, choices: tuple[str, ...], where: str) -> str:
    """``value`` if it is one of ``choices``, else a ValueError naming ``where``, ``key`` and the
    valid values."""
    if value not in choices:
        raise ValueError(f"{where}: {key} must be one of {list(choices)}, got {value!r}")
    return str(value)


def check_action_limits(value: Any, where: str) -> str:
    """``value`` if it is one of :data:`ACTION_LIMITS` (else a ValueError naming ``where``)."""
    return _check_choice("action_limits", value, ACTION_LIMITS, where)


def check_action_mapping(value: Any, where: str) -> str:
    """``value`` if it is one of :data:`dg_env.task.spaces.ACTION_MAPPINGS` (else a ValueError
    naming ``where``)."""
    return _check_choice("action_mapping", value, ACTION_MAPPINGS, where)


def policy_file_text(action_limits: str, action_mapping: str = ACTION_MAPPINGS[0]) -> str:
    """The content of :data:`POLICY_FILE` for actions in ``action_limits`` after ``action_mapping``
    (written only if not ``linear``); a ValueError for a value not valid."""
    content = {"action_limits": check_action_limits(action_limits, POLICY_FILE)}
    if check_action_mapping(action_mapping, POLICY_FILE) != ACTION_MAPPINGS[0]:
        content["action_mapping"] = action_mapping
    return json.dumps(content) + "\n"


def read_policy_file(path: Path) -> tuple[str, str]:
    """The ``action_limits`` and ``action_mapping`` (absent: ``linear``) of the policy file
    ``path``; a ValueError naming it unless it is a JSON object with ``action_limits`` (one of
    :data:`ACTION_LIMITS`), optionally ``action_mapping`` (one of
    :data:`dg_env.task.spaces.ACTION_MAPPINGS`), and no other key."""
    content = read_json_object(path, "policy file")
    if "action_limits" not in content or not set(content) <= set(POLICY_KEYS):
        raise ValueError(
            f'{path}: expected {{"action_limits": ...[, "action_mapping": ...]}}, '
            f"got {content!r:.80}"
        )
    return (
        check_action_limits(content["action_limits"], str(path)),
        check_action_mapping(content.get("action_mapping", ACTION_MAPPINGS[0]), str(path)),
    )
