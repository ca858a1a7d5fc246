#!/usr/bin/env bash
# The `gait` preset's runs (every weight and seed found in RUNS_DIR): finish each run at its last checkpoint,
# choose its policy by the gait verdict on validation episodes (exocrutch select, reset seeds from 20000; 5 for
# gait, 10 for gait_frontal: the run's validation_episodes), evaluate it on 5 other episodes (Table V metrics and
# the gait analysis, seeds 10000-10004), make Table V, Fig. 4, the gait pictures (annotated strip, video,
# footfall diagram, gait-cycle angles) and the HTML report, export each policy to ONNX and copy the small
# artifacts here. Usage: bash results/gait/collect.sh [RUNS_DIR]
# The runs were trained with (results/gait/COMMANDS.md):
#   exocrutch train --preset gait --w-crutch W --seed S --run-dir runs/v10b/wW-sS --set progress_bar=false
set -euo pipefail
cd "$(dirname "$0")/../.."
S=${1:-runs/v9}
OUT=${OUT:-results/gait}  # where the artifacts go
x=.venv/bin/exocrutch
RUNS=(); for r in "$S"/w*-s*; do [ -d "$r" ] && RUNS+=("$r"); done  # run folders (not their logs)
for r in "${RUNS[@]}"; do  # a run stopped with Ctrl-C: its policy at the last checkpoint
  [ -f "$r/policy.pt" ] && continue
  last=$(ls "$r"/checkpoints/ckpt_*.pt | tail -1 | sed 's/.*ckpt_0*\([0-9]*\)\.pt/\1/')
  $x train --resume "$r" --set total_iterations="$last"
done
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
for r in "${RUNS[@]}"; do [ -f "$r/selection.json" ] || $x select "$r"; done
$x evaluate "${RUNS[@]}"
$x table "$S" --no-evaluate
$x plot "$S"
R=${RENDER_RUN:-w0-s0}  # Fig. 5: a policy that walks (the verdict)
$x render "$S/$R" --out "$S"
$x report "$S" --no-evaluate --no-render
cp "$S"/table.md "$S"/table.csv "$S"/gait.csv "$S"/*.png "$S"/episode.mp4 "$S"/report.html "$OUT"/
for r in "${RUNS[@]}"; do
  n=$(basename "$r"); mkdir -p "$OUT/runs/$n/checkpoints"
  $x export "$r" --onnx "$OUT/runs/$n/policy.onnx"
  cp "$r"/config.yaml "$r"/meta.json "$r"/progress.csv "$r"/evaluation.json "$r"/policy.pt "$r"/selection.json \
    "$r"/gait_checks.csv "$OUT/runs/$n/"
  cp "$(ls "$r"/checkpoints/ckpt_*.pt | tail -1)" "$OUT/runs/$n/checkpoints/"  # resume point for more training
done
cp "$S"/sweep.json "$OUT"/sweep.json
