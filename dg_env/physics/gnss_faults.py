r"""The truth's GNSS velocity faults beyond white noise: a Gauss-Markov error and outliers.

A scenario's ``gnss`` section may give its receiver a slowly varying velocity error
(``markov_rms_mps``, ``markov_tau_s``) and spikes (``outlier_probability``, ``outlier_mps``).
They are the truth's, not the filter's model: the filter (optionally behind an innovation
gate, :func:`dg_env.filter.kalman.gated_update`) does not know them.

Notes
-----
The Gauss-Markov error b (RMS σ_m, correlation time τ) discretized exactly, and a spike s
of magnitude A with probability p, from two standard normals w₀, w₁ a step:

.. math::

    b_{k+1} = a\,b_k + \sigma_m\sqrt{1 - a^2}\,w_0, \quad a = e^{-h/\tau}, \quad
    b_0 \sim N(0, \sigma_m^2); \qquad
    s_{k+1} = A\,\operatorname{sign}(w_1)\,[\,|w_1| > c\,], \quad
    P(|w_1| > c) = p;

both are part of δV^GNSS, so y2 = δV_N − V_E γ − σ_y2 e − b − s.

The normals come from a child generator that each episode spawns from its env's generator
(``Generator.spawn``, which does not advance the parent's stream): a scenario without faults
draws exactly what it drew before, and one with faults has the same truth and y1 noise as the
same scenario without them (common random numbers).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy import special

from dg_env.params import Scenario

Array = NDArray[np.float64]

NORMALS_PER_STEP = 2
"""Standard normals a step of the faults draws (w₀ for b, w₁ for the spike)."""


class GnssFaults(NamedTuple):
    """The per-step constants of a scenario's GNSS faults (module Notes)."""

    a: float
    """e^{−h/τ}."""
    q: float
    """σ_m √(1 − a²) [m/s]."""
    sigma: float
    """σ_m [m/s], the stationary RMS (law of b_0)."""
    outlier_c: float
    """c with P(|w| > c) = p (inf: no outliers)."""
    outlier_mps: float
    """Spike magnitude A [m/s]."""


def gnss_faults(scenario: Scenario) -> GnssFaults | None:
    """The per-step constants of the scenario's GNSS faults, or None if it has none."""
    g = scenario.gnss
    if not g.has_faults:
        return None
    a = float(np.exp(-scenario.episode.dt_s / g.markov_tau_s))
    spikes = g.outlier_probability > 0.0 and g.outlier_mps > 0.0
    return GnssFaults(
        a=a,
        q=g.markov_rms_mps * float(np.sqrt(1.0 - a * a)),
        sigma=g.markov_rms_mps,
        # the normal's upper p/2 quantile, −Φ⁻¹(p/2): scipy.stats.norm.isf's own formula, without
        # importing scipy.stats (about a second per interpreter)
        outlier_c=float(-special.ndtri(g.outlier_probability / 2)) if spikes else np.inf,
        outlier_mps=g.outlier_mps,
    )


class FaultStep(NamedTuple):
    """One step of the faults of N envs."""

    error: Array
    """(N,) b_{k+1} [m/s]."""
    dy: Array
    """(N, 2) what the faults add to y_{k+1}: (0, −(b + s))."""
    outlier: NDArray[np.bool_]
    """(N,) True where y2 carries a spike."""


def fault_step(faults: GnssFaults, error: Array, w: Array) -> FaultStep:
    """Advance b_k (N,) with the step's normals ``w`` (N, 2) (module Notes)."""
    # b_{k+1} = a b_k + σ_m √(1 − a²) w₀
    b = faults.a * error + faults.q * w[:, 0]
    # s = A sign(w₁) where |w₁| > c (probability p)
    outlier = np.abs(w[:, 1]) > faults.outlier_c
    spike = np.where(outlier, np.copysign(faults.outlier_mps, w[:, 1]), 0.0)
    # y2 = δV_N − V_E γ − δV^GNSS, with b and s part of δV^GNSS: Δy = (0, −(b + s))
    dy = np.zeros((len(b), 2))
    dy[:, 1] = -(b + spike)
    return FaultStep(error=b, dy=dy, outlier=outlier)
