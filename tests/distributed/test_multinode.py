"""Ray beyond one node: a cluster of a head and two worker nodes, each its own raylet on this
machine (``ray.cluster_utils.Cluster``, what ``ray start --head`` and ``ray start --address``
make on real hosts), joined by the scripts through ``--address`` as a user joins a cluster
(docs/ray.md, "On a cluster").

The results grid (``eval/results.py``) runs three tiny trials and records the node each ran on
(``placement.json``): they spread over at least two nodes. RLlib's PPO (``train/rllib_ppo.py``)
runs two env runners and records their nodes: at least two nodes in all with its driver. The
scripts run from a temporary folder with their default output folders
(:func:`clean_runs.run_cleanly`: exit 0, the repository unchanged, files only under ``runs/``).
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from clean_runs import run_cleanly

NODE_CPUS = 1
"""CPUs each node declares: three on this 2-core machine, so that one CPU per trial makes the
scheduler use every node."""
NODE_STORE = 80 * 1024**2
"""Each node's object store [bytes]: the trials exchange paths and small dicts."""


@pytest.fixture(scope="module")
def cluster() -> Iterator[Any]:
    """A head and two worker nodes, each a raylet of its own; shut down after the module."""
    from ray.cluster_utils import Cluster

    c = Cluster(
        initialize_head=True,
        head_node_args={
            "num_cpus": NODE_CPUS,
            "include_dashboard": False,
            "object_store_memory": NODE_STORE,
        },
    )
    for _ in range(2):
        c.add_node(num_cpus=NODE_CPUS, object_store_memory=NODE_STORE)
    c.wait_for_nodes()
    try:
        yield c
    finally:
        c.shutdown()


def _nodes(cluster: Any) -> set[str]:
    return {node.node_id for node in cluster.list_all_nodes()}


@pytest.mark.xdist_group("ray")
@pytest.mark.slow
def test_the_results_grid_spreads_its_trials_over_the_clusters_nodes(
    cluster: Any, tmp_path: Path
) -> None:
    nodes = _nodes(cluster)
    assert len(nodes) == 3
    args = ["--algos", "ppo", "--seeds", "0,1,2", "--scenarios", "paper", "--episodes", "5"]
    args += ["--total-timesteps", "1024", "--n-envs", "4", "--address", cluster.address]
    done = run_cleanly("eval/results.py", args, tmp_path)
    (placement,) = (tmp_path / "runs" / "results" / "tune").glob("*/placement.json")
    ran_on = json.loads(placement.read_text())["nodes"]
    assert sorted(ran_on) == ["ppo-0", "ppo-1", "ppo-2"]
    assert set(ran_on.values()) <= nodes
    assert len(set(ran_on.values())) >= 2, ran_on
    assert f"3 trials ran on {len(set(ran_on.values()))} Ray nodes" in done.stdout


@pytest.mark.xdist_group("ray")
@pytest.mark.slow
def test_rllib_runs_its_env_runners_on_the_clusters_nodes(cluster: Any, tmp_path: Path) -> None:
    args = ["--env-runners", "2", "--envs-per-runner", "2", "--iterations", "1"]
    args += ["--train-batch", "400", "--minibatch", "100", "--epochs", "1"]
    args += ["--eval-episodes", "5", "--eval-scenarios", "nominal", "--address", cluster.address]
    done = run_cleanly("train/rllib_ppo.py", args, tmp_path)
    (out,) = (tmp_path / "runs" / "rllib").glob("*")
    placement = json.loads((out / "placement.json").read_text())
    used = {placement["driver"], *placement["env_runners"]}
    assert len(placement["env_runners"]) == 2
    assert used <= _nodes(cluster)
    assert len(used) >= 2, placement
    assert f"2 env runners and the driver on {len(used)} Ray nodes" in done.stdout
    progress = json.loads((out / "progress.json").read_text())
    assert progress[-1]["env_steps"] >= 400
