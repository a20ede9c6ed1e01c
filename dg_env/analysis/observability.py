"""Observability of the gyro model: the paper's rank test, its exact value, and a Gramian.

1. The paper's test: the floating-point rank of M = [H; HA; …; HA⁸]
   (``numpy.linalg.matrix_rank``), 6 of 9 for the paper's scenario.
2. The exact rank of the same M in rational arithmetic (:class:`fractions.Fraction`) on the
   float entries' exact values: 7 when the three Gauss-Markov dampings differ, 6 when they are
   equal (the bundled scenarios); the analytic directions v1, v2 (and v3) span ker M.
3. For a finite window and a time-varying model (a turn), the observability Gramian in
   prior-scaled coordinates, and its weak directions (less informed by the data than by the
   prior).

Run ``python -m dg_env.analysis.observability --scenario paper`` (``--help`` for the options).
Derivation: ``docs/model.md``, "Observability" and "The prior's floor and the Gramian".
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Sequence
from fractions import Fraction
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from dg_env.numerics.rational import ExactMatrix, exact_matmul, exact_rank, to_exact
from dg_env.params import Scenario
from dg_env.physics.discretize import model_sequence
from dg_env.physics.model import (
    N_STATES,
    RANDOM_STATES,
    STATE_NAMES,
    StateIndex,
    continuous_model,
    heading_coupling_rate,
)
from dg_env.physics.truth import initial_law
from dg_env.scenarios import load_scenario

Array = NDArray[np.float64]

WEAK_INFORMATION = 1.0
"""A scaled Gramian eigenvalue below this is a weak direction (data < prior information)."""


def observability_matrix(A: Array, H: Array) -> Array:
    """M = [H; HA; …; HA^{n−1}] of shape (n m, n) in floating point.

    Examples
    --------
    >>> observability_matrix(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[1.0, 0.0]]))
    array([[1., 0.],
           [0., 1.]])
    """
    n = A.shape[-1]
    blocks = [H]
    for _ in range(n - 1):
        # H A^{k+1} = (H A^k) A
        blocks.append(blocks[-1] @ A)
    return np.vstack(blocks)


def exact_observability_matrix(A: Array, H: Array) -> ExactMatrix:
    """M = [H; HA; …; HA^{n−1}] computed exactly from the float entries of A and H."""
    A_q, block = to_exact(A), to_exact(H)
    rows: ExactMatrix = [list(r) for r in block]
    for _ in range(A.shape[-1] - 1):
        # H A^{k+1} = (H A^k) A, exactly
        block = exact_matmul(block, A_q)
        rows.extend(list(r) for r in block)
    return rows


def analytic_directions(A: Array, H: Array) -> ExactMatrix:
    """The analytic unobservable directions v1, v2, and v3 when μ1 = μ2 = μ3 (``docs/model.md``,
    "Observability"), exactly, from the entries of A and H: ω_η = A[γ, β], 1/R = −A[β, δV_N],
    V_E = −H[1, γ], g = H[0, β]."""
    q = to_exact(A)
    h = to_exact(H)
    omega_eta = q[StateIndex.GAMMA][StateIndex.BETA]
    inv_r = -q[StateIndex.BETA][StateIndex.DV_N]
    v_east = -h[1][StateIndex.GAMMA]
    g = h[0][StateIndex.BETA]
    omega_p = heading_coupling_rate(omega_eta, v_east, inv_r)
    v1 = [Fraction(0)] * N_STATES
    # (γ, δV_N, ω_x^s) = (1/ω', V_E/ω', 1): a constant X drift balanced by a heading error
    v1[StateIndex.GAMMA], v1[StateIndex.DV_N], v1[StateIndex.OMEGA_X_S] = (
        1 / omega_p,
        v_east / omega_p,
        Fraction(1),
    )
    v2 = [Fraction(0)] * N_STATES
    # (β, ω_z^s, δa^s) = (−1/g, ω_η/g, 1): tilt, Z drift and accelerometer bias
    v2[StateIndex.BETA], v2[StateIndex.OMEGA_Z_S], v2[StateIndex.DA_S] = (
        -1 / g,
        omega_eta / g,
        Fraction(1),
    )
    out = [v1, v2]
    mu = [-q[i][i] for i in RANDOM_STATES]
    if mu[0] == mu[1] == mu[2]:
        v3 = [Fraction(0)] * N_STATES
        # (β, ω_x^r, ω_z^r, δa^r) = (−1/g, μ/g, ω_η/g, 1): A v3 = −μ v3, H v3 = 0
        v3[StateIndex.BETA], v3[StateIndex.OMEGA_X_R] = -1 / g, mu[0] / g
        v3[StateIndex.OMEGA_Z_R], v3[StateIndex.DA_R] = omega_eta / g, Fraction(1)
        out.append(v3)
    return out


class RankReport(NamedTuple):
    """The rank test of a time-invariant model."""

    float_rank: int
    """numpy ``matrix_rank`` of M (the paper's test)."""
    exact_rank: int
    """Rank of M over the rationals."""
    null_basis: Array
    """(9 − exact_rank, 9) exact null-space basis, rounded to float."""
    analytic: Array
    """(2 or 3, 9) the analytic directions of :func:`analytic_directions`, rounded to float."""
    analytic_in_null_space: bool
    """M v = 0 exactly for every analytic direction."""
    analytic_span_null_space: bool
    """The analytic directions span the whole null space (exactly)."""


def rank_report(A: Array, H: Array) -> RankReport:
    """Float and exact rank of M = [H; …; HA⁸], the exact null space, the analytic directions."""
    M_q = exact_observability_matrix(A, H)
    ex = exact_rank(M_q)
    directions = analytic_directions(A, H)
    residual = exact_matmul(M_q, [list(c) for c in zip(*directions, strict=True)])
    in_null = all(v == 0 for row in residual for v in row)
    # the directions span ker M iff they lie in it, are independent, and match its dimension
    spans = in_null and exact_rank(directions).rank == len(directions) == len(ex.null_basis)
    return RankReport(
        float_rank=int(np.linalg.matrix_rank(observability_matrix(A, H))),
        exact_rank=ex.rank,
        null_basis=np.array([[float(v) for v in b] for b in ex.null_basis]).reshape(-1, N_STATES),
        analytic=np.array([[float(v) for v in d] for d in directions]),
        analytic_in_null_space=in_null,
        analytic_span_null_space=spans,
    )


def prior_floor(P0: Array, null_basis: Array) -> Array:
    """P_floor (n, n) = V (Vᵀ P0⁻¹ V)⁻¹ Vᵀ: the covariance left when the observable part of x0 is
    known exactly, for the prior ``P0`` (n, n, SPD) and ``null_basis`` V (d, n) of the
    unobservable subspace. Derivation: ``docs/model.md``, "The prior's floor and the Gramian"."""
    chol = np.linalg.cholesky(P0)
    # V_s = L⁻¹ V (solve, not inv), then Q = orth(V_s)
    V_s = np.linalg.solve(chol, np.asarray(null_basis, dtype=float).T)
    Q, _ = np.linalg.qr(V_s)
    # P_floor = L Q Qᵀ Lᵀ
    LQ = chol @ Q
    return LQ @ LQ.T


class GramianReport(NamedTuple):
    """Observability over a window of the discrete (possibly time-varying) model."""

    window_s: float
    n_steps: int
    W: Array
    """(9, 9) Gramian in SI units (about x0)."""
    scale: Array
    """(9,) D: prior σ of each state, the scaling of the coordinates."""
    information: Array
    """(9,) eigenvalues of W_s = D W D, descending."""
    directions: Array
    """(9, 9) rows: the matching unit eigenvectors in scaled coordinates."""
    rank: int
    """Numerical rank of W_s (singular values of O_s above max(shape)·eps·s_max)."""
    weak: NDArray[np.intp]
    """Indices into ``information`` of the weak directions (λ < WEAK_INFORMATION)."""


def gramian_report(scenario: Scenario, window_s: float | None = None) -> GramianReport:
    """Observability Gramian of ``scenario`` over ``window_s`` [s] (default: its episode).

    Raises
    ------
    ValueError
        If ``window_s`` is not positive, or a state has a zero prior σ (no scaling).
    """
    if window_s is not None:
        if not window_s > 0:
            raise ValueError(f"window_s must be > 0, got {window_s}")
        episode = dataclasses.replace(scenario.episode, duration_s=float(window_s))
        scenario = scenario.replace(episode=episode)
    seq = model_sequence(scenario)
    T = scenario.n_steps
    scale = np.sqrt(np.diag(initial_law(scenario).P0))
    if np.any(scale == 0):
        raise ValueError("every state needs a nonzero prior σ to scale the Gramian")
    r_inv_sqrt = 1.0 / seq.R_sqrt
    blocks = np.empty((T, 2, N_STATES))
    # Φ(0, 0) D = D; Φ(k+1, 0) D = Φ_k Φ(k, 0) D
    Phi_D = np.diag(scale)
    for k in range(T):
        Phi_D = seq.Phi[k] @ Phi_D
        # row block of O_s: R^{-1/2} H_{k+1} Φ(k+1, 0) D
        blocks[k] = r_inv_sqrt[:, None] * (seq.H[k] @ Phi_D)
        # no GNSS at t_{k+1}: no y2 row
        blocks[k, 1] *= seq.gnss_available[k + 1]
    O_s = blocks.reshape(-1, N_STATES)
    _, s, Vt = np.linalg.svd(O_s, full_matrices=False)
    tol = s[0] * max(O_s.shape) * np.finfo(float).eps
    info = s**2
    # W = D⁻¹ W_s D⁻¹, W_s = O_sᵀ O_s
    W = (O_s.T @ O_s) / np.outer(scale, scale)
    return GramianReport(
        window_s=T * seq.dt_s,
        n_steps=T,
        W=W,
        scale=scale,
        information=info,
        directions=Vt,
        rank=int(np.sum(s > tol)),
        weak=np.flatnonzero(info < WEAK_INFORMATION),
    )


def describe_direction(v: Array, names: Sequence[str] = STATE_NAMES, tol: float = 0.02) -> str:
    """A direction as ``+0.71 gamma −0.71 dv_n``: components above ``tol`` of the largest."""
    v = np.asarray(v, dtype=float)
    big = np.max(np.abs(v))
    if big == 0:
        return "0"
    # sign convention: the largest component positive
    v = v * np.sign(v[np.argmax(np.abs(v))])
    terms = [f"{c:+.3g} {n}" for c, n in zip(v, names, strict=True) if abs(c) > tol * big]
    return " ".join(terms)


def format_report(scenario: Scenario, window_s: float | None = None) -> str:
    """The text printed by :func:`main`."""
    lines = [f"scenario {scenario.name!r}: {scenario.description}".rstrip()]
    cm = continuous_model(scenario, 0.0)
    rr = rank_report(cm.A, cm.H)
    frozen = "" if scenario.time_invariant else " (model frozen at t = 0; V_E varies)"
    lines += [
        "",
        f"Rank test of M = [H; HA; ...; HA^8]{frozen}",
        f"  floating-point rank (numpy matrix_rank, the paper's test): {rr.float_rank} of 9",
        f"  exact rank (rational arithmetic on the float entries):      {rr.exact_rank} of 9",
        "  unobservable subspace, exact null-space basis (SI units):",
    ]
    lines += [
        f"    n{j + 1}: {describe_direction(b, tol=1e-12)}" for j, b in enumerate(rr.null_basis)
    ]
    lines.append(
        "  analytic directions (docs/model.md, Observability): v1, v2 "
        "(omega' = omega_eta + V_E/R), and v3 when "
        "mu1 = mu2 = mu3:"
    )
    lines += [
        f"    v{j + 1}: {describe_direction(v, tol=1e-12)}" for j, v in enumerate(rr.analytic)
    ]
    lines.append(
        f"  M v = 0 exactly: {rr.analytic_in_null_space}; "
        f"they span the null space: {rr.analytic_span_null_space}"
    )
    g = gramian_report(scenario, window_s)
    lines += [
        "",
        f"Observability Gramian over {g.window_s:g} s ({g.n_steps} steps), coordinates scaled "
        "by the prior sigma",
        f"  numerical rank of W_s: {g.rank} of 9",
        f"  weak directions (information < {WEAK_INFORMATION:g}, i.e. the data inform them less "
        "than the prior):",
    ]
    if len(g.weak) == 0:
        lines.append("    none")
    for i in g.weak:
        # a direction in scaled coordinates, shown in scaled coordinates (units of prior σ)
        lines.append(f"    lambda = {g.information[i]:.3g}: {describe_direction(g.directions[i])}")
    lines.append(
        "  information of every direction: " + ", ".join(f"{v:.3g}" for v in g.information)
    )
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    """Command-line options of :func:`main`."""
    parser = argparse.ArgumentParser(
        prog="python -m dg_env.analysis.observability",
        description="Observability of the gyro model: the paper's rank test, the exact rank, "
        "the unobservable subspace, and the observability Gramian over a window.",
    )
    parser.add_argument(
        "--scenario", default="paper", help="bundled scenario name or YAML path (default: paper)"
    )
    parser.add_argument(
        "--window-s",
        type=float,
        default=None,
        help="length of the Gramian window [s] (default: the scenario's episode duration)",
    )
    return parser


def main(argv: Sequence[str] | None = None) -> None:
    """Print the observability report of a scenario."""
    args = build_parser().parse_args(argv)
    print(format_report(load_scenario(args.scenario), args.window_s))


if __name__ == "__main__":
    main()
