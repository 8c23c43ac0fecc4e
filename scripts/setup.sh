#!/usr/bin/env bash
# Creates .venv and installs hgd into it. torch 2.13.0 (CPU) goes first so that the
# project's torch range is already satisfied and pip never pulls a CUDA build.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then "$PY" -m venv .venv; fi
pip_install() {
  # pip lists every local index location it skips; show only the rest of what it says
  local log status=0
  log=$(mktemp)
  .venv/bin/python -m pip install --quiet --disable-pip-version-check "$@" >"$log" 2>&1 || status=$?
  grep -v "is ignored: it is neither" "$log" || true
  rm -f "$log"
  return "$status"
}
if ! .venv/bin/python -c "import hgd, torch, dvc, mlflow, hydra, ray, submitit" >/dev/null 2>&1 || [ pyproject.toml -nt .venv/.installed ]; then
  pip_install "torch==2.13.0"
  pip_install -e ".[test,cluster]"  # cluster: the submitit and Ray launchers (tests/test_launchers.py)
  touch .venv/.installed
fi
