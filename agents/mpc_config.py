"""The ``mpc`` agent's configuration: ``configs/agents/mpc.yaml``, read strictly by
:func:`load_mpc_config` into an :class:`MPCConfig` (its fields are the file's keys)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from dg_env.files.package_data import AGENT_CONFIG_DIR
from dg_env.files.yaml_mapping import read_yaml_mapping

DEFAULT_CONFIG = AGENT_CONFIG_DIR / "mpc.yaml"
"""The agent's configuration file."""


class MPCConfigError(ValueError):
    """A bad MPC configuration file; the message names the file and the key."""


@dataclasses.dataclass(frozen=True)
class MPCConfig:
    """The MPC agent's horizon and OSQP settings (``configs/agents/mpc.yaml``).

    Raises
    ------
    MPCConfigError
        For a value out of its range (below).
    """

    horizon_steps: int = 30
    """H ≥ 1: steps predicted from step k, truncated at the episode's end T."""
    eps_abs: float = 1e-7
    """OSQP absolute tolerance, ≥ 0 (not both it and ``eps_rel`` zero)."""
    eps_rel: float = 1e-7
    """OSQP relative tolerance, ≥ 0."""
    max_iter: int = 10000
    """OSQP iteration limit, ≥ 1; a solve that reaches it falls back."""
    polish: bool = True
    """OSQP solution polishing (its ``polishing``: an active-set refinement of the ADMM
    solution)."""

    def __post_init__(self) -> None:
        if self.horizon_steps < 1:
            raise MPCConfigError(f"horizon_steps must be >= 1, got {self.horizon_steps}")
        if self.max_iter < 1:
            raise MPCConfigError(f"max_iter must be >= 1, got {self.max_iter}")
        if self.eps_abs < 0 or self.eps_rel < 0 or self.eps_abs == self.eps_rel == 0:
            raise MPCConfigError(
                f"eps_abs and eps_rel must be >= 0 and not both zero, got "
                f"{self.eps_abs}, {self.eps_rel}"
            )

    def osqp_settings(self) -> dict[str, Any]:
        """OSQP's ``setup`` keyword arguments."""
        return {
            "eps_abs": self.eps_abs,
            "eps_rel": self.eps_rel,
            "max_iter": self.max_iter,
            "polishing": self.polish,
            "warm_starting": True,
            "verbose": False,
        }


def _typed(value: Any, kind: type, where: str) -> Any:
    """``value`` as ``kind`` (int, float or bool); PyYAML's ``1e-7`` (a string) is a number."""
    if kind is bool:
        if not isinstance(value, bool):
            raise MPCConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if isinstance(value, bool):
        raise MPCConfigError(f"{where}: expected a number, got {value!r}")
    if isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            raise MPCConfigError(f"{where}: expected a number, got {value!r}") from None
    if not isinstance(value, (int, float)):
        raise MPCConfigError(f"{where}: expected a number, got {value!r}")
    if kind is int:
        if not float(value).is_integer():
            raise MPCConfigError(f"{where}: expected an integer, got {value!r}")
        return int(value)
    return float(value)


def load_mpc_config(path: str | Path = DEFAULT_CONFIG) -> MPCConfig:
    """Read an MPC configuration file strictly; missing keys keep :class:`MPCConfig`'s defaults.

    Raises
    ------
    MPCConfigError
        Naming the file (and the key) for a missing file, malformed YAML, an unknown key, a
        wrong type or an out-of-range value.
    """
    path = Path(path)
    raw = read_yaml_mapping(path, MPCConfigError, "MPC settings")
    fields = {f.name: f for f in dataclasses.fields(MPCConfig)}
    kinds = {"horizon_steps": int, "eps_abs": float, "eps_rel": float, "max_iter": int}
    kwargs: dict[str, Any] = {}
    for key, value in raw.items():
        if key not in fields:
            raise MPCConfigError(
                f"{path}: unknown key {key!r}; allowed keys: {', '.join(sorted(fields))}"
            )
        kwargs[key] = _typed(value, kinds.get(key, bool), f"{path}: {key}")
    try:
        return MPCConfig(**kwargs)
    except MPCConfigError as exc:
        raise MPCConfigError(f"{path}: {exc}") from None
