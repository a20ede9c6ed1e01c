"""The GNSS receiver: velocity noise, outages and faults (``gnss``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from dg_env.params import limits as lim
from dg_env.params.fields import duration_field
from dg_env.params.fields import param_field as _f
from dg_env.params.fields import probability_field as _p


@dataclass(frozen=True)
class Outage:
    """A GNSS outage on a fixed schedule: no velocity (no y2 update) for t in [start, end)."""

    start_s: float = _f("start_s", lo=0.0, hi=lim.MAX_DURATION_S, hi_open=False, doc="outage start")
    duration_s: float = duration_field("its length")


@dataclass(frozen=True)
class Gnss:
    """GNSS receiver velocity error, and the outage schedule."""

    velocity_noise_rms_mps: float = _f(
        "velocity_noise_rms_mps",
        default=0.1,
        lo=0.0,
        lo_open=True,
        floor=lim.MIN_NOISE_RMS_MPS,
        hi=lim.MAX_NOISE_RMS_MPS,
        hi_open=False,
        doc="white noise of the GNSS north velocity (measurement y2), RMS per sample",
    )
    outages: tuple[Outage, ...] = _f("outages", default=(), doc="list of outages")
    markov_rms_mps: float = _f(
        "markov_rms_mps",
        default=0.0,
        lo=0.0,
        hi=lim.MAX_NOISE_RMS_MPS,
        hi_open=False,
        doc="stationary RMS of a first-order Gauss-Markov GNSS velocity error in y2 (truth "
        "only: the filter does not model it)",
    )
    markov_tau_s: float = _f(
        "markov_tau_s",
        default=60.0,
        lo=0.0,
        lo_open=True,
        hi=lim.MAX_DURATION_S,
        hi_open=False,
        doc="correlation time τ of that error",
    )
    outlier_probability: float = _p(
        "outlier_probability",
        "probability per sample of a spike on the GNSS velocity (y2)",
        default=0.0,
    )
    outlier_mps: float = _f(
        "outlier_mps",
        default=0.0,
        lo=0.0,
        hi=100 * lim.MAX_NOISE_RMS_MPS,
        hi_open=False,
        doc="spike magnitude (sign random)",
    )

    @property
    def has_faults(self) -> bool:
        """True when the truth's y2 carries Gauss-Markov errors or outliers."""
        return self.markov_rms_mps > 0.0 or (
            self.outlier_probability > 0.0 and self.outlier_mps > 0.0
        )

    def available(self, t_s: Any) -> Any:
        """True where the GNSS gives a velocity at times ``t_s`` (outside every outage)."""
        t = np.asarray(t_s, dtype=float)
        out = np.zeros(t.shape, dtype=bool)
        for o in self.outages:
            out |= (t >= o.start_s) & (t < o.start_s + o.duration_s)
        return ~out
