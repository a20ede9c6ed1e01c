"""JSON files read strictly: a file the project reads back (a model's metadata, a statistics
file, the reference-cost table) is an object whose keys appear once, with no ``NaN`` or
``Infinity`` (Python's ``json`` accepts both by default, and the last of two equal keys wins
silently), and every error names the file.

>>> import tempfile, pathlib
>>> p = pathlib.Path(tempfile.mkdtemp()) / "x.json"
>>> _ = p.write_text('{"a": 1, "a": 2}')
>>> read_json_object(p)
Traceback (most recent call last):
...
ValueError: .../x.json: key 'a' appears twice
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise _DuplicateKeyError(key)
        out[key] = value
    return out


class _DuplicateKeyError(ValueError):
    def __init__(self, key: str) -> None:
        super().__init__(key)
        self.key = key


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a JSON number")


def loads_strict(text: str, where: str, what: str = "file") -> Any:
    """``json.loads(text)`` with duplicate keys and ``NaN``/``Infinity`` refused (a ValueError
    naming ``where`` and ``what`` it should be)."""
    try:
        return json.loads(text, object_pairs_hook=_no_duplicates, parse_constant=_no_constant)
    except _DuplicateKeyError as exc:
        raise ValueError(f"{where}: key {exc.key!r} appears twice") from None
    except ValueError as exc:  # JSONDecodeError and the constants
        raise ValueError(f"{where}: not a readable {what} (not valid JSON: {exc})") from None


def read_json_object(path: Path, what: str = "file") -> dict[str, Any]:
    """The JSON object in ``path`` (:func:`loads_strict`); a FileNotFoundError if it does not
    exist, a ValueError naming it and ``what`` it should be if it cannot be read or decoded or
    is not an object."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{path}: a folder, not a {what}")
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such {what}")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not a readable {what} ({exc})") from exc
    doc = loads_strict(text, str(path), what)
    if not isinstance(doc, dict):
        raise ValueError(f"{path}: a {what} is a JSON object, got {type(doc).__name__}")
    return doc


def content_digest(content: bytes | str | dict[str, Any]) -> str:
    """The SHA-256 of a file's bytes, or of a JSON object's canonical form (keys sorted, no
    spaces), as 64 hex digits: the hash that binds a file to the one written beside it."""
    if isinstance(content, dict):
        content = json.dumps(content, sort_keys=True, separators=(",", ":"))
    if isinstance(content, str):
        content = content.encode()
    return hashlib.sha256(content).hexdigest()
