"""Receding-horizon constrained LQ control (MPC) on the filter's estimate, solved with OSQP.

At step k :class:`MPCAgent` minimizes the env's cost over the next H_k = min(H, T − k) steps
plus lqg's Riccati tail, on the nominal model with the box −1 ≤ a ≤ 1, from x̂_k, and applies
a_k (lqg's −K_k x̂_k where no constraint binds). The problem (:mod:`dg_env.agents.mpc_qp`), its
solving and fallback: ``docs/agents.md``, "mpc: the constrained optimum on the estimate".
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
        (:func:`load_mpc_config`, an MPCConfigError if that file is bad).

    Attributes
    ----------
    n_actions, n_unconstrained, n_qp, n_fallbacks : int
        Actions computed; of them, those whose unconstrained sequence stayed in the box (the
        exact shortcut), those solved by OSQP, and those where OSQP failed and the clipped
        unconstrained (LQG) action was used.

    >>> from dg_env.scenarios import load_scenario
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
        """First actions (N, 3) and the solutions to warm-start the next step from; a ValueError
        if the elapsed fraction gives no step of this scenario
        (:func:`~dg_env.agents.lqg.elapsed_steps`)."""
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
