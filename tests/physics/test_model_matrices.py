"""Closed forms of the model: results known exactly, checked to rounding.

The model matrices entry by entry against docs/model.md, the time-varying model of a turn; the
trihedron-rate formulas.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dg_env.params import DEG, Scenario
from dg_env.physics.discretize import model_sequence
from dg_env.physics.model import (
    EARTH_RADIUS_M,
    EARTH_RATE_RADPS,
    GRAVITY_MPS2,
    StateIndex,
    continuous_model,
    trihedron_rates,
)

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
