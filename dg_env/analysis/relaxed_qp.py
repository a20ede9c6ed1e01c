"""The perfect-foresight problem behind the dual bound (``dg_env.analysis.dual_bound``): a
box-constrained LQ problem with a revealed innovation path and a linear penalty, condensed onto
the actions and solved exactly by an active-set method (OSQP on the sparse form as the
cross-check and fallback). Derivation: ``docs/optimum.md``, "The dual bound".
"""

from __future__ import annotations

import numpy as np
import osqp
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from dg_env.progress import Progress

Array = NDArray[np.float64]
OSQP_SETTINGS = {
    "eps_abs": 1e-9,
    "eps_rel": 1e-9,
    "max_iter": 200_000,
    "polishing": True,
    "warm_starting": True,
    "verbose": False,
}
"""OSQP's settings for the relaxed QPs: tight tolerances and polishing, so that each optimal value
is exact to far below the Monte Carlo error (a value above the true minimum would bias the bound
up)."""


class RelaxedProblem:
    """The perfect-foresight problem of one linear system, for any revealed innovation path:
    min over a_0 … a_{T−1} in the box of Σ_k (x_{k+1}ᵀ Q x_{k+1} + a_kᵀ R a_k) − π, subject to
    x_{k+1} = Φ_k x_k + B_k a_k + e_{k+1} from a given x_0 (π: the module docstring's penalty,
    equal to Σ_k [2 x_{k+1}ᵀ S_{k+1} e_{k+1} − e_{k+1}ᵀ S_{k+1} e_{k+1} − tr(S_{k+1} Σ^e_{k+1})]).

    Condensed on the actions, X = [x_1; …; x_T] = S^u a + D(e) (D: the path with a = 0), the
    objective is aᵀ H a + 2 gᵀ a + c with H = S^uᵀ Q̄ S^u + R̄ (the same for every path) and
    g = S^uᵀ (Q̄ D − S̄ e). :meth:`values` solves it exactly by a primal-dual active-set method on
    H's inverse (the box binds on few entries), each solution checked against the KKT conditions;
    :meth:`values_osqp` solves the sparse form by OSQP (the cross-check, and the fallback of an
    episode where the active-set method does not converge).

    Parameters
    ----------
    Phi, B : ndarray, shapes (T, n, n), (T, n, m)
        The estimate's transition and action input matrices.
    Q, R : ndarray, shapes (n, n), (m, m)
        The cost weights (Q symmetric PSD on x_1 … x_T, R symmetric PD).
    S : ndarray, shape (T, n, n)
        The penalty's value matrices S_1 … S_T (zeros: no penalty).
    e_cov : ndarray, shape (T, n, n)
        The innovations' covariances Σ^e_1 … Σ^e_T.
    box : float or ndarray (m,)
        The bound on |a_k| per action (the env's box: 1).

    Raises
    ------
    ValueError
        If the shapes do not fit, or the box is not positive.
    """

    def __init__(
        self,
        Phi: ArrayLike,
        B: ArrayLike,
        Q: ArrayLike,
        R: ArrayLike,
        S: ArrayLike,
        e_cov: ArrayLike,
        box: float | ArrayLike = 1.0,
    ) -> None:
        self.Phi, self.B = np.asarray(Phi, float), np.asarray(B, float)
        self.Q, self.R = np.asarray(Q, float), np.asarray(R, float)
        self.S, self.e_cov = np.asarray(S, float), np.asarray(e_cov, float)
        T, n, m = self.B.shape
        shapes = (self.Phi.shape, self.Q.shape, self.R.shape, self.S.shape, self.e_cov.shape)
        if shapes != ((T, n, n), (n, n), (m, m), (T, n, n), (T, n, n)):
            raise ValueError(
                f"shapes do not fit: B {self.B.shape}, then (Phi, Q, R, S, e_cov) {shapes}"
            )
        self.box = np.broadcast_to(np.asarray(box, float), (m,)).copy()
        if not (self.box > 0).all():
            raise ValueError(f"box must be positive, got {self.box}")
        self.T, self.n, self.m = T, n, m
        self._osqp: osqp.OSQP | None = None
        self.n_fallbacks = 0
        # S^u (nT, mT): x_{k+1} = Σ_{j ≤ k} Φ_k ⋯ Φ_{j+1} B_j a_j
        Su = np.zeros((n * T, m * T))
        row = np.zeros((n, m * T))
        for k in range(T):
            row = self.Phi[k] @ row
            row[:, m * k : m * (k + 1)] += self.B[k]
            Su[n * k : n * (k + 1)] = row
        self.Su = Su
        QSu = np.einsum("ij,tjc->tic", self.Q, Su.reshape(T, n, m * T)).reshape(n * T, m * T)
        H = Su.T @ QSu + np.kron(np.eye(T), self.R)
        self.H = 0.5 * (H + H.T)
        self.H_inv = np.linalg.inv(self.H)
        self.H_inv = 0.5 * (self.H_inv + self.H_inv.T)
        self.trace_term = float(np.einsum("tij,tji->", self.S, self.e_cov))

    def free_path(self, x0: ArrayLike, e: ArrayLike) -> Array:
        """D (N, T, n): the path x_1 … x_T with every action zero."""
        e = np.asarray(e, float)
        D = np.empty_like(e)
        d = np.broadcast_to(np.asarray(x0, float), (len(e), self.n))
        for k in range(self.T):
            d = d @ self.Phi[k].T + e[:, k]
            D[:, k] = d
        return D

    def linear_term(self, x0: ArrayLike, e: ArrayLike) -> tuple[Array, Array]:
        """g (N, mT) and c (N,) of the condensed objective aᵀ H a + 2 gᵀ a + c."""
        e = np.asarray(e, float)
        D = self.free_path(x0, e)
        Se = np.einsum("tij,ntj->nti", self.S, e)
        QD = D @ self.Q  # Q symmetric
        g = (QD - Se).reshape(len(e), -1) @ self.Su
        c = (
            np.einsum("nti,nti->n", D, QD)
            - 2 * np.einsum("nti,nti->n", D, Se)
            + np.einsum("nti,nti->n", e, Se)
            + self.trace_term
        )
        return g, c

    def penalty(self, x: ArrayLike, e: ArrayLike) -> Array:
        """π (N,) of paths x (N, T + 1, n) with innovations e (N, T, n)."""
        x, e = np.asarray(x, float), np.asarray(e, float)
        Se = np.einsum("tij,ntj->nti", self.S, e)
        return (
            2 * np.einsum("nti,nti->n", x[:, 1:], Se)
            - np.einsum("nti,nti->n", e, Se)
            - self.trace_term
        )

    def cost(self, x: ArrayLike, a: ArrayLike) -> Array:
        """Σ_k x_{k+1}ᵀ Q x_{k+1} + a_kᵀ R a_k (N,) of paths x (N, T + 1, n), a (N, T, m)."""
        x, a = np.asarray(x, float), np.asarray(a, float)
        return np.einsum("nti,ij,ntj->n", x[:, 1:], self.Q, x[:, 1:]) + np.einsum(
            "nti,ij,ntj->n", a, self.R, a
        )

    def _box_qp(self, g: Array, first: Array | None, max_iter: int = 400) -> Array | None:
        # min aᵀHa + 2gᵀa, |a| ≤ box (a_0 = first where given), by the primal-dual active-set
        # method (Hintermüller, Ito & Kunisch 2003): fix the active entries at their bounds, solve
        # for the rest through H⁻¹ (a = a_u − H⁻¹_{:A} λ, (H⁻¹)_{AA} λ = (a_u − b)_A), move
        # entries by primal and dual feasibility (after max_iter / 4 steps one entry at a time,
        # which breaks the rare cycles); None if the sets do not settle
        bound = np.tile(self.box, self.T)
        fixed = np.zeros(bound.size, dtype=bool)
        target = np.zeros(bound.size)
        if first is not None:
            fixed[: self.m], target[: self.m] = True, first
        a_u = -self.H_inv @ g
        upper, lower = (a_u > bound) & ~fixed, (a_u < -bound) & ~fixed
        for step in range(max_iter):
            active = np.flatnonzero(upper | lower | fixed)
            if active.size == 0:
                a, lam = a_u, np.zeros(0)
            else:
                b = np.where(upper, bound, np.where(lower, -bound, target))[active]
                lam = np.asarray(
                    np.linalg.solve(self.H_inv[np.ix_(active, active)], a_u[active] - b), float
                )
                a = a_u - self.H_inv[:, active] @ lam
                a[active] = b
            # multipliers μ = −(H a + g): ≥ 0 at an upper bound, ≤ 0 at a lower one
            mu = np.zeros_like(a)
            mu[active] = lam
            new_upper = ((a > bound + 1e-12) | (upper & (mu > 0))) & ~fixed
            new_lower = ((a < -bound - 1e-12) | (lower & (mu < 0))) & ~fixed
            if np.array_equal(new_upper, upper) and np.array_equal(new_lower, lower):
                return np.where(fixed, target, np.clip(a, -bound, bound))
            if step >= max_iter // 4:
                # the sets cycle (H is no M-matrix): move only the worst violation at a time
                violation = np.maximum(np.abs(a) - bound, 0.0) * ~(upper | lower | fixed)
                violation += np.abs(mu) * ((upper & (mu <= 0)) | (lower & (mu >= 0)))
                worst = int(np.argmax(violation))
                new_upper, new_lower = upper.copy(), lower.copy()
                new_upper[worst], new_lower[worst] = bool(new_upper[worst] ^ upper[worst]), False
                if upper[worst] or lower[worst]:  # leaves its bound
                    new_upper[worst] = new_lower[worst] = False
                else:  # joins the bound it passes
                    new_upper[worst], new_lower[worst] = a[worst] > 0, a[worst] < 0
            upper, lower = new_upper, new_lower
        return None

    def solve(
        self,
        x0: ArrayLike,
        e: ArrayLike,
        progress: Progress | None = None,
        first_action: ArrayLike | None = None,
    ) -> Array:
        """The relaxed problem's minimizers a* (N, T, m) for innovation paths e (N, T, n) from
        x0 (n,), with a_0 = ``first_action`` (m,) in every episode where given: exact (KKT) by
        the active-set method, OSQP where it does not converge."""
        e = np.asarray(e, float)
        first = None if first_action is None else np.asarray(first_action, float)
        g, _ = self.linear_term(x0, e)
        out = np.empty((len(e), self.m * self.T))
        for i in range(len(e)):
            a = self._box_qp(g[i], first)
            if a is None:
                self.n_fallbacks += 1
                a = self._osqp_solution(x0, e[i], first)
            out[i] = a
            if progress is not None:
                progress.update(1)
        return out.reshape(len(e), self.T, self.m)

    def gradient(self, x0: ArrayLike, e: ArrayLike, a: ArrayLike) -> Array:
        """∂ objective / ∂ a (N, T, m) at actions a (N, T, m): 2 (H a + g)."""
        a, e = np.asarray(a, float), np.asarray(e, float)
        g, _ = self.linear_term(x0, e)
        flat = a.reshape(len(a), -1)
        return (2 * (flat @ self.H + g)).reshape(a.shape)

    def objective(self, x0: ArrayLike, e: ArrayLike, a: ArrayLike) -> Array:
        """The relaxed objective (N,) at actions a (N, T, m): cost − π of the path they make."""
        a, e = np.asarray(a, float), np.asarray(e, float)
        g, c = self.linear_term(x0, e)
        flat = a.reshape(len(a), -1)
        return np.einsum("ni,ij,nj->n", flat, self.H, flat) + 2 * np.einsum("ni,ni->n", g, flat) + c

    def path(self, x0: ArrayLike, e: ArrayLike, a: ArrayLike) -> Array:
        """x (N, T + 1, n): x_0 then x_{k+1} = Φ_k x_k + B_k a_k + e_{k+1}."""
        a, e = np.asarray(a, float), np.asarray(e, float)
        x = np.empty((len(e), self.T + 1, self.n))
        x[:, 0] = x0
        for k in range(self.T):
            x[:, k + 1] = x[:, k] @ self.Phi[k].T + a[:, k] @ self.B[k].T + e[:, k]
        return x

    def values(self, x0: ArrayLike, e: ArrayLike, progress: Progress | None = None) -> Array:
        """The relaxed problem's optimal values (N,) for innovation paths e (N, T, n) from x0."""
        a = self.solve(x0, e, progress)
        return self.objective(x0, e, a)

    def _osqp_solution(self, x0: ArrayLike, e: Array, first: Array | None = None) -> Array:
        # the sparse form, z = [a_0 … a_{T−1}; x_1 … x_T], ½ zᵀ P z + qᵀ z with P = 2 blkdiag(R̄, Q̄),
        # q = −2 S̄ e on the states; rows x_{k+1} − Φ_k x_k − B_k a_k = e_{k+1} (+ Φ_0 x_0), the box
        T, n, m = self.T, self.n, self.m
        rhs = e.reshape(-1).copy()
        rhs[:n] += self.Phi[0] @ np.asarray(x0, float)
        q = np.concatenate([np.zeros(m * T), -2 * np.einsum("tij,tj->ti", self.S, e).reshape(-1)])
        bound = np.tile(self.box, T)
        lo, hi = np.concatenate([rhs, -bound]), np.concatenate([rhs, bound])
        if first is not None:  # a_0 fixed: its box rows pinned
            lo[n * T : n * T + m] = hi[n * T : n * T + m] = first
        if self._osqp is None:
            eye_T = sp.identity(T, format="csc")
            P = sp.block_diag([sp.kron(eye_T, 2 * self.R), sp.kron(eye_T, 2 * self.Q)])
            sub = sp.lil_matrix((n * T, n * T))
            for k in range(1, T):
                sub[n * k : n * (k + 1), n * (k - 1) : n * k] = -self.Phi[k]
            A_eq = sp.hstack([sp.block_diag([-b for b in self.B]), sp.identity(n * T) + sub])
            A_box = sp.hstack([sp.identity(m * T), sp.csc_matrix((m * T, n * T))])
            self._osqp = osqp.OSQP()
            self._osqp.setup(
                sp.triu(P, format="csc"),
                q,
                sp.vstack([A_eq, A_box], format="csc"),
                lo,
                hi,
                **OSQP_SETTINGS,
            )
        else:
            self._osqp.update(q=q, l=lo, u=hi)
        res = self._osqp.solve(raise_error=False)
        if res.info.status_val not in (
            osqp.SolverStatus.OSQP_SOLVED,
            osqp.SolverStatus.OSQP_SOLVED_INACCURATE,
        ):
            raise RuntimeError(f"OSQP did not solve a relaxed QP: {res.info.status}")
        return np.clip(res.x[: m * T], -bound, bound)

    def values_osqp(self, x0: ArrayLike, e: ArrayLike) -> Array:
        """:meth:`values` by OSQP on the sparse form (warm-started from the previous path)."""
        e = np.asarray(e, float)
        a = np.stack([self._osqp_solution(x0, ei) for ei in e]).reshape(len(e), self.T, self.m)
        return self.objective(x0, e, a)
