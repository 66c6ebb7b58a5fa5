#!/usr/bin/env bash
# The imitation runs of results/imitation.md, one process at a time (single-threaded each),
# then the report. Expert plans are cached in results/models/dagger/plans/ (git-ignored), so
# a rerun skips them. `--quick` anywhere: the same commands in seconds (results/quick/).
set -euo pipefail
cd "$(dirname "$0")/.."
export NUMBA_NUM_THREADS=1 OMP_NUM_THREADS=1
PY=${PY:-.venv/bin/python}
if [[ "${1:-}" == "--quick" ]]; then
  for task in reach_point obstacle; do
    $PY -m arm_env.train.dagger --quick --task "$task" --no-progress
  done
  $PY scripts/imitation_report.py --runs results/quick/dagger --out results/quick/imitation
  exit 0
fi
# reach_point: the full comparison (200 plans, BC curve N = 10, 50, 200, 4 DAgger rounds)
$PY -m arm_env.train.dagger --task reach_point --seeds 0 --no-progress
# the other tasks: 100 plans, N = 10, 50, 100, 2 DAgger rounds, 1 DART iteration
for task in obstacle reach_speed obstacle_less; do
  $PY -m arm_env.train.dagger --task "$task" --seeds 0 --pool 100 --demos 10 50 100 \
    --init-demos 100 --rounds 2 --dart-rounds 1 --no-progress
done
# reach_state: its goal observation lacks the target state's velocities (docs/imitation.md)
$PY -m arm_env.train.dagger --task reach_state --seeds 0 --pool 50 --demos 10 50 \
  --init-demos 50 --rounds 1 --dart-rounds 1 --episodes 25 --no-progress
$PY scripts/imitation_report.py
