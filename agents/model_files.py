"""Model files read without running code: the pickle refusal every reader shares.

A pickle-based model file (an SB3 zip's pickled entries, a ``vecnormalize.pkl``) is read only
with ``allow_pickle=True``; without it, an :class:`UnsafeModelFileError` names it and the
opt-in. How: ``docs/agents.md``, "Model files read without running code".
"""

from __future__ import annotations

from typing import Any, TypeGuard

PICKLE_RISK = "model files from others are code: only for files you trust"
"""What every opt-in to pickle-based model files says."""
OPT_IN = "allow_pickle=True (eval/evaluate.py --allow-pickle, train/*.py --allow-pickle)"
"""How to opt in to pickle-based model files, from the API and the scripts."""


class UnsafeModelFileError(ValueError):
    """A model file (or an entry of one) that only unpickling could read; the message names
    it and the opt-in."""


def pickle_refusal(what: str, opt_in: str = OPT_IN) -> str:
    """The message refusing ``what`` (a file or an entry) without the opt-in."""
    return (
        f"{what} is a pickle, which runs code when loaded; load it with {opt_in} only if "
        f"you trust it: {PICKLE_RISK}"
    )


def is_number(value: Any) -> TypeGuard[int | float]:
    """Whether a JSON value is a number (an int or float, not a bool)."""
    return isinstance(value, int | float) and not isinstance(value, bool)
