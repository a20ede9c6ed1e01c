"""Closed forms: results known exactly, checked to rounding.

Riccati fixed point of a scalar random walk; zero-noise discretization = expm and ∫ expm;
Van Loan's identities (semigroup, Lyapunov ODE, the defining integral); Gauss-Markov states;
the model matrices entry by entry against docs/model.md; the trihedron-rate formulas; the step's
linear algebra (the closed-loop matrix, the blocked product's rows independent of the batch,
the written-out NIS and gain correction).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
from conftest import prior_scale, scaled_cov

from dg_env.filter import covariance, kalman
from dg_env.numerics import row_products
from dg_env.params import DEG, Scenario
from dg_env.physics.discretize import model_sequence, van_loan
from dg_env.physics.model import (
    EARTH_RADIUS_M,
    EARTH_RATE_RADPS,
    GRAVITY_MPS2,
    RANDOM_STATES,
    StateIndex,
    continuous_model,
    trihedron_rates,
)
from dg_env.sim.plan import closed_loop_matrix
from dg_env.sim.state import CompiledScenario

# ---------------------------------------------------------------- scalar Riccati fixed point


@pytest.mark.parametrize(("q", "r"), [(1.0, 1.0), (1e-4, 0.1), (3.0, 1e-3)])
def test_scalar_random_walk_riccati_fixed_point(q: float, r: float) -> None:
    # x_{k+1} = x_k + w, w ~ N(0, q);  y = x + v, v ~ N(0, r).  The DARE P = P − P²/(P + r) + q
    # gives P²  − q P − q r = 0, so P⁻ = (q + sqrt(q² + 4 q r)) / 2, K = P⁻/(P⁻ + r),
    # P⁺ = r P⁻ / (P⁻ + r).
    p_prior = (q + math.sqrt(q * q + 4 * q * r)) / 2
    # the error contracts by (1 − K) per step, K ≈ 0.03 at the slowest case: 3000 steps suffice
    T = 3000
    one = np.ones((T, 1, 1))
    cov = covariance.covariance_sequence(
        np.array([[10.0]]), one, q * one, one[:, :, :1], np.array([[r]]), time_invariant=True
    )
    np.testing.assert_allclose(cov.P_prior[-1, 0, 0], p_prior, rtol=1e-12)
    np.testing.assert_allclose(cov.K[-1, 0, 0], p_prior / (p_prior + r), rtol=1e-12)
    np.testing.assert_allclose(cov.P_post[-1, 0, 0], r * p_prior / (p_prior + r), rtol=1e-12)
    np.testing.assert_allclose(cov.S[-1, 0, 0], p_prior + r, rtol=1e-12)


def test_scalar_update_gives_the_closed_form_s_k_and_joseph_p() -> None:
    # one update from P⁻ = 4, R = 1: S = 5, K = 4/5, P = (1 − K)² 4 + K² 1 = 4/5 (Joseph form)
    g = kalman.gain(np.array([[4.0]]), np.array([[1.0]]), np.array([[1.0]]))
    np.testing.assert_allclose([g.S[0, 0], g.K[0, 0], g.P[0, 0]], [5.0, 0.8, 0.8], rtol=1e-15)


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


# ------------------------------------------------------- model matrices vs docs/model.md


def test_model_matrices_match_model_md(paper: Scenario) -> None:
    veh = paper.vehicle
    v_east = veh.speed_mps * math.sin(veh.heading_rad)
    omega_eta = EARTH_RATE_RADPS * math.cos(veh.latitude_rad) + v_east / EARTH_RADIUS_M
    g = GRAVITY_MPS2
    mu = [s.random_mu_per_s for s in paper.error_sources]
    sig = [s.random_rms for s in paper.error_sources]
    b, c, v, xs, xr, zs, zr, a_s, a_r = range(9)
    A = np.zeros((9, 9))
    A[b, c], A[b, v], A[b, xs], A[b, xr] = -omega_eta, -1 / EARTH_RADIUS_M, 1, 1
    A[c, b], A[c, zs], A[c, zr] = omega_eta, 1, 1
    A[v, b], A[v, a_s], A[v, a_r] = g, 1, 1
    A[xr, xr], A[zr, zr], A[a_r, a_r] = -mu[0], -mu[1], -mu[2]
    G = np.zeros((9, 3))
    G[xr, 0], G[zr, 1], G[a_r, 2] = (math.sqrt(2 * s**2 * m) for s, m in zip(sig, mu, strict=True))
    H = np.array([[g, 0, 0, 0, 0, 0, 0, 1, 1], [0, -v_east, 1, 0, 0, 0, 0, 0, 0]])
    # the paper's B (9×4) on [β̂, γ̂, δV̂_N, ω̂_z^s] with the Z compensation is B_u · K_gain
    B_paper = np.zeros((9, 4))
    B_paper[b, 0], B_paper[c, 1], B_paper[v, 2], B_paper[c, 3] = -0.2, -0.2, -0.1, -1.0
    gains = np.array([[-0.2, 0, 0, 0], [0, -0.2, 0, -1.0], [0, 0, -0.1, 0]])
    cm = continuous_model(paper)
    for i in range(9):
        for j in range(9):
            assert cm.A[i, j] == pytest.approx(A[i, j], rel=1e-14, abs=0), (i, j)
    np.testing.assert_array_equal(cm.G, G)
    np.testing.assert_allclose(cm.H, H, rtol=1e-15, atol=0)
    np.testing.assert_array_equal(cm.B @ gains, B_paper)
    assert cm.A[StateIndex.BETA, StateIndex.GAMMA] == -cm.A[StateIndex.GAMMA, StateIndex.BETA]


def test_time_varying_model_follows_heading(turn_scenario: Scenario) -> None:
    # V_E(t) = V sin(ψ0 + ψ̇ t) enters A[β,γ] = −ω_η, A[γ,β] = ω_η and H[1,γ] = −V_E
    seq = model_sequence(turn_scenario)
    veh = turn_scenario.vehicle
    t = np.arange(turn_scenario.n_steps + 1) * seq.dt_s
    v_east = veh.speed_mps * np.sin(veh.heading_rad + veh.turn_rate_radps * t)
    np.testing.assert_allclose(seq.v_east_mps, v_east, rtol=1e-14, atol=1e-12)
    np.testing.assert_allclose(seq.H[:, 1, StateIndex.GAMMA], -v_east[1:], rtol=1e-14, atol=1e-12)
    cm = continuous_model(turn_scenario, t)
    omega_eta = EARTH_RATE_RADPS * math.cos(veh.latitude_rad) + v_east / EARTH_RADIUS_M
    np.testing.assert_allclose(cm.A[:, StateIndex.GAMMA, StateIndex.BETA], omega_eta, rtol=1e-14)


# ------------------------------------------------------------------ trihedron rates


@pytest.mark.parametrize("lat_deg", [-70.0, 0.0, 30.0, 60.0, 88.0])
def test_trihedron_rates_equal_both_closed_forms(lat_deg: float) -> None:
    lat = lat_deg * DEG
    v_north, v_east = np.array([20.0, -5.0, 0.0]), np.array([3.0, 30.0, -12.0])
    r = trihedron_rates(lat, v_north, v_east)
    lam_dot = v_east / (EARTH_RADIUS_M * math.cos(lat))
    U, R = EARTH_RATE_RADPS, EARTH_RADIUS_M
    # ω_ξ = −V_N / R
    np.testing.assert_allclose(r.omega_xi, -v_north / R, rtol=1e-15)
    # ω_η = U cos φ + V_E / R = (U + λ̇) cos φ
    np.testing.assert_allclose(r.omega_eta, U * math.cos(lat) + v_east / R, rtol=1e-13)
    np.testing.assert_allclose(r.omega_eta, (U + lam_dot) * math.cos(lat), rtol=1e-13)
    # ω_ζ = U sin φ + (V_E / R) tan φ = (U + λ̇) sin φ
    np.testing.assert_allclose(r.omega_zeta, (U + lam_dot) * math.sin(lat), rtol=1e-13, atol=1e-30)
    np.testing.assert_allclose(
        r.omega_zeta, U * math.sin(lat) + v_east / R * math.tan(lat), rtol=1e-12, atol=1e-30
    )
    np.testing.assert_allclose(r.lambda_dot, lam_dot, rtol=1e-15)


def test_trihedron_rates_at_rest_are_the_earth_rate_components() -> None:
    # at rest: (0, U cos φ, U sin φ): on the equator (0, U, 0), at 45° ω_η = ω_ζ = U/√2
    r0 = trihedron_rates(0.0, 0.0, 0.0)
    assert (float(r0.omega_xi), float(r0.omega_eta), float(r0.omega_zeta)) == (
        0.0,
        EARTH_RATE_RADPS,
        0.0,
    )
    r = trihedron_rates(45 * DEG, 0.0, 0.0)
    np.testing.assert_allclose(r.omega_eta, r.omega_zeta, rtol=1e-15)
    np.testing.assert_allclose(r.omega_eta, EARTH_RATE_RADPS / math.sqrt(2), rtol=1e-15)


# ---------------------------------------------------------------- the step's linear algebra


def test_closed_loop_matrix_is_truth_then_filter(paper_core: CompiledScenario) -> None:
    # [x⁺; y; x̂⁻; ν] = C [x; u; z; e; x̂] equals the truth's product, then the filter's on its y
    M, G = paper_core.truth_map[0], paper_core.innovation_map[0]
    C = closed_loop_matrix(M, G)
    rng = np.random.default_rng(7)
    scale = np.sqrt(np.diag(paper_core.law.P0))
    x, x_hat = scale * rng.standard_normal((2, 50, 9))
    u, ze = 1e-4 * rng.standard_normal((50, 3)), rng.standard_normal((50, 11))
    out = np.concatenate([x, u, ze, x_hat], axis=1) @ C.T
    xy = np.concatenate([x, u, ze], axis=1) @ M.T
    prior_nu = np.concatenate([x_hat, u, xy[:, 9:]], axis=1) @ G.T
    np.testing.assert_allclose(out[:, :11], xy, rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(out[:, 11:], prior_nu, rtol=1e-9, atol=1e-15)
    # the truth does not see the estimate; the filter's x̂⁻ does not see the truth
    assert np.all(C[:11, 23:] == 0.0)
    assert np.all(C[11:20, :9] == 0.0) and np.all(C[11:20, 12:23] == 0.0)


@pytest.mark.parametrize("which", ["closed_loop", "filter"])
def test_block_matvec_rows_do_not_depend_on_the_batch(
    paper_core: CompiledScenario, which: str
) -> None:
    # a row's product has the same bits at any place in any batch, among any neighbours
    assert paper_core.closed_loop_T is not None
    M_T = (
        paper_core.closed_loop_T
        if which == "closed_loop"
        else paper_core.innovation_map[0].T.copy()
    )
    rng = np.random.default_rng(11)
    n, p = 4096, M_T.shape[0]
    v = rng.standard_normal((n, p)) * rng.uniform(1e-6, 1e3, (n, 1))
    full = row_products.block_matvec(v, M_T)
    for _ in range(100):
        i, m = rng.integers(n), int(rng.integers(1, 80))
        pos = int(rng.integers(m))
        batch = rng.standard_normal((row_products.padded_rows(m), p)) * 1e5
        batch[m:] = 0.0
        batch[pos] = v[i]
        np.testing.assert_array_equal(row_products.block_matvec(batch, M_T)[pos], full[i])
    with pytest.raises(ValueError, match="multiple of 16 rows"):
        row_products.block_matvec(v[:17], M_T)


def test_nis_and_correction_written_out_equal_their_definitions() -> None:
    rng = np.random.default_rng(13)
    N = 64
    nu = rng.standard_normal((N, 2))
    A = rng.standard_normal((N, 2, 2))
    S_inv = A @ A.transpose(0, 2, 1) + np.eye(2)
    K = rng.standard_normal((N, 9, 2))
    x_prior = rng.standard_normal((N, 9))
    # νᵀ S⁻¹ ν and x̂⁻ + K ν, to rounding
    np.testing.assert_allclose(
        kalman.nis(nu, S_inv), np.einsum("ni,nij,nj->n", nu, S_inv, nu), rtol=1e-13
    )
    np.testing.assert_allclose(
        kalman.correct_state(x_prior, nu, K), x_prior + np.einsum("nij,nj->ni", K, nu), rtol=1e-13
    )
    # shared and gathered-per-row forms give the same bits
    shared = kalman.nis_packed(nu, kalman.nis_weights(S_inv[0]))
    gathered = kalman.nis_packed(nu, np.repeat(kalman.nis_weights(S_inv[:1]), N, axis=0))
    np.testing.assert_array_equal(shared, gathered)
    rows_K = kalman.gain_rows(K[0])
    np.testing.assert_array_equal(
        kalman.correct_state_rows(x_prior, nu, rows_K),
        kalman.correct_state_rows(x_prior, nu, np.repeat(rows_K[None], N, axis=0)),
    )
