#!/usr/bin/env bash
# Set everything up (with the sweep extra), then run the whole suite: lint, format check, type
# check, the import contracts, tests and doctests. Extra arguments go to pytest (e.g.
# `bash tools/test.sh -k kalman`).
#
# `bash tools/test.sh --fast [pytest arguments]`: the fast tier, for the edit-and-test loop
# (about a minute of pytest on two cores): ruff check, ruff format --check, lint-imports, then
# pytest on the tests not marked `slow` (closed forms, oracles, the API, the quick statistics, a
# sample of each fuzz class, 30 Hypothesis examples instead of 300). No mypy, no script or
# interpreter in a subprocess, no training run, no Ray, no wheel build, no SIGKILL loop: the
# plain command runs those (tests/ mirrors the package: `bash tools/test.sh tests/filter` runs
# one layer's tests).
set -euo pipefail
cd "$(dirname "$0")/.."
FAST=0
if [ "${1:-}" = "--fast" ]; then
  FAST=1
  shift
fi
# the sweep extra (Ray Tune, RLlib, Optuna) too, so that its tests run
DG_ENV_EXTRAS=sweep bash tools/setup.sh
export MPLBACKEND=Agg
# One BLAS thread for the tests. The batched filter multiplies many small (9 × 9) matrices,
# where OpenBLAS's thread pool only adds synchronization; under load (other processes on the
# cores) its threads thrash: a reset of 512 randomized envs took 17-38 s with the default
# threads and 0.12 s with one.
export OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
# Bytecode cached: the suite starts a few hundred interpreters (scripts, fuzz children), and
# without it each one recompiles the package and pytest re-rewrites every test module.
unset PYTHONDONTWRITEBYTECODE
echo "== ruff check"; .venv/bin/ruff check .
echo "== ruff format --check"; .venv/bin/ruff format --check .
if [ "$FAST" = 0 ]; then
  echo "== mypy"; .venv/bin/mypy
fi
echo "== lint-imports"; .venv/bin/lint-imports
# two workers (pytest-xdist), one per core; the tests on Ray share one of them, one at a time
if [ "$FAST" = 1 ]; then
  echo "== pytest (fast tier)"
  .venv/bin/python -m pytest -n 2 --dist loadgroup -m "not slow" --hypothesis-profile=fast "$@"
else
  echo "== pytest"; .venv/bin/python -m pytest -n 2 --dist loadgroup "$@"
fi
