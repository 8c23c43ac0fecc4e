#!/usr/bin/env bash
# Set up, then run the paper protocol end to end with the simulated `human` expert.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export PATH="$PWD/.venv/bin:$PATH"
dvc repro "$@"
echo
echo "Report: $PWD/outputs/report/report.md"
python -m pipeline.headline
