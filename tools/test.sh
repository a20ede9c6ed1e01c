#!/usr/bin/env bash
# Set everything up, then run the whole suite: lint, format check, type check, tests and
# doctests. Extra arguments go to pytest (e.g. `bash tools/test.sh -k kalman`).
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
export MPLBACKEND=Agg
echo "== ruff check"; .venv/bin/ruff check .
echo "== ruff format --check"; .venv/bin/ruff format --check .
echo "== mypy"; .venv/bin/mypy
echo "== pytest"; .venv/bin/python -m pytest "$@"
