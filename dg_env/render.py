"""Rendering of an episode for ``render_mode="rgb_array"`` and ``"ansi"``.

matplotlib is imported lazily, inside :func:`episode_figure`, so the env never needs it unless
a frame is drawn.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from dg_env.params import DEG_PER_H, Scenario


def status_line(info: dict[str, Any], n_steps: int) -> str:
    """One line: step, true γ and β against the filter's σ, and the last corrections."""
    text = (
        f"step {info['step']:4d}/{n_steps}  γ {info['gamma_arcmin']:+8.2f}′ "
        f"(σ {info['sigma_gamma_arcmin']:6.2f}′)  β {info['beta_arcmin']:+7.3f}′ "
        f"(σ {info['sigma_beta_arcmin']:6.3f}′)"
    )
    if "control" in info:
        wx, wz, acc = info["control"]
        text += f"  ω_x^k {wx / DEG_PER_H:+9.2f}°/h  ω_z^k {wz / DEG_PER_H:+9.2f}°/h  a {acc:+.2e}"
    return text


def episode_figure(history: list[dict[str, Any]], scenario: Scenario) -> NDArray[np.uint8]:
    """An RGB frame (H, W, 3) of the episode so far: γ and β with the filter's ±σ, corrections."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    h = scenario.episode.dt_s
    t = np.array([d["step"] for d in history]) * h
    fig = Figure(figsize=(6.4, 4.8), dpi=80)
    canvas = FigureCanvasAgg(fig)
    axes = fig.subplots(3, 1, sharex=True)
    for ax, key, label in (
        (axes[0], "gamma", "γ [arcmin]"),
        (axes[1], "beta", "β [arcmin]"),
    ):
        val = np.array([d[f"{key}_arcmin"] for d in history])
        sig = np.array([d[f"sigma_{key}_arcmin"] for d in history])
        ax.plot(t, val, color="C0", label="true error")
        ax.fill_between(t, -sig, sig, color="C1", alpha=0.3, label="filter ±σ")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=7)
    ctrl = np.array([d["control"] for d in history[1:]]) if len(history) > 1 else np.zeros((0, 3))
    if len(ctrl):
        axes[2].plot(t[1:], ctrl[:, 0] / DEG_PER_H, label="ω_x^k")
        axes[2].plot(t[1:], ctrl[:, 1] / DEG_PER_H, label="ω_z^k")
        axes[2].legend(loc="upper right", fontsize=7)
    axes[2].set_ylabel("correction [deg/h]")
    axes[2].set_xlabel("time [s]")
    axes[2].set_xlim(0, scenario.episode.duration_s)
    axes[2].grid(alpha=0.3)
    fig.suptitle(f"DirectionalGyro-v0 · {scenario.name}", fontsize=9)
    fig.tight_layout()
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()
