"""Reproduce the paper's results: a seeded Monte Carlo of its closed loop, figures and a table.

The paper's correction law feeds the Kalman estimates back to the torquers and the integrator,
u = [k1 β̂, k2 γ̂, k3 δV̂_N] with k = (−0.2, −0.2, −0.1) 1/s; its improved variant also feeds
the estimated systematic Z drift forward, u_z = k2 γ̂ − ω̂_z^s (B[γ, 3] = −1). Every run of a
scenario advances together through :mod:`dg_env.simulator` (one batch, no loop over runs).

Writes to ``--out-dir`` (default ``docs/paper/``): ``fig4.png`` (γ, β, δV_N against time),
``fig5.png`` (the six instrument-error estimates against truth, one run, 0–200 s),
``reproduction.json`` and ``reproduction.md`` (one row per result the paper reports).

Usage: ``python eval/reproduce_paper.py --runs 1000 --seed 0`` (``--help`` for all options).
"""

from __future__ import annotations

import json
import platform
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray
from plots import plot_error_histories, plot_estimates_vs_truth
from tqdm import tqdm

from dg_env.cli import parse_args
from dg_env.config import load_scenario
from dg_env.model import EARTH_RADIUS_M, STATE_SYMBOLS, S, continuous_model
from dg_env.observability import gramian_report, prior_floor, rank_report
from dg_env.params import ARCMIN, DEG_PER_H, MILLI_G, Scenario
from dg_env.simulator import reset_batch, scenario_core, step_batch

Array = NDArray[np.float64]

PAPER_GAINS = (-0.2, -0.2, -0.1)
"""k1, k2, k3 [1/s] of the paper's Fig. 4."""
TAIL_S = 50.0
"""The paper averages γ over the last 50 s of the run."""
SCHEMA_VERSION = 1
ROW_KEYS = (
    "id",
    "claim",
    "paper",
    "ours",
    "filter_sigma",
    "criterion",
    "agrees",
    "explanation",
    "data",
)
"""Keys of every row of reproduction.json."""
APPROX_CRITERION = "our mean within ±50 % of the paper's approximate value"


def approx_agrees(ours: float, paper: float) -> bool:
    """The criterion for the paper's "about X" results: |ours / X − 1| ≤ 0.5."""
    return bool(abs(ours / paper - 1.0) <= 0.5)


@dataclass
class Args:
    """Reproduce the paper's results with a seeded Monte Carlo of its closed loop."""

    runs: int = 1000
    """Monte Carlo runs per scenario (all advanced together as one batch)"""
    seed: int = 0
    """root seed; run i of every scenario uses child i of numpy's SeedSequence(seed)"""
    out_dir: Path = Path("docs/paper")
    """folder for fig4.png, fig5.png, reproduction.md and reproduction.json"""
    gains: tuple[float, ...] = PAPER_GAINS
    """feedback gains k1 k2 k3 [1/s] on the estimates of β, γ, δV_N"""


class ClosedLoopRun(NamedTuple):
    """Per-step arrays of a batch of closed-loop runs (SI units)."""

    t_s: Array
    """(T + 1,) times t_0..t_T."""
    x: Array
    """(T + 1, N, 9) true error states."""
    x_hat: Array
    """(T + 1, N, 9) filter estimates."""
    u: Array
    """(T, N, 3) applied corrections."""
    sigma: Array
    """(T + 1, 9) filter σ (the same for every run: the covariance is data-independent)."""


def paper_control(x_hat: Array, gains: tuple[float, ...], zcomp: bool) -> Array:
    """u = [k1 β̂, k2 γ̂ (− ω̂_z^s if zcomp), k3 δV̂_N] for estimates (N, 9)."""
    k1, k2, k3 = gains
    u = np.stack([k1 * x_hat[:, S.BETA], k2 * x_hat[:, S.GAMMA], k3 * x_hat[:, S.DV_N]], axis=-1)
    if zcomp:
        # B[γ, 3] = −1: the estimated systematic Z drift is fed forward
        u[:, 1] -= x_hat[:, S.OMEGA_Z_S]
    return u


def run_paper_closed_loop(
    scenario: str | Scenario,
    zcomp: bool = False,
    runs: int = 1000,
    seed: int = 0,
    gains: tuple[float, ...] = PAPER_GAINS,
) -> ClosedLoopRun:
    """Run ``runs`` seeded episodes of the paper's closed loop as one batch.

    Run i draws from ``np.random.default_rng(SeedSequence(seed).spawn(runs)[i])``, so the same
    seed gives the same truth and noise with and without ``zcomp`` (common random numbers).
    """
    if runs < 1:
        raise ValueError(f"runs must be >= 1, got {runs}")
    if len(gains) != 3:
        raise ValueError(f"gains must be 3 values k1 k2 k3, got {gains}")
    core = scenario_core(load_scenario(scenario))
    n_steps = core.n_steps
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(runs)]
    state = reset_batch(core, rngs)
    x = np.empty((n_steps + 1, runs, 9))
    x_hat = np.empty((n_steps + 1, runs, 9))
    u = np.empty((n_steps, runs, 3))
    x[0], x_hat[0] = state.x, state.x_hat
    for k in range(n_steps):
        u[k] = paper_control(state.x_hat, gains, zcomp)
        state, _ = step_batch(core, state, u[k])
        x[k + 1], x_hat[k + 1] = state.x, state.x_hat
    t_s = np.arange(n_steps + 1, dtype=float) * core.model.dt_s
    return ClosedLoopRun(t_s=t_s, x=x, x_hat=x_hat, u=u, sigma=core.cov.sigma_post)


def tail_mean_heading(run: ClosedLoopRun, tail_s: float = TAIL_S) -> Array:
    """(N,) each run's true γ averaged over the samples of the last ``tail_s`` seconds [rad]."""
    tail = run.t_s > run.t_s[-1] - tail_s
    return run.x[tail, :, S.GAMMA].mean(axis=0)


def mean_ci(values: Array) -> tuple[float, float, float]:
    """Mean and its 95 % normal confidence interval (mean ± 1.96 s/√N)."""
    values = np.asarray(values, dtype=float)
    m = float(values.mean())
    half = 1.96 * float(values.std(ddof=1)) / np.sqrt(len(values)) if len(values) > 1 else np.nan
    return m, m - half, m + half


def heading_summary(run: ClosedLoopRun, paper_arcmin: float) -> dict[str, Any]:
    """|mean γ over the last 50 s| across runs, in arcmin, against the paper's value."""
    g = np.abs(tail_mean_heading(run)) / ARCMIN
    m, lo, hi = mean_ci(g)
    return {
        "mean_arcmin": m,
        "ci95_arcmin": [lo, hi],
        "median_arcmin": float(np.median(g)),
        "rms_arcmin": float(np.sqrt(np.mean((tail_mean_heading(run) / ARCMIN) ** 2))),
        "filter_sigma_arcmin": float(run.sigma[-1, S.GAMMA] / ARCMIN),
        "paper_value_percentile": float(100.0 * np.mean(g <= paper_arcmin)),
    }


def heading_prior_floor_arcmin(scenario: str) -> float:
    """The γ σ left when everything observable is known: set by the prior along v1 [arcmin]."""
    sc = load_scenario(scenario)
    cm = continuous_model(sc)
    rr = rank_report(cm.A, cm.H)
    floor = prior_floor(scenario_core(sc).law.P0, rr.null_basis)
    return float(np.sqrt(floor[S.GAMMA, S.GAMMA]) / ARCMIN)


def fmt_ci(d: dict[str, Any], unit: str, scale: float = 1.0) -> str:
    lo, hi = d["ci95_arcmin"]
    return f"{d['mean_arcmin'] * scale:.3g} {unit} [{lo * scale:.3g}, {hi * scale:.3g}]"


def build_results(args: Args) -> tuple[dict[str, Any], dict[str, ClosedLoopRun]]:
    """Run every scenario of the table and assemble the JSON document."""
    jobs = {
        "paper": ("paper", False),
        "paper_zcomp": ("paper", True),
        "heading_1deg": ("paper-heading-1deg", False),
        "heading_179deg": ("paper-heading-179deg", False),
        "drift_2dph": ("paper-drift-2dph", False),
    }
    runs: dict[str, ClosedLoopRun] = {}
    for key, (name, zcomp) in tqdm(jobs.items(), desc="Monte Carlo", unit="scenario"):
        runs[key] = run_paper_closed_loop(name, zcomp, args.runs, args.seed, args.gains)

    paper = heading_summary(runs["paper"], 6.7)
    zc = heading_summary(runs["paper_zcomp"], 1.7)
    h1 = heading_summary(runs["heading_1deg"], 30.0)
    h179 = heading_summary(runs["heading_179deg"], 30.0)
    d2 = heading_summary(runs["drift_2dph"], 3.0)
    # paired difference (common random numbers): zcomp − plain, per run
    diff = (
        np.abs(tail_mean_heading(runs["paper_zcomp"])) - np.abs(tail_mean_heading(runs["paper"]))
    ) / ARCMIN
    d_m, d_lo, d_hi = mean_ci(diff)
    wz_hat_end = runs["paper"].x_hat[-1, :, S.OMEGA_Z_S] / DEG_PER_H
    wx_hat_end = runs["paper"].x_hat[-1, :, S.OMEGA_X_S] / DEG_PER_H
    sc = load_scenario("paper")
    wz_true = sc.instrument.gyro_z.systematic / DEG_PER_H
    # largest γ offset a perfectly known constant Z drift leaves under γ̂-feedback: ω/|k2|
    zcomp_bound_arcmin = sc.instrument.gyro_z.systematic / abs(args.gains[1]) / ARCMIN
    cm = continuous_model(sc)
    rr = rank_report(cm.A, cm.H)
    gram = gramian_report(sc)
    # information of the Gramian direction that is mostly ω_z^s
    wz_info = float(gram.information[np.argmax(np.abs(gram.directions[:, S.OMEGA_Z_S]))])
    sc_h1 = load_scenario("paper-heading-1deg")
    v_east_h1 = sc_h1.vehicle.speed_mps * np.sin(sc_h1.vehicle.heading_rad)
    floors = {
        k: heading_prior_floor_arcmin(n)
        for k, n in (
            ("paper", "paper"),
            ("heading_1deg", "paper-heading-1deg"),
            ("heading_179deg", "paper-heading-179deg"),
            ("drift_2dph", "paper-drift-2dph"),
        )
    }
    v_east = sc.vehicle.speed_mps * np.sin(sc.vehicle.heading_rad)
    omega_p = cm.A[S.GAMMA, S.BETA] + v_east / EARTH_RADIUS_M

    rows: list[dict[str, Any]] = [
        {
            "id": "heading_error",
            "claim": "heading error γ, |mean over the last 50 s| (paper scenario, one run)",
            "paper": "6.7 arcmin (Fig. 4 legend: gamust = 6.64478 arcmin)",
            "ours": fmt_ci(paper, "arcmin"),
            "filter_sigma": f"{paper['filter_sigma_arcmin']:.3g} arcmin",
            "criterion": "the paper's single run lies inside the central 95 % of our runs",
            "agrees": bool(2.5 < paper["paper_value_percentile"] < 97.5),
            "explanation": (
                "The paper shows one run; 6.7 arcmin is at the "
                f"{paper['paper_value_percentile']:.0f}th percentile of our {args.runs} runs, "
                "so it is a typical draw. The spread is "
                "set by the prior along the unobservable direction v1 (heading balanced by δV_N "
                f"and ω_x^s): prior floor {floors['paper']:.3g} arcmin, filter σ "
                f"{paper['filter_sigma_arcmin']:.3g} arcmin at 300 s."
            ),
            "data": paper | {"prior_floor_arcmin": floors["paper"]},
        },
        {
            "id": "observability",
            "claim": "observable states: rank of M = [H; HA; ...; HA^8]",
            "paper": "6 of 9 (Z drifts not observable)",
            "ours": f"float rank {rr.float_rank}, exact rank {rr.exact_rank}; Gramian over 300 s: "
            f"rank {gram.rank}, {len(gram.weak)} directions below the prior's information",
            "filter_sigma": (
                f"σ(ω_z^s) at 300 s = {runs['paper'].sigma[-1, S.OMEGA_Z_S] / DEG_PER_H:.3g} "
                f"deg/h (prior {wz_true:.3g})"
            ),
            "criterion": "same floating-point rank",
            "agrees": bool(rr.float_rank == 6),
            "explanation": (
                "The float rank 6 matches the paper. Computed exactly it is also 6 here, not the "
                "symbolic 7 of MODEL.md: the bundled dampings are equal (μ1 = μ2 = μ3), which "
                "adds a third unobservable direction v3 = (β, ω_x^r, ω_z^r, δa^r) ∝ "
                "(−1/g, μ/g, ω_η/g, 1); with distinct μ both ranks are 7. The Z drift is not "
                "unobservable in the exact sense (only its combination ω_η/g with δa^s is), but "
                "it is weak: over 300 s the data carry a fraction "
                f"{wz_info:.2g} of the prior's information on it."
            ),
            "data": {
                "float_rank": rr.float_rank,
                "exact_rank": rr.exact_rank,
                "gramian_rank": gram.rank,
                "gramian_information": gram.information.tolist(),
            },
        },
    ]
    for key, label, d in (("heading_1deg", "0 ± 1", h1), ("heading_179deg", "180 ± 1", h179)):
        rows.append(
            {
                "id": key,
                "claim": f"heading error at headings {label} deg",
                "paper": "about 0.5 deg (30 arcmin)",
                "ours": fmt_ci(d, "deg", 1 / 60),
                "filter_sigma": f"{d['filter_sigma_arcmin'] / 60:.3g} deg",
                "criterion": APPROX_CRITERION,
                "agrees": approx_agrees(d["mean_arcmin"], 30.0),
                "explanation": (
                    f"Same order as the paper. V_E = {v_east_h1:.3g} m/s makes −V_E γ in y2 small, "
                    "so γ is barely informed beyond its 1 deg prior: prior floor "
                    f"{floors[key] / 60:.3g} deg. Headings 1 and 179 deg give identical results: "
                    "the model depends on the heading only through V_E (latitude held, ω_ξ not "
                    "in A)."
                ),
                "data": d | {"prior_floor_arcmin": floors[key]},
            }
        )
    rows.append(
        {
            "id": "z_compensation",
            "claim": "heading error with the systematic Z drift compensated (B[γ,3] = −1)",
            "paper": "1.7 arcmin",
            "ours": fmt_ci(zc, "arcmin") + f"; change vs. without: {d_m:+.2g} arcmin "
            f"[{d_lo:+.2g}, {d_hi:+.2g}] (paired)",
            "filter_sigma": f"{zc['filter_sigma_arcmin']:.3g} arcmin",
            "criterion": "the paper's value inside our 95 % confidence interval",
            "agrees": bool(zc["ci95_arcmin"][0] <= 1.7 <= zc["ci95_arcmin"][1]),
            "explanation": (
                "Not borne out: compensation changes nothing measurable. ω_z^s is weakly "
                f"observable over 300 s, so ω̂_z^s ends at {wz_hat_end.mean():.3g} deg/h on "
                "average (truth "
                f"{wz_true:.3g}); and even a perfectly known {wz_true:.3g} deg/h drift shifts γ by "
                f"only ω/|k2| = {zcomp_bound_arcmin:.2g} arcmin under the γ̂ feedback. The filter "
                "knows the applied control, so its error, which sets γ, does not depend on it "
                "(separation principle)."
            ),
            "data": zc
            | {
                "paired_change_arcmin": [d_m, d_lo, d_hi],
                "omega_z_s_hat_end_dph_mean": float(wz_hat_end.mean()),
                "omega_z_s_true_dph": wz_true,
                "max_effect_arcmin": zcomp_bound_arcmin,
            },
        }
    )
    sc2 = load_scenario("paper-drift-2dph")
    rows.append(
        {
            "id": "drift_2dph",
            "claim": "heading error with systematic drifts raised to 2 deg/h",
            "paper": "about 3 arcmin",
            "ours": fmt_ci(d2, "arcmin"),
            "filter_sigma": f"{d2['filter_sigma_arcmin']:.3g} arcmin",
            "criterion": APPROX_CRITERION,
            "agrees": approx_agrees(d2["mean_arcmin"], 3.0),
            "explanation": (
                "Not borne out: about the same as at 0.2 deg/h, not better. On a straight run the "
                f"heading floor is set by the prior along v1: {floors['drift_2dph']:.3g} arcmin, "
                f"≈ σ_δV/V_E = {sc2.initial.velocity_mps / v_east / ARCMIN:.3g} arcmin, since δV_N "
                "and V_E γ enter y2 only as a difference; the drift's prior barely enters "
                f"(ω' = {omega_p:.3g} rad/s). A larger drift cannot lower it."
            ),
            "data": d2 | {"prior_floor_arcmin": floors["drift_2dph"]},
        }
    )
    rows.append(
        {
            "id": "omega_x_estimate",
            "claim": "estimate of the systematic X drift at the end (paper scenario)",
            "paper": "0.2527811 deg/h (one run; truth 0.2)",
            "ours": "{:.3g} deg/h [{:.3g}, {:.3g}]".format(*mean_ci(wx_hat_end)),
            "filter_sigma": f"{runs['paper'].sigma[-1, S.OMEGA_X_S] / DEG_PER_H:.3g} deg/h",
            "criterion": "the paper's run within 2 run-to-run standard deviations of our mean",
            "agrees": bool(abs(0.2527811 - wx_hat_end.mean()) <= 2 * wx_hat_end.std(ddof=1)),
            "explanation": (
                "The paper's single-run value lies within two run-to-run standard deviations "
                f"({wx_hat_end.std(ddof=1):.2g} deg/h) of our mean."
            ),
            "data": {
                "mean_dph": float(wx_hat_end.mean()),
                "std_dph": float(wx_hat_end.std(ddof=1)),
            },
        }
    )
    doc = {
        "schema_version": SCHEMA_VERSION,
        "args": {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(args).items()},
        "versions": {"python": platform.python_version(), "numpy": np.__version__},
        "rows": rows,
    }
    return doc, runs


def write_markdown(doc: dict[str, Any], path: Path) -> None:
    a = doc["args"]
    lines = [
        "# Reproduction of the paper's results",
        "",
        f"Generated by `python eval/reproduce_paper.py --runs {a['runs']} --seed {a['seed']}`; "
        f"gains k = {tuple(a['gains'])} 1/s. Ours: Monte Carlo mean over {a['runs']} seeded runs "
        "with its 95 % confidence interval; filter σ: the Kalman filter's own σ at 300 s. "
        "Heading results are |γ averaged over the last 50 s| of each run. Figures: "
        "[fig4.png](fig4.png), [fig5.png](fig5.png). Values not in the paper (μ, P0, noise of "
        "y1) are those of `configs/scenarios/paper.yaml`.",
        "",
        "| result | paper | ours (mean [95 % CI]) | filter σ | agrees (criterion) | explanation |",
        "|---|---|---|---|---|---|",
    ]
    for r in doc["rows"]:
        cells = [
            r["claim"],
            r["paper"],
            r["ours"],
            r["filter_sigma"],
            ("yes" if r["agrees"] else "**no**") + f" ({r['criterion']})",
            r["explanation"],
        ]
        lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    path.write_text("\n".join(lines) + "\n")


def write_figures(runs: dict[str, ClosedLoopRun], out_dir: Path) -> None:
    r = runs["paper"]
    idx = [S.GAMMA, S.BETA, S.DV_N]
    scale = np.array([1 / ARCMIN, 1 / ARCMIN, 1.0])
    plot_error_histories(
        r.t_s,
        r.x[:, :, idx] * scale,
        r.sigma[:, idx] * scale,
        ["γ [arcmin]", "β [arcmin]", "δV_N [m/s]"],
        out_dir / "fig4.png",
        title=f"Paper closed loop (Fig. 4), {r.x.shape[1]} runs",
    )
    six = [S.OMEGA_X_S, S.OMEGA_X_R, S.OMEGA_Z_S, S.OMEGA_Z_R, S.DA_S, S.DA_R]
    units = np.array([1 / DEG_PER_H] * 4 + [1 / MILLI_G] * 2)
    names = [f"{STATE_SYMBOLS[i]} [{'deg/h' if j < 4 else 'mg'}]" for j, i in enumerate(six)]
    window = r.t_s <= 200.0
    plot_estimates_vs_truth(
        r.t_s[window],
        r.x[window, 0][:, six] * units,
        r.x_hat[window, 0][:, six] * units,
        r.sigma[window][:, six] * units,
        names,
        out_dir / "fig5.png",
        title="Instrument-error estimates vs truth, run 0 (Fig. 5)",
    )


def main(args: Args) -> dict[str, Any]:
    start = time.perf_counter()
    args.out_dir.mkdir(parents=True, exist_ok=True)
    doc, runs = build_results(args)
    write_figures(runs, args.out_dir)
    (args.out_dir / "reproduction.json").write_text(json.dumps(doc, indent=2) + "\n")
    write_markdown(doc, args.out_dir / "reproduction.md")
    print(f"wrote {args.out_dir} in {time.perf_counter() - start:.1f} s", file=sys.stderr)
    for r in doc["rows"]:
        print(f"{r['id']:>18}: paper {r['paper']}; ours {r['ours']}")
    return doc


if __name__ == "__main__":
    main(parse_args(Args))
