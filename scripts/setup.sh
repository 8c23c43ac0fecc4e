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
if ! .venv/bin/python -c "import hgd, torch, dvc, mlflow, hydra, ray, submitit, minari, imitation; from imitation.algorithms import dagger" >/dev/null 2>&1 \
    || [ pyproject.toml -nt .venv/.installed ] || [ scripts/setup.sh -nt .venv/.installed ]; then
  pip_install "torch==2.13.0"
  # cluster: the submitit and Ray launchers (tests/test_launchers.py); peers: Minari (hgd.export)
  pip_install -e ".[test,cluster,peers]"
  # imitation (hgd.export.to_transitions, docs/peer_bc.py) without its pins: imitation 1.0.1 asks
  # for gymnasium~=0.29 and stable-baselines3~=2.2, hgd for gymnasium>=1.0; the parts used here
  # (imitation.data.types, imitation.algorithms.bc on stable-baselines3 2.9) run on gymnasium 1.x
  # with what is installed already (tests/test_wrappers.py checks both)
  pip_install --no-deps "imitation==1.0.1" "stable-baselines3==2.9.2"
  # imitation.algorithms.dagger (docs/peer_dagger.py) imports imitation.data.serialize, which needs
  # datasets and jsonpickle; datasets needs dill, multiprocess, xxhash and huggingface_hub (with
  # hf-xet, httpx2, httpcore2, truststore); their other requirements (pyarrow, pandas, fsspec,
  # requests, ...) are hgd's already. --no-deps at the versions pip resolved beside the rest, so
  # nothing installed before changes version
  pip_install --no-deps "datasets==5.2.0" "jsonpickle==4.1.4" "dill==0.4.1" "multiprocess==0.70.19" \
    "xxhash==4.1.0" "huggingface_hub==2.8.0" "hf-xet==1.8.2" "httpx2==2.18.1" "httpcore2==2.18.1" \
    "truststore==0.10.5"
  touch .venv/.installed
fi
