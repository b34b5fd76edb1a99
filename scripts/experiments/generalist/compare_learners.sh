#!/usr/bin/env bash
# The learner x action comparison at equal budget: PPO and CrossQ, raw actions (120 per
# window) and 8 B-spline coefficients per dof (24), on PercussionGym/CaxixiSuite-v0 (the
# 24-performance train pool), one env and one BLAS/torch thread each, all four at once so
# that they share the machine alike. Run it again to resume each run for STEPS more steps.
#   PERCUSSION_GYM_CONTEXT_CACHE=runs/context_store STEPS=6000 bash scripts/experiments/generalist/compare_learners.sh
set -euo pipefail
cd "$(dirname "$0")/../../.."
STEPS=${STEPS:-6000}
OUT=${OUT:-runs/generalist}
export OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 PERCUSSION_GYM_WORKERS=1
mkdir -p "$OUT"
for algo in ppo crossq; do
  for action in raw basis8; do
    kwargs=()
    [[ $action == basis8 ]] && kwargs=(action_basis=8)
    run="$OUT/${algo}_${action}"
    resume=()
    [[ -f $run/run.json ]] && resume=(--resume)
    nohup .venv/bin/python agents/train_ppo.py --env-id PercussionGym/CaxixiSuite-v0 --algo "$algo" \
      --env-kwargs "${kwargs[@]}" --n-envs 1 --timesteps "$STEPS" --seed 0 --out "$run" \
      --checkpoint-freq 2000 --eval-freq 0 --no-progress "${resume[@]}" > "$run.log" 2>&1 &
  done
done
wait
