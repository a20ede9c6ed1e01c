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

from pathlib import Path

from dg_env.agents.base import Agent, ZeroAgent
from dg_env.agents.fixed_gain import PAPER_GAINS_PER_S, FixedGainAgent
from dg_env.agents.lqg import LQGAgent
from dg_env.agents.mpc import MPCAgent
from dg_env.params import Scenario
from dg_env.scenarios.loader import load_scenario

SB3_PREFIX = "sb3:"
RLLIB_PREFIX = "rllib:"
AGENT_NAMES: tuple[str, ...] = (
    "fixed-gain",
    "fixed-gain-zcomp",
    "lqg",
    "mpc",
    "zero",
    "ppo-nominal",
    "ppo-generalist",
    "sb3:PATH",
    "rllib:PATH",
)
"""Valid agent names (``sb3:PATH`` and ``rllib:PATH`` stand for any path to a saved SB3 model
or RLlib checkpoint)."""
TRAINED_AGENTS = ("ppo-nominal", "ppo-generalist")
"""The named agents that are shipped trained policies (:data:`TRAINED_AGENT_DIR`)."""

__all__ = [
    "AGENT_NAMES",
    "PAPER_GAINS_PER_S",
    "TRAINED_AGENTS",
    "Agent",
    "FixedGainAgent",
    "LQGAgent",
    "MPCAgent",
    "ZeroAgent",
    "make_agent",
]


def make_agent(name: str, scenario: str | Path | Scenario) -> Agent:
    """The agent called ``name`` for ``scenario`` (a Scenario, bundled name or YAML path).

    Raises
    ------
    ValueError
        For an unknown name (the message lists the valid ones), an empty ``sb3:`` path, or a
        saved model that does not fit the scenario's spaces.
    FileNotFoundError
        For an ``sb3:PATH`` that does not exist.
    """
    if not isinstance(name, str):
        raise ValueError(f"agent name must be a string, got {type(name).__name__} {name!r:.80}")
    sc = load_scenario(scenario)
    if name == "fixed-gain":
        return FixedGainAgent(sc.limits)
    if name == "fixed-gain-zcomp":
        return FixedGainAgent(sc.limits, z_compensation=True)
    if name == "lqg":
        return LQGAgent(sc)
    if name == "mpc":
        return MPCAgent(sc)
    if name == "zero":
        return ZeroAgent()
    if name in TRAINED_AGENTS:
        from dg_env.agents.sb3_agent import SB3Agent
        from dg_env.files.package_data import TRAINED_AGENT_DIR

        agent = SB3Agent(TRAINED_AGENT_DIR / name / "model.zip")
        agent.name = name
        return agent
    if name.startswith(RLLIB_PREFIX):
        path = name[len(RLLIB_PREFIX) :]
        if not path:
            raise ValueError(f"agent {name!r}: give the checkpoint's path after 'rllib:'")
        from dg_env.agents.rllib_agent import RLlibAgent  # needs Ray: the sweep extra

        return RLlibAgent(path)
    if name.startswith(SB3_PREFIX):
        path = name[len(SB3_PREFIX) :]
        if not path:
            raise ValueError(f"agent {name!r}: give the model's path after 'sb3:'")
        from dg_env.agents.sb3_agent import SB3Agent  # torch is imported only when needed

        return SB3Agent(path)
    raise ValueError(f"unknown agent {name!r}; valid agents: {', '.join(AGENT_NAMES)}")
