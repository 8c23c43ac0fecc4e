#!/usr/bin/env bash
# Set up, then run the test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
# slow tests first (tests/conftest.py), handed out one at a time, so neither core idles at the end
exec .venv/bin/python -m pytest -n 2 --maxschedchunk 1 "$@"
