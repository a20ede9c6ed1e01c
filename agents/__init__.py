"""Controllers for ``DirectionalGyro``, all on SB3's ``predict(obs, state, episode_start,
deterministic) -> (action, state)`` protocol, for one observation or a batch, built by name
with :func:`make_agent` (:data:`AGENT_NAMES`: ``fixed-gain``, ``fixed-gain-zcomp``, ``lqg``,
``mpc``, ``zero``, ``ppo-nominal``, ``ppo-generalist``, ``sb3:PATH``, ``rllib:PATH``). What
each is: ``docs/agents.md``, "The agents".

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
    is_agent_name,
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
    "is_agent_name",
    "make_agent",
]
