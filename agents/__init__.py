"""Controllers for ``DirectionalGyro``, all on SB3's ``predict(obs, state, episode_start,
deterministic) -> (action, state)`` protocol, for one observation or a batch.

==================  ==========================================================================
name                controller
==================  ==========================================================================
``fixed-gain``      the paper's law u = [k1 β̂, k2 γ̂, k3 δV̂_N], k = (−0.2, −0.2, −0.1) 1/s
``fixed-gain-zcomp`` the same, with the estimated systematic Z drift fed forward
``lqg``             finite-horizon LQG optimum of the env's quadratic reward
``mpc``             receding-horizon constrained LQ on the estimate, the exact box (OSQP)
``zero``            no feedback
``sb3:PATH``        a saved Stable-Baselines3 model (``vecnormalize.json``, ``policy.json``)
``rllib:PATH``      an RLlib checkpoint (``train/rllib_ppo.py``; needs the ``sweep`` extra)
``ppo-nominal``     the shipped PPO specialist, trained on ``nominal`` (``train/ppo.py``)
``ppo-generalist``  the shipped PPO generalist, trained on ``randomized-wide`` with the v1
                    observation (its rollouts get the limits)
==================  ==========================================================================

The shipped policies live in ``dg_env/data/agents/<name>/`` with ``agent.json``, the command,
seed and budget that trained them.

Examples
--------
>>> import numpy as np
>>> agent = make_agent("fixed-gain", "paper")
>>> agent.predict(np.zeros((2, 25), dtype=np.float32))[0].shape
(2, 3)
"""

from __future__ import annotations

from dg_env.agents.base import Agent, ZeroAgent
from dg_env.agents.fixed_gain import PAPER_GAINS_PER_S, FixedGainAgent
from dg_env.agents.lqg import LQGAgent
from dg_env.agents.mpc import MPCAgent
from dg_env.agents.registry import (
    AGENT_NAMES,
    RLLIB_PREFIX,
    SB3_PREFIX,
    TRAINED_AGENTS,
    agent_factory,
    make_agent,
)

__all__ = [
    "AGENT_NAMES",
    "PAPER_GAINS_PER_S",
    "RLLIB_PREFIX",
    "SB3_PREFIX",
    "TRAINED_AGENTS",
    "Agent",
    "FixedGainAgent",
    "LQGAgent",
    "MPCAgent",
    "ZeroAgent",
    "agent_factory",
    "make_agent",
]
