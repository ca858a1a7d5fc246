#!/usr/bin/env bash
# The main job on the default config, small but real (a few minutes on 2 cores):
#  1. install into .venv;
#  2. build the model, simulate quiet standing, write out/model.xml and out/model.png;
#  3. a miniature study: the baseline and the paper's agent 1 (w = 4e4), one seed each, 100 PPO iterations of
#     the gait_frontal preset (200k steps; TensorBoard logs in each run's tb/), then Table V, Fig. 4, the gait strip
#     and the HTML report under out/study/, and a video of agent 1 (up to 10 s) with its loads, out/study/play.mp4.
# Rendering is headless: the OpenGL backend is picked when rendering starts (EGL, else OSMesa), or MUJOCO_GL.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install.sh
x=.venv/bin/exocrutch
$x model --out out/model.xml --image out/model.png
$x sweep out/study --preset gait_frontal --weights 0,40000 --seeds 0 --set total_iterations=100
$x report out/study --episodes 2
$x play out/study --video out/study/play.mp4 --seconds 10
echo "open out/study/report.html; play out/study/play.mp4; tensorboard --logdir out/study"
echo "the command line: .venv/bin/exocrutch --help (or 'source .venv/bin/activate' to have exocrutch on PATH)"
