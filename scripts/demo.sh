#!/usr/bin/env bash
# Quick start 1/2: set up .venv if needed, then run the main job on the built-in demo.
# Output goes to out/demo/, replaced on every run (extra arguments pass to `percussion-gym demo`).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup_env.sh
exec .venv/bin/percussion-gym demo --out out/demo --overwrite "$@"  # out/demo is the quick start's own
