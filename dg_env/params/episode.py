"""Control limits, reward weights and the episode (``control_limits``, ``reward``, ``episode``)."""

from __future__ import annotations

from dataclasses import dataclass

from dg_env.params import limits as lim
from dg_env.params.fields import duration_field
from dg_env.params.fields import param_field as _f
from dg_env.params.units import ARCMIN, DEG, DEG_PER_S


@dataclass(frozen=True)
class ControlLimits:
    """Largest correction the torquers and the integrator can apply (action ±1 maps to these)."""

    omega_x_radps: float = _f(
        "omega_x_dps",
        DEG_PER_S,
        default=1.0 * DEG_PER_S,
        lo=0.0,
        lo_open=True,
        floor=lim.MIN_CONTROL_LIMIT,
        hi=lim.MAX_RATE_LIMIT_DPS,
        hi_open=False,
        doc="X torquer rate ω_x^k limit",
    )
    omega_z_radps: float = _f(
        "omega_z_dps",
        DEG_PER_S,
        default=1.0 * DEG_PER_S,
        lo=0.0,
        lo_open=True,
        floor=lim.MIN_CONTROL_LIMIT,
        hi=lim.MAX_RATE_LIMIT_DPS,
        hi_open=False,
        doc="Z torquer rate ω_z^k limit",
    )
    accel_mps2: float = _f(
        "accel_mps2",
        default=0.1,
        lo=0.0,
        lo_open=True,
        floor=lim.MIN_CONTROL_LIMIT,
        hi=lim.MAX_ACCEL_LIMIT_MPS2,
        hi_open=False,
        doc="integrator correction limit",
    )


@dataclass(frozen=True)
class Reward:
    """Weights of r = −[(γ/γ_ref)² + w_β (β/β_ref)² + w_u ‖a‖²] on the true errors."""

    heading_ref_rad: float = _f(
        "heading_ref_arcmin",
        ARCMIN,
        default=10 * ARCMIN,
        lo=0.0,
        lo_open=True,
        floor=lim.MIN_REF_ARCMIN,
        hi=lim.MAX_REF_ARCMIN,
        hi_open=False,
    )
    tilt_ref_rad: float = _f(
        "tilt_ref_arcmin",
        ARCMIN,
        default=10 * ARCMIN,
        lo=0.0,
        lo_open=True,
        floor=lim.MIN_REF_ARCMIN,
        hi=lim.MAX_REF_ARCMIN,
        hi_open=False,
    )
    tilt_weight: float = _f("tilt_weight", default=1.0, lo=0.0, hi=lim.MAX_WEIGHT, hi_open=False)
    action_weight: float = _f(
        "action_weight", default=0.01, lo=0.0, hi=lim.MAX_WEIGHT, hi_open=False
    )


@dataclass(frozen=True)
class Episode:
    """Step, duration and divergence limit of an episode."""

    dt_s: float = _f(
        "dt_s",
        default=1.0,
        lo=0.0,
        lo_open=True,
        floor=lim.MIN_DT_S,
        hi=lim.MAX_DT_S,
        hi_open=False,
        doc="step h",
    )
    duration_s: float = duration_field(
        "episode length (n_steps = duration / h, in [10, 100 000])", default=300.0
    )
    divergence_limit_rad: float = _f(
        "divergence_limit_deg",
        DEG,
        default=10 * DEG,
        lo=0.0,
        lo_open=True,
        hi=lim.MAX_DIVERGENCE_DEG,
        hi_open=False,
        doc="episode terminates when the true |γ| or |β| exceeds this",
    )

    @property
    def n_steps(self) -> int:
        """Number of steps h in the episode."""
        return max(1, round(self.duration_s / self.dt_s))
