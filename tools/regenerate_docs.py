"""Regenerate the committed, generated files of ``docs/`` (and the reference-cost table).

Every script under ``eval/`` writes to a fresh ``runs/<script>/<time>/`` folder by default, so
running one never changes a tracked file. This is the one command that does, on purpose: it
runs each generator with the output folder it owns in the repository and says which files it
rewrites.

Usage::

    python tools/regenerate_docs.py                  # list the steps and the files each rewrites
    python tools/regenerate_docs.py --run            # run them all (about 2 hours here)
    python tools/regenerate_docs.py --run --only evaluation,sweeps
    python tools/regenerate_docs.py --reformat       # rewrite the files in today's format only

``--reformat`` runs nothing: it reads each generated JSON file the steps rewrite and writes it
again with the generated-file writer (:mod:`dg_env.files.generated`: compact, series rounded,
an evaluation's curves thinned), and normalizes the shipped model zips' metadata (their
members' bytes kept), so a change of format needs no regeneration; on files already in the
format it changes nothing.

The hand-written pages that interpret these numbers (``docs/results_notes.md``,
``docs/performance_notes.md``, ``docs/paper/README.md``, ``docs/optimum.md``) are not generated:
read them again after a regeneration.
"""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

from dg_env.cli import parse_args, run_script
from dg_env.files.atomic import atomic_write_text
from dg_env.files.generated import dumps_generated, normalize_zip_file, thin_curves
from dg_env.scenarios import bundled_scenarios

ROOT = Path(__file__).resolve().parent.parent
EVAL_SCENARIOS = ",".join(bundled_scenarios())
"""Every bundled scenario, in the loader's order."""


class Step(NamedTuple):
    """One generator: its name, its command (from the repository root), what it rewrites."""

    name: str
    command: tuple[str, ...]
    rewrites: tuple[str, ...]
    minutes: float
    """about how long it takes on the 2-core development machine"""


STEPS = (
    Step(
        "reference-costs",
        (
            "eval/reference_costs.py",
            "--out-dir",
            "docs",
            "--table",
            "dg_env/data/reference_costs.json",
        ),
        ("docs/reference_costs.md", "dg_env/data/reference_costs.json"),
        1.5,
    ),
    Step(
        "dual-bound",
        ("eval/dual_bound.py", "--out-dir", "docs"),
        ("docs/dual_bound.md", "docs/dual_bound.json"),
        4.0,
    ),
    Step(
        "evaluation",
        (
            "eval/evaluate.py",
            "--agents",
            "fixed-gain,fixed-gain-zcomp,lqg,mpc,zero",
            "--scenarios",
            EVAL_SCENARIOS,
            "--no-progress",
            "--out-dir",
            "docs/evaluation",
        ),
        tuple(f"docs/evaluation/evaluation.{ext}" for ext in ("md", "json", "png")),
        5,
    ),
    Step(
        "results",
        ("eval/results.py", "--out-dir", "docs", "--ship"),
        (
            "docs/results.md",
            "docs/results.json",
            "docs/results_curves.png",
            *(
                f"dg_env/data/agents/{name}/{f}"
                for name in ("ppo-nominal", "ppo-generalist")
                for f in ("model.zip", "vecnormalize.json", "agent.json")
            ),
        ),
        80,
    ),
    Step(
        "weave-plans",
        (
            "eval/plan_weave.py",
            *("--out-dir", "docs", "--max-iterations", "80"),
            *("--table", "dg_env/data/weave_plans.json"),
        ),
        (
            "docs/weave_plans.md",
            "docs/weave_plans.json",
            *(f"docs/weave_plans_weave-heading-{h}deg.png" for h in (1, 179)),
            "dg_env/data/weave_plans.json",
        ),
        12,
    ),
    Step(
        "weave-ppo",
        ("eval/evaluate_weave.py", "--train-seeds", "0,1,2", "--ship"),
        tuple(
            f"dg_env/data/agents/ppo-weave-seed{seed}/{f}"
            for seed in (0, 1, 2)
            for f in ("model.zip", "vecnormalize.json", "agent.json")
        ),
        # with the three runs in runs/weave reused; without them it trains them first, one
        # after the other (about 16 min a seed); its page goes to runs/weave/<time>/
        50,
    ),
    *(
        Step(
            f"weave-bc-{seed}",
            ("train/bc_weave.py", "--seed", str(seed), "--ship", "--runs-dir", "runs/weave"),
            tuple(
                f"dg_env/data/agents/bc-weave-seed{seed}/{f}"
                for f in ("model.zip", "vecnormalize.json", "agent.json")
            ),
            5,
        )
        for seed in (0, 1, 2)
    ),
    Step(
        "weave",
        (
            "eval/evaluate_weave.py",
            "--out-dir",
            "docs",
            "--policies",
            ",".join(
                f"dg_env/data/agents/{algo}-weave-seed{seed}"
                for algo in ("ppo", "bc")
                for seed in (0, 1, 2)
            ),
        ),
        (
            "docs/weave.md",
            "docs/weave.json",
            *(f"docs/weave_sigma_gamma_weave-heading-{h}deg.png" for h in (1, 179)),
        ),
        # the shipped policies: PPO's (trained by `eval/evaluate_weave.py --train-seeds 0,1,2
        # --ship`, about 16 min a seed) and the cloned ones of the weave-bc steps
        3,
    ),
    Step(
        "paper",
        ("eval/reproduce_paper.py", "--runs", "1000", "--seed", "0", "--out-dir", "docs/paper"),
        tuple(
            f"docs/paper/{f}"
            for f in ("reproduction.md", "reproduction.json", "fig4.png", "fig5.png")
        ),
        1,
    ),
    Step(
        "sweeps",
        ("eval/sweep.py", "--episodes", "64", "--seed", "0", "--out-dir", "docs/sweeps"),
        tuple(f"docs/sweeps/{f}" for f in ("sweep.json", "sweep.png", "urban_sigma_gamma.png")),
        1,
    ),
    Step(
        "grid",
        (
            "eval/bench_grid.py",
            "--algos",
            "ppo",
            "--seeds",
            "0,1,2",
            "--output",
            "docs/performance_grid.md",
        ),
        ("docs/performance_grid.md", "docs/performance_grid.json"),
        12,
    ),
    Step(
        "performance",
        (
            "eval/bench_env.py",
            "--output",
            "docs/performance.md",
            "--grid-table",
            "docs/performance_grid.md",
        ),
        ("docs/performance.md",),
        3,
    ),
)
"""In order: the reference costs first (the evaluation's scores read them)."""


@dataclass
class Args:
    """Regenerate the generated files of docs/ (lists the steps unless --run)."""

    run: bool = False
    """run the steps (without it: only list them and the files they rewrite)"""
    only: str = ""
    """comma-separated step names (default: all)"""
    reformat: bool = False
    """only rewrite the steps' generated JSON files and model zips in today's format, from
    their own content (nothing run)"""


def selected(only: str) -> list[Step]:
    """The steps named in ``only`` (all when empty), in their order; an unknown name exits."""
    names = [n.strip() for n in only.split(",") if n.strip()]
    unknown = sorted(set(names) - {s.name for s in STEPS})
    if unknown:
        raise SystemExit(
            f"--only: unknown step {unknown[0]!r}; steps: {', '.join(s.name for s in STEPS)}"
        )
    return [s for s in STEPS if not names or s.name in names]


AGENT_OWN_FILES = ("vecnormalize.json", "policy.json")
"""A shipped agent's files that the agents' code writes in its own format (not generated files):
``--reformat`` leaves them as they are."""


def reformatted(path: Path) -> str:
    """The text of the JSON file ``path`` in the generated-file format, from its own content
    (an evaluation's curves thinned, as the scripts write them)."""
    doc = json.loads(path.read_text())
    scenarios = doc.get("scenarios") if isinstance(doc, dict) else None
    if isinstance(scenarios, dict) and all(isinstance(sc, dict) for sc in scenarios.values()):
        doc = thin_curves(doc)
    return dumps_generated(doc)


def reformat(steps: list[Step]) -> list[str]:
    """Rewrite the generated JSON files and model zips that ``steps`` rewrite in today's format
    (:func:`reformatted`, :func:`~dg_env.files.generated.normalize_zip_file`); returns the
    files that changed."""
    changed = []
    for rel in (f for step in steps for f in step.rewrites):
        path = ROOT / rel
        if path.name in AGENT_OWN_FILES or path.suffix not in (".json", ".zip"):
            continue
        if not path.is_file():
            print(f"note: {rel} does not exist: not reformatted")
        elif path.suffix == ".zip":
            changed += [rel] if normalize_zip_file(path) else []
        elif (text := reformatted(path)) != path.read_text():
            atomic_write_text(path, text)
            changed.append(rel)
    return changed


def main(args: Args) -> None:
    steps = selected(args.only)
    if args.reformat:
        changed = reformat(steps)
        for rel in changed:
            print(f"reformatted {rel}")
        print(f"{len(changed)} files reformatted (nothing run)")
        return
    for step in steps:
        print(f"{step.name} (~{step.minutes:g} min): python {shlex.join(step.command)}")
        print(f"    rewrites {', '.join(step.rewrites)}")
    if not args.run:
        print("(nothing run: add --run to regenerate these files)")
        return
    env = {
        **os.environ,
        "OPENBLAS_NUM_THREADS": "1",
        "OMP_NUM_THREADS": "1",
        "MKL_NUM_THREADS": "1",
    }
    env.setdefault("MPLBACKEND", "Agg")
    t0 = time.perf_counter()
    for i, step in enumerate(steps, 1):
        print(
            f"== [{i}/{len(steps)}] {step.name} ({(time.perf_counter() - t0) / 60:.1f} min so far)",
            flush=True,
        )
        subprocess.run([sys.executable, *step.command], cwd=ROOT, env=env, check=True)
    files = sum(len(s.rewrites) for s in steps)
    print(f"regenerated {files} files in {(time.perf_counter() - t0) / 60:.1f} min")


if __name__ == "__main__":
    run_script(lambda: main(parse_args(Args)))
