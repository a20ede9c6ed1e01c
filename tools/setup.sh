#!/usr/bin/env bash
# Set up a local virtual environment in .venv: the pinned CPU torch first (a plain `torch`
# requirement would pull a multi-GB CUDA build), then this project with its dev extras.
# Idempotent: a second run only checks (the stamp of pyproject.toml it installed, and that
# everything imports) and prints one line.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
TORCH="torch==2.13.0"
STAMP=.venv/.dg-env-setup
WANT="$(sha256sum pyproject.toml | cut -d' ' -f1) $TORCH"
CHECK="import dg_env, gymnasium, stable_baselines3, filterpy, torch, osqp"
if [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$WANT" ] \
  && .venv/bin/python -c "$CHECK" 2>/dev/null; then
  echo "setup: .venv up to date"
  exit 0
fi
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
export PIP_DISABLE_PIP_VERSION_CHECK=1
.venv/bin/python -m pip install --quiet --upgrade pip >/dev/null 2>&1 || true
.venv/bin/python -m pip install --quiet "$TORCH" 2>&1 | grep -v "^WARNING: Location" || true
.venv/bin/python -m pip install --quiet -e ".[dev]" 2>&1 | grep -v "^WARNING: Location" || true
.venv/bin/python -c "$CHECK" \
  || { echo "setup failed: dg_env or a dependency does not import" >&2; exit 1; }
echo "$WANT" > "$STAMP"
echo "setup: .venv ready ($(.venv/bin/python -c 'import torch; print("torch", torch.__version__)'))"
