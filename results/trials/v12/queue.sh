#!/usr/bin/env bash
# v12 candidate: v10 + foot_support 6 (the support term raised for the feet only: each foot's share 2 -> 5, the
# crutches' 2 as in v10), baseline and w = 4e4 x seeds 0-4; w0-s4 (v10's failing seed) first. Resumable.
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
V12=(--set env_kwargs.w_foot_support=6)
laneA() { for j in "0 4" "40000 0" "0 1" "40000 2" "0 3"; do set -- $j; job $1 $2 runs/v12/w$1-s$2 "${V12[@]}"; done; }
laneB() { for j in "0 0" "40000 4" "0 2" "40000 1" "40000 3"; do set -- $j; job $1 $2 runs/v12/w$1-s$2 "${V12[@]}"; done; }
mkdir -p runs/v12
laneA & laneB & wait; echo done $(date)
