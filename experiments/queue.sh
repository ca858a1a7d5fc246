#!/usr/bin/env bash
# Train, choose and evaluate a trial version of the `gait` preset, baseline and w = 4e4 x seeds 0-4, two runs at
# a time (one per core). Resumable: a run with selection.json is skipped, one with checkpoints resumed; a file
# runs/PAUSE holds the next run back. Usage: bash results/trials/queue.sh v12|...|v26|gait_frontal|gf-... [SEEDS]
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
#   v23: v20 on frontal joint axes that cannot turn a foot about the vertical (results/trials/v23/axes.py: the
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
#   gait_frontal: the adopted preset itself (= v26), each policy chosen on 10 validation episodes instead of 5, ties
#        broken by the neighbouring checkpoints (selection_rule steadiest; docs/paper.md, "Choosing the policy")
#   gf-sagittal, gf-no-sway, gf-no-foot-support, gf-threshold-3mm: the ablation of gait_frontal
#        (w = 4e4; gf-sagittal also the baseline), one addition over gait left out each: the frontal-plane joints (and the
#        sway), the 3 cm sway, the feet's support term
#        (foot_support 6), eq. 17's 1.6 mm threshold (gait's 3 mm); v25 is gait_frontal with 0.26 m steps
#   v25-no-level-axes, v25-no-slip-45: the ablation of v25's additions over v19 (w = 4e4 only), one left out each
#        (v24 is v25 without the compliant ankles)
set -uo pipefail
cd "$(dirname "$0")/../.."
X=.venv/bin/exocrutch
case "${1:-}" in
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
       X=".venv/bin/python results/trials/v23/axes.py" ;;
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
  *) echo "usage: bash results/trials/queue.sh v12|...|v26|gait_frontal|gf-... [SEEDS] (got '${1:-}')" >&2; exit 2 ;;
esac
V=$1
job() { w=$1; s=$2; d=runs/$V/w$w-s$s
  [ -f $d/selection.json ] && return 0
  while [ -f runs/PAUSE ]; do sleep 10; done
  if [ ! -f $d/policy.pt ]; then
    if ls $d/checkpoints/ckpt_*.pt > /dev/null 2>&1; then $X train --resume $d >> $d.log 2>&1
    else rm -rf $d; $X train --preset ${PRESET:-gait} --w-crutch $w --seed $s --run-dir $d --set progress_bar=false \
           ${SET[@]+"${SET[@]}"} > $d.log 2>&1; fi
  fi
  $X select $d ${SELECT[@]+"${SELECT[@]}"} > runs/$V/sel-w$w-s$s.log 2>&1 && $X evaluate $d > runs/$V/eval-w$w-s$s.log 2>&1
  echo "$(date +%T) finished $d rc=$?"; }
SEEDS=${2:-0 1 2 3 4}
lane() { w=$1; for s in $SEEDS; do job $w $s; done; }
mkdir -p runs/$V
for w in ${WEIGHTS:-0 40000}; do lane $w & done; wait; echo done $(date)
