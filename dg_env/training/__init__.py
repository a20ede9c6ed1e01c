"""The training machinery behind ``train/ppo.py`` and ``train/sac.py``, which stay flat scripts
(CleanRL): each one parses its ``Args`` (a :class:`TrainArgs`) and calls :func:`run` (the weave
env's scripts, ``train/ppo_weave.py`` and ``train/td3_weave.py``, call
:func:`dg_env.training.weave_runs.run_weave`).

==========================  =====================================================================
module                      what it holds
==========================  =====================================================================
``args``                    :class:`TrainArgs`, the command line the scripts share
``hyperparameters``         the strict loader of rl-zoo3-layout YAML (:func:`load_hyperparameters`)
``envs``                    the seed plan and the training VecEnv (:func:`make_vec_env`)
``run_folder``              ``runs/<scenario>__<algo>__<seed>__<time>/``, run.json and versions
``callbacks``               the paired evaluation during training (``learning_curve.json``)
``checkpoints``             periodic and Ctrl-C checkpoints, and ``--resume``
``pipeline``                :func:`run`: train, save, final evaluation and its printed summary
``weave``                   :func:`~dg_env.training.weave_runs.run_weave`: the same for the weave
env
``errors``                  :class:`TrainingError`, what every bad input raises
==========================  =====================================================================

Layering: this subpackage is the layer above ``dg_env.agents`` (it evaluates through
``dg_env.agents.make_agent`` and loads policies with ``dg_env.agents.sb3_agent``), which is
itself above the core ``dg_env`` modules. The core modules never import ``dg_env.agents``, and
``dg_env/__init__.py`` never imports ``dg_env.training`` (``import dg_env`` stays free of torch).
"""

from __future__ import annotations

from dg_env.training.args import TrainArgs
from dg_env.training.callbacks import PairedEvalCallback
from dg_env.training.checkpoints import Checkpoint, latest_checkpoint
from dg_env.training.errors import TrainingError
from dg_env.training.hyperparameters import (
    ACTIVATIONS,
    OWN_KEYS,
    ZOO_KEYS,
    Hyperparameters,
    load_hyperparameters,
)
from dg_env.training.pipeline import final_evaluation, run, summary_lines
from dg_env.training.run_folder import MODEL_FILE
from dg_env.training.vec_envs import EVAL_SEED, FINAL_EVAL_SEED, TRAIN_SEED_STRIDE, make_vec_env

__all__ = [
    "ACTIVATIONS",
    "EVAL_SEED",
    "FINAL_EVAL_SEED",
    "MODEL_FILE",
    "OWN_KEYS",
    "TRAIN_SEED_STRIDE",
    "ZOO_KEYS",
    "Checkpoint",
    "Hyperparameters",
    "PairedEvalCallback",
    "TrainArgs",
    "TrainingError",
    "final_evaluation",
    "latest_checkpoint",
    "load_hyperparameters",
    "make_vec_env",
    "run",
    "summary_lines",
]
