#!/usr/bin/env bash
# The main job on the default config, small but real (README, "Set-up": the times measured):
#  1. install what exocrutch needs into .venv (not the test extras: scripts/install.sh --test);
#  2. build the model, simulate quiet standing, write out/model.xml and out/model.png;
#  3. a miniature study, `sweep`'s defaults: the baseline and the paper's agent 1 (w = 4e4), seed 0, the
#     gait_frontal preset, here 100 PPO iterations (200k steps; TensorBoard logs in each run's tb/) and each policy
#     chosen by `select` on 2 validation episodes per checkpoint; then Table V, Fig. 4, the gait strip and the HTML
#     report under out/study/, and a video of agent 1 (up to 10 s) with its loads, out/study/play.mp4.
# Rendering is headless: the OpenGL backend is picked when rendering starts (EGL, else OSMesa), or MUJOCO_GL.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install.sh
x=.venv/bin/exocrutch
step() { echo "[main ${SECONDS}s] $*"; }
step "model"; $x model --out out/model.xml --image out/model.png
step "sweep"; $x sweep out/study --set total_iterations=100 --set validation_episodes=2
step "report"; $x report out/study --episodes 2
step "play"; $x play out/study --video out/study/play.mp4 --seconds 10
step "done"
echo "open out/study/report.html; play out/study/play.mp4; tensorboard --logdir out/study"
echo "the command line: .venv/bin/exocrutch --help (or 'source .venv/bin/activate' to have exocrutch on PATH)"
