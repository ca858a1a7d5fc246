#!/usr/bin/env bash
# Train, choose and evaluate the runs of one preset, trial version or ablation: every weight in WEIGHTS x every
# seed in SEEDS, one lane per weight (two weights = two runs at a time, one per core). Each run is
#   exocrutch train --preset P --w-crutch W --seed S --run-dir runs/NAME/wW-sS --set progress_bar=false [--set ...]
#   exocrutch select runs/NAME/wW-sS [--episodes N --rule R]; exocrutch evaluate runs/NAME/wW-sS
# Resumable: a run with selection.json is skipped, one with checkpoints resumed; a file runs/PAUSE holds the next
# run back. Logs: runs/NAME/wW-sS.log, runs/NAME/sel-*.log, runs/NAME/eval-*.log. Then experiments/collect.sh.
#
# Usage: experiments/queue.sh NAME [SEEDS]      (SEEDS: "0 1 2 3 4" unless the NAME says otherwise)
#        WEIGHTS="0 40000" experiments/queue.sh NAME [SEEDS]   (override the NAME's weights)
#        experiments/queue.sh --help | --list
# The presets (results/<folder> they made; docs/presets.md):
#   paper: the paper's preset at its budget, 8000 iterations, seed 0 (results/paper_budget)
#   paper-pd, paper-pd-cwalk100: its ablations, 1000 iterations, baseline, seed 0: the PD action; and c_walk 100
#   tuned: the tuned preset's reduced study, 900 iterations, w = 0, 2e4, 4e4, seeds 0-2 (superseded; docs/history.md)
#   gait: Table IV on the gait preset (v10), every weight, seeds 0-4 (results/gait)
#   gait-async: gait with async_update, baseline, seed 0 (superseded; docs/history.md)
#   gait-no-imitation, gait-no-end-effector, gait-no-support, gait-no-foot-slip, gait-no-rsi, gait-no-clock,
#   gait-no-tripod, gait-leg-residual-0.3: the ablation of gait, baseline, seed 0, 3 validation episodes (the
#        committed one, results/gait/ablation until commit 5b1541b, ran on v7)
#   gait_frontal: the main preset, baseline and w = 4e4, each policy chosen on 10 validation episodes, ties broken
#        by the neighbouring checkpoints (results/gait_frontal; docs/gait_analysis.md, "Choosing the policy")
#   gait_robust: a robust controller's first recipe (issue 30; pilot A of docs/robustness.md, "Training a robust
#        controller: the pilots", which found it buys no survival): each gait_frontal policy of
#        results/gait_frontal/runs (same weight and seed) trained on 200 iterations more in the gait_robust world
#        (init_policy; learning rate 1e-4), a checkpoint every 20 iterations, chosen as gait_frontal
#   gait_command: walking as a user walks (issue 31, docs/command.md): gait_frontal with a commanded speed,
#        starts from standing and stops; baseline and w = 4e4, seeds 0-2, chosen as gait_frontal
#   gait_population: one controller for many users (issue 29, docs/users.md): gait_frontal on a training user of
#        the "clinic" population per episode, stature and mass observed; baseline and w = 4e4, seeds 0-2, chosen as
#        gait_frontal but on 5 validation episodes (its validation and evaluation episodes are training users; the
#        held-out users: exocrutch users)
#   gf-sagittal, gf-no-sway, gf-no-foot-support, gf-threshold-3mm: the ablation of gait_frontal
#        (w = 4e4; gf-sagittal also the baseline), one addition over gait left out each: the frontal-plane joints (and the
#        sway), the 3 cm sway, the feet's support term
#        (foot_support 6), eq. 17's 1.6 mm threshold (gait's 3 mm) (results/gait_frontal/ablation)
# The trial versions of gait (docs/history.md; their folders left the tree, docs/history.md says where git keeps them):
#   v12: v10 + foot_support 6 (the support term raised for the feet only: each foot's share 2 -> 5, the
#        crutches' 2 as in v10)
#   v13: v12 + crutch tips 25 cm beside the feet (15 in v10-v12); stopped after seeds 0-1
#   v14: v12 + eq. 17's contact threshold 3 mm -> 1.6 mm (75 N -> 39 N, 10 % -> 5 % body weight): at 3 mm the
#        crutch-weighted agents hold the planted crutch just above it (median 3.9 mm) while the other swings
#   v15: v14 on the model with the frontal-plane joints (hip ab/adduction, ankle inversion, shoulder abduction),
#        the reference swaying the pelvis 5 cm over the stance foot in each foot's swing, the frontal residuals
#        0.02 rad per unit action (pd_frontal_action_scale; 0.1 rad, the legs' scale: no learning in 190 iterations)
#   v16: v15 with the feet's mean place under the pelvis (foot_shift -0.06 -> 0): with the sway, the static least
#        crutch load in the feet's swings falls from 16.0 to 8.7 % of body weight
#   v17: v16 with the foot-slip weight 30 -> 60 (v16's agent 1 failed the verdict on foot slip alone, 1.2 cm/step,
#        its loaded feet sliding sideways 5x as far as on the sagittal model); stopped at iteration 350, still falling
#   v18: v16 with a 3 cm sway (lateral_sway 0.05 -> 0.03): less sideways motion of the loaded feet; the static
#        least crutch load in the feet's swings 12.9 % of body weight (8.8 at 5 cm)
#   v19: v18 with 0.26 m reference steps (step_length 0.24 -> 0.26; period 1.92 -> 2.08 s): v18's agent 1 walked
#        on 0.197 m steps, just under the verdict's 0.20 m
#   v20: v19 with the foot-slip weight 30 -> 45: v19's two failures are foot slip alone (1.00 and 1.22-1.25 cm/step);
#        the frontal model's loaded feet slide back and forth sideways (benchmarks/foot_slide.py)
#   v21: v20 with the frontal residual 0.02 -> 0.04 rad per unit action (pd_frontal_action_scale): v19's failing
#        agent holds its hip ab/adduction actions at the +-1 limit in 13-25 % of the steps; stopped at iteration
#        142-147, the episodes still 200-290 steps long (v20's at iteration 135: 290-570)
#   v22: v20 trained 600 iterations instead of 500 (1.23 M steps): v20's validation slip was still falling at
#        iteration 500 (w0-s1 1.40 -> 1.19 from iteration 250, w0-s0 1.29 -> 0.89)
#   v23: v20 on frontal joint axes that cannot turn a foot about the vertical (experiments/v23_axes.py: the
#        ankle's pitch before its inversion, the hip ab/adduction axis horizontal in the reference pose): the
#        frontal policies' loaded feet are twisted 3x as hard as the sagittal ones' (|Mz| median 29-45 vs 4-13 N m)
#   v24: v23 with the model option instead of the wrapper (ModelConfig.frontal_axes="level"): the same joints and
#        axes, but the body named foot_r is the foot (v23's wrapper left that name on the massless link between
#        the ankle's two joints), so the reference also solves the inversion and the policy observes the foot
#   v25: v24 with compliant ankle inversion servos (300 N m/rad, 15 N m s/rad instead of the legs' 1000 and 50):
#        evaluated with them, unchanged trained policies slide 0.1-0.3 cm/step less (v24 agent 1 seed 0:
#        0.95 -> 0.81; v19's failing agent 1 of seed 2: 1.23 -> 0.96, and it then passes the verdict)
#   v26: v25 with 0.28 m reference steps (step_length 0.26 -> 0.28; period 2.08 -> 2.24 s): v25's feet no longer
#        slip past the limit (0.60-0.81 cm/step); its one failure is a baseline step of 0.199 m, under the 0.20 floor
#   v25-no-level-axes, v25-no-slip-45: the ablation of v25's additions over v19 (w = 4e4 only), one left out each
#        (v24 is v25 without the compliant ankles)

#   v19-no-sway, v19-feet-behind: the ablation of v19 (w = 4e4, seed 0): no sway; the feet 6 cm behind (gait's)
set -uo pipefail
cd "$(dirname "$0")/.."
X=.venv/bin/exocrutch
case "${1:-}" in
  -h|--help) sed -n '2,/^set -uo/p' "$0" | sed '$d' | sed 's/^# \{0,1\}//'; exit 0 ;;
  --list) sed -n 's/^  \([a-z][a-z0-9_.-]*\)) .*/\1/p' "$0"; exit 0 ;;
  paper) SET=(--set keep_checkpoints=80); PRESET=paper; SEEDS=${2:-0} ;;
  paper-pd) SET=(--set total_iterations=1000 --set keep_checkpoints=10 --set env_kwargs.action_mode=pd)
       PRESET=paper; WEIGHTS=${WEIGHTS:-0}; SEEDS=${2:-0} ;;
  paper-pd-cwalk100) SET=(--set total_iterations=1000 --set keep_checkpoints=10 --set env_kwargs.action_mode=pd
            --set env_kwargs.c_walk=100); PRESET=paper; WEIGHTS=${WEIGHTS:-0}; SEEDS=${2:-0} ;;
  tuned) SET=(--set total_iterations=900); PRESET=tuned; WEIGHTS=${WEIGHTS:-0 20000 40000}; SEEDS=${2:-0 1 2}
       SELECT=(--skip) ;;   # the tuned runs keep no checkpoints to choose from: policy.pt is the last iterate
  gait) SET=(); PRESET=gait; WEIGHTS=${WEIGHTS:-0 10000 20000 30000 40000} ;;
  gait-async) SET=(--set async_update=true); PRESET=gait; WEIGHTS=${WEIGHTS:-0}; SEEDS=${2:-0} ;;
  gait-no-imitation) SET=(--set env_kwargs.w_imitation=0) ;;&
  gait-no-end-effector) SET=(--set env_kwargs.w_end_effector=0) ;;&
  gait-no-support) SET=(--set env_kwargs.w_support=0) ;;&
  gait-no-foot-slip) SET=(--set env_kwargs.w_foot_slip=0) ;;&
  gait-no-rsi) SET=(--set env_kwargs.reference_state_init=false) ;;&
  gait-no-clock) SET=(--set env_kwargs.gait_clock=false) ;;&
  gait-no-tripod) SET=(--set env_kwargs.crutch_tip_lateral=null) ;;&
  gait-leg-residual-0.3) SET=(--set env_kwargs.pd_leg_action_scale=null) ;;&
  gait-no-*|gait-leg-*) PRESET=gait; WEIGHTS=${WEIGHTS:-0}; SEEDS=${2:-0}; SELECT=(--episodes 3)
       SET+=(--set total_iterations=500) ;;
  v19-no-sway) SET=(--set env_kwargs.w_foot_support=6 --set env_kwargs.crutch_contact_threshold=0.0016
            --set env_kwargs.frontal_plane=true --set env_kwargs.lateral_sway=0.03 --set env_kwargs.foot_shift=0
            --set env_kwargs.step_length=0.26
            --set env_kwargs.lateral_sway=0); WEIGHTS=${WEIGHTS:-40000}; SEEDS=${2:-0} ;;
  v19-feet-behind) SET=(--set env_kwargs.w_foot_support=6 --set env_kwargs.crutch_contact_threshold=0.0016
            --set env_kwargs.frontal_plane=true --set env_kwargs.lateral_sway=0.03 --set env_kwargs.foot_shift=0
            --set env_kwargs.step_length=0.26
            --set env_kwargs.foot_shift=-0.06); WEIGHTS=${WEIGHTS:-40000}; SEEDS=${2:-0} ;;
  v12) SET=(--set env_kwargs.w_foot_support=6) ;;
  v13) SET=(--set env_kwargs.w_foot_support=6 --set env_kwargs.crutch_tip_lateral=0.25) ;;
  v14) SET=(--set env_kwargs.w_foot_support=6 --set env_kwargs.crutch_contact_threshold=0.0016) ;;
  v15) SET=(--set env_kwargs.w_foot_support=6 --set env_kwargs.crutch_contact_threshold=0.0016
            --set env_kwargs.frontal_plane=true --set env_kwargs.lateral_sway=0.05) ;;
  v16) SET=(--set env_kwargs.w_foot_support=6 --set env_kwargs.crutch_contact_threshold=0.0016
            --set env_kwargs.frontal_plane=true --set env_kwargs.lateral_sway=0.05 --set env_kwargs.foot_shift=0) ;;
  v17) SET=(--set env_kwargs.w_foot_support=6 --set env_kwargs.crutch_contact_threshold=0.0016
            --set env_kwargs.frontal_plane=true --set env_kwargs.lateral_sway=0.05 --set env_kwargs.foot_shift=0
            --set env_kwargs.w_foot_slip=60) ;;
  v18) SET=(--set env_kwargs.w_foot_support=6 --set env_kwargs.crutch_contact_threshold=0.0016
            --set env_kwargs.frontal_plane=true --set env_kwargs.lateral_sway=0.03 --set env_kwargs.foot_shift=0) ;;
  v19) SET=(--set env_kwargs.w_foot_support=6 --set env_kwargs.crutch_contact_threshold=0.0016
            --set env_kwargs.frontal_plane=true --set env_kwargs.lateral_sway=0.03 --set env_kwargs.foot_shift=0
            --set env_kwargs.step_length=0.26) ;;
  v20) SET=(--set env_kwargs.w_foot_support=6 --set env_kwargs.crutch_contact_threshold=0.0016
            --set env_kwargs.frontal_plane=true --set env_kwargs.lateral_sway=0.03 --set env_kwargs.foot_shift=0
            --set env_kwargs.step_length=0.26 --set env_kwargs.w_foot_slip=45) ;;
  v21) SET=(--set env_kwargs.w_foot_support=6 --set env_kwargs.crutch_contact_threshold=0.0016
            --set env_kwargs.frontal_plane=true --set env_kwargs.lateral_sway=0.03 --set env_kwargs.foot_shift=0
            --set env_kwargs.step_length=0.26 --set env_kwargs.w_foot_slip=45 --set env_kwargs.pd_frontal_action_scale=0.04) ;;
  v22) SET=(--set env_kwargs.w_foot_support=6 --set env_kwargs.crutch_contact_threshold=0.0016
            --set env_kwargs.frontal_plane=true --set env_kwargs.lateral_sway=0.03 --set env_kwargs.foot_shift=0
            --set env_kwargs.step_length=0.26 --set env_kwargs.w_foot_slip=45 --set total_iterations=600) ;;
  v23) SET=(--set env_kwargs.w_foot_support=6 --set env_kwargs.crutch_contact_threshold=0.0016
            --set env_kwargs.frontal_plane=true --set env_kwargs.lateral_sway=0.03 --set env_kwargs.foot_shift=0
            --set env_kwargs.step_length=0.26 --set env_kwargs.w_foot_slip=45)
       X=".venv/bin/python experiments/v23_axes.py" ;;
  v24) SET=(--set env_kwargs.w_foot_support=6 --set env_kwargs.crutch_contact_threshold=0.0016
            --set env_kwargs.frontal_plane=true --set env_kwargs.lateral_sway=0.03 --set env_kwargs.foot_shift=0
            --set env_kwargs.step_length=0.26 --set env_kwargs.w_foot_slip=45 --set env_kwargs.frontal_axes=level) ;;
  v25) SET=(--set env_kwargs.w_foot_support=6 --set env_kwargs.crutch_contact_threshold=0.0016
            --set env_kwargs.frontal_plane=true --set env_kwargs.lateral_sway=0.03 --set env_kwargs.foot_shift=0
            --set env_kwargs.step_length=0.26 --set env_kwargs.w_foot_slip=45 --set env_kwargs.frontal_axes=level
            --set env_kwargs.pd_ankle_inversion_stiffness=300 --set env_kwargs.pd_ankle_inversion_damping=15) ;;
  v26) SET=(--set env_kwargs.w_foot_support=6 --set env_kwargs.crutch_contact_threshold=0.0016
            --set env_kwargs.frontal_plane=true --set env_kwargs.lateral_sway=0.03 --set env_kwargs.foot_shift=0
            --set env_kwargs.step_length=0.28 --set env_kwargs.w_foot_slip=45 --set env_kwargs.frontal_axes=level
            --set env_kwargs.pd_ankle_inversion_stiffness=300 --set env_kwargs.pd_ankle_inversion_damping=15) ;;
  v25-no-level-axes) SET=(--set env_kwargs.w_foot_support=6 --set env_kwargs.crutch_contact_threshold=0.0016
            --set env_kwargs.frontal_plane=true --set env_kwargs.lateral_sway=0.03 --set env_kwargs.foot_shift=0
            --set env_kwargs.step_length=0.26 --set env_kwargs.w_foot_slip=45
            --set env_kwargs.pd_ankle_inversion_stiffness=300 --set env_kwargs.pd_ankle_inversion_damping=15)
       WEIGHTS=40000 ;;
  v25-no-slip-45) SET=(--set env_kwargs.w_foot_support=6 --set env_kwargs.crutch_contact_threshold=0.0016
            --set env_kwargs.frontal_plane=true --set env_kwargs.lateral_sway=0.03 --set env_kwargs.foot_shift=0
            --set env_kwargs.step_length=0.26 --set env_kwargs.frontal_axes=level
            --set env_kwargs.pd_ankle_inversion_stiffness=300 --set env_kwargs.pd_ankle_inversion_damping=15)
       WEIGHTS=40000 ;;
  gait_frontal) SET=(); PRESET=gait_frontal; SELECT=(--episodes 10 --rule steadiest) ;;
  gf-sagittal) SET=(--set env_kwargs.frontal_plane=false --set env_kwargs.lateral_sway=0
            --set env_kwargs.frontal_axes=urdf); PRESET=gait_frontal
       WEIGHTS=${WEIGHTS:-40000} ;;   # WEIGHTS="0 40000": the baseline too
  gf-no-sway) SET=(--set env_kwargs.lateral_sway=0); PRESET=gait_frontal; WEIGHTS=40000 ;;
  gf-no-foot-support) SET=(--set env_kwargs.w_foot_support=0); PRESET=gait_frontal; WEIGHTS=40000 ;;
  gf-threshold-3mm) SET=(--set env_kwargs.crutch_contact_threshold=0.003); PRESET=gait_frontal; WEIGHTS=40000 ;;
  gait_robust) SET=(--set learning_rate=0.0001 --set total_iterations=200 --set checkpoint_every=20)
       PRESET=gait_robust; SELECT=(--episodes 10 --rule steadiest); INIT=results/gait_frontal/runs ;;
  gait_population) SET=(); PRESET=gait_population; SELECT=(--episodes 5 --rule steadiest); SEEDS=${2:-0 1 2} ;;
  gait_command) SET=(); PRESET=gait_command; SELECT=(--episodes 10 --rule steadiest); SEEDS=${2:-0 1 2} ;;
  *) echo "error: unknown NAME '${1:-}'; one of: $(sed -n 's/^  \([a-z][a-z0-9_.-]*\)) .*/\1/p' "$0" | tr '\n' ' ')(experiments/queue.sh --help)" >&2
     exit 2 ;;
esac
V=$1
job() { w=$1; s=$2; d=runs/$V/w$w-s$s
  [ -f $d/selection.json ] && return 0
  while [ -f runs/PAUSE ]; do sleep 10; done
  if [ ! -f $d/policy.pt ]; then
    if ls $d/checkpoints/ckpt_*.pt > /dev/null 2>&1; then $X train --resume $d >> $d.log 2>&1
    else rm -rf $d; $X train --preset ${PRESET:-gait} --w-crutch $w --seed $s --run-dir $d --set progress_bar=false \
           ${SET[@]+"${SET[@]}"} ${INIT:+--set init_policy=$INIT/w$w-s$s/policy.pt} > $d.log 2>&1; fi
  fi
  if [ "${SELECT[*]-}" = --skip ]; then $X evaluate $d > runs/$V/eval-w$w-s$s.log 2>&1
  else $X select $d ${SELECT[@]+"${SELECT[@]}"} > runs/$V/sel-w$w-s$s.log 2>&1 && $X evaluate $d > runs/$V/eval-w$w-s$s.log 2>&1; fi
  echo "$(date +%T) finished $d rc=$?"; }
SEEDS=${SEEDS:-${2:-0 1 2 3 4}}
lane() { w=$1; for s in $SEEDS; do job $w $s; done; }
mkdir -p runs/$V
for w in ${WEIGHTS:-0 40000}; do lane $w & done; wait; echo done $(date)
