"""Closed forms of the filter: results known exactly, checked to rounding.

Riccati fixed point of a scalar random walk; one scalar update's S, K and Joseph P; the
written-out NIS and gain correction of the step (shared and per-row forms the same bits).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dg_env.filter import covariance, kalman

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
