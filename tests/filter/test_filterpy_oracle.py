"""Reference oracles: our discretization and Kalman filter against filterpy, to rtol 1e-10.

Covariances are compared in scaled units D⁻¹ P D⁻¹ (D: prior σ), estimates as D⁻¹ x̂, since
the entries of P span 1e-13..1e-3 and an unscaled tolerance would hide errors in the small ones.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import prior_scale, scaled_cov, seeded_rngs
from filterpy.common import van_loan_discretization

from dg_env.filter import filterpy_oracle as filterpy_reference
from dg_env.filter import kalman
from dg_env.params import Scenario
from dg_env.physics.discretize import model_sequence, van_loan
from dg_env.physics.model import continuous_model
from dg_env.sim.plan import compile_scenario
from dg_env.sim.state import CompiledScenario
from dg_env.sim.step import reset_batch, step_batch

RTOL = 1e-10


def _assert_scaled_close(actual: np.ndarray, desired: np.ndarray, D: np.ndarray) -> None:
    # entrywise relative to the largest scaled entry: the scaled matrices are O(1)
    a, d = scaled_cov(actual, D), scaled_cov(desired, D)
    np.testing.assert_allclose(a, d, rtol=RTOL, atol=RTOL * np.abs(d).max())


# ------------------------------------------------------------------ discretization


@pytest.mark.parametrize("h", [0.1, 1.0, 5.0])
def test_van_loan_matches_filterpy(paper: Scenario, h: float) -> None:
    cm = continuous_model(paper)
    ours = van_loan(cm.A, cm.B, cm.G, h)
    phi, Q = van_loan_discretization(cm.A, cm.G, h)
    np.testing.assert_allclose(ours.Phi, phi, rtol=RTOL, atol=1e-14)
    _assert_scaled_close(ours.Qd, Q, prior_scale(paper))


def test_van_loan_batched_matches_filterpy_per_step(turn_scenario: Scenario) -> None:
    # the time-varying model is discretized as a batch; each step equals filterpy's
    seq = model_sequence(turn_scenario)
    t_mid = (np.arange(turn_scenario.n_steps) + 0.5) * seq.dt_s
    cm = continuous_model(turn_scenario, t_mid)
    D = prior_scale(turn_scenario)
    for k in (0, 77, turn_scenario.n_steps - 1):
        phi, Q = van_loan_discretization(cm.A[k], cm.G, seq.dt_s)
        np.testing.assert_allclose(seq.Phi[k], phi, rtol=RTOL, atol=1e-14)
        _assert_scaled_close(seq.Qd[k], Q, D)


def test_van_loan_random_systems_match_filterpy() -> None:
    rng = np.random.default_rng(2024)
    for _ in range(5):
        A = rng.standard_normal((4, 4))
        G = rng.standard_normal((4, 2))
        ours = van_loan(A, np.zeros((4, 1)), G, 0.3)
        phi, Q = van_loan_discretization(A, G, 0.3)
        np.testing.assert_allclose(ours.Phi, phi, rtol=RTOL)
        np.testing.assert_allclose(ours.Qd, Q, rtol=RTOL, atol=RTOL * np.abs(Q).max())


# ------------------------------------------------------------------- Kalman filter


def _closed_loop_data(core: CompiledScenario, seed: int, n_steps: int) -> tuple[np.ndarray, ...]:
    """One seeded run of the simulator under a feedback law: x̂, u, y per step."""
    state = reset_batch(core, seeded_rngs(seed, 1))
    gains = np.array([-0.2, -0.2, -0.1])
    x_hat, us, ys = [state.x_hat[0].copy()], [], []
    for _ in range(n_steps):
        u = gains * state.x_hat[:, :3]
        state, res = step_batch(core, state, u)
        x_hat.append(state.x_hat[0].copy())
        us.append(u[0])
        ys.append(res.y[0])
    return np.array(x_hat), np.array(us), np.array(ys)


@pytest.mark.parametrize("which", ["paper", "turn"])
def test_kalman_matches_filterpy(
    which: str, paper_core: CompiledScenario, turn_scenario: Scenario
) -> None:
    core = paper_core if which == "paper" else compile_scenario(turn_scenario)
    m = core.model
    D = np.sqrt(np.diag(core.law.P0))
    n_steps = 120
    x_hat_sim, us, ys = _closed_loop_data(core, seed=7, n_steps=n_steps)
    kf = filterpy_reference.make_filterpy(
        core.law.x0_filter, core.law.P0, m.Phi[0], m.Gamma[0], m.Qd[0], m.H[0], m.R
    )
    x, P = core.law.x0_filter.copy(), core.law.P0.copy()
    for k in range(n_steps):
        kf.F, kf.B, kf.Q, kf.H = m.Phi[k], m.Gamma[k], m.Qd[k], m.H[k]
        filterpy_reference.filterpy_step(kf, us[k], ys[k])
        pred = kalman.predict(x, P, us[k], m.Phi[k], m.Gamma[k], m.Qd[k])
        upd = kalman.update(pred.x, pred.P, ys[k], m.H[k], m.R)
        x, P = upd.x, upd.P
        ref_x = kf.x[:, 0]
        # batched predict/update vs filterpy
        np.testing.assert_allclose(x / D, ref_x / D, rtol=RTOL, atol=RTOL)
        _assert_scaled_close(P, kf.P, D)
        np.testing.assert_allclose(upd.K, kf.K, rtol=RTOL, atol=RTOL * np.abs(kf.K).max())
        # precomputed-gain path of the simulator vs filterpy
        np.testing.assert_allclose(x_hat_sim[k + 1] / D, ref_x / D, rtol=RTOL, atol=RTOL)
        _assert_scaled_close(core.cov.P_post[k + 1], kf.P, D)
        # innovation statistics: ν = y − H x̂⁻, S = H P⁻ Hᵀ + R
        np.testing.assert_allclose(upd.innovation, kf.y[:, 0], rtol=RTOL, atol=1e-12)
        np.testing.assert_allclose(upd.S, kf.S, rtol=RTOL)


def test_batch_of_filters_equals_single_filters(paper_core: CompiledScenario) -> None:
    # N filters in one batch == N filters run alone, bit for bit (dg_env.rows: row-wise
    # arithmetic independent of the batch); N spans two blocks of rows.py's BLAS product
    N, n_steps = 20, 40
    batch = reset_batch(paper_core, seeded_rngs(3, N))
    singles = [reset_batch(paper_core, [rng]) for rng in seeded_rngs(3, N)]
    rng_u = np.random.default_rng(99)
    for _ in range(n_steps):
        u = 1e-6 * rng_u.standard_normal((N, 3))
        batch, res = step_batch(paper_core, batch, u)
        for i, single in enumerate(singles):
            single, res_i = step_batch(paper_core, single, u[i : i + 1])
            np.testing.assert_array_equal(batch.x[i], single.x[0])
            np.testing.assert_array_equal(batch.x_hat[i], single.x_hat[0])
            np.testing.assert_array_equal(res.y[i], res_i.y[0])
            np.testing.assert_array_equal(res.innovation[i], res_i.innovation[0])
            np.testing.assert_array_equal(res.nis[i], res_i.nis[0])


def test_batched_predict_update_equals_single(paper_core: CompiledScenario) -> None:
    # kalman.predict/update on (N, 9) states with per-row covariances == one row at a time
    m = paper_core.model
    rng = np.random.default_rng(5)
    N = 4
    D = np.sqrt(np.diag(paper_core.law.P0))
    x = D * rng.standard_normal((N, 9))
    L = D[:, None] * rng.standard_normal((N, 9, 9)) / 3
    P = L @ np.swapaxes(L, -1, -2) + np.diag(D**2)
    u = 1e-6 * rng.standard_normal((N, 3))
    y = rng.standard_normal((N, 2)) * m.R_sqrt
    pred = kalman.predict(x, P, u, m.Phi[0], m.Gamma[0], m.Qd[0])
    upd = kalman.update(pred.x, pred.P, y, m.H[0], m.R)
    for i in range(N):
        p1 = kalman.predict(x[i], P[i], u[i], m.Phi[0], m.Gamma[0], m.Qd[0])
        u1 = kalman.update(p1.x, p1.P, y[i], m.H[0], m.R)
        np.testing.assert_allclose(upd.x[i] / D, u1.x / D, rtol=1e-13, atol=1e-13)
        _assert_scaled_close(upd.P[i], u1.P, D)
        np.testing.assert_allclose(upd.nis[i], u1.nis, rtol=1e-12)
