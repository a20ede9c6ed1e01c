"""(to be merged into eval/plots.py)"""

from __future__ import annotations

from pathlib import Path
from typing import Any


def plot_rms_curves(results: dict[str, Any], path: Path) -> Path:
    """RMS true heading error vs time per agent, with 95% bootstrap bands; a panel per scenario."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenarios = results["scenarios"]
    fig, axes = plt.subplots(
        1, len(scenarios), figsize=(5.5 * len(scenarios), 4), squeeze=False, sharey=False
    )
    for ax, (name, sc) in zip(axes[0], scenarios.items(), strict=True):
        for i, (agent, c) in enumerate(sc["curves"].items()):
            ax.plot(c["t_s"], c["rms"], color=f"C{i}", label=agent)
            ax.fill_between(c["t_s"], c["lo"], c["hi"], color=f"C{i}", alpha=0.2)
        ax.set_yscale("log")
        ax.set_title(f"{name}" + (" (proven optimum: lqg)" if sc["proven_optimum"] else ""))
        ax.set_xlabel("time [s]")
        ax.set_ylabel("RMS true heading error γ [arcmin]")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    fig.suptitle(f"{results['episodes']} paired episodes, 95% bootstrap bands")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
