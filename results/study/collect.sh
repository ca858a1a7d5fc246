#!/usr/bin/env bash
# Evaluate the study's runs (Table V metrics and the gait analysis), make Table V, Fig. 4, the gait pictures
# (annotated strip, video, footfall diagram, gait-cycle angles), the HTML report and each policy's ONNX export,
# then copy the small artifacts here. Usage: bash results/study/collect.sh [SWEEP_DIR]
set -euo pipefail
cd "$(dirname "$0")/../.."
S=${1:-runs/study}
OUT=results/study
x=.venv/bin/exocrutch
$x sweep "$S" --preset tuned --weights 0,20000,40000 --seeds 0,1,2 --set total_iterations=600  # manifest; skips finished runs
$x evaluate "$S"/w*-s*
$x table "$S" --no-evaluate
$x plot "$S"
R=${RENDER_RUN:-w40000-s0}  # Fig. 5: the paper's agent 1 (w = 4e4); the report's gait run while none walks
$x render "$S/$R" --out "$S"
$x report "$S" --no-evaluate --no-render
cp "$S"/table.md "$S"/table.csv "$S"/gait.csv "$S"/*.png "$S"/episode.mp4 "$S"/report.html "$OUT"/
for r in "$S"/w*-s*; do
  n=$(basename "$r"); mkdir -p "$OUT/runs/$n"
  $x export "$r" --onnx "$OUT/runs/$n/policy.onnx"
  cp "$r"/config.yaml "$r"/meta.json "$r"/progress.csv "$r"/evaluation.json "$r"/policy.pt "$OUT/runs/$n/"
done
# the manifest, pointing at the copied run folders (so that `exocrutch table|report results/study` work)
.venv/bin/python - "$S/sweep.json" "$OUT/sweep.json" <<'PY'
import json, sys
manifest = json.load(open(sys.argv[1]))
for run in manifest["runs"]:
    run["dir"] = "runs/" + run["name"]
open(sys.argv[2], "w").write(json.dumps(manifest, indent=2))
PY
