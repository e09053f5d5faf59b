#!/usr/bin/env bash
# The test suite, from a fresh clone: set up, lint, then every test (extra args go to pytest).
set -euo pipefail
cd "$(dirname "$0")/.."
bash infra/setup.sh dev
export MUJOCO_GL=${MUJOCO_GL:-egl}
export WARP_CACHE_PATH=${WARP_CACHE_PATH:-$HOME/.cache/unimo/warp}
.venv/bin/ruff check .
.venv/bin/ruff format --check . >/dev/null || { echo "ruff format would change files: run .venv/bin/ruff format ."; exit 1; }
.venv/bin/python -m pytest "$@"
