"""Closed forms of the discretization: results known exactly, checked to rounding.

Zero-noise discretization = expm and ∫ expm; Van Loan's identities (semigroup, Lyapunov ODE,
the defining integral); Gauss-Markov states.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
from conftest import prior_scale, scaled_cov

from dg_env.params import Scenario
from dg_env.physics.discretize import van_loan
from dg_env.physics.model import (
    RANDOM_STATES,
    continuous_model,
)

# ------------------------------------------------------------ zero-noise discretization


def _paper_A_B(paper: Scenario) -> tuple[np.ndarray, np.ndarray]:
    cm = continuous_model(paper)
    return cm.A, cm.B


def test_zero_noise_phi_is_expm(paper: Scenario) -> None:
    A, B = _paper_A_B(paper)
    h = paper.episode.dt_s
    d = van_loan(A, B, np.zeros((9, 3)), h)
    # atol: scipy's expm leaves ~1e-15 where Φ has a structural zero (Φ entries are O(1))
    np.testing.assert_allclose(d.Phi, scipy.linalg.expm(A * h), rtol=1e-12, atol=1e-14)
    assert np.all(d.Qd == 0.0)


def test_gamma_is_integral_of_expm_closed_form() -> None:
    # for an invertible A: Γ = ∫₀ʰ e^{As} ds B = A⁻¹ (e^{Ah} − I) B
    rng = np.random.default_rng(11)
    A = rng.standard_normal((5, 5)) - 2.0 * np.eye(5)
    B = rng.standard_normal((5, 2))
    h = 0.7
    d = van_loan(A, B, np.zeros((5, 1)), h)
    expected = np.linalg.solve(A, (scipy.linalg.expm(A * h) - np.eye(5)) @ B)
    np.testing.assert_allclose(d.Gamma, expected, rtol=1e-11, atol=1e-13)


def test_gamma_is_integral_of_expm_quadrature(paper: Scenario) -> None:
    # the paper's A is singular (constant states): Γ = ∫₀ʰ e^{As} ds B by adaptive quadrature
    A, B = _paper_A_B(paper)
    h = paper.episode.dt_s
    integral, _ = scipy.integrate.quad_vec(
        lambda s: scipy.linalg.expm(A * s), 0.0, h, epsabs=0, epsrel=1e-13
    )
    d = van_loan(A, B, np.zeros((9, 3)), h)
    np.testing.assert_allclose(d.Gamma, integral @ B, rtol=1e-11, atol=1e-15)


# --------------------------------------------------------------- Van Loan's identities


def _qd(paper: Scenario, h: float) -> tuple[np.ndarray, np.ndarray]:
    cm = continuous_model(paper)
    d = van_loan(cm.A, cm.B, cm.G, h)
    return d.Phi, d.Qd


def test_van_loan_qd_over_two_steps_is_the_semigroup_composition(paper: Scenario) -> None:
    # Q_d(2h) = Φ(h) Q_d(h) Φ(h)ᵀ + Q_d(h)   (noise over [0,h] carried to 2h, plus [h,2h])
    D = prior_scale(paper)
    for h in (0.1, 1.0, 10.0):
        Phi, Qd = _qd(paper, h)
        _, Qd2 = _qd(paper, 2 * h)
        rhs = Phi @ Qd @ Phi.T + Qd
        big = np.abs(scaled_cov(Qd2, D)).max()
        np.testing.assert_allclose(scaled_cov(Qd2, D), scaled_cov(rhs, D), rtol=0, atol=1e-12 * big)


def test_van_loan_qd_derivative_solves_the_lyapunov_equation(paper: Scenario) -> None:
    # d/dh Q_d = A Q_d + Q_d Aᵀ + G Gᵀ, by a central difference (error O(δ²) ≈ 1e-10 relative)
    cm = continuous_model(paper)
    D = prior_scale(paper)
    h, delta = 1.0, 1e-4
    _, Qd = _qd(paper, h)
    deriv = (_qd(paper, h + delta)[1] - _qd(paper, h - delta)[1]) / (2 * delta)
    rhs = cm.A @ Qd + Qd @ cm.A.T + cm.G @ cm.G.T
    big = np.abs(scaled_cov(rhs, D)).max()
    np.testing.assert_allclose(scaled_cov(deriv, D), scaled_cov(rhs, D), rtol=0, atol=1e-7 * big)


def test_van_loan_qd_equals_its_defining_integral(paper: Scenario) -> None:
    # Q_d = ∫₀ʰ e^{As} G Gᵀ e^{Aᵀs} ds by adaptive quadrature
    cm = continuous_model(paper)
    D = prior_scale(paper)
    h = paper.episode.dt_s
    GGt = cm.G @ cm.G.T

    def integrand(s: float) -> np.ndarray:
        E = scipy.linalg.expm(cm.A * s)
        return E @ GGt @ E.T

    integral, _ = scipy.integrate.quad_vec(integrand, 0.0, h, epsabs=0, epsrel=1e-13)
    _, Qd = _qd(paper, h)
    big = np.abs(scaled_cov(integral, D)).max()
    np.testing.assert_allclose(scaled_cov(Qd, D), scaled_cov(integral, D), rtol=0, atol=1e-11 * big)


@pytest.mark.parametrize("h", [0.1, 1.0, 50.0])
def test_gauss_markov_states_discretize_to_their_closed_form(paper: Scenario, h: float) -> None:
    # Φ_ii = e^{−μh}, Q_d,ii = σ² (1 − e^{−2μh}) for each Gauss-Markov state
    Phi, Qd = _qd(paper, h)
    for src, i in zip(paper.error_sources, RANDOM_STATES, strict=True):
        mu, sigma = src.random_mu_per_s, src.random_rms
        np.testing.assert_allclose(Phi[i, i], math.exp(-mu * h), rtol=1e-13)
        np.testing.assert_allclose(Qd[i, i], sigma**2 * -math.expm1(-2 * mu * h), rtol=1e-11)
