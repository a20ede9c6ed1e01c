#!/usr/bin/env bash
# Set up a local virtual environment in .venv: the pinned CPU torch first (a plain `torch`
# requirement would pull a multi-GB CUDA build), then this project with its extras: `dev`, and
# those named in DG_ENV_EXTRAS (comma-separated; the test command adds `sweep`, Ray).
# Idempotent: a second run only checks (the stamp of pyproject.toml and the extras it
# installed, and that everything imports) and prints one line.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
TORCH="torch==2.13.0"
STAMP=.venv/.dg-env-setup
BASE="$(sha256sum pyproject.toml | cut -d' ' -f1) $TORCH"
# the extras: dev, those asked for, and those a stamp of the same pyproject already holds
HAD=""
if [ -f "$STAMP" ] && [ "$(cut -d' ' -f1-2 "$STAMP")" = "$BASE" ]; then
  HAD="$(cut -d' ' -f3 -s "$STAMP")"
fi
EXTRAS="$(echo "dev,${DG_ENV_EXTRAS:-},$HAD" | tr ',' '\n' | sed '/^$/d' | sort -u | paste -sd, -)"
WANT="$BASE $EXTRAS"
CHECK="import dg_env, gymnasium, stable_baselines3, filterpy, torch, osqp"
case ",$EXTRAS," in *,sweep,*) CHECK="$CHECK, ray.tune, ray.rllib, optuna" ;; esac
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
.venv/bin/python -m pip install --quiet -e ".[$EXTRAS]" 2>&1 | grep -v "^WARNING: Location" || true
.venv/bin/python -c "$CHECK" \
  || { echo "setup failed: dg_env or a dependency does not import" >&2; exit 1; }
# the numba kernels compiled into their cache once, rather than in every first process
OPENBLAS_NUM_THREADS=1 .venv/bin/python tools/compile_kernels.py
echo "$WANT" > "$STAMP"
echo "setup: .venv ready ($(.venv/bin/python -c 'import torch; print("torch", torch.__version__)'); extras $EXTRAS)"
