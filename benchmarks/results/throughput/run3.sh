#!/usr/bin/env bash
# Window 3: the synchronous and the asynchronous update (async_update) side by side, this code only (the
# "before" of windows 1-2 is unchanged), twice (~8 min on the 2-core VM).  Outputs: $OUT/after{1,2}.{txt,json},
# scaling.png, table.md (window 2's before files as the before column).
# usage: benchmarks/results/throughput/run3.sh [python]
set -euo pipefail
PY=${1:-python}
ROOT=$(cd "$(dirname "$0")/../../.." && pwd)
OUT=${OUT:-$ROOT/benchmarks/results/throughput/window3}
W2=$ROOT/benchmarks/results/throughput/window2
mkdir -p "$OUT"
cd "$ROOT"
for i in 1 2; do
  sb3=--no-sb3; [ "$i" = 1 ] && sb3=
  uptime | tee "$OUT/after$i.txt"
  PYTHONPATH=$ROOT/src "$PY" benchmarks/train_throughput.py --label "after (async)" --iterations 8 \
    --shapes 16x128,64x32,128x16 --threads 1,2 --update-threads 1,2 --async-update 0,1 --copies 16,64,128 $sb3 \
    --json "$OUT/after$i.json" | tee -a "$OUT/after$i.txt"
done
"$PY" benchmarks/throughput_table.py "$W2/before1.json,$W2/before2.json" "$OUT/after1.json,$OUT/after2.json" \
  | tee "$OUT/table.md"
"$PY" - "$OUT" "$W2" <<'PYEOF'
import json, sys
from pathlib import Path
sys.path.insert(0, "benchmarks")
from throughput_table import merge
from train_throughput import plot_scaling
out, w2 = Path(sys.argv[1]), Path(sys.argv[2])
rec = lambda d, side: merge([json.loads((d / f"{side}{i}.json").read_text()) for i in (1, 2)])
plot_scaling(rec(out, "after"), rec(w2, "before"), out / "scaling.png")
PYEOF
