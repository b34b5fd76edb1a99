#!/usr/bin/env bash
# Quick start 2/2: set up .venv if needed, then run the whole test suite
# on every core (extra arguments pass to pytest, e.g. -m "not slow" or -n 0).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup_env.sh
# One worker per core (pytest-xdist; pass -n 0 to run serially; an idle worker steals queued
# tests, so that a few long ones do not end the run serially), each with single-threaded
# BLAS so that the workers do not oversubscribe the cores.
export OPENBLAS_NUM_THREADS=${OPENBLAS_NUM_THREADS:-1} OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
exec .venv/bin/python -m pytest -n auto --dist worksteal "$@"
