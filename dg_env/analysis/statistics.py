"""The statistics of paired Monte Carlo comparisons: bootstrap intervals (Agarwal et al., 2021,
*Deep RL at the edge of the statistical precipice*), paired differences, normal-theory
intervals, the optimality gap and control variates.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]
CONFIDENCE = 0.95
"""Level of every confidence interval."""
NORMAL_Z = 1.96
"""z of the two-sided 95 % normal interval (:func:`mean_ci`), rounded as the reports use it."""


class PairedDifference(NamedTuple):
    """Mean and standard error of the paired difference a − b of two per-episode samples."""

    mean: float
    se: float


def paired_difference(a: Array, b: Array) -> PairedDifference:
    """Mean of d = a − b over episodes and its standard error s_d / √E (ddof 1); mean / se is the
    paired t statistic (``scipy.stats.ttest_rel``). ``ValueError`` unless a and b are 1-D, of
    one length ≥ 2."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.ndim != 1 or a.shape != b.shape or len(a) < 2:
        raise ValueError(
            f"paired_difference: a and b must be 1-D of one length >= 2, got {a.shape}, {b.shape}"
        )
    d = a - b
    return PairedDifference(float(d.mean()), float(d.std(ddof=1) / np.sqrt(len(d))))


class MeanInterval(NamedTuple):
    """A sample mean with the half-width of its 95 % normal interval."""

    value: float
    half_width: float
    """:data:`NORMAL_Z` · s / √N (ddof 1); NaN for fewer than two values."""

    @property
    def lo(self) -> float:
        """Lower end, value − half-width."""
        return self.value - self.half_width

    @property
    def hi(self) -> float:
        """Upper end, value + half-width."""
        return self.value + self.half_width


def mean_ci(values: ArrayLike) -> MeanInterval:
    """Mean of ``values`` (N,) and its 95 % normal interval, mean ± 1.96 s/√N (for paired samples
    pass the differences a − b).

    Examples
    --------
    >>> m = mean_ci([1.0, 2.0, 3.0])
    >>> m.value, round(m.half_width, 6), round(m.hi, 6)
    (2.0, 1.131607, 3.131607)
    """
    x = np.asarray(values, dtype=float)
    mean = float(x.mean())
    # half-width = z s / √N
    half = NORMAL_Z * float(x.std(ddof=1)) / np.sqrt(len(x)) if len(x) > 1 else np.nan
    return MeanInterval(mean, float(half))


class Estimate(NamedTuple):
    """A statistic with its percentile-bootstrap 95% confidence interval."""

    value: float
    lo: float
    hi: float

    def as_dict(self) -> dict[str, float]:
        """``{"value", "ci_low", "ci_high"}`` for JSON."""
        return {"value": self.value, "ci_low": self.lo, "ci_high": self.hi}


def bootstrap(
    statistic: Callable[..., Array],
    *samples: Array,
    rng: np.random.Generator,
    n_boot: int = 2000,
) -> Estimate:
    """95 % percentile bootstrap of ``statistic``, which maps arrays (B, E, …) to (B,), over the
    episode axis E, resampled jointly for every sample so paired comparisons stay paired."""
    n_episodes = samples[0].shape[0]
    value = float(statistic(*(s[None] for s in samples))[0])
    idx = rng.integers(0, n_episodes, size=(n_boot, n_episodes))
    boots = statistic(*(s[idx] for s in samples))
    alpha = (1 - CONFIDENCE) / 2
    lo, hi = np.quantile(boots, [alpha, 1 - alpha])
    return Estimate(value, float(lo), float(hi))


def optimality_gap(ret: Array, ret_opt: Array) -> Array:
    """(J − J_opt) / |J_opt| with J = −E[return] over the last axis (episodes): a number for (E,)
    samples, one gap per resample for bootstrap stacks (B, E).

    Examples
    --------
    >>> float(optimality_gap(np.array([-110.0, -130.0]), np.array([-100.0, -100.0])))
    0.2
    """
    # J = −mean return over episodes
    j, j_opt = -np.mean(ret, axis=-1), -np.mean(ret_opt, axis=-1)
    return (j - j_opt) / np.abs(j_opt)


class ControlVariateEstimate(NamedTuple):
    """A mean estimated with control variates of known mean (:func:`control_variate_mean`)."""

    mean: float
    se: float
    """Its standard error."""
    beta: Array
    """(m,) the fitted coefficients."""
    variance_ratio: float
    """Residual variance over the plain sample variance (1: no reduction)."""

    def as_dict(self) -> dict[str, float]:
        """``{"value", "se", "ci_low", "ci_high", "variance_ratio"}`` for JSON (normal 95 %)."""
        half = NORMAL_Z * self.se
        return {
            "value": self.mean,
            "se": self.se,
            "ci_low": self.mean - half,
            "ci_high": self.mean + half,
            "variance_ratio": self.variance_ratio,
        }


def control_variate_mean(
    y: ArrayLike, controls: ArrayLike, control_means: ArrayLike
) -> ControlVariateEstimate:
    """E[y] from paired samples y (E,) and controls c (E, m) whose exact means μ (m,) are known:
    the regression estimator μ̂ = ȳ − β̂ᵀ (c̄ − μ) and its standard error (the plain mean for
    m = 0). ``ValueError`` for fewer than m + 2 samples. Derivation: ``docs/optimum.md``, "The
    control-variate estimator".

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> c = rng.standard_normal(1000)
    >>> est = control_variate_mean(3.0 + c, c[:, None], [0.0])
    >>> round(est.mean, 12), est.se < 1e-12
    (3.0, True)
    """
    y = np.asarray(y, dtype=float)
    c = np.asarray(controls, dtype=float).reshape(len(y), -1)
    mu = np.asarray(control_means, dtype=float).reshape(-1)
    n, m = c.shape
    if n < m + 2:
        raise ValueError(f"control_variate_mean: need at least {m + 2} samples, got {n}")
    yc, cc = y - y.mean(), c - c.mean(axis=0)
    # β = argmin ‖(y − ȳ) − (c − c̄) β‖²
    beta = np.linalg.lstsq(cc, yc, rcond=None)[0] if m else np.zeros(0)
    resid = yc - cc @ beta
    # μ̂ = ȳ − βᵀ (c̄ − μ);  se² = Σ e² / (E − m − 1) / E
    mean = float(y.mean() - beta @ (c.mean(axis=0) - mu))
    var_resid = float(resid @ resid) / (n - m - 1)
    var_y = float(yc @ yc) / (n - 1)
    ratio = var_resid / var_y if var_y > 0 else 0.0
    return ControlVariateEstimate(mean, float(np.sqrt(var_resid / n)), beta, ratio)
