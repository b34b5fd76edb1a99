#!/usr/bin/env bash
# Quick start 2/2: set up .venv if needed, then run the whole test suite
# (extra arguments pass to pytest, e.g. -m "not slow").
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup_env.sh
exec .venv/bin/python -m pytest "$@"
