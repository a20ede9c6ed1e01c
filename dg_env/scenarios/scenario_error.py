"""The one error a bad scenario raises: :class:`ScenarioError`, naming the key and the file."""

from __future__ import annotations


class ScenarioError(ValueError):
    """A scenario file or name that cannot be loaded; the message names the key and the file."""
