"""Receding-horizon constrained LQ control (MPC) on the filter's estimate, solved with OSQP.

At step k the agent reads the filter estimate :math:`\\hat x_k` from the observation and solves
the finite-horizon problem of the env's own cost (:mod:`dg_env.task.cost`,
:mod:`dg_env.agents.lqg`) over
the next :math:`H_k = \\min(H, T - k)` steps, with the action box of the scenario,

.. math::

    \\min_{a_k, \\dots, a_{k+H_k-1}} \\ \\sum_{i=1}^{H_k} x_{k+i}^T Q x_{k+i}
        + \\sum_{i=0}^{H_k-1} a_{k+i}^T R a_{k+i}
        + x_{k+H_k}^T (P_{k+H_k} - Q) x_{k+H_k}
    \\quad \\text{s.t.} \\quad x_k = \\hat x_k, \\quad
    x_{j+1} = \\Phi_j x_j + B_j a_j, \\quad -1 \\le a_j \\le 1,

and applies :math:`a_k`. :math:`\\Phi_j` and :math:`B_j = \\Gamma_j \\operatorname{diag}(u_{\\max})`
are the scenario's model sequence (time-varying where the scenario is; for ``randomized``, the
nominal model, as :class:`dg_env.agents.lqg.LQGAgent` uses), and :math:`P_j` the finite-horizon
Riccati value matrices of :func:`dg_env.agents.lqg.lqg_solution` (:math:`P_T = Q`, so the terminal
term vanishes where the horizon is truncated at T). The terminal term makes the problem the
Bellman tail of the unconstrained LQ problem: where no constraint binds, its solution is the
LQG law, :math:`a_k = -K_k \\hat x_k` exactly. The env's reward at step k is
:math:`-(x_{k+1}^T Q x_{k+1} + a_k^T R a_k)`, so the problem's first stage is the reward of the
step the action is applied to.

The condensed problem and its exact shortcut are in :mod:`dg_env.agents.mpc_qp`; the
configuration in :mod:`dg_env.agents.mpc_config`.

Notes
-----
**Solving.** One OSQP solver per step k (its :math:`\\mathcal H` is the same for every env at
that step), set up on first use and kept; each env that needs it is one
``update(q=...)``, ``warm_start(x, y)``, ``solve()``. The warm start is the env's previous
solution and dual shifted by one step (the tail padded with the clipped unconstrained sequence
and zero duals), carried in SB3's recurrent ``state`` (:class:`MPCState`); without it (a
``state`` of None, a new episode, a step that does not follow the stored one) it is the clipped
unconstrained sequence and zero duals. Solving env by env keeps every env's action independent
of the rest of the batch (up to OSQP's adaptive ρ, which the solver carries from one solve to
the next: within the tolerances). One block-diagonal OSQP problem per step over the batch was
measured slower (its setup per step, and its iterations run to the slowest env).

**Failure.** The box is never empty, so the QP is always feasible; OSQP may still stop without
converging (``max_iter``). Any status other than *solved* or *solved inaccurate* (or a
non-finite solution) falls back to the clipped unconstrained action, which is LQG's
:math:`\\operatorname{clip}(-K_k \\hat x_k)`, and counts it in :attr:`MPCAgent.n_fallbacks`.

References
----------
F. Borrelli, A. Bemporad, M. Morari, *Predictive Control for Linear and Hybrid Systems*
(2017), ch. 8 (batch approach, condensing) and ch. 12. B. Stellato et al., "OSQP: an
operator splitting solver for quadratic programs", *Math. Prog. Comp.* 12 (2020).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import osqp
import scipy.sparse as sp
from numpy.typing import NDArray

from dg_env.agents.base import Agent, Array, Starts
from dg_env.agents.lqg import elapsed_steps
from dg_env.agents.mpc_config import DEFAULT_CONFIG, MPCConfig, MPCConfigError, load_mpc_config
from dg_env.agents.mpc_qp import mpc_problem, prediction_matrices
from dg_env.params import Scenario
from dg_env.task.spaces import ACTION_DIM, control_limits_vector, estimate_from_observation

ACCEPTED = (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
"""OSQP statuses whose solution is used; any other falls back."""

__all__ = [
    "DEFAULT_CONFIG",
    "MPCAgent",
    "MPCConfig",
    "MPCConfigError",
    "MPCState",
    "load_mpc_config",
    "mpc_problem",
    "prediction_matrices",
]


class MPCState(NamedTuple):
    """The warm start carried in SB3's recurrent ``state``: each env's last solution."""

    step: NDArray[np.int64]
    """(N,) the step k each row was solved at (−1: none)."""
    solution: Array
    """(N, 3H) the action sequence a_k … a_{k+H_k−1}, zero-padded past 3 H_k."""
    dual: Array
    """(N, 3H) OSQP's duals of the box, zero-padded."""


class MPCAgent(Agent):
    """Receding-horizon constrained LQ on the filter's estimate (module docstring), by OSQP.

    ``predict`` returns an :class:`MPCState` as SB3's recurrent state: passed back on the next
    call (as :func:`dg_env.analysis.rollout.rollout` does) it warm-starts OSQP; it never changes an
    action beyond the solver's tolerance, so None is fine too.

    Parameters
    ----------
    scenario : Scenario
        Its nominal model gives Φ_k, Γ_k; its reward Q, R; its limits B_k; its T the end.
    config : MPCConfig, optional
        Horizon and OSQP settings; default: ``configs/agents/mpc.yaml``
        (:func:`load_mpc_config`). Keys: ``horizon_steps`` (H), ``eps_abs``, ``eps_rel``,
        ``max_iter``, ``polish``.

    Attributes
    ----------
    n_actions, n_unconstrained, n_qp, n_fallbacks : int
        Actions computed; of them, those whose unconstrained sequence stayed in the box (the
        exact shortcut), those solved by OSQP, and those where OSQP failed and the clipped
        unconstrained (LQG) action was used.

    Examples
    --------
    >>> from dg_env.scenarios.loader import load_scenario
    >>> agent = MPCAgent(load_scenario("nominal"), MPCConfig(horizon_steps=10))
    >>> obs = np.zeros((2, 25))
    >>> obs[:, 1] = [1.0, 100.0]  # γ̂ = 1 and 100 arcmin at k = 0
    >>> action, state = agent.predict(obs)
    >>> action.shape, agent.n_unconstrained, agent.n_qp, agent.n_fallbacks
    ((2, 3), 1, 1, 0)
    """

    name = "mpc"

    def __init__(self, scenario: Scenario, config: MPCConfig | None = None) -> None:
        self.scenario = scenario
        self.limits_vector = control_limits_vector(scenario.limits)
        self.config = load_mpc_config() if config is None else config
        self.n_steps = scenario.n_steps
        self.problem = mpc_problem(scenario, self.config.horizon_steps)
        self._solvers: dict[int, osqp.OSQP] = {}
        self.n_actions = self.n_unconstrained = self.n_qp = self.n_fallbacks = 0

    def _solver(self, k: int) -> osqp.OSQP:
        """Step k's OSQP solver: ½ aᵀ H a + qᵀ a, −1 ≤ a ≤ 1 (set up on first use)."""
        if k not in self._solvers:
            qp = self.problem.qp(k)
            n = len(qp.H)
            solver = osqp.OSQP()
            solver.setup(
                sp.triu(qp.H, format="csc"),
                np.zeros(n),
                sp.identity(n, format="csc"),
                -np.ones(n),
                np.ones(n),
                **self.config.osqp_settings(),
            )
            self._solvers[k] = solver
        return self._solvers[k]

    def counters(self) -> dict[str, int]:
        """Actions taken, how many the unconstrained shortcut gave, QPs solved, fallbacks."""
        return {
            "n_actions": self.n_actions,
            "n_unconstrained": self.n_unconstrained,
            "n_qp": self.n_qp,
            "n_fallbacks": self.n_fallbacks,
        }

    def act(self, obs: Array) -> Array:
        """First actions (N, 3) of the constrained solutions, cold-started."""
        return self.step(obs, None, None)[0]

    def step(self, obs: Array, state: Any, episode_start: Starts) -> tuple[Array, MPCState]:
        """First actions (N, 3) and the solutions to warm-start the next step from."""
        n_env = len(obs)
        width = ACTION_DIM * self.config.horizon_steps
        k_all = np.minimum(elapsed_steps(obs, self.n_steps), self.n_steps - 1)
        x_hat = estimate_from_observation(obs)
        prev = state if isinstance(state, MPCState) and len(state.step) == n_env else None
        out = MPCState(
            step=k_all.copy(), solution=np.zeros((n_env, width)), dual=np.zeros((n_env, width))
        )
        for k in np.unique(k_all).tolist():
            rows = np.flatnonzero(k_all == k)
            G = self.problem.gain(k)
            n_var = len(G)
            # a* = 𝒢_k x̂_k, the unconstrained minimizer
            unconstrained = x_hat[rows] @ G.T
            out.solution[rows, :n_var] = unconstrained
            outside = np.flatnonzero(np.any(np.abs(unconstrained) > 1.0, axis=1))
            self.n_actions += len(rows)
            self.n_unconstrained += len(rows) - len(outside)
            for j in outside.tolist():
                i = int(rows[j])
                follows = (
                    prev is not None
                    and prev.step[i] == k - 1
                    and (episode_start is None or not episode_start[i])
                )
                sol = self._solve(k, x_hat[i], unconstrained[j], prev, i, follows)
                if sol is None:
                    self.n_fallbacks += 1
                    out.solution[i, :n_var] = np.clip(unconstrained[j], -1.0, 1.0)
                    out.step[i] = -1  # no warm start from a fallback
                else:
                    self.n_qp += 1
                    out.solution[i, :n_var], out.dual[i, :n_var] = sol
        return out.solution[:, :ACTION_DIM].copy(), out

    def _solve(
        self,
        k: int,
        x_hat: Array,
        unconstrained: Array,
        prev: MPCState | None,
        i: int,
        follows: bool,
    ) -> tuple[Array, Array] | None:
        """OSQP's solution and duals for one env at step k, or None if it failed."""
        solver = self._solver(k)
        n_var = len(unconstrained)
        # warm start: the previous solution shifted one step, its tail the clipped a*
        x0 = np.clip(unconstrained, -1.0, 1.0)
        y0 = np.zeros(n_var)
        if follows and prev is not None:
            kept = min(n_var, ACTION_DIM * (self.problem.steps(k - 1).stop - k))
            x0[:kept] = prev.solution[i, ACTION_DIM : ACTION_DIM + kept]
            y0[:kept] = prev.dual[i, ACTION_DIM : ACTION_DIM + kept]
        # q = F x̂_k: OSQP minimizes ½ aᵀ H a + qᵀ a, the cost halved
        solver.update(q=self.problem.qp(k).F @ x_hat)
        solver.warm_start(x=x0, y=y0)
        result = solver.solve(raise_error=False)
        x = np.array(result.x, dtype=float)
        if result.info.status_val not in ACCEPTED or not np.all(np.isfinite(x)):
            return None
        return np.clip(x, -1.0, 1.0), np.array(result.y, dtype=float)
