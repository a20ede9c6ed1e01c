"""Exact zero-order-hold discretization of the gyro model (Van Loan, 1978), and its cache:
Φ = e^{Ah}, Γ = ∫₀ʰ e^{As} ds B, Q_d = ∫₀ʰ e^{As} G Gᵀ e^{Aᵀs} ds. A time-varying model (a turn)
is discretized per step with A at the step's midpoint and H at its end.

Derivation: ``docs/model.md``, "Exact discretization".
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from dg_env.params import Scenario
from dg_env.physics.kinematics import kinematics
from dg_env.physics.model import N_CONTROLS, N_STATES, continuous_model


class Discretized(NamedTuple):
    """Φ, Γ, Q_d of one or a batch of steps."""

    Phi: NDArray[np.float64]
    """(..., 9, 9) state transition e^{Ah}."""
    Gamma: NDArray[np.float64]
    """(..., 9, 3) control input ∫₀ʰ e^{As} ds B."""
    Qd: NDArray[np.float64]
    """(..., 9, 9) process-noise covariance."""


def van_loan(
    A: NDArray[np.float64], B: NDArray[np.float64], G: NDArray[np.float64], h: float
) -> Discretized:
    """Exact discretization of A (..., n, n), B (n, m) and G (n, k) (unit-intensity white noise)
    over the step ``h`` [s], batched over A's leading axes; ``ValueError`` unless h > 0.

    Examples
    --------
    >>> d = van_loan(np.array([[-0.5]]), np.array([[1.0]]), np.array([[1.0]]), 2.0)
    >>> bool(np.isclose(d.Phi[0, 0], np.exp(-1.0)))
    True
    >>> bool(np.isclose(d.Qd[0, 0], (1 - np.exp(-2.0)) / (2 * 0.5)))  # ∫ e^{-2·0.5 s} ds
    True
    """
    if not h > 0:
        raise ValueError(f"step h must be > 0, got {h}")
    A = np.asarray(A, dtype=float)
    n, m = B.shape
    batch = A.shape[:-2]
    # Van Loan block: M = [[-A, G Gᵀ], [0, Aᵀ]] h
    M = np.zeros((*batch, 2 * n, 2 * n))
    M[..., :n, :n] = -A * h
    M[..., :n, n:] = (G @ G.T) * h
    M[..., n:, n:] = np.swapaxes(A, -1, -2) * h
    E = scipy.linalg.expm(M)
    # Φ = (e^M)₂₂ᵀ
    Phi = np.swapaxes(E[..., n:, n:], -1, -2)
    # Q_d = Φ (e^M)₁₂, symmetrized against rounding
    Qd = Phi @ E[..., :n, n:]
    Qd = 0.5 * (Qd + np.swapaxes(Qd, -1, -2))
    # Γ = top-right block of exp([[A, B], [0, 0]] h)
    C = np.zeros((*batch, n + m, n + m))
    C[..., :n, :n] = A * h
    C[..., :n, n:] = B * h
    Gamma = scipy.linalg.expm(C)[..., :n, n:]
    return Discretized(Phi=Phi, Gamma=Gamma, Qd=Qd)


def noise_factor(Qd: NDArray[np.float64]) -> NDArray[np.float64]:
    """L with L Lᵀ = Q_d, from the symmetric eigen-decomposition (Q_d may be near-singular): the
    process noise is w = L z, one standard normal per state per step whatever the matrices."""
    vals, vecs = np.linalg.eigh(Qd)
    # L = V diag(sqrt(max(λ, 0))): eigenvalues of order −1e-30 are rounding, clipped
    return vecs * np.sqrt(np.clip(vals, 0.0, None))[..., None, :]


class ModelSequence(NamedTuple):
    """The discrete model of a scenario for every step of its episode (read-only arrays): step k
    propagates from t_k = k h to t_{k+1}, where its measurement is taken. A time-invariant
    scenario's arrays are broadcast views of one step's matrices (callers may use index 0)."""

    Phi: NDArray[np.float64]
    """(T, 9, 9)"""
    Gamma: NDArray[np.float64]
    """(T, 9, 3)"""
    Qd: NDArray[np.float64]
    """(T, 9, 9)"""
    L: NDArray[np.float64]
    """(T, 9, 9) factor of Q_d"""
    H: NDArray[np.float64]
    """(T, 2, 9) measurement matrix at t_{k+1}"""
    R: NDArray[np.float64]
    """(2, 2) measurement-noise covariance per sample"""
    R_sqrt: NDArray[np.float64]
    """(2,) measurement-noise standard deviations"""
    latitude_rad: NDArray[np.float64]
    """(T + 1,) latitude at t_0..t_T"""
    heading_rad: NDArray[np.float64]
    """(T + 1,)"""
    v_north_mps: NDArray[np.float64]
    """(T + 1,)"""
    v_east_mps: NDArray[np.float64]
    """(T + 1,)"""
    dt_s: float
    time_invariant: bool
    """True when Φ, Γ, Q_d, H are the same at every step (the GNSS schedule may still vary)."""
    gnss_available: NDArray[np.bool_]
    """(T + 1,) True where the GNSS gives y2 at t_0..t_T; step k's update uses entry k + 1."""


def _readonly(a: NDArray[np.float64]) -> NDArray[np.float64]:
    # The sequence is cached and shared by every env: nobody may write into it.
    if a.flags.writeable:
        a.setflags(write=False)
    return a


def measurement_sigma(scenario: Scenario) -> NDArray[np.float64]:
    """(2,) σ_y of the measurement noise: the accelerometer's [m/s²], the GNSS velocity's [m/s]."""
    return np.array(
        [scenario.instrument.accel_noise_rms_mps2, scenario.gnss.velocity_noise_rms_mps]
    )


@functools.lru_cache(maxsize=64)
def model_sequence(scenario: Scenario) -> ModelSequence:
    """Discretize the scenario's model for its whole episode (cached per scenario)."""
    h = scenario.episode.dt_s
    T = scenario.n_steps
    t_nodes = np.arange(T + 1) * h
    kin = kinematics(scenario, t_nodes)
    if scenario.time_invariant:
        cm = continuous_model(scenario, 0.0)
        d = van_loan(cm.A, cm.B, cm.G, h)
        L = noise_factor(d.Qd)

        def rep(a: NDArray[np.float64]) -> NDArray[np.float64]:
            return np.broadcast_to(a, (T, *a.shape))

        Phi, Gamma, Qd, Ls, H = rep(d.Phi), rep(d.Gamma), rep(d.Qd), rep(L), rep(cm.H)
    else:
        cm_mid = continuous_model(scenario, t_nodes[:-1] + 0.5 * h)
        d = van_loan(cm_mid.A, cm_mid.B, cm_mid.G, h)
        Phi, Gamma, Qd, Ls = d.Phi, d.Gamma, d.Qd, noise_factor(d.Qd)
        H = continuous_model(scenario, t_nodes[1:]).H
    available = np.asarray(scenario.gnss.available(t_nodes), dtype=bool)
    available.setflags(write=False)
    r_sqrt = measurement_sigma(scenario)
    assert Phi.shape == (T, N_STATES, N_STATES) and Gamma.shape == (T, N_STATES, N_CONTROLS)
    return ModelSequence(
        Phi=_readonly(Phi),
        Gamma=_readonly(Gamma),
        Qd=_readonly(Qd),
        L=_readonly(Ls),
        H=_readonly(H),
        R=_readonly(np.diag(r_sqrt**2)),
        R_sqrt=_readonly(r_sqrt),
        latitude_rad=_readonly(kin.latitude_rad),
        heading_rad=_readonly(kin.heading_rad),
        v_north_mps=_readonly(kin.v_north_mps),
        v_east_mps=_readonly(kin.v_east_mps),
        dt_s=h,
        time_invariant=scenario.time_invariant,
        gnss_available=available,
    )
