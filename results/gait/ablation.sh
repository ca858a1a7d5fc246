#!/usr/bin/env bash
# Ablation of the `gait` preset (issue 10): the baseline (w = 0), seed 0, 500 iterations, trained once without
# each addition the preset keeps; each run's policy is chosen by `exocrutch select` (3 validation episodes) and
# evaluated on the same 5 episodes as results/gait (reset seeds 10000-10004). Usage: bash results/gait/ablation.sh NAME...  (no NAME: all, two at a time, one per core)
#   then: bash results/gait/ablation.sh --collect
set -euo pipefail
cd "$(dirname "$0")/../.."
x=.venv/bin/exocrutch
S=runs/ablation
OUT=results/gait/ablation
declare -A SET=(
  [no-imitation]="env_kwargs.w_imitation=0"
  [no-end-effector]="env_kwargs.w_end_effector=0"
  [no-support]="env_kwargs.w_support=0"
  [no-foot-slip]="env_kwargs.w_foot_slip=0"
  [no-rsi]="env_kwargs.reference_state_init=false"
  [no-clock]="env_kwargs.gait_clock=false"
  [no-tripod]="env_kwargs.crutch_tip_lateral=null"
  [leg-residual-0.3]="env_kwargs.pd_leg_action_scale=null"
)
ORDER=(no-imitation no-end-effector no-support no-foot-slip no-rsi no-clock no-tripod leg-residual-0.3)
train() {
  mkdir -p "$S"
  $x train --preset gait --w-crutch 0 --seed 0 --run-dir "$S/$1" --set progress_bar=false \
    --set total_iterations=500 --set "${SET[$1]}" > "$S/$1.log" 2>&1
}
if [ "${1:-}" = --collect ]; then
  mkdir -p "$OUT"
  for r in "$S"/*/; do
    n=$(basename "$r"); [ -f "$r/policy.pt" ] || continue
    [ -f "$r/selection.json" ] || $x select "$r"
    $x evaluate "$r"
    mkdir -p "$OUT/$n"
    $x export "$r" --onnx "$OUT/$n/policy.onnx"
    cp "$r"/config.yaml "$r"/progress.csv "$r"/evaluation.json "$r"/policy.pt "$r"/selection.json \
      "$r"/gait_checks.csv "$OUT/$n/"
  done
  exit 0
fi
names=("$@"); [ ${#names[@]} -gt 0 ] || names=("${ORDER[@]}")
for n in "${names[@]}"; do [ -n "${SET[$n]:-}" ] || { echo "unknown ablation $n; one of ${ORDER[*]}" >&2; exit 2; }; done
export -f train; export x S
for n in "${names[@]}"; do echo "$n"; done | SETS="$(declare -p SET)" xargs -P 2 -I{} bash -c 'eval "$SETS"; train {}'
