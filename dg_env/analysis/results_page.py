"""The results page (``docs/results.md``, written by ``eval/results.py``): the recipes it
compares, and its tables, rendered from ``results.json`` alone (:func:`write_page`).

The tables: acceptance per policy (≥ fixed-gain; gap to lqg ≤ 10 % on nominal), the generalist
on every scenario, the mean over training seeds, a per-algorithm summary, the effective gains
beside the LQG gains, and the full evaluation tables
(:func:`dg_env.analysis.report.markdown_table`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from dg_env.analysis.report import markdown_table

BASELINES = ("fixed-gain", "fixed-gain-zcomp", "lqg", "zero")
"""The agents every trained policy is evaluated beside, on the same episodes."""


@dataclass(frozen=True)
class Recipe:
    """How one kind of policy on this page is trained: ``train/<script>.py`` with ``args``."""

    script: str
    """The training script's name (``ppo``, ``sac``, ``td3``)."""
    scenario: str = "nominal"
    """The scenario it trains on."""
    args: tuple[str, ...] = ()
    """Further arguments of the script (hyperparameter file, env version)."""


RECIPES = {
    "ppo": Recipe("ppo"),
    "sac": Recipe("sac"),
    "td3": Recipe("td3"),
    "ppo-generalist": Recipe(
        "ppo",
        "randomized-wide",
        ("--env-version", "1", "--hyperparameters", "configs/train/ppo-generalist.yaml"),
    ),
}
"""The policies this page can train, by name: the nominal specialists of each algorithm, and
the generalist trained on the wide randomization with the limits observed (v1)."""


GAIN_STEPS = (1, 10, 100)
"""Steps at which the policies' effective gains are measured."""


def _fmt(e: dict[str, float], digits: int = 1, pct: bool = False) -> str:
    f = 100.0 if pct else 1.0
    return (
        f"{f * e['value']:.{digits}f} [{f * e['ci_low']:.{digits}f}, {f * e['ci_high']:.{digits}f}]"
    )


def policies(results: dict[str, Any]) -> dict[str, list[str]]:
    """The trained policies by algorithm, ``{"ppo": ["ppo-s0", …]}``, from ``results["runs"]``."""
    out: dict[str, list[str]] = {}
    for name in results["runs"]:
        out.setdefault(name.rsplit("-s", 1)[0], []).append(name)
    return out


def acceptance_table(results: dict[str, Any]) -> list[str]:
    """Per policy on nominal and paper: paired return − fixed-gain and the gap to lqg."""
    lines = [
        "| policy | scenario | return − fixed-gain (paired, 95% CI) | ≥ fixed-gain? | "
        "gap to lqg | ≤ 10% (nominal)? | score |",
        "|---|---|---|---|---|---|---|",
    ]
    for names in policies(results).values():
        for name in names:
            for sc_name in ("nominal", "paper"):
                if sc_name not in results["scenarios"]:
                    continue
                row = results["scenarios"][sc_name]["agents"][name]
                d, g = row["return_minus_reference"], row["gap_to_lqg"]
                ok = "yes (CI overlaps 0)" if d["ci_high"] >= 0 else "**no**"
                ok = "yes" if d["ci_low"] >= 0 else ok
                gap_ok = "point estimate only" if g["value"] <= 0.10 else "**no**"
                gap_ok = "yes" if g["ci_high"] <= 0.10 else gap_ok
                gap_ok = gap_ok if sc_name == "nominal" else "—"
                gap = _fmt(g, 1, pct=True)
                score = _fmt(row["score"], 1) if "score" in row else "—"
                lines.append(
                    f"| {name} | {sc_name} | {_fmt(d)} | {ok} | {gap} % | {gap_ok} | {score} |"
                )
    return lines


GENERALIST_MARGIN = 0.05
"""Where the best reference beats fixed-gain by at least this (its gap), a generalist must
beat fixed-gain (paired CI above 0); elsewhere not be worse beyond Monte Carlo error."""


def generalist_table(results: dict[str, Any]) -> list[str]:
    """Per policy trained off ``nominal`` and per scenario: the paired return − fixed-gain, the
    test it must pass there, and its gap to the best reference (lqg or mpc; lqg where the
    score's top is the proven bound)."""
    lines = [
        "| policy | scenario | fixed-gain's gap to best ref. | return − fixed-gain (paired, "
        "95% CI) | must | passes? | gap to best ref. |",
        "|---|---|---|---|---|---|---|",
    ]
    for algo, names in policies(results).items():
        if RECIPES.get(algo, Recipe(algo)).scenario == "nominal":
            continue
        for name in names:
            for sc_name, sc in results["scenarios"].items():
                row = sc["agents"][name]
                # where the top is the proven bound (nominal) the best reference is lqg
                key = "gap_to_best_reference" if "gap_to_best_reference" in row else "gap_to_lqg"
                fixed = sc["agents"]["fixed-gain"].get(key)
                d, gap = row["return_minus_reference"], row.get(key)
                margin = fixed is not None and fixed["value"] >= GENERALIST_MARGIN
                must = "beat fixed-gain" if margin else "not be worse"
                ok = d["ci_low"] > 0 if margin else d["ci_high"] >= 0
                lines.append(
                    f"| {name} | {sc_name} | {'—' if fixed is None else _fmt(fixed, 1, True)} "
                    f"{'' if fixed is None else '%'} | {_fmt(d)} | {must} | "
                    f"{'yes' if ok else '**no**'} | "
                    f"{'—' if gap is None else _fmt(gap, 1, True) + ' %'} |"
                )
    return lines


def _episodes_text(results: dict[str, Any]) -> str:
    # the fixed episode count, or the range the sizing chose
    if results["episodes"] is not None:
        return str(results["episodes"])
    sizes = [sc["episodes"] for sc in results["scenarios"].values()]
    return f"{min(sizes)}–{max(sizes)} (sized per scenario)"


def _mean_score(sc: dict[str, Any], names: list[str]) -> str:
    # the mean normalized score of these agents on one scenario, or — without a reference row
    scores = [sc["agents"][n]["score"]["value"] for n in names if "score" in sc["agents"][n]]
    return f"{np.mean(scores):.1f}" if scores else "—"


def seed_mean_table(results: dict[str, Any]) -> list[str]:
    """Per scenario: each algorithm's mean return over its seeds, and the baselines'."""
    lines = [
        "| scenario | agent | mean return (over seeds) | spread (min … max) | gap to lqg (mean) | "
        "score (mean) |",
        "|---|---|---|---|---|---|",
    ]
    for sc_name, sc in results["scenarios"].items():
        for algo, names in policies(results).items():
            rets = [sc["agents"][n]["return"]["value"] for n in names]
            gaps = [sc["agents"][n]["gap_to_lqg"]["value"] for n in names]
            lines.append(
                f"| {sc_name} | {algo} ({len(names)} seeds) | {np.mean(rets):.1f} | "
                f"{min(rets):.1f} … {max(rets):.1f} | {100 * np.mean(gaps):.1f} % | "
                f"{_mean_score(sc, names)} |"
            )
        for b in BASELINES:
            row = sc["agents"][b]
            lines.append(
                f"| {sc_name} | {b} | {row['return']['value']:.1f} | — | "
                f"{100 * row['gap_to_lqg']['value']:.1f} % | {_mean_score(sc, [b])} |"
            )
    return lines


def gains_table(results: dict[str, Any]) -> list[str]:
    """Effective feedback gains −∂u/∂x̂ [1/s] of each agent at the steps of GAIN_STEPS."""
    steps = [str(k) for k in GAIN_STEPS]
    lines = [
        "| agent | " + " | ".join(f"γ̂ gain, step {k} | β̂ gain, step {k}" for k in steps) + " |",
        "|---|" + "---|---|" * len(steps),
    ]
    for name, per_k in results["effective_gains"].items():
        cells = " | ".join(f"{per_k[k]['gamma']:.3f} | {per_k[k]['beta']:.3f}" for k in steps)
        lines.append(f"| {name} | {cells} |")
    return lines


def summary_table(results: dict[str, Any]) -> list[str]:
    """Per algorithm: the acceptance figures on nominal and where it falls below fixed-gain."""
    sc = results["scenarios"]
    lines = [
        "| algorithm | gap to lqg on nominal, min–max (mean) | seeds above fixed-gain on "
        "nominal (paired CI > 0) | mean return on nominal (fixed-gain) | "
        "scenarios where the mean over seeds is below fixed-gain |",
        "|---|---|---|---|---|",
    ]
    for algo, names in policies(results).items():
        mean_ret = {
            s: float(np.mean([v["agents"][n]["return"]["value"] for n in names]))
            for s, v in sc.items()
        }
        worse = [s for s in sc if mean_ret[s] < sc[s]["agents"]["fixed-gain"]["return"]["value"]]
        gap, above, nominal = "—", "—", "—"
        if "nominal" in sc:
            rows = [sc["nominal"]["agents"][n] for n in names]
            gaps = [100 * r["gap_to_lqg"]["value"] for r in rows]
            gap = f"{min(gaps):.1f}–{max(gaps):.1f} % ({np.mean(gaps):.1f} %)"
            n_above = sum(r["return_minus_reference"]["ci_low"] >= 0 for r in rows)
            above = f"{n_above} of {len(names)}"
            fixed = sc["nominal"]["agents"]["fixed-gain"]["return"]["value"]
            nominal = f"{mean_ret['nominal']:.1f} ({fixed:.1f})"
        below = ", ".join(f"`{w}`" for w in worse) or "none"
        lines.append(f"| {algo} | {gap} | {above} | {nominal} | {below} |")
    return lines


def _recipes_text(names: dict[str, list[str]]) -> str:
    # each recipe's script and training scenario
    out = []
    for algo in names:
        recipe = RECIPES.get(algo, Recipe(algo))
        extra = f" `{' '.join(recipe.args)}`" if recipe.args else ""
        out.append(f"{algo} (`train/{recipe.script}.py`{extra} on `{recipe.scenario}`)")
    return ", ".join(out)


def write_page(results: dict[str, Any]) -> str:
    """The Markdown of the results page (``docs/results.md``), from results.json alone."""
    names = policies(results)
    seeds = sorted({int(n.rsplit("-s", 1)[1]) for ns in names.values() for n in ns})
    train_min, wall_s = results.get("training_wall_min"), results.get("wall_s")
    times = "" if train_min is None else f"training {train_min:.0f} min of wall time; "
    times += "" if wall_s is None else f"this session {wall_s / 60:.1f} min; "
    lines = [
        "# Results: learned correction control against the paper's gains and the LQG optimum",
        "",
        f"Generated by `python eval/results.py` ({times}training seeds "
        f"{','.join(map(str, seeds))} of {_recipes_text(names)}; "
        f"{_episodes_text(results)} paired episodes per agent and scenario on "
        f"held-out seeds {results['seed']}..); notes: [results_notes.md](results_notes.md).",
        "",
        "![learning curves](results_curves.png)",
        "",
        "## Acceptance on held-out seeds",
        "",
        *acceptance_table(results),
        "",
        "## The generalist on every scenario",
        "",
        *generalist_table(results),
        "",
        "## Mean over training seeds",
        "",
        *seed_mean_table(results),
        "",
        "## Per algorithm",
        "",
        *summary_table(results),
        "",
        f"## Effective feedback gains −∂u/∂x̂ [1/s] at steps {GAIN_STEPS}",
        "",
        *gains_table(results),
        "",
        "## Full tables",
        "",
        markdown_table(results),
    ]
    return "\n".join(lines) + "\n"
