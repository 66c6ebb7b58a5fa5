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
# reach_point, DAgger variant "capped": refuse states beyond 5 J*, standardize with the
# plans' moments, fit budget growing with the aggregate
$PY -m arm_env.train.dagger --task reach_point --seeds 0 --methods dagger --rounds 3 \
  --refuse-factor 5 --expert-norm --grow-steps --tag capped --no-progress
# reach_point, a second seed of BC and BC + Sobolev (merged into the report)
$PY -m arm_env.train.dagger --task reach_point --seeds 1 --methods bc bcs \
  --out results/models/dagger/seed1 --no-progress
# reach_point, BC + Sobolev on 400 plans (200 more expert plans; merged into the report)
$PY -m arm_env.train.dagger --task reach_point --seeds 0 --pool 400 --demos 400 \
  --methods bcs --out results/models/dagger/n400 --no-progress
# reach_point, BC + Sobolev with a 10 000-step fit (variant "long")
$PY -m arm_env.train.dagger --task reach_point --seeds 0 --methods bcs --demos 200 \
  --steps 10000 --tag long --no-progress
# 10 000-step fits: DART and DAgger on reach_point (variant "dlong"), BC + Sobolev on the
# other tasks (variant "long"), and 30 000 steps on reach_point (variant "long30")
D="$PY -m arm_env.train.dagger --seeds 0 --steps 10000 --no-progress"
$D --task reach_point --methods dart dagger --rounds 2 --dart-rounds 1 --tag dlong
for task in obstacle obstacle_less reach_speed; do
  $D --task $task --pool 100 --init-demos 100 --methods bcs --demos 100 --tag long
done
$D --task reach_state --pool 50 --init-demos 50 --methods bcs --demos 50 --tag long
$PY -m arm_env.train.dagger --seeds 0 --steps 30000 --no-progress --task reach_point \
  --methods bcs --demos 200 --tag long30
# obstacle: 100 plans, N = 10, 50, 100, 2 DAgger rounds, 1 DART iteration
$PY -m arm_env.train.dagger --task obstacle --seeds 0 --pool 100 --demos 10 50 100 \
  --init-demos 100 --rounds 2 --dart-rounds 1 --no-progress
# reach_speed, obstacle_less (the CPU left): BC N = 10, 50, 100, BC + Sobolev N = 50, 100,
# 1 DAgger round
for task in reach_speed obstacle_less; do
  $PY -m arm_env.train.dagger --task "$task" --seeds 0 --pool 100 --demos 10 50 100 \
    --sobolev-demos 50 100 --methods bc bcs dagger --init-demos 100 --rounds 1 --no-progress
done
# reach_state (run when its goal observation still hid part of the target, docs/imitation.md)
$PY -m arm_env.train.dagger --task reach_state --seeds 0 --pool 50 --demos 10 50 \
  --sobolev-demos 50 --init-demos 50 --methods bc bcs --no-progress
# 2026-12-20: more plans with the long fit on reach_point (variant "n1000long": 400 and 1000
# plans, 30 000 steps, then one DAgger round from the 1000-plan model); the obstacle tasks
# on the "close" obstacles of suite v3 and the -v1 ids (variant "close": 200 plans,
# N = 10, 50, 200, 10 000 steps, 2 DAgger rounds, 1 DART iteration); reach_state and
# reach_speed with 200 plans (variant "p200": BC and BC + Sobolev, N = 10, 50, 200)
L="$PY -m arm_env.train.dagger --seeds 0 --no-progress"
$L --task reach_point --methods bcs --demos 400 1000 --pool 1000 --steps 30000 --tag n1000long
$L --task reach_point --methods dagger --init-demos 1000 --pool 1000 --steps 30000 --rounds 1 \
  --tag n1000long
for task in obstacle obstacle_less; do
  $L --task $task --methods bc bcs dart dagger --demos 10 50 200 --pool 200 --init-demos 200 \
    --steps 10000 --rounds 2 --dart-rounds 1 --tag close
done
for task in reach_state reach_speed; do
  $L --task $task --methods bc bcs --demos 10 50 200 --pool 200 --steps 10000 --tag p200
done
# 2026-12-20 (later): more plans and the mode-gated learner (variants "n4000": BC + Sobolev on
# 2000 and 4000 reach_point plans, three seeds at 4000 and at 1000, the mode-gated learner mbcs
# on 1000 (three seeds) and 4000 plans; "n4000w": a 512x512 network on 4000 plans; "n1000":
# 1000 plans of the other tasks, BC + Sobolev and mbcs; mbcs on reach_state's 200 plans)
N="$L --task reach_point --pool 4000 --steps 30000 --tag n4000"
$N --methods bcs --demos 2000 4000
$N --methods bcs --demos 4000 --seeds 1 2
$N --methods mbcs --demos 1000 4000
$N --methods mbcs --demos 1000 --seeds 1 2
$N --methods bcs --demos 1000 --seeds 1 2
$L --task reach_point --methods bcs --demos 4000 --pool 4000 --steps 30000 --hidden 512 512 \
  --tag n4000w
$L --task reach_state --methods mbcs --demos 200 --pool 200 --steps 10000 --tag p200
for task in reach_speed obstacle obstacle_less; do
  $L --task $task --methods bcs mbcs --demos 1000 --pool 1000 --steps 30000 --tag n1000
done
for task in obstacle obstacle_less; do
  $L --task $task --methods mbcs --demos 1000 --pool 1000 --steps 30000 --tag n1000 --seeds 1 2
done
# 2026-12-20 (evening): 100 000-step fits of the mode-gated learner ("n4000L": 4000
# reach_point plans, seeds 0-2 (the same plans, other initializations); "n1000L": 1000 plans of
# the other tasks; "n2000L": 2000 obstacle / obstacle_less plans, 1000 solved more), and the
# mode-gated DAgger from the 1000-plan model ("md", 200 episodes a round)
$L --task reach_point --methods mbcs --demos 4000 --pool 4000 --steps 100000 --tag n4000L \
  --seeds 0 1 2
for task in obstacle obstacle_less reach_speed; do
  $L --task $task --methods mbcs --demos 1000 --pool 1000 --steps 100000 --tag n1000L
done
for task in obstacle obstacle_less; do
  $L --task $task --methods mbcs --demos 2000 --pool 2000 --steps 100000 --tag n2000L
done
for task in obstacle obstacle_less; do
  $L --task $task --methods mbcs --demos 2000 --pool 2000 --steps 100000 --tag n2000L \
    --seeds 1 2
done
$L --task reach_state --methods mbcs --demos 200 --pool 200 --steps 100000 --tag p200L
$L --task reach_point --methods mdagger --init-demos 1000 --pool 4000 --steps 30000 \
  --rounds 2 --episodes 200 --tag md
$PY scripts/evidence/dagger_labels.py
$PY scripts/evidence/gate_oracle.py --model results/models/dagger/reach_point/mbcs-n4000-1000-s0.pt \
  --out results/gate_oracle.md
# 2026-12-20 (night): 4000 plans of each obstacle task (2000 solved more), 1000 of reach_state
# (800 more), 100 000-step fits, seeds 0-2; probes of reach_speed's learner
for task in obstacle obstacle_less; do
  $L --task $task --methods mbcs --demos 4000 --pool 4000 --steps 100000 --tag n4000L \
    --seeds 0 1 2
done
$L --task reach_state --methods mbcs --demos 1000 --pool 1000 --steps 100000 --tag p1000L \
  --seeds 0 1 2
$PY scripts/evidence/gate_oracle.py --model results/models/dagger/reach_speed/mbcs-n1000L-1000-s0.pt \
  --task reach_speed --pool 1000 --demos 1000 --out results/gate_oracle_reach_speed.md
$PY scripts/evidence/terminal_errors.py --model results/models/dagger/reach_speed/mbcs-n1000L-1000-s0.pt \
  --task reach_speed --out results/terminal_errors_reach_speed.md
$PY scripts/evidence/gate_oracle.py --model results/models/dagger/obstacle/mbcs-n4000L-4000-s1.pt \
  --task obstacle --pool 4000 --demos 4000 --seed 1 --out results/gate_oracle_obstacle_s1.md
$PY scripts/evidence/gate_accuracy.py --task obstacle --pool 4000 --seed 1 --steps 1000 3000 10000 \
  --out results/gate_accuracy_obstacle.md
# the gate relabelled by the policy's own best mode (what --gate-relabel does after the fit),
# applied to the saved models; then the seeds pooled on the current suite
D=results/models/dagger
for task in obstacle obstacle_less; do
  for s in 0 1 2; do
    $PY scripts/evidence/gate_relabel.py --model $D/$task/mbcs-n4000L-4000-s$s.pt --task $task \
      --pool 4000 --instances 4000 --seed $s --save $D/$task/mbcs-n4000L-relabel-4000-s$s.pt \
      --out results/gate_relabel_${task}_s$s.md
  done
  for v in n4000L n4000L-relabel; do
    $PY scripts/evidence/score_models.py --task $task --models $D/$task/mbcs-$v-4000-s{0,1,2}.pt \
      --out results/score_${task}_${v#n4000L-}.md
  done
done
$PY scripts/evidence/gate_relabel.py --model $D/reach_point/mbcs-n4000L-4000-s0.pt --task reach_point \
  --pool 4000 --instances 4000 --seed 0 --save $D/reach_point/mbcs-n4000L-relabel-4000-s0.pt \
  --out results/gate_relabel_reach_point_s0.md
$PY scripts/evidence/gate_relabel.py --model $D/reach_speed/mbcs-n1000L-1000-s0.pt --task reach_speed \
  --pool 1000 --instances 1000 --seed 0 --save $D/reach_speed/mbcs-n1000L-relabel-1000-s0.pt \
  --out results/gate_relabel_reach_speed_s0.md
$PY scripts/evidence/gate_relabel.py --model $D/reach_state/mbcs-p1000L-1000-s0.pt --task reach_state \
  --pool 1000 --instances 1000 --seed 0 --save $D/reach_state/mbcs-p1000L-relabel-1000-s0.pt \
  --out results/gate_relabel_reach_state_s0.md
# the gate relabelled inside the run (2026-12-21): reach_state seeds 1-2 on the cached plans,
# pooled with seed 0's relabelled model
$L --task reach_state --methods mbcs --demos 1000 --pool 1000 --steps 100000 --tag p1000LR \
  --gate-relabel --seeds 1 2
$PY scripts/evidence/score_models.py --task reach_state --models \
  $D/reach_state/mbcs-p1000L-relabel-1000-s0.pt $D/reach_state/mbcs-p1000LR-1000-s{1,2}.pt \
  --out results/score_reach_state_relabel.md
# reach_speed on 4000 plans (3000 solved more), relabelled in the run; then 3 modes
$L --task reach_speed --methods mbcs --demos 4000 --pool 4000 --steps 100000 --tag n4000LR \
  --gate-relabel --seeds 0
$L --task reach_speed --methods mbcs --demos 4000 --pool 4000 --steps 100000 --modes 3 \
  --tag n4000LRm3 --gate-relabel --seeds 0
$PY scripts/evidence/score_models.py --task reach_speed --models $D/reach_speed/mbcs-n4000LR-4000-s0.pt \
  --out results/score_reach_speed_n4000LR.md
# reach_state on 2000 plans (1000 solved more): where its cost goes, the last action exact,
# the J* its episode polishes to, and the last step's samples weighted (docs/imitation.md#the-last-action-2026-12-21)
$L --task reach_state --methods mbcs --demos 2000 --pool 2000 --steps 100000 --tag p2000LR \
  --gate-relabel --seeds 0
$PY scripts/evidence/terminal_errors.py --model $D/reach_state/mbcs-p2000LR-2000-s0.pt \
  --out results/terminal_errors_reach_state.md
$PY scripts/evidence/terminal_errors.py --model $D/reach_state/mbcs-p2000LR-2000-s0.pt \
  --exact-last-step --out results/terminal_errors_reach_state_exact_last.md
for suite in train/eval_suite_v3.json train/eval_suite_v2.json; do
  $PY scripts/evidence/policy_start_polish.py --policy \
    mbcs@reach_state=$D/reach_state/mbcs-p2000LR-2000-s0.pt --max-ratio 1.5 --suite $suite --store
done
$L --task reach_state --methods mbcs --demos 2000 --pool 2000 --steps 100000 --final-weight 100 \
  --tag p2000LRf100 --gate-relabel --seeds 0 1 2
$L --task reach_state --methods mbcs --demos 2000 --pool 2000 --steps 100000 --final-weight 30 \
  --tag p2000LRf30 --gate-relabel --seeds 0
$L --task reach_state --methods mbcs --demos 2000 --pool 2000 --steps 100000 --final-weight 1000 \
  --tag p2000LRf1000 --gate-relabel --seeds 0
$PY scripts/evidence/terminal_errors.py --model $D/reach_state/mbcs-p2000LRf100-2000-s0.pt \
  --out results/terminal_errors_reach_state_f100.md
$PY scripts/evidence/score_models.py --task reach_state --models \
  $D/reach_state/mbcs-p2000LR-2000-s0.pt $D/reach_state/mbcs-p2000LRf30-2000-s0.pt \
  $D/reach_state/mbcs-p2000LRf100-2000-s{0,1,2}.pt \
  $D/reach_state/mbcs-p2000LRf1000-2000-s0.pt --out results/score_reach_state_final_weight.md
# the end of the horizon (docs/imitation.md#the-end-of-the-horizon-2026-12-21): what one action
# error costs, where the learners lose the optimum, and the time-to-go features
$PY scripts/evidence/action_hessians.py --out results/action_hessians.md
for m in reach_speed/mbcs-n4000LR-4000-s0 reach_state/mbcs-p2000LRf100-2000-s0 \
    obstacle/mbcs-n4000L-relabel-4000-s0 obstacle_less/mbcs-n4000L-relabel-4000-s0; do
  $PY scripts/evidence/regret_profile.py --model $D/$m.pt --out results/regret_profile_${m%%/*}.md
done
$L --task reach_speed --methods mbcs --demos 4000 --pool 4000 --steps 100000 --tag n4000LRt \
  --gate-relabel --features time_to_go --seeds 0 1
$L --task reach_speed --methods mbcs --demos 4000 --pool 4000 --steps 100000 --tag n4000LRw10x10 \
  --gate-relabel --final-weight 10 --final-steps 10 --seeds 0
$L --task reach_speed --methods mbcs --demos 4000 --pool 4000 --steps 100000 --tag n4000LRtD \
  --gate-relabel --features time_to_go --late-labels 4000 --late-from 0.8 --seeds 0
$L --task reach_state --methods mbcs --demos 2000 --pool 2000 --steps 100000 --final-weight 100 \
  --tag p2000LRf100t --gate-relabel --features time_to_go --seeds 0 1 2
$PY scripts/evidence/regret_profile.py --model $D/reach_speed/mbcs-n4000LR-4000-s0.pt \
  --store train/eval_suite_v3.json --store train/eval_suite_v2.json  # three lower J*
for m in reach_speed/mbcs-n4000LRt-4000-s0:reach_speed_time_to_go \
    reach_state/mbcs-p2000LRf100t-2000-s0:reach_state_time_to_go \
    reach_speed/mbcs-n4000LRtD-late-4000-s0:reach_speed_late; do
  $PY scripts/evidence/regret_profile.py --model $D/${m%%:*}.pt --out results/regret_profile_${m##*:}.md
done
$PY scripts/evidence/score_models.py --task reach_state --models \
  $D/reach_state/mbcs-p2000LRf100t-2000-s{0,1,2}.pt --out results/score_reach_state_time_to_go.md
$PY scripts/evidence/score_models.py --task reach_speed --models $D/reach_speed/mbcs-n4000LR-4000-s0.pt \
  $D/reach_speed/mbcs-n4000LRw10x10-4000-s0.pt $D/reach_speed/mbcs-n4000LRt-4000-s{0,1}.pt \
  $D/reach_speed/mbcs-n4000LRtD-late-4000-s0.pt --out results/score_reach_speed_time_to_go.md
$L --task obstacle_less --methods mbcs --demos 4000 --pool 4000 --steps 100000 --tag n4000LRt \
  --gate-relabel --features time_to_go --seeds 1 0 2
$PY scripts/evidence/score_models.py --task obstacle_less --models \
  $D/obstacle_less/mbcs-n4000L-relabel-4000-s{0,1,2}.pt $D/obstacle_less/mbcs-n4000LRt-4000-s{0,1,2}.pt \
  --out results/score_obstacle_less_time_to_go.md
# the predicted terminal miss as inputs (docs/imitation.md#the-predicted-terminal-miss-2026-12-21-sixth-session):
# reach_speed on its first 1000 plans, with the time-to-go inputs alone and with the miss
$L --task reach_speed --methods mbcs --demos 1000 --pool 1000 --steps 100000 --tag n1000LRt \
  --gate-relabel --features time_to_go --seeds 0
$L --task reach_speed --methods mbcs --demos 1000 --pool 1000 --steps 100000 --tag n1000LRe \
  --gate-relabel --features terminal --seeds 0 1
$PY scripts/evidence/score_models.py --task reach_speed --models $D/reach_speed/mbcs-n1000L-1000-s0.pt $D/reach_speed/mbcs-n1000L-relabel-1000-s0.pt \
  $D/reach_speed/mbcs-n1000LRt-1000-s0.pt $D/reach_speed/mbcs-n1000LRe-1000-s{0,1}.pt \
  --out results/score_reach_speed_terminal.md
$PY scripts/evidence/regret_profile.py --model $D/reach_speed/mbcs-n1000LRe-1000-s0.pt \
  --out results/regret_profile_reach_speed_terminal.md
$PY scripts/evidence/terminal_errors.py --model $D/reach_speed/mbcs-n1000LRe-1000-s0.pt \
  --out results/terminal_errors_reach_speed_terminal.md
$PY scripts/plan_modes.py --record results/models/dagger/reach_point-n1000long.json
$PY scripts/imitation_observability.py
$PY scripts/imitation_report.py --runs results/models/dagger results/models/dagger/seed1 \
  results/models/dagger/n400
# obstacle with the time-to-go inputs and the relabelled gate (docs/imitation.md#numbers), and
# reach_speed on its first 1000 plans with the torques' acceleration in the predicted miss
$L --task obstacle --methods mbcs --demos 4000 --pool 4000 --steps 100000 --tag n4000LRt \
  --gate-relabel --features time_to_go --seeds 0 1 2
$PY scripts/evidence/score_models.py --task obstacle --models \
  $D/obstacle/mbcs-n4000L-relabel-4000-s{0,1,2}.pt $D/obstacle/mbcs-n4000LRt-4000-s{0,1,2}.pt \
  --out results/score_obstacle_time_to_go.md
# (run in the eighth session, seeds 0 and 1 side by side)
$L --task reach_speed --methods mbcs --demos 1000 --pool 1000 --steps 100000 --tag n1000LRa \
  --gate-relabel --features terminal_accel --seeds 0 1
$PY scripts/evidence/score_models.py --task reach_speed --models $D/reach_speed/mbcs-n1000LRt-1000-s0.pt \
  $D/reach_speed/mbcs-n1000LRe-1000-s{0,1}.pt $D/reach_speed/mbcs-n1000LRa-1000-s0.pt \
  --out results/score_reach_speed_terminal_accel.md
$PY scripts/evidence/terminal_errors.py --model $D/reach_speed/mbcs-n1000LRa-1000-s0.pt \
  --out results/terminal_errors_reach_speed_terminal_accel.md
# (ninth session: 4000 plans, seeds 0 and 1 on one core each, the relabelling batched)
$L --task reach_speed --methods mbcs --demos 4000 --pool 4000 --steps 100000 --tag n4000LRa \
  --gate-relabel --features terminal_accel --seeds 0 1
$PY scripts/evidence/score_models.py --task reach_speed --models $D/reach_speed/mbcs-n1000LRa-1000-s{0,1}.pt \
  $D/reach_speed/mbcs-n4000LRt-4000-s{0,1}.pt $D/reach_speed/mbcs-n4000LRa-4000-s{0,1}.pt \
  --out results/score_reach_speed_terminal_accel_4000.md
$PY scripts/evidence/terminal_errors.py --model $D/reach_speed/mbcs-n4000LRa-4000-s0.pt \
  --out results/terminal_errors_reach_speed_terminal_accel_4000.md
$PY scripts/evidence/plan_sensitivity.py --tasks reach_speed --rollouts 2 \
  --model reach_speed=$D/reach_speed/mbcs-n4000LRa-4000-s0.pt \
  --out results/plan_sensitivity_reach_speed_terminal_accel_4000.md
# (tenth session) short of data or of the fit: residuals on training vs unseen plans, the
# gate oracle, the two seeds as one policy; then twice the steps and a wider network
for m in "1000 0 n1000LRa-1000-s0 1000_s0" "4000 0 n4000LRa-4000-s0 4000_s0" \
         "4000 1 n4000LRa-4000-s1 4000_s1"; do
  set -- $m
  $PY scripts/evidence/fit_residual.py --model $D/reach_speed/mbcs-$3.pt --task reach_speed \
    --pool $1 --demos $1 --seed $2 --out results/fit_residual_reach_speed_terminal_accel_$4.md
done
$PY scripts/evidence/fit_residual.py --model $D/obstacle/mbcs-n4000L-relabel-4000-s0.pt \
  --task obstacle --out results/fit_residual_obstacle_4000_s0.md
$PY scripts/evidence/gate_oracle.py --model $D/reach_speed/mbcs-n4000LRa-4000-s0.pt \
  --task reach_speed --pool 4000 --demos 4000 --seed 0 --modes 8 \
  --out results/gate_oracle_reach_speed_terminal_accel_4000.md
$PY scripts/evidence/score_models.py --task reach_speed --models \
  $D/reach_speed/mbcs-n4000LRa-4000-s{0,1}.pt --ensemble --out results/score_reach_speed_ensemble_4000.md
$L --task reach_speed --methods mbcs --demos 4000 --pool 4000 --steps 200000 --tag n4000LRa200k \
  --gate-relabel --features terminal_accel --seeds 0 1
$PY scripts/evidence/score_models.py --task reach_speed --models \
  $D/reach_speed/mbcs-n4000LRa200k-4000-s{0,1}.pt --out results/score_reach_speed_terminal_accel_4000_200k.md
for s in 0 1; do
  $PY scripts/evidence/fit_residual.py --model $D/reach_speed/mbcs-n4000LRa200k-4000-s$s.pt \
    --task reach_speed --seed $s --out results/fit_residual_reach_speed_terminal_accel_4000_200k_s$s.md
done
$L --task reach_speed --methods mbcs --demos 4000 --pool 4000 --steps 100000 --hidden 512 512 \
  --tag n4000LRa512 --gate-relabel --features terminal_accel --seeds 0 1
$PY scripts/evidence/score_models.py --task reach_speed --models \
  $D/reach_speed/mbcs-n4000LRa512-4000-s{0,1}.pt --out results/score_reach_speed_terminal_accel_4000_512.md
for s in 0 1; do
  $PY scripts/evidence/fit_residual.py --model $D/reach_speed/mbcs-n4000LRa512-4000-s$s.pt \
    --task reach_speed --seed $s --out results/fit_residual_reach_speed_terminal_accel_4000_512_s$s.md
done
# how precise a learner must be: the expert's law under action errors, the learners' errors
$PY scripts/evidence/plan_sensitivity.py --rollouts 8 --model reach_point=$D/reach_point/mbcs-n4000L-relabel-4000-s0.pt \
  --model reach_state=$D/reach_state/mbcs-p2000LRf100t-2000-s0.pt \
  --model obstacle=$D/obstacle/mbcs-n4000L-relabel-4000-s0.pt \
  --model obstacle_less=$D/obstacle_less/mbcs-n4000LRt-4000-s0.pt \
  --model reach_speed=$D/reach_speed/mbcs-n4000LRt-4000-s0.pt --out results/plan_sensitivity.md
$PY scripts/evidence/plan_sensitivity.py --tasks reach_speed --rollouts 8 \
  --model reach_speed=$D/reach_speed/mbcs-n1000LRa-1000-s0.pt
$PY scripts/evidence/plan_tracking_probe.py reach_speed 1000 20000
