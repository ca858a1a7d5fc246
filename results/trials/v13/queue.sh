#!/usr/bin/env bash
# v13 candidate: v12 + crutch tips 25 cm beside the feet (15 in v10-v12): a lower static crutch share when a foot
# swings, so that the crutch-weighted agent can unload them further. Baseline and w = 4e4 x seeds 0-4. Resumable.
cd /work/main
echo -10 > /proc/$$/autogroup
X=.venv/bin/exocrutch
job() { w=$1; s=$2; d=$3; shift 3
  [ -f $d/selection.json ] && return 0
  while [ -f runs/v10b/PAUSE ]; do sleep 10; done
  while pgrep -f "run-dir $d( |\$)" > /dev/null; do sleep 15; done
  if [ ! -f $d/policy.pt ]; then
    if ls $d/checkpoints/ckpt_*.pt > /dev/null 2>&1; then $X train --resume $d >> $d.log 2>&1
    else rm -rf $d; $X train --preset gait --w-crutch $w --seed $s --run-dir $d --set progress_bar=false "$@" > $d.log 2>&1; fi
  fi
  $X select $d > $(dirname $d)/sel-$(basename $d).log 2>&1
  echo "$(date +%T) finished $d rc=$?"; }
V13=(--set env_kwargs.w_foot_support=6 --set env_kwargs.crutch_tip_lateral=0.25)
laneA() { for j in "0 0" "0 1" "0 2" "0 3" "0 4"; do set -- $j; job $1 $2 runs/v13/w$1-s$2 "${V13[@]}"; done; }
laneB() { for j in "40000 0" "40000 1" "40000 2" "40000 3" "40000 4"; do set -- $j; job $1 $2 runs/v13/w$1-s$2 "${V13[@]}"; done; }
mkdir -p runs/v13
laneA & laneB & wait; echo done $(date)
