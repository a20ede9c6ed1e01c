"""The rows of the paper-reproduction table (``eval/reproduce_paper.py``, ``docs/paper/``): each
result of the paper beside ours from the Monte Carlo runs of its closed loop, the criterion
they are compared by, whether they agree, and the numbers behind ours.

Heading results are the paper's metric, |γ averaged over the last 50 s|
(:func:`dg_env.analysis.metrics.paper_metric`), with 95 % normal intervals
(:func:`dg_env.analysis.statistics.mean_ci`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from dg_env.analysis.metrics import paper_metric
from dg_env.analysis.observability import gramian_report, prior_floor, rank_report
from dg_env.analysis.rollout import ClosedLoopRun
from dg_env.analysis.statistics import mean_ci
from dg_env.params import ARCMIN, DEG_PER_H
from dg_env.physics.kinematics import velocity_components
from dg_env.physics.model import StateIndex, continuous_model, heading_coupling_rate
from dg_env.scenarios import load_scenario
from dg_env.sim.plan import compile_scenario
from dg_env.task.observation import tilt_heading_sigma_arcmin

Array = NDArray[np.float64]

ROW_KEYS = ("id", "claim", "paper", "ours", "filter_sigma", "criterion", "agrees", "data")
"""Keys of every row of reproduction.json."""
JOBS = {
    "paper": ("paper", False),
    "paper_zcomp": ("paper", True),
    "heading_1deg": ("paper-heading-1deg", False),
    "heading_179deg": ("paper-heading-179deg", False),
    "drift_2dph": ("paper-drift-2dph", False),
}
"""Closed loops run: key → (scenario, Z-drift compensation)."""
APPROX_TOLERANCE = 0.5
"""The paper's "about X" results agree when |ours / X − 1| ≤ this."""
APPROX_CRITERION = "our mean within ±50 % of the paper's approximate value"


def run_metric(run: ClosedLoopRun) -> Array:
    """(N,) each run's paper metric [rad]: |true γ averaged over the last 50 s|."""
    # γ after each step, (N, T)
    return paper_metric(run.x[1:, :, StateIndex.GAMMA].T, run.t_s[1] - run.t_s[0])


def heading_summary(run: ClosedLoopRun, paper_arcmin: float) -> dict[str, Any]:
    """The paper's metric across runs, in arcmin, against the paper's value."""
    g = run_metric(run) / ARCMIN
    m = mean_ci(g)
    return {
        "mean_arcmin": m.value,
        "ci95_arcmin": [m.lo, m.hi],
        "median_arcmin": float(np.median(g)),
        "rms_arcmin": float(np.sqrt(np.mean(g**2))),
        "filter_sigma_arcmin": float(tilt_heading_sigma_arcmin(run.sigma)[-1, StateIndex.GAMMA]),
        "paper_value_percentile": float(100.0 * np.mean(g <= paper_arcmin)),
    }


def heading_prior_floor_arcmin(scenario: str) -> float:
    """The γ σ left when everything observable is known: set by the prior along v1 [arcmin]."""
    sc = load_scenario(scenario)
    cm = continuous_model(sc)
    rr = rank_report(cm.A, cm.H)
    floor = prior_floor(compile_scenario(sc).law.P0, rr.null_basis)
    return float(np.sqrt(floor[StateIndex.GAMMA, StateIndex.GAMMA]) / ARCMIN)


def fmt_ci(d: dict[str, Any], unit: str, scale: float = 1.0) -> str:
    lo, hi = d["ci95_arcmin"]
    return f"{d['mean_arcmin'] * scale:.3g} {unit} [{lo * scale:.3g}, {hi * scale:.3g}]"


def row(
    row_id: str,
    paper: dict[str, dict[str, Any]],
    ours: str,
    filter_sigma: str,
    criterion: str,
    agrees: bool,
    data: dict[str, Any],
) -> dict[str, Any]:
    """One row of reproduction.json; claim and paper value from the paper-values file."""
    values = (row_id, paper[row_id]["claim"], paper[row_id]["paper"], ours, filter_sigma)
    return dict(zip(ROW_KEYS, (*values, criterion, bool(agrees), data), strict=True))


def heading_error_row(
    runs: dict[str, ClosedLoopRun], paper: dict[str, dict[str, Any]]
) -> dict[str, Any]:
    d = heading_summary(runs["paper"], paper["heading_error"]["value_arcmin"])
    return row(
        "heading_error",
        paper,
        fmt_ci(d, "arcmin"),
        f"{d['filter_sigma_arcmin']:.3g} arcmin",
        "the paper's single run lies inside the central 95 % of our runs",
        2.5 < d["paper_value_percentile"] < 97.5,
        d | {"prior_floor_arcmin": heading_prior_floor_arcmin("paper")},
    )


def observability_row(
    runs: dict[str, ClosedLoopRun], paper: dict[str, dict[str, Any]]
) -> dict[str, Any]:
    sc = load_scenario("paper")
    cm = continuous_model(sc)
    rr = rank_report(cm.A, cm.H)
    gram = gramian_report(sc)
    # information of the Gramian direction that is mostly ω_z^s
    wz_info = float(gram.information[np.argmax(np.abs(gram.directions[:, StateIndex.OMEGA_Z_S]))])
    wz_sigma = float(runs["paper"].sigma[-1, StateIndex.OMEGA_Z_S] / DEG_PER_H)
    wz_prior = sc.instrument.gyro_z.systematic / DEG_PER_H
    return row(
        "observability",
        paper,
        f"float rank {rr.float_rank}, exact rank {rr.exact_rank}; Gramian over 300 s: "
        f"rank {gram.rank}, {len(gram.weak)} directions below the prior's information",
        f"σ(ω_z^s) at 300 s = {wz_sigma:.3g} deg/h (prior {wz_prior:.3g})",
        "same floating-point rank",
        rr.float_rank == paper["observability"]["rank"],
        {
            "float_rank": rr.float_rank,
            "exact_rank": rr.exact_rank,
            "gramian_rank": gram.rank,
            "gramian_information": gram.information.tolist(),
            "gramian_weak_directions": len(gram.weak),
            "omega_z_s_information": wz_info,
            "omega_z_s_filter_sigma_end_dph": wz_sigma,
            "omega_z_s_prior_dph": wz_prior,
        },
    )


def near_pole_heading_row(
    row_id: str, runs: dict[str, ClosedLoopRun], paper: dict[str, dict[str, Any]]
) -> dict[str, Any]:
    """Headings 0 ± 1 and 180 ± 1 deg: ``row_id`` is ``heading_1deg`` or ``heading_179deg``."""
    target = paper[row_id]["value_arcmin"]
    d = heading_summary(runs[row_id], target)
    vehicle = load_scenario(JOBS[row_id][0]).vehicle
    v_east = float(velocity_components(vehicle.speed_mps, vehicle.heading_rad).east_mps)
    return row(
        row_id,
        paper,
        fmt_ci(d, "deg", 1 / 60),
        f"{d['filter_sigma_arcmin'] / 60:.3g} deg",
        APPROX_CRITERION,
        abs(d["mean_arcmin"] / target - 1.0) <= APPROX_TOLERANCE,
        d
        | {"prior_floor_arcmin": heading_prior_floor_arcmin(JOBS[row_id][0]), "v_east_mps": v_east},
    )


def z_compensation_row(
    runs: dict[str, ClosedLoopRun], paper: dict[str, dict[str, Any]], k2_per_s: float
) -> dict[str, Any]:
    target = paper["z_compensation"]["value_arcmin"]
    zc = heading_summary(runs["paper_zcomp"], target)
    # paired difference (common random numbers): zcomp − plain, per run
    diff = mean_ci((run_metric(runs["paper_zcomp"]) - run_metric(runs["paper"])) / ARCMIN)
    wz_hat_end = runs["paper"].x_hat[-1, :, StateIndex.OMEGA_Z_S] / DEG_PER_H
    wz = load_scenario("paper").instrument.gyro_z.systematic
    # largest γ offset a perfectly known constant Z drift leaves under γ̂-feedback: ω/|k2|
    bound_arcmin = wz / abs(k2_per_s) / ARCMIN
    ours = fmt_ci(zc, "arcmin") + f"; change vs. without: {diff.value:+.2g} arcmin "
    return row(
        "z_compensation",
        paper,
        ours + f"[{diff.lo:+.2g}, {diff.hi:+.2g}] (paired)",
        f"{zc['filter_sigma_arcmin']:.3g} arcmin",
        "the paper's value inside our 95 % confidence interval",
        zc["ci95_arcmin"][0] <= target <= zc["ci95_arcmin"][1],
        zc
        | {
            "paired_change_arcmin": [diff.value, diff.lo, diff.hi],
            "omega_z_s_hat_end_dph_mean": float(wz_hat_end.mean()),
            "omega_z_s_true_dph": wz / DEG_PER_H,
            "max_effect_arcmin": bound_arcmin,
        },
    )


def drift_row(runs: dict[str, ClosedLoopRun], paper: dict[str, dict[str, Any]]) -> dict[str, Any]:
    target = paper["drift_2dph"]["value_arcmin"]
    d = heading_summary(runs["drift_2dph"], target)
    sc = load_scenario(JOBS["drift_2dph"][0])
    v_east = float(velocity_components(sc.vehicle.speed_mps, sc.vehicle.heading_rad).east_mps)
    # ω′ = ω_η + V_E / R couples a constant X drift to γ (A[γ, β] = ω_η)
    omega_p = float(
        heading_coupling_rate(continuous_model(sc).A[StateIndex.GAMMA, StateIndex.BETA], v_east)
    )
    return row(
        "drift_2dph",
        paper,
        fmt_ci(d, "arcmin"),
        f"{d['filter_sigma_arcmin']:.3g} arcmin",
        APPROX_CRITERION,
        abs(d["mean_arcmin"] / target - 1.0) <= APPROX_TOLERANCE,
        d
        | {
            "prior_floor_arcmin": heading_prior_floor_arcmin(JOBS["drift_2dph"][0]),
            # σ_δV / V_E: the heading error that a δV_N of one prior σ balances in y2
            "velocity_sigma_over_v_east_arcmin": sc.initial.velocity_mps / v_east / ARCMIN,
            "omega_prime_radps": omega_p,
        },
    )


def omega_x_row(runs: dict[str, ClosedLoopRun], paper: dict[str, dict[str, Any]]) -> dict[str, Any]:
    wx_hat_end = runs["paper"].x_hat[-1, :, StateIndex.OMEGA_X_S] / DEG_PER_H
    m, sd = mean_ci(wx_hat_end), float(wx_hat_end.std(ddof=1))
    return row(
        "omega_x_estimate",
        paper,
        f"{m.value:.3g} deg/h [{m.lo:.3g}, {m.hi:.3g}]",
        f"{runs['paper'].sigma[-1, StateIndex.OMEGA_X_S] / DEG_PER_H:.3g} deg/h",
        "the paper's run within 2 run-to-run standard deviations of our mean",
        abs(paper["omega_x_estimate"]["value_dph"] - m.value) <= 2 * sd,
        {"mean_dph": float(wx_hat_end.mean()), "std_dph": sd},
    )
