#!/usr/bin/env bash
# Quick start 2/2: set up .venv if needed, lint src/, then run the test suite on every
# core. Tests marked slow (a PPO run, the shipped policy's listening check, the listen
# command, two experiment scripts, two of the three built-ins' sound ordering, PPO and the
# scaling benchmark on Ray's workers; each has a smaller form in the default tier) run with
# --all; other arguments pass to pytest (-k env, -n 0).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup_env.sh
# One worker per core (pytest-xdist; pass -n 0 to run serially; an idle worker steals queued
# tests, so that a few long ones do not end the run serially), each with single-threaded
# BLAS so that the workers do not oversubscribe the cores.
export OPENBLAS_NUM_THREADS=${OPENBLAS_NUM_THREADS:-1} OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
# and no forked helpers of their own (percussion_gym.parallel; the tests of it ask for them)
export PERCUSSION_GYM_WORKERS=${PERCUSSION_GYM_WORKERS:-1}
.venv/bin/ruff check src  # the project's lint settings: pyproject.toml [tool.ruff]
select=(-m "not slow")
if [ "${1:-}" = "--all" ]; then
    select=()
    shift
fi
exec .venv/bin/python -m pytest -n auto --dist worksteal "${select[@]}" "$@"
