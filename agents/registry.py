"""The agents by name: :func:`make_agent` (``fixed-gain``, ``lqg``, ``mpc``, the shipped
policies, ``sb3:PATH``, ``rllib:PATH``) and the factory of ``--allow-pickle``."""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

from dg_env.agents.base import Agent, ZeroAgent
from dg_env.agents.fixed_gain import FixedGainAgent
from dg_env.agents.lqg import LQGAgent
from dg_env.agents.mpc import MPCAgent
from dg_env.params import Scenario
from dg_env.scenarios import load_scenario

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


def is_agent_name(name: str) -> bool:
    """Whether ``name`` names an agent :func:`make_agent` builds (a fixed name, or ``sb3:`` or
    ``rllib:`` and a path), without building it.

    >>> [is_agent_name(n) for n in ("lqg", "sb3:runs/x/model.zip", "rllib:ckpt", "sb3", "x")]
    [True, True, True, False, False]
    """
    if name in AGENT_NAMES and not name.endswith(":PATH"):
        return True
    return any(name.startswith(p) and len(name) > len(p) for p in (SB3_PREFIX, RLLIB_PREFIX))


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
        agent.warn_outside_domain(sc)
        return agent
    if name.startswith(RLLIB_PREFIX):
        path = name[len(RLLIB_PREFIX) :]
        if not path:
            raise ValueError(f"agent {name!r}: give the checkpoint's path after 'rllib:'")
        from dg_env.agents.rllib_agent import RLlibAgent  # no Ray: the readable copy of the policy

        return RLlibAgent(path)
    if name.startswith(SB3_PREFIX):
        path = name[len(SB3_PREFIX) :]
        if not path:
            raise ValueError(f"agent {name!r}: give the model's path after 'sb3:'")
        from dg_env.agents.sb3_agent import SB3Agent  # torch is imported only when needed

        model = SB3Agent(path)
        model.warn_outside_domain(sc)
        return model
    raise ValueError(f"unknown agent {name!r}; valid agents: {', '.join(AGENT_NAMES)}")


class AgentFactory(Protocol):
    """What ``make_agent`` is: an agent from its name and scenario."""

    def __call__(self, name: str, scenario: str | Path | Scenario) -> Agent: ...


def agent_factory(allow_pickle: bool) -> AgentFactory:
    """``make_agent``, with ``sb3:PATH`` models and ``rllib:PATH`` checkpoints loaded with
    ``allow_pickle`` (the factory of ``eval/evaluate.py --allow-pickle``)."""

    def factory(name: str, scenario: str | Path | Scenario) -> Agent:
        if allow_pickle and name.startswith(RLLIB_PREFIX) and len(name) > len(RLLIB_PREFIX):
            from dg_env.agents.rllib_agent import RLlibAgent

            return RLlibAgent(name[len(RLLIB_PREFIX) :], allow_pickle=True)
        path = name[len(SB3_PREFIX) :] if name.startswith(SB3_PREFIX) else ""
        if allow_pickle and path:
            from dg_env.agents.sb3_agent import SB3Agent

            agent = SB3Agent(path, allow_pickle=True)
            agent.warn_outside_domain(load_scenario(scenario))
            return agent
        return make_agent(name, scenario)

    return factory
