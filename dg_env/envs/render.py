"""Rendering of an episode for ``render_mode="rgb_array"`` and ``"ansi"``.

An env keeps one :class:`EpisodeRenderer` (one figure and canvas, made at its first frame)
and blits each frame onto it. matplotlib is imported lazily, when a renderer is made, so the
env never needs it unless a frame is drawn.
"""

from __future__ import annotations

import math
from itertools import pairwise
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dg_env.params import DEG_PER_H, Scenario


class RenderModes(list[str]):
    """The render modes of an env's ``metadata``: a list of strings that also reports any
    non-string as contained.

    ``gym.make`` checks ``render_mode in metadata["render_modes"]`` before it builds the env and,
    for a mode it does not find, calls ``render_mode.endswith`` (a raw ``AttributeError`` for
    ``render_mode=5``). Reported as contained, a non-string reaches the env, whose
    :func:`check_render_mode` names it; strings are looked up as in a list.

    >>> modes = RenderModes(["rgb_array", "ansi"])
    >>> "ansi" in modes, "human" in modes, 5 in modes, modes == ["rgb_array", "ansi"]
    (True, False, True, True)
    """

    def __contains__(self, mode: object) -> bool:
        return not isinstance(mode, str) or super().__contains__(mode)


def check_render_mode(render_mode: object, modes: list[str]) -> str | None:
    """``render_mode`` if it is None or one of ``modes``.

    Raises
    ------
    ValueError
        Naming the modes and the value given, whatever its type.
    """
    if render_mode is not None and not (isinstance(render_mode, str) and render_mode in modes):
        raise ValueError(f"render_mode must be one of {list(modes)} or None, got {render_mode!r}")
    return render_mode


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


FIGSIZE_IN = (6.4, 4.8)
DPI = 80
"""Frames are ``FIGSIZE_IN × DPI`` = 512 × 384 pixels: (384, 512, 3) uint8."""
_LADDER = (1.0, 1.5, 2.0, 3.0, 5.0, 7.5, 10.0)
# each y limit is ± a value of this ladder × a power of ten: it changes only when the episode's
# extent outgrows it, so most frames reuse a drawn background
_STRIPS = 16
# drawn strips kept per axes, by its y-limits (the vector env's sub-envs share one renderer)


def _rung(extent: float) -> float:
    # the smallest ladder value ≥ 1.05 extent (extent > 0, finite)
    need = 1.05 * extent
    e = math.floor(math.log10(need))
    # m / 10^−e, not m · 10^e: 3 / 10 is the double nearest 0.3, 3 · 0.1 is not
    rungs = (m * 10.0**e if e >= 0 else m / 10.0**-e for m in _LADDER)
    return next(r for r in rungs if r >= need)


def axis_limits(*arrays: NDArray[np.float64]) -> tuple[float, float]:
    """y-limits (lo, hi) that hold every value with 5 % to spare: −lo and hi on a
    1-1.5-2-3-5-7.5 ladder (× 10ᵏ), neither under a tenth of the larger; (−1, 1) when no value
    is finite and non-zero (or the values are beyond 10^±300)."""
    finite = [a[np.isfinite(a)] for a in arrays]
    finite = [a for a in finite if a.size]
    top = max((float(a.max()) for a in finite), default=0.0)
    bottom = min((float(a.min()) for a in finite), default=0.0)
    extent = max(top, -bottom)
    if not 1e-300 < extent < 1e300:
        return (-1.0, 1.0)
    floor = _rung(extent) / 10.0
    return (
        -max(_rung(-bottom) if bottom < 0 else 0.0, floor),
        max(_rung(top) if top > 0 else 0.0, floor),
    )


class EpisodeRenderer:
    """One matplotlib figure and Agg canvas, kept for every frame an env draws.

    The figure is cut into three horizontal strips, one per axes. Each axes' frame, ticks,
    labels and grid are drawn into its strip (and its legend into a patch) only when its
    y-limits change (rarely, see :func:`axis_limits`), and kept by those limits; a frame
    restores the three strips, draws the curves and the σ bands over them and pastes the
    legends on top (blitting), so a frame costs a few milliseconds instead of a figure's
    construction and layout. The figure is never registered with ``pyplot`` (no window, no entry in
    ``plt.get_fignums()``) and matplotlib is imported only when a renderer is made. Pickling
    keeps only the title and duration: the copy draws its own figure.
    """

    def __init__(self, title: str, duration_s: float) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.collections import PolyCollection
        from matplotlib.figure import Figure
        from matplotlib.transforms import Bbox

        self.title, self.duration_s = title, float(duration_s)
        self.figure: Figure | None = Figure(figsize=FIGSIZE_IN, dpi=DPI)
        self._canvas = FigureCanvasAgg(self.figure)
        axes = self.figure.subplots(3, 1, sharex=True)
        self._axes = list(axes)
        self._lines, self._bands = [], []
        for ax, label in ((axes[0], "γ [arcmin]"), (axes[1], "β [arcmin]")):
            (line,) = ax.plot([], [], color="C0", label="true error", animated=True)
            band = PolyCollection([], color="C1", alpha=0.3, label="filter ±σ", animated=True)
            ax.add_collection(band, autolim=False)
            self._lines.append(line)
            self._bands.append(band)
            ax.set_ylabel(label)
        self._controls = [
            axes[2].plot([], [], color=f"C{i}", label=label, animated=True)[0]
            for i, label in enumerate(("ω_x^k", "ω_z^k"))
        ]
        self._legends = [
            axes[0].legend(loc="upper right", fontsize=7),
            None,
            axes[2].legend(loc="upper right", fontsize=7),
        ]
        for legend in self._legends:
            if legend is not None:
                legend.set_animated(True)
        self._artists = [
            (self._bands[0], self._lines[0]),
            (self._bands[1], self._lines[1]),
            tuple(self._controls),
        ]
        axes[2].set_ylabel("correction [deg/h]")
        axes[2].set_xlabel("time [s]")
        axes[2].set_xlim(0, self.duration_s)
        for ax in axes:
            ax.grid(alpha=0.3)
            ax.set_ylim(-0.0015, 0.0015)  # lay out for tick labels as wide as "−0.0015"
        self.figure.suptitle(title, fontsize=9)
        self.figure.tight_layout()
        self._limits: list[tuple[float, float]] = [ax.get_ylim() for ax in axes]
        # the strips: full width, cut halfway between the axes' extents (their tick labels and
        # axis labels included), at whole pixels
        canvas = self._canvas
        canvas.draw()
        renderer = canvas.get_renderer()
        extents = [ax.get_tightbbox(renderer) for ax in axes]
        width, height = self.figure.bbox.width, self.figure.bbox.height
        cuts = [float(round(height))]
        for upper, lower in pairwise(extents):
            cuts.append(float(round((upper.y0 + lower.y1) / 2)))
        cuts.append(0.0)
        self._strips = [
            Bbox.from_extents(0.0, bottom, width, top) for top, bottom in pairwise(cuts)
        ]
        # each strip without its axes (the title stays in the top one)
        for ax in axes:
            ax.set_visible(False)
        canvas.draw()
        self._blank = [canvas.copy_from_bbox(strip) for strip in self._strips]
        for ax in axes:
            ax.set_visible(True)
        self._drawn: list[dict[tuple[float, float], tuple[Any, Any]]] = [{} for _ in axes]

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.title, self.duration_s))

    def frame(
        self,
        t: NDArray[np.float64],
        gamma: NDArray[np.float64],
        sigma_gamma: NDArray[np.float64],
        beta: NDArray[np.float64],
        sigma_beta: NDArray[np.float64],
        control: NDArray[np.float64],
    ) -> NDArray[np.uint8]:
        """The (H, W, 3) uint8 frame of γ and β [arcmin] with the filter's ±σ at times ``t``
        [s], and the corrections ``control`` (len(t) − 1, 2) [deg/h] from the second time on."""
        if self.figure is None:
            raise RuntimeError("the renderer is closed")
        for line, band, val, sig in zip(
            self._lines, self._bands, (gamma, beta), (sigma_gamma, sigma_beta), strict=True
        ):
            line.set_data(t, val)
            band.set_verts([np.concatenate([np.stack([t, sig], 1), np.stack([t, -sig], 1)[::-1]])])
        for line, column in zip(self._controls, control.T, strict=True):
            line.set_data(t[1:], column)
        limits = (
            axis_limits(gamma, sigma_gamma, -sigma_gamma),
            axis_limits(beta, sigma_beta, -sigma_beta),
            axis_limits(control),
        )
        canvas = self._canvas
        renderer = canvas.get_renderer()
        strips = []
        for k, (ax, lim, drawn) in enumerate(zip(self._axes, limits, self._drawn, strict=True)):
            if lim != self._limits[k]:
                ax.set_ylim(*lim)
                self._limits[k] = lim
            strip = drawn.pop(lim, None)
            if strip is None:
                strip = self._draw_strip(k, renderer)
                if len(drawn) >= _STRIPS:
                    del drawn[next(iter(drawn))]  # the least recently used
            drawn[lim] = strip
            strips.append(strip)
        for ax, artists, (strip, legend) in zip(self._axes, self._artists, strips, strict=True):
            canvas.restore_region(strip)
            for artist in artists:
                ax.draw_artist(artist)
            if legend is not None:
                canvas.restore_region(legend)
        return np.asarray(self._canvas.buffer_rgba())[..., :3].copy()

    def _draw_strip(self, k: int, renderer: Any) -> tuple[Any, Any]:
        # axes k drawn on its blank strip at its current y-limits, without the animated
        # artists; then its legend, kept as a patch to paste over the curves (drawing a legend
        # costs more than the rest of a frame)
        canvas, ax, legend = self._canvas, self._axes[k], self._legends[k]
        canvas.restore_region(self._blank[k])
        ax.draw(renderer)
        strip = canvas.copy_from_bbox(self._strips[k])
        if legend is None:
            return strip, None
        legend.draw(renderer)
        return strip, canvas.copy_from_bbox(legend.get_window_extent(renderer).padded(1))

    def history_frame(self, history: list[dict[str, Any]], dt_s: float) -> NDArray[np.uint8]:
        """:meth:`frame` of an episode's infos so far (the single env's history)."""
        t = np.array([d["step"] for d in history], dtype=np.float64) * dt_s
        gamma, sigma_gamma, beta, sigma_beta = (
            np.array([d[key] for d in history], dtype=np.float64)
            for key in ("gamma_arcmin", "sigma_gamma_arcmin", "beta_arcmin", "sigma_beta_arcmin")
        )
        control = np.array([d["control"][:2] for d in history[1:]], dtype=np.float64)
        return self.frame(
            t, gamma, sigma_gamma, beta, sigma_beta, control.reshape(-1, 2) / DEG_PER_H
        )

    def close(self) -> None:
        """Releases the figure and its drawn strips; :meth:`frame` then raises."""
        self._drawn = [{} for _ in self._drawn]
        self._blank = []
        self.figure = None


def renderer_for(scenario: Scenario) -> EpisodeRenderer:
    """The renderer of an env of ``scenario``: its name in the title, its duration on x."""
    return EpisodeRenderer(f"DirectionalGyro-v0 · {scenario.name}", scenario.episode.duration_s)


def episode_figure(history: list[dict[str, Any]], scenario: Scenario) -> NDArray[np.uint8]:
    """An RGB frame (H, W, 3) of the episode so far: γ and β with the filter's ±σ, corrections.

    A one-off renderer; an env keeps its :class:`EpisodeRenderer` instead."""
    renderer = renderer_for(scenario)
    try:
        return renderer.history_frame(history, scenario.episode.dt_s)
    finally:
        renderer.close()
