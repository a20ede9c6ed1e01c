"""Work beyond one machine, on Ray: the results grid as Tune trials, hyperparameter search,
and RLlib.

==========================  =====================================================================
module                      what it holds
==========================  =====================================================================
``grid``                    :func:`run_grid`: one Tune trial per training run of the results page
                            (``eval/results.py``), restored by the same command when interrupted
``search``                  :func:`search`: Optuna through Tune with ASHA early stopping
                            (``train/search.py``), and the searched YAML it writes
``rllib``                   the env registered with RLlib, RLlib's PPO config
                            (``train/rllib_ppo.py``) and :class:`RLlibAgent`, a trained RLlib
                            module on the agents' ``predict`` protocol
==========================  =====================================================================

Ray is the optional extra ``sweep`` (``pip install -e '.[sweep]'``; the test command installs
it). Without it every other part of dg-env works, and these entry points exit with the line
that says how to install it (:func:`require_ray`). Importing this package does not import Ray.
"""

from __future__ import annotations

import os
from typing import Any

INSTALL_HINT = "pip install -e '.[sweep]' (from the repository; `bash tools/test.sh` installs it)"
"""How to install Ray with the versions this project is tested with."""

THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
"""BLAS thread pools pinned in every Ray worker to the CPUs of its trial."""


def require_ray(what: str) -> None:
    """Exit with how to install Ray if it (or its Tune part) does not import.

    Raises
    ------
    SystemExit
        Naming ``what`` needs it and the install command.
    """
    try:
        import ray
        import ray.tune  # noqa: F401
    except ImportError as exc:
        raise SystemExit(
            f"{what} runs on Ray, which is not installed here ({exc}); install it with: "
            f"{INSTALL_HINT}"
        ) from None


def init_ray(address: str, cpus_per_trial: int, num_cpus: int = 0) -> dict[str, Any]:
    """Start local Ray on this machine's cores, or connect to the cluster at ``address``.

    Every worker gets its BLAS pools pinned to ``cpus_per_trial`` threads (the variables are read
    when a worker imports numpy, so they are set in its environment, not in the trial) and the
    Agg backend of matplotlib. Returns the cluster's resources. A Ray already started in this
    process is kept.

    Raises
    ------
    SystemExit
        If the cluster at ``address`` cannot be joined (naming ``--address``).

    Parameters
    ----------
    address : str
        ``""``: a local Ray with ``num_cpus`` CPUs (0: ``os.cpu_count()``); otherwise the
        address of a running cluster (``ray start --head`` prints it, e.g. ``10.0.0.1:6379``),
        or ``auto`` for the one this machine belongs to.
    cpus_per_trial : int
        CPUs each trial declares; the threads its BLAS and torch use.
    """
    import ray

    if not ray.is_initialized():
        env_vars = {name: str(cpus_per_trial) for name in THREAD_VARIABLES}
        env_vars["MPLBACKEND"] = "Agg"
        env_vars["PYTHONWARNINGS"] = os.environ.get("PYTHONWARNINGS", "")
        runtime_env = {"env_vars": env_vars}
        if address:
            try:
                ray.init(address=address, runtime_env=runtime_env, log_to_driver=False)
            except (ConnectionError, RuntimeError) as exc:
                raise SystemExit(
                    f"--address: cannot join the Ray cluster at {address!r} ({exc}). Is "
                    "`ray start --head` running there? With host:port, Ray 2.60 wants "
                    "RAY_AUTH_MODE=token and the head's ~/.ray/auth_token on this node "
                    "(docs/ray.md)"
                ) from None
        else:
            ray.init(
                num_cpus=num_cpus or os.cpu_count() or 1,
                include_dashboard=False,
                runtime_env=runtime_env,
                log_to_driver=False,
                # the trials exchange file paths and small dicts, not arrays
                object_store_memory=200 * 1024**2,
            )
    return dict(ray.cluster_resources())
