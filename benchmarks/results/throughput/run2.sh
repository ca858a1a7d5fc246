#!/usr/bin/env bash
# Repeat of run.sh, interleaved (before, after, before, after) so that drift of the shared VM shows as spread
# (~5 min on the 2-core VM).  Outputs: $OUT/{before,after}{1,2}.{txt,json}, scaling.png, table.md.
# usage: benchmarks/results/throughput/run2.sh [python]
set -euo pipefail
PY=${1:-python}
ROOT=$(cd "$(dirname "$0")/../../.." && pwd)
OUT=${OUT:-$ROOT/benchmarks/results/throughput/window2}
BEFORE=${BEFORE:-/tmp/exocrutch-e0c3147}
if [ ! -d "$BEFORE/src" ]; then mkdir -p "$BEFORE" && git -C "$ROOT" archive e0c3147 | tar -x -C "$BEFORE"; fi
mkdir -p "$OUT"
cd "$ROOT"
for i in 1 2; do
  sb3=--no-sb3; [ "$i" = 1 ] && sb3=
  uptime | tee "$OUT/before$i.txt"
  PYTHONPATH=$BEFORE/src "$PY" benchmarks/train_throughput.py --label "before (e0c3147)" --iterations 8 \
    --shapes 16x128,128x16 --threads 1,2 --update-threads 1 --copies 16,64,128 --no-sb3 \
    --json "$OUT/before$i.json" | tee -a "$OUT/before$i.txt"
  uptime | tee "$OUT/after$i.txt"
  PYTHONPATH=$ROOT/src "$PY" benchmarks/train_throughput.py --label "after (issue 14)" --iterations 8 \
    --shapes 16x128,64x32,128x16 --threads 1,2 --update-threads 1,2 --copies 8,16,32,64,128 $sb3 \
    --json "$OUT/after$i.json" | tee -a "$OUT/after$i.txt"
done
"$PY" benchmarks/throughput_table.py "$OUT/before1.json,$OUT/before2.json" "$OUT/after1.json,$OUT/after2.json" \
  | tee "$OUT/table.md"
"$PY" - "$OUT" <<'PYEOF'
import json, sys
from pathlib import Path
sys.path.insert(0, "benchmarks")
from throughput_table import merge
from train_throughput import plot_scaling
out = Path(sys.argv[1])
rec = lambda side: merge([json.loads((out / f"{side}{i}.json").read_text()) for i in (1, 2)])
plot_scaling(rec("after"), rec("before"), out / "scaling.png")
PYEOF
