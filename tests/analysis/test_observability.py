"""Observability: exact rational ranks, the analytic unobservable directions, the Gramian, CLI."""

from __future__ import annotations

import os
from collections.abc import Callable
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
import warm_python
from conftest import prior_scale

from dg_env.analysis.observability import (
    analytic_directions,
    exact_observability_matrix,
    gramian_report,
    main,
    observability_matrix,
    prior_floor,
    rank_report,
)
from dg_env.numerics.rational import exact_rank, to_exact
from dg_env.params import Scenario
from dg_env.params.earth import EARTH_RADIUS_M
from dg_env.physics.discretize import model_sequence
from dg_env.physics.model import RANDOM_STATES, StateIndex, continuous_model
from dg_env.physics.truth import initial_law
from dg_env.scenarios import load_scenario

WriteYaml = Callable[..., Path]

DISTINCT_MU = """extends: paper
instrument:
  gyro_x: {random_mu_per_s: 0.01}
  gyro_z: {random_mu_per_s: 0.02}
  accelerometer: {random_mu_per_s: 0.03}
"""

# ---------------------------------------------------------------- closed forms


def test_exact_rank_of_small_matrices_is_their_true_rank() -> None:
    q = to_exact(np.array([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0]]))
    ex = exact_rank(q)
    assert ex.rank == 1 and len(ex.null_basis) == 2
    for v in ex.null_basis:
        assert sum(a * b for a, b in zip(q[0], v, strict=True)) == 0
    assert exact_rank(to_exact(np.eye(3))).rank == 3
    # a rank the float test gets wrong: [[1, 1], [1, 1 + 2⁻⁵²]] is exactly rank 2
    tiny = np.array([[1.0, 1.0], [1.0, 1.0 + 2.0**-52]])
    assert np.linalg.matrix_rank(tiny) == 1 and exact_rank(to_exact(tiny)).rank == 2


def test_exact_observability_matrix_rounds_to_the_float_one(paper: Scenario) -> None:
    # the rational M rounds to the float M: the exact arithmetic computes the same matrix
    cm = continuous_model(paper)
    M_q = exact_observability_matrix(cm.A, cm.H)
    M = observability_matrix(cm.A, cm.H)
    M_round = np.array([[float(v) for v in row] for row in M_q])
    np.testing.assert_allclose(M_round, M, rtol=1e-12, atol=0)
    assert all(isinstance(v, Fraction) for row in M_q for v in row)


def test_analytic_directions_are_eigenvectors(paper: Scenario) -> None:
    # A v1 = A v2 = 0, A v3 = −μ v3, H v = 0 (checked exactly)
    cm = continuous_model(paper)
    A_q, H_q = to_exact(cm.A), to_exact(cm.H)
    v1, v2, v3 = analytic_directions(cm.A, cm.H)
    mu = Fraction(paper.instrument.gyro_x.random_mu_per_s)

    def times(M: list[list[Fraction]], v: list[Fraction]) -> list[Fraction]:
        return [sum((a * b for a, b in zip(row, v, strict=True)), Fraction(0)) for row in M]

    assert times(A_q, v1) == [0] * 9 and times(A_q, v2) == [0] * 9
    assert times(A_q, v3) == [-mu * c for c in v3]
    assert all(times(H_q, v) == [0, 0] for v in (v1, v2, v3))


def test_prior_floor_of_gamma_equals_its_closed_form(paper: Scenario) -> None:
    # 1/σ²_γ,floor = 1/σ²_γ0 + V_E²/σ²_V0 + ω'²/σ²_x0 (v1 alone carries γ)
    cm = continuous_model(paper)
    P0 = initial_law(paper).P0
    floor = prior_floor(P0, rank_report(cm.A, cm.H).null_basis)
    v_east = -cm.H[1, StateIndex.GAMMA]
    omega_p = cm.A[StateIndex.GAMMA, StateIndex.BETA] + v_east / EARTH_RADIUS_M
    info = (
        1 / P0[StateIndex.GAMMA, StateIndex.GAMMA]
        + v_east**2 / P0[StateIndex.DV_N, StateIndex.DV_N]
    )
    info += omega_p**2 / P0[StateIndex.OMEGA_X_S, StateIndex.OMEGA_X_S]
    np.testing.assert_allclose(floor[StateIndex.GAMMA, StateIndex.GAMMA], 1 / info, rtol=1e-10)
    # the floor is a conditional covariance: 0 ≤ P_floor ≤ P0, of rank dim ker M = 3
    D = np.sqrt(np.diag(P0))
    floor_s = floor / np.outer(D, D)
    assert np.linalg.eigvalsh(np.eye(9) - floor_s).min() > -1e-12
    assert np.linalg.matrix_rank(floor_s, tol=1e-10) == 3


# ---------------------------------------------------------------- the paper's test


def test_paper_scenario_has_float_and_exact_rank_six(paper: Scenario) -> None:
    cm = continuous_model(paper)
    rr = rank_report(cm.A, cm.H)
    # the paper's floating-point test gives 6 of 9
    assert rr.float_rank == 6
    # equal dampings (μ1 = μ2 = μ3 in paper.yaml) add v3: exactly 6 as well
    mu = [s.random_mu_per_s for s in paper.error_sources]
    assert mu[0] == mu[1] == mu[2]
    assert rr.exact_rank == 6 and rr.null_basis.shape == (3, 9)
    assert rr.analytic_in_null_space and rr.analytic_span_null_space


def test_distinct_dampings_give_exact_rank_seven(write_yaml: WriteYaml) -> None:
    # the symbolic rank 7 (docs/model.md, Observability): two unobservable directions, v1 and
    # v2, which span ker M
    sc = load_scenario(write_yaml(DISTINCT_MU, "mu.yaml"))
    cm = continuous_model(sc)
    rr = rank_report(cm.A, cm.H)
    assert rr.exact_rank == 7 and rr.analytic.shape == (2, 9)
    assert rr.analytic_in_null_space and rr.analytic_span_null_space
    # the analytic directions have docs/model.md's entries: (γ, δV_N, ω_x^s) = (1/ω', V_E/ω', 1)
    v_east = -cm.H[1, StateIndex.GAMMA]
    omega_p = cm.A[StateIndex.GAMMA, StateIndex.BETA] + v_east / EARTH_RADIUS_M
    np.testing.assert_allclose(
        rr.analytic[0, [StateIndex.GAMMA, StateIndex.DV_N, StateIndex.OMEGA_X_S]],
        [1 / omega_p, v_east / omega_p, 1.0],
        rtol=1e-14,
    )
    assert rr.analytic[0, [StateIndex.BETA, *RANDOM_STATES]].tolist() == [0.0] * 4


# ---------------------------------------------------------------- Gramian


def test_gramian_equals_its_defining_sum(paper: Scenario) -> None:
    # W = Σ_k Φ(k,0)ᵀ H_kᵀ R⁻¹ H_k Φ(k,0), summed directly over a 60 s window
    window = 60.0
    g = gramian_report(paper, window)
    seq = model_sequence(paper)
    W = np.zeros((9, 9))
    Phi_k0 = np.eye(9)
    R_inv = np.linalg.inv(seq.R)
    for k in range(60):
        Phi_k0 = seq.Phi[k] @ Phi_k0
        W += Phi_k0.T @ seq.H[k].T @ R_inv @ seq.H[k] @ Phi_k0
    D = prior_scale(paper)
    Ws, ref = g.W * np.outer(D, D), W * np.outer(D, D)
    np.testing.assert_allclose(Ws, ref, rtol=0, atol=1e-10 * np.abs(ref).max())
    assert g.n_steps == 60 and g.window_s == 60.0


def _information_along(g, v: np.ndarray) -> float:  # type: ignore[no-untyped-def]
    # vᵀ W_s v for the unit direction of v in scaled coordinates
    vs = v / g.scale
    vs = vs / np.linalg.norm(vs)
    return float(vs @ (g.W * np.outer(g.scale, g.scale)) @ vs)


def test_straight_run_leaves_v1_unobservable_turn_observes_it(
    paper: Scenario, turn_scenario: Scenario
) -> None:
    cm = continuous_model(paper)
    v1 = rank_report(cm.A, cm.H).analytic[0]
    straight, turn = gramian_report(paper), gramian_report(turn_scenario)
    # straight: the v1 direction carries no information (rounding only, vs λ_max ≈ 4e5)
    assert _information_along(straight, v1) < 1e-9 * straight.information[0]
    assert straight.rank == 6
    # turning: V_E(t) changes, the heading/X-drift ambiguity is resolved (data beat the prior)
    assert _information_along(turn, v1) > 1.0
    assert turn.rank > straight.rank


def test_weak_directions_include_the_z_drift(paper: Scenario) -> None:
    # ω_z^s is observable exactly but weak over 300 s: its direction is among the weak ones
    g = gramian_report(paper)
    wz = int(np.argmax(np.abs(g.directions[:, StateIndex.OMEGA_Z_S])))
    assert wz in g.weak and 0 < g.information[wz] < 1.0


def test_gramian_rejects_bad_window(paper: Scenario) -> None:
    with pytest.raises(ValueError, match="window_s"):
        gramian_report(paper, 0.0)


# ---------------------------------------------------------------- CLI


def test_main_prints_ranks_and_directions(capsys: pytest.CaptureFixture[str]) -> None:
    main(["--scenario", "paper"])
    out = capsys.readouterr().out
    assert "floating-point rank (numpy matrix_rank, the paper's test): 6 of 9" in out
    assert "exact rank (rational arithmetic on the float entries):      6 of 9" in out
    assert "gamma" in out and "omega_x_s" in out and "they span the null space: True" in out


def test_main_reports_a_window_for_a_turn(
    write_yaml: WriteYaml, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write_yaml("extends: paper\nvehicle:\n  turn_rate_dps: 0.5\n", "turn.yaml")
    main(["--scenario", str(path), "--window-s", "120"])
    out = capsys.readouterr().out
    assert "over 120 s (120 steps)" in out and "V_E varies" in out
    assert "weak directions" in out


@pytest.mark.slow
def test_module_help_lists_its_options() -> None:
    res = warm_python.run(
        ["-m", "dg_env.analysis.observability", "--help"], cwd=".", env=dict(os.environ), timeout=60
    )
    assert res.returncode == 0, res.stderr
    assert "--window-s" in res.stdout and "--scenario" in res.stdout
