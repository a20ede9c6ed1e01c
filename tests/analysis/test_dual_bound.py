"""The dual (information-relaxation) bound: the relaxed QP's solver against OSQP and the KKT
conditions (exact), then the three sanity checks of the construction: without the box the bound
is the exact unconstrained optimum on every episode, without the penalty it falls far below, and
on a scalar problem whose constrained optimum dynamic programming gives, bound ≤ J* ≤ clipped LQ
(statistical); last, the bracket it gives on ``nominal`` and the reference table's use of it.

Derivation: ``docs/optimum.md``, "The dual bound".
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import dg_env
from dg_env.agents.lqg import unclipped_lqg_cost
from dg_env.analysis.dual_bound import (
    clipped_law_paths,
    dual_bound,
    first_action_bound,
    scenario_problem,
)
from dg_env.analysis.lookahead import compare_lookahead, lookahead_actions
from dg_env.analysis.relaxed_qp import RelaxedProblem
from dg_env.analysis.score import REFERENCE_COSTS, reference_costs, score_reference
from dg_env.scenarios import load_scenario
from dg_env.task.riccati import lqg_solution, riccati_recursion

NOMINAL = load_scenario("nominal")
SEED = 7_000_000


def _random_problem(rng: np.random.Generator, T: int = 12, n: int = 3, m: int = 2):
    Phi = np.eye(n) + 0.3 * rng.standard_normal((T, n, n))
    B = rng.standard_normal((T, n, m))
    Q, R = np.diag(rng.uniform(0.5, 2, n)), np.diag(rng.uniform(0.1, 1, m))
    W = np.broadcast_to(0.5 * np.eye(n), (T, n, n))
    S = riccati_recursion(Phi, B, Q, R, W).P[1:]
    return RelaxedProblem(Phi, B, Q, R, S, W, box=0.5), W


# --------------------------------------------------------------------------- exact


def test_the_active_set_solution_is_osqps_and_satisfies_the_kkt_conditions() -> None:
    rng = np.random.default_rng(0)
    problem, _ = _random_problem(rng)
    x0 = np.array([3.0, -2.0, 1.0])
    e = rng.standard_normal((6, problem.T, problem.n)) * np.sqrt(0.5)
    a = problem.solve(x0, e)
    assert problem.n_fallbacks == 0
    binding = np.isclose(np.abs(a), 0.5).sum()
    assert binding >= 6  # the box binds: the test is not the unconstrained case
    np.testing.assert_allclose(problem.objective(x0, e, a), problem.values_osqp(x0, e), atol=1e-6)
    # KKT: gradient zero off the bounds, pointing out of the box on them
    grad = problem.gradient(x0, e, a)
    free = np.abs(a) < 0.5 - 1e-9
    assert np.abs(grad[free]).max() < 1e-8
    assert (grad[~free] * np.sign(a[~free]) <= 1e-8).all()
    # the objective is cost − penalty of the path the actions make
    x = problem.path(x0, e, a)
    np.testing.assert_allclose(
        problem.objective(x0, e, a), problem.cost(x, a) - problem.penalty(x, e), rtol=1e-10
    )


def test_a_fixed_first_action_is_kept_and_the_rest_optimal() -> None:
    rng = np.random.default_rng(1)
    problem, _ = _random_problem(rng)
    x0 = np.array([3.0, -2.0, 1.0])
    e = rng.standard_normal((4, problem.T, problem.n))
    first = np.array([0.1, -0.2])
    a = problem.solve(x0, e, first_action=first)
    np.testing.assert_array_equal(a[:, 0], np.broadcast_to(first, (4, 2)))
    grad = problem.gradient(x0, e, a)[:, 1:]
    free = np.abs(a[:, 1:]) < 0.5 - 1e-9
    assert np.abs(grad[free]).max() < 1e-8


def test_bad_shapes_and_box_are_refused() -> None:
    eye = np.ones((2, 1, 1))
    with pytest.raises(ValueError, match="shapes do not fit"):
        RelaxedProblem(eye, eye, np.eye(2), np.eye(1), eye, eye)
    with pytest.raises(ValueError, match="box must be positive"):
        RelaxedProblem(eye, eye, np.eye(1), np.eye(1), eye, eye, box=0.0)
    with pytest.raises(ValueError, match="exact"):
        dual_bound(load_scenario("paper"), 5, SEED)
    with pytest.raises(ValueError, match="first_step"):
        dual_bound(NOMINAL, 5, SEED, first_step="later")


# --------------------------------------------------------------------------- sanity (statistical)


@pytest.mark.parametrize("first_step", ["relaxed", "fixed"])
def test_without_the_box_the_bound_is_the_unconstrained_optimum_on_every_episode(
    first_step: str,
) -> None:
    # sanity (a): the box widened ×1000; the LQG-value penalty cancels the value of foresight
    db = dual_bound(NOMINAL, 30, SEED, box=1000.0, first_step=first_step, show_progress=False)
    exact = unclipped_lqg_cost(NOMINAL)
    assert abs(db.relaxed.mean() - exact) < 1e-6 * exact
    assert db.relaxed.std() < 1e-6 * exact  # near-zero spread: every episode gives it
    np.testing.assert_allclose(db.reference, exact, rtol=1e-8)  # the unclipped law, J̃ − π


@pytest.mark.slow
def test_without_the_penalty_the_bound_falls_far_below() -> None:
    # sanity (b): foresight is worth a lot; the penalty is what takes it away
    kw = {"first_step": "relaxed", "show_progress": False}
    plain = dual_bound(NOMINAL, 100, SEED, penalty="none", **kw).bound()
    penalized = dual_bound(NOMINAL, 100, SEED, **kw).bound()
    assert plain.mean + 10 * (plain.se + penalized.se) < penalized.mean
    assert plain.mean < 0.9 * unclipped_lqg_cost(NOMINAL)


def _scalar_dp(T: int, b: float, q: float, r: float, sigma: float, x0: float) -> float:
    # J* of x_{k+1} = x_k + b a_k + w_k, |a_k| ≤ 1, cost Σ q x_{k+1}² + r a_k², by dynamic
    # programming on a grid (Gauss–Hermite expectation, linear interpolation); error ~3e-3 here
    xs = np.linspace(-12, 12, 801)
    acts = np.linspace(-1, 1, 161)
    nodes, weights = np.polynomial.hermite_e.hermegauss(15)
    weights = weights / weights.sum()
    V = np.zeros_like(xs)
    for _ in range(T):
        xn = xs[:, None, None] + b * acts[None, :, None] + sigma * nodes
        V = ((weights * (q * xn**2 + np.interp(xn, xs, V))).sum(-1) + r * acts**2).min(1)
    return float(np.interp(x0, xs, V))


@pytest.mark.slow
def test_on_a_scalar_problem_bound_below_the_dp_optimum_below_clipped_lq() -> None:
    # sanity (c): a 1-state system whose box binds often (x0 = 2.5 σ, |a| ≤ 1)
    T, b, q, r, sigma, x0 = 8, 1.0, 1.0, 0.5, 1.0, 2.5
    one = np.ones((T, 1, 1))
    W = sigma**2 * one
    sol = riccati_recursion(one, b * one, np.array([[q]]), np.array([[r]]), W)
    j_star = _scalar_dp(T, b, q, r, sigma, x0)
    N = 8000
    w = np.random.default_rng(2).normal(0, sigma, (N, T, 1))
    x = np.empty((N, T + 1, 1))
    a = np.empty((N, T, 1))
    x[:, 0] = x0
    for k in range(T):
        a[:, k] = np.clip(-sol.K[k, 0, 0] * x[:, k], -1, 1)
        x[:, k + 1] = x[:, k] + b * a[:, k] + w[:, k]
    problem = RelaxedProblem(one, b * one, np.array([[q]]), np.array([[r]]), sol.P[1:], W)
    clipped = problem.cost(x, a) - problem.penalty(x, w)  # the penalty: a control variate
    _, bound = first_action_bound(problem, [x0], w, a[0, 0])
    se_b, se_c = bound.std() / np.sqrt(N), clipped.std() / np.sqrt(N)
    print(f"\nbound {bound.mean():.4f} ± {se_b:.4f}, J* {j_star:.4f}, clipped {clipped.mean():.4f}")
    assert bound.mean() - 4 * se_b <= j_star <= clipped.mean() + 4 * se_c + 0.01
    assert bound.mean() > j_star - 0.05 * j_star  # and a tight bound, not a trivial one


# --------------------------------------------------------------------------- nominal


@pytest.mark.slow
def test_the_penalty_has_zero_mean_under_the_clipped_law() -> None:
    paths = clipped_law_paths(NOMINAL, lqg_solution(NOMINAL).K, 400, SEED)
    problem, error_cost = scenario_problem(NOMINAL)
    pi = problem.penalty(paths.x_hat, paths.innovation)
    assert abs(pi.mean()) < 4 * pi.std() / np.sqrt(len(pi)) and pi.std() > 1.0
    # so J̃ − π (the cost on the estimate, less the penalty) and the env's own cost estimate
    # the same E J
    reference = problem.cost(paths.x_hat, paths.action) + error_cost - pi
    diff = reference - paths.cost
    assert abs(diff.mean()) < 4 * diff.std() / np.sqrt(len(diff))


@pytest.mark.slow
def test_on_nominal_a_non_anticipative_first_action_closes_the_bracket() -> None:
    db = dual_bound(NOMINAL, 200, SEED, show_progress=False)
    plain = dual_bound(NOMINAL, 200, SEED, first_step="relaxed", show_progress=False)
    gap, ref = db.gap(), db.reference_mean()
    assert gap.mean > -4 * gap.se  # a lower bound: never above the clipped law beyond noise
    assert gap.mean + 4 * gap.se < 0.003 * ref.mean
    # the plain relaxation (a_0 with foresight) leaves about 1 % open
    assert plain.gap().mean > 0.005 * ref.mean
    assert (plain.reference - plain.relaxed).min() > -1e-6  # the law's path is feasible


# --------------------------------------------------------------------------- the reference table


def test_the_score_tops_at_the_dual_bound_where_the_filter_is_exact() -> None:
    table = reference_costs()
    for name, row in table.items():
        exact = load_scenario(name).filter_is_exact
        assert (row["top"]["what"] == "dual bound") == exact, name
        if exact:
            # a lower bound: never above the clipped law beyond its paired interval, and
            # above the unconstrained bound that ignores the box
            assert row["lqg_minus_dual_bound"]["ci_high"] >= 0.0, name
            assert row["dual_bound"]["cost"] > row["lower_bound"]["cost"], name
            assert "information relaxation" in row["top"]["method"]
    ref = score_reference("nominal")
    assert ref.top == "dual bound" and ref.top_cost == pytest.approx(
        table["nominal"]["dual_bound"]["cost"], rel=1e-3
    )


def test_a_table_of_another_version_is_refused_naming_it(tmp_path: Path) -> None:
    doc = json.loads(REFERENCE_COSTS.read_text())
    doc["schema"] = "dg-env/reference-costs/v2"
    path = tmp_path / "reference_costs.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=r"table version 'dg-env/reference-costs/v2' is not"):
        dg_env.score("nominal", -250.0, path=path)


# --------------------------------------------------------------------------- the lookahead policy


@pytest.mark.slow
def test_the_lookahead_without_candidates_is_the_clipped_law_on_the_same_episodes() -> None:
    # no shift to try: every decision is the clipped action, and the pairing (the innovations
    # shared by both policies' episodes, checked inside) gives a difference of exactly zero
    out = compare_lookahead(NOMINAL, 20, SEED, steps=3, offsets=())
    assert out.changed == 0.0 and out.difference.mean == 0.0 and out.difference.se == 0.0


def test_the_lookahead_scores_candidates_by_the_same_samples() -> None:
    x_hat = np.zeros((4, 9))
    x_hat[:, 1] = [0.05, -0.05, 0.0, 0.001]  # γ̂ far out: the heading torquer saturates
    a, moved = lookahead_actions(NOMINAL, x_hat, 1, np.random.default_rng(0), samples=256)
    lqg = np.clip(-x_hat @ lqg_solution(NOMINAL).K[1].T, -1, 1)
    assert a.shape == (4, 3) and np.all(np.abs(a) <= 1.0)
    # where the clipped action is far inside the box, no shift of it is better
    np.testing.assert_array_equal(a[2:], lqg[2:])
    assert not moved[2:].any()
