#!/usr/bin/env bash
# Before/after throughput of issue 14, in one idle window (~5 min on the 2-core VM).
#   before: commit e0c3147 (main before issue 14), exported to $BEFORE, measured by this branch's script
#   after : this checkout
# usage: benchmarks/results/throughput/run.sh [python]
set -euo pipefail
PY=${1:-python}
ROOT=$(cd "$(dirname "$0")/../../.." && pwd)
OUT=$ROOT/benchmarks/results/throughput
BEFORE=${BEFORE:-/tmp/exocrutch-e0c3147}
if [ ! -d "$BEFORE/src" ]; then mkdir -p "$BEFORE" && git -C "$ROOT" archive e0c3147 | tar -x -C "$BEFORE"; fi
cd "$ROOT"
uptime | tee "$OUT/before.txt"
PYTHONPATH=$BEFORE/src "$PY" benchmarks/train_throughput.py --label "before (e0c3147)" --iterations 8 \
  --shapes 16x128,64x32 --threads 1,2 --update-threads 1 --no-sb3 --json "$OUT/before.json" | tee -a "$OUT/before.txt"
uptime | tee "$OUT/after.txt"
PYTHONPATH=$ROOT/src "$PY" benchmarks/train_throughput.py --label "after (issue 14)" --iterations 8 \
  --shapes 16x128,64x32,128x16 --threads 1,2 --update-threads 1,2 --json "$OUT/after.json" \
  --plot "$OUT/scaling.png" --before "$OUT/before.json" | tee -a "$OUT/after.txt"
"$PY" benchmarks/throughput_table.py "$OUT/before.json" "$OUT/after.json" | tee "$OUT/table.md"
