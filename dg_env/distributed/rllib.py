"""The env on RLlib: its registration and the PPO configuration of ``train/rllib_ppo.py``.

RLlib's env runners build their envs from a registered creator (:func:`register`, which each
runner calls through ``tune.register_env``'s registry). Each runner steps
``num_envs_per_env_runner`` single :class:`dg_env.envs.single.DirectionalGyroEnv` through
gymnasium's
``SyncVectorEnv``, not the native batched :class:`dg_env.envs.vector.DirectionalGyroVectorEnv`:
RLlib's API accepts a vector entry point (``gym_env_vectorize_mode="VECTOR_ENTRY_POINT"``),
but its single-agent env runner assumes gymnasium's default ``NEXT_STEP`` autoreset (the
observation after a final one is a reset observation, for any action), while the native
env resets in the same step (``SAME_STEP``, ``info["final_obs"]``). Fed the native env, RLlib
would end every episode on the next episode's first observation and begin the next one a
step late.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

ENV_NAME = "dg_env"
"""The name the env is registered under in RLlib (``config.environment(ENV_NAME, ...)``)."""


def make_env(env_config: dict[str, Any]) -> Any:
    """RLlib's env creator: the single env for ``env_config`` (``scenario``: a bundled name or
    a YAML path, default ``nominal``; ``observe_limits``: the v1 observation)."""
    from dg_env.envs.single import DirectionalGyroEnv

    unknown = set(env_config) - {"scenario", "observe_limits"}
    if unknown:
        raise ValueError(
            f"env_config: unknown keys {sorted(unknown)}; valid: scenario, observe_limits"
        )
    return DirectionalGyroEnv(
        scenario=env_config.get("scenario", "nominal"),
        observe_limits=bool(env_config.get("observe_limits", False)),
    )


def register() -> None:
    """Register :func:`make_env` with RLlib (Tune's registry) as :data:`ENV_NAME`."""
    from ray import tune

    tune.register_env(ENV_NAME, make_env)


def ppo_config(
    scenario: str,
    env_runners: int,
    envs_per_runner: int,
    train_batch: int,
    minibatch: int,
    epochs: int,
    seed: int,
    observe_limits: bool = False,
) -> Any:
    """RLlib's PPO on the env with the project's PPO recipe where RLlib has the same knob
    (``configs/train/ppo.yaml``: γ 0.6, λ 0.9, lr 3e-4, clip 0.2, no entropy bonus,
    separate [64, 64] tanh policy and value networks), its defaults elsewhere. The value loss is
    not clipped (RLlib's default clip of 10 is in reward units, and this env's returns are
    hundreds)."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig

    register()
    return (
        PPOConfig()
        .environment(ENV_NAME, env_config={"scenario": scenario, "observe_limits": observe_limits})
        .env_runners(
            num_env_runners=env_runners,
            num_envs_per_env_runner=envs_per_runner,
            num_cpus_per_env_runner=1,
        )
        .training(
            lr=3e-4,
            gamma=0.6,
            lambda_=0.9,
            clip_param=0.2,
            entropy_coeff=0.0,
            vf_clip_param=float("inf"),
            num_epochs=epochs,
            minibatch_size=minibatch,
            train_batch_size_per_learner=train_batch,
        )
        .rl_module(
            model_config=DefaultModelConfig(
                fcnet_hiddens=[64, 64], fcnet_activation="tanh", vf_share_layers=False
            )
        )
        .debugging(seed=seed)
    )


_ACTIVATION_NAMES = {"Tanh": "tanh", "ReLU": "relu", "SiLU": "silu", "ELU": "elu"}
"""torch's activation modules → the names of :data:`dg_env.agents.rllib_agent.ACTIVATIONS`."""


def export_policy_net(module: Any, folder: Path) -> Path:
    """Write the actor of a PPO RLModule (its actor encoder, then its ``pi`` head) into
    ``folder`` as :data:`~dg_env.agents.rllib_agent.POLICY_NET` and its weights, the form
    :class:`~dg_env.agents.rllib_agent.RLlibAgent` reads without unpickling; returns the
    description's path. A ValueError for a layer other than a linear one or a supported
    activation (the network would not be reproduced)."""
    import io

    import numpy as np
    from torch import nn

    from dg_env.agents.rllib_agent import POLICY_NET, POLICY_NET_FORMAT, POLICY_WEIGHTS
    from dg_env.files.atomic import atomic_write_many
    from dg_env.files.generated import dumps_generated
    from dg_env.files.strict_json import content_digest

    layers: list[dict[str, Any]] = []
    arrays: dict[str, Any] = {}
    actor = getattr(module.encoder, "actor_encoder", None)
    if actor is None:
        raise ValueError("the module's encoder has no actor_encoder (vf_share_layers must be off)")
    for part in (actor, module.pi):
        for leaf in part.modules():
            if list(leaf.children()):
                continue  # a container: its leaves come next
            if isinstance(leaf, nn.Linear):
                i = len(arrays) // 2
                arrays[f"w{i}"] = leaf.weight.detach().cpu().numpy().astype(np.float64)
                arrays[f"b{i}"] = leaf.bias.detach().cpu().numpy().astype(np.float64)
                layers.append({"linear": i})
            elif type(leaf).__name__ in _ACTIVATION_NAMES:
                layers.append({"activation": _ACTIVATION_NAMES[type(leaf).__name__]})
            elif not isinstance(leaf, nn.Identity):
                raise ValueError(f"the policy network has a {type(leaf).__name__} layer")
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    weights = buffer.getvalue()
    doc = {
        "format": POLICY_NET_FORMAT,
        "observation_dim": int(arrays["w0"].shape[1]),
        "action_dim": int(arrays[f"w{len(arrays) // 2 - 1}"].shape[0] // 2),
        "layers": layers,
        "weights": {"file": POLICY_WEIGHTS, "sha256": content_digest(weights)},
    }
    text = dumps_generated(doc).encode()
    atomic_write_many(
        [
            (folder / POLICY_WEIGHTS, lambda f: f.write(weights)),
            (folder / POLICY_NET, lambda f: f.write(text)),
        ]
    )
    return folder / POLICY_NET
