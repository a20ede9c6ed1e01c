#!/usr/bin/env bash
# Set everything up (with the sweep extra), then run the whole suite: lint, format check, type check, tests and
# doctests. Extra arguments go to pytest (e.g. `bash tools/test.sh -k kalman`).
set -euo pipefail
cd "$(dirname "$0")/.."
# the sweep extra (Ray Tune, RLlib, Optuna) too, so that its tests run
DG_ENV_EXTRAS=sweep bash tools/setup.sh
export MPLBACKEND=Agg
# One BLAS thread for the tests. The batched filter multiplies many small (9 × 9) matrices,
# where OpenBLAS's thread pool only adds synchronization; under load (other processes on the
# cores) its threads thrash: a reset of 512 randomized envs took 17-38 s with the default
# threads and 0.12 s with one.
export OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
echo "== ruff check"; .venv/bin/ruff check .
echo "== ruff format --check"; .venv/bin/ruff format --check .
echo "== mypy"; .venv/bin/mypy
# two workers (pytest-xdist), one per core; the tests on Ray share one of them
echo "== pytest"; .venv/bin/python -m pytest -n 2 --dist loadgroup "$@"
