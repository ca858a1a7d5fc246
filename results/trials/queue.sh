#!/usr/bin/env bash
# Train, choose and evaluate a trial version of the `gait` preset, baseline and w = 4e4 x seeds 0-4, two runs at
# a time (one per core). Resumable: a run with selection.json is skipped, one with checkpoints resumed; a file
# runs/PAUSE holds the next run back. Usage: bash results/trials/queue.sh v12|v13|v14|v15
#   v12: v10 + foot_support 6 (the support term raised for the feet only: each foot's share 2 -> 5, the
#        crutches' 2 as in v10)
#   v13: v12 + crutch tips 25 cm beside the feet (15 in v10-v12); stopped after seeds 0-1
#   v14: v12 + eq. 17's contact threshold 3 mm -> 1.6 mm (75 N -> 39 N, 10 % -> 5 % body weight): at 3 mm the
#        crutch-weighted agents hold the planted crutch just above it (median 3.9 mm) while the other swings
#   v15: v14 on the model with the frontal-plane joints (hip ab/adduction, ankle inversion, shoulder abduction),
#        the reference swaying the pelvis 5 cm over the stance foot in each foot's swing, the frontal residuals
#        0.02 rad per unit action (pd_frontal_action_scale; 0.1 rad, the legs' scale: no learning in 190 iterations)
set -uo pipefail
cd "$(dirname "$0")/../.."
X=.venv/bin/exocrutch
case "${1:-}" in
  v12) SET=(--set env_kwargs.w_foot_support=6) ;;
  v13) SET=(--set env_kwargs.w_foot_support=6 --set env_kwargs.crutch_tip_lateral=0.25) ;;
  v14) SET=(--set env_kwargs.w_foot_support=6 --set env_kwargs.crutch_contact_threshold=0.0016) ;;
  v15) SET=(--set env_kwargs.w_foot_support=6 --set env_kwargs.crutch_contact_threshold=0.0016
            --set env_kwargs.frontal_plane=true --set env_kwargs.lateral_sway=0.05) ;;
  *) echo "usage: bash results/trials/queue.sh v12|v13|v14|v15 (got '${1:-}')" >&2; exit 2 ;;
esac
V=$1
job() { w=$1; s=$2; d=runs/$V/w$w-s$s
  [ -f $d/selection.json ] && return 0
  while [ -f runs/PAUSE ]; do sleep 10; done
  if [ ! -f $d/policy.pt ]; then
    if ls $d/checkpoints/ckpt_*.pt > /dev/null 2>&1; then $X train --resume $d >> $d.log 2>&1
    else rm -rf $d; $X train --preset gait --w-crutch $w --seed $s --run-dir $d --set progress_bar=false \
           "${SET[@]}" > $d.log 2>&1; fi
  fi
  $X select $d > runs/$V/sel-w$w-s$s.log 2>&1 && $X evaluate $d > runs/$V/eval-w$w-s$s.log 2>&1
  echo "$(date +%T) finished $d rc=$?"; }
lane() { w=$1; for s in 0 1 2 3 4; do job $w $s; done; }
mkdir -p runs/$V
lane 0 & lane 40000 & wait; echo done $(date)
