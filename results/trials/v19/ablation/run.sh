#!/usr/bin/env bash
# gait_frontal ablation, agent 1 seed 0, one addition left out at a time; each run's small files were copied to
# results/trials/v19/ablation/<name>/. Usage: bash results/trials/v19/ablation/run.sh
cd "$(dirname "$0")/../../../.." && mkdir -p runs/v19abl
X=.venv/bin/exocrutch
abl() { n=$1; shift; d=runs/v19abl/$n
  $X train --preset gait_frontal --w-crutch 40000 --seed 0 --run-dir $d --set progress_bar=false "$@" > $d.log 2>&1
  $X select $d > $d.sel.log 2>&1 && $X evaluate $d > $d.eval.log 2>&1; echo "$(date +%T) finished $d"; }
abl no_sway --set env_kwargs.lateral_sway=0 &
abl feet_behind --set env_kwargs.foot_shift=-0.06 &
wait
