#!/usr/bin/env bash
# Collect the trained runs of one folder into a results folder: every result folder's COMMANDS.md uses this.
#
# Usage: experiments/collect.sh [options] RUNS_DIR OUT
#   RUNS_DIR  a folder of run folders wW-sS (as experiments/queue.sh or exocrutch sweep make them)
#   OUT       the results folder to fill (results/NAME)
# Options:
#   --render RUN      the run rendered for Fig. 5 (gait strip, video, footfall, gait cycle); default w0-s0
#   --video-seconds S keep the first S seconds of the rendered video (default 8; 0 keeps the whole episode)
#   --no-select       evaluate each run's policy.pt as it is (runs that kept no checkpoints to choose from)
#   --small           ablation runs: per run only its small files (config, progress, validation checks,
#                     selection, evaluation) and its ONNX policy, no table, figures or report; one run goes
#                     into OUT itself, several into OUT/<run>
#   -h, --help        this text
#
# What it does, in order: a run stopped with Ctrl-C gets its policy at the last checkpoint (exocrutch train
# --resume); writes RUNS_DIR/sweep.json (the runs found); chooses each run's policy by the gait verdict on its
# validation episodes unless it has selection.json (exocrutch select: reset seeds from 20000, the run's
# validation_episodes and selection_rule); evaluates it on 5 other episodes (exocrutch evaluate: Table V's metrics
# and the gait analysis, reset seeds 10000-10004); makes Table V, Fig. 4 and the training figures, the gait
# pictures and the HTML report (exocrutch table, plot, render, report); exports each policy to ONNX and copies
# the small artifacts into OUT. Per run OUT/runs/wW-sS/ gets policy.pt (what evaluate, play and render load),
# policy.onnx, config.yaml, meta.json, progress.csv, evaluation.json and, where chosen, selection.json and
# gait_checks.csv. Checkpoints stay in RUNS_DIR (results/README.md, "Size budget").
set -euo pipefail
usage() { sed -n '2,/^set -euo/p' "$0" | sed '$d' | sed 's/^# \{0,1\}//'; }
RENDER=w0-s0; VIDEO_S=8; SELECT=1; SMALL=0; ARGS=()
while [ $# -gt 0 ]; do
  case "$1" in
    -h|--help) usage; exit 0 ;;
    --render) RENDER=${2:?--render needs a run name}; shift 2 ;;
    --video-seconds) VIDEO_S=${2:?--video-seconds needs a number}; shift 2 ;;
    --no-select) SELECT=0; shift ;;
    --small) SMALL=1; shift ;;
    -*) echo "error: unknown option '$1'; allowed: --render RUN, --video-seconds S, --no-select, --small, --help" >&2
        exit 2 ;;
    *) ARGS+=("$1"); shift ;;
  esac
done
[ ${#ARGS[@]} -eq 2 ] || { echo "error: expected RUNS_DIR OUT, got ${#ARGS[@]} argument(s) (experiments/collect.sh --help)" >&2; exit 2; }
cd "$(dirname "$0")/.."
S=${ARGS[0]}; OUT=${ARGS[1]}
[ -d "$S" ] || { echo "error: RUNS_DIR '$S' is not a folder" >&2; exit 2; }
x=.venv/bin/exocrutch
RUNS=(); for r in "$S"/w*-s* "$S"/*/; do r=${r%/}; [ -f "$r/config.yaml" ] && RUNS+=("$r"); done
[ ${#RUNS[@]} -gt 0 ] || { echo "error: no run folder (with config.yaml) in '$S'" >&2; exit 2; }
readarray -t RUNS < <(printf '%s\n' "${RUNS[@]}" | sort -u)
for r in "${RUNS[@]}"; do  # a run stopped with Ctrl-C: its policy at the last checkpoint
  [ -f "$r/policy.pt" ] && continue
  last=$(ls "$r"/checkpoints/ckpt_*.pt | tail -1 | sed 's/.*ckpt_0*\([0-9]*\)\.pt/\1/')
  $x train --resume "$r" --set total_iterations="$last"
done
if [ $SELECT = 1 ]; then for r in "${RUNS[@]}"; do [ -f "$r/selection.json" ] || $x select "$r"; done; fi
$x evaluate "${RUNS[@]}"
mkdir -p "$OUT"
copy_run() {  # $1 run folder, $2 its folder under OUT, then the files to copy when present
  local r=$1 to=$2; shift 2; mkdir -p "$to"
  $x export "$r" --onnx "$to/policy.onnx"
  for f in "$@"; do [ -f "$r/$f" ] && cp "$r/$f" "$to/"; done; return 0
}
if [ $SMALL = 1 ]; then
  for r in "${RUNS[@]}"; do
    to=$OUT; [ ${#RUNS[@]} -gt 1 ] && to=$OUT/$(basename "$r")
    copy_run "$r" "$to" config.yaml progress.csv evaluation.json selection.json gait_checks.csv
  done
  exit 0
fi
.venv/bin/python - "$S" <<'PY'
import json, sys
from pathlib import Path
runs = []
for d in sorted(Path(sys.argv[1]).glob("w*-s*")):
    if d.is_dir():
        w, s = d.name[1:].split("-s")
        runs.append({"name": d.name, "weight": float(w), "seed": int(s), "dir": "runs/" + d.name, "attempts": 0,
                     "history": [], "status": "done"})
(Path(sys.argv[1]) / "sweep.json").write_text(json.dumps({"runs": runs}, indent=2))
PY
for r in "${RUNS[@]}"; do mkdir -p "$S/runs"; ln -sfn "../$(basename "$r")" "$S/runs/$(basename "$r")"; done
$x table "$S" --no-evaluate
$x plot "$S"
$x render "$S/$RENDER" --out "$S"
if [ "$VIDEO_S" != 0 ]; then  # a short video: the first VIDEO_S seconds, same frames
  ff=$(.venv/bin/python -c "import imageio_ffmpeg; print(imageio_ffmpeg.get_ffmpeg_exe())")
  "$ff" -loglevel error -y -i "$S/episode.mp4" -t "$VIDEO_S" -c copy "$S/episode_short.mp4"
  mv "$S/episode_short.mp4" "$S/episode.mp4"
fi
$x report "$S" --no-evaluate --no-render
cp "$S"/table.md "$S"/table.csv "$S"/gait.csv "$S"/*.png "$S"/episode.mp4 "$S"/report.html "$OUT"/
for r in "${RUNS[@]}"; do
  copy_run "$r" "$OUT/runs/$(basename "$r")" config.yaml meta.json progress.csv evaluation.json policy.pt \
    selection.json gait_checks.csv
done
cp "$S"/sweep.json "$OUT"/sweep.json
