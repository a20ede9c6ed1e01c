"""Reading the project's YAML files (scenarios, hyperparameters, agent settings): one mapping.

Every such file is data only, read with ``yaml.safe_load``; what each key means is checked by
its own strict loader.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml


def read_yaml_mapping(path: Path, error: type[Exception], what: str) -> dict[str, Any]:
    """The mapping in the YAML file ``path`` ({} for an empty file).

    Raises ``error`` naming the file for a missing file, malformed YAML, or a top level that is
    not a mapping (of ``what``, e.g. "hyperparameters").

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.NamedTemporaryFile("w", suffix=".yaml", delete=False) as f:
    ...     _ = f.write("- a list")
    >>> read_yaml_mapping(Path(f.name), ValueError, "settings")
    Traceback (most recent call last):
    ...
    ValueError: ...: expected a mapping of settings at the top level, got list
    """
    if not path.is_file():
        raise error(f"{what} file {path} does not exist")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise error(f"{path}: malformed YAML: {exc}") from exc
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise error(
            f"{path}: expected a mapping of {what} at the top level, got {type(data).__name__}"
        )
    return data
