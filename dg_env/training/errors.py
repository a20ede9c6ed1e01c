"""The one error a bad training input raises."""

from __future__ import annotations


class TrainingError(RuntimeError):
    """A bad hyperparameter file, run folder or checkpoint; the message names it."""
