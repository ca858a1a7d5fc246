"""Learning with one iteration of policy lag: a synchronous and an ``async_update`` run of the same preset, weight
and seed, side by side (issue 14).  Not a test: it reads two finished run folders (``exocrutch select`` run on
both) and prints and plots what they learned against env steps.

    python benchmarks/async_learning.py SYNC_RUN ASYNC_RUN [--plot out.png] [--json out.json]

Printed per run: iterations, env steps, training wall time and steps/s (the runs may have shared the machine with
other trainings: compare wall time only where they ran side by side), the return and episode length over the
last 50 iterations, approx-KL and clip fraction, and the gait verdict of every checkpoint from its
``selection.json`` (validation episodes passing, first passing checkpoint).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import statistics
from pathlib import Path


def read_progress(run: Path) -> list[dict[str, float]]:
    with (run / "progress.csv").open(newline="") as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


def summary(run: Path) -> dict:
    rows = read_progress(run)
    tail = rows[-50:]

    def mean(key: str) -> float:
        vals = [r[key] for r in tail if not math.isnan(r.get(key, math.nan))]
        return statistics.mean(vals) if vals else math.nan

    sel = json.loads((run / "selection.json").read_text()) if (run / "selection.json").exists() else None
    checks = [(c["iteration"], c["passed"], c["episodes"], c["env_steps"]) for c in sel["checks"]] if sel else []
    return {"run": str(run), "iterations": int(rows[-1]["iteration"]), "env_steps": int(rows[-1]["env_steps"]),
            "time_s": rows[-1]["time_s"], "sps": rows[-1]["env_steps"] / rows[-1]["time_s"],
            "return_last50": mean("ep_return_mean"), "length_last50": mean("ep_length_mean"),
            "approx_kl_last50": mean("approx_kl"), "clip_frac_last50": mean("clip_frac"),
            "checks": checks, "first_passing": sel.get("first_passing") if sel else None,
            "selected": (sel["selected_iteration"], sel["selected_passed"]) if sel else None}


def plot(runs: dict[str, Path], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4))
    for label, run in runs.items():
        rows = read_progress(run)
        ended = [r for r in rows if not math.isnan(r["ep_return_mean"])]  # iterations in which episodes ended
        ax.plot([r["env_steps"] / 1e6 for r in ended], [r["ep_return_mean"] for r in ended], label=label, lw=1)
        s = summary(run)
        if s["checks"]:
            bx.plot([c[3] / 1e6 for c in s["checks"]], [c[1] for c in s["checks"]],
                    marker="o", label=label)
    ax.set(xlabel="env steps (M)", ylabel="mean return of the episodes that ended",
           title="training return (2000-step episodes end rarely once it walks)")
    bx.set(xlabel="env steps (M)", ylabel="validation episodes passing the gait verdict", ylim=(-0.2, 5.2),
           title="gait verdict of each checkpoint (exocrutch select)")
    ax.legend()
    bx.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sync_run", type=Path)
    ap.add_argument("async_run", type=Path)
    ap.add_argument("--plot", type=Path)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    runs = {"synchronous": args.sync_run, "async_update": args.async_run}
    out = {}
    for label, run in runs.items():
        s = out[label] = summary(run)
        first = s["first_passing"]
        print(f"{label:12s} {s['run']}: {s['iterations']} iterations, {s['env_steps'] / 1e6:.2f} M steps, "
              f"{s['time_s']:.0f} s ({s['sps']:,.0f} steps/s); last 50 iterations: return {s['return_last50']:.1f}, "
              f"episode length {s['length_last50']:.0f}, approx-KL {s['approx_kl_last50']:.3f}, clip fraction "
              f"{s['clip_frac_last50']:.2f}")
        print(f"{'':12s} verdict per checkpoint (iteration: passing/episodes): "
              + " ".join(f"{it}:{p}/{n}" for it, p, n, _ in s["checks"]))
        print(f"{'':12s} first passing: "
              + (f"iteration {first['iteration']} ({first['env_steps'] / 1e6:.2f} M steps)" if first else "none")
              + (f"; selected iteration {s['selected'][0]} ({s['selected'][1]}/5)" if s["selected"] else ""))
    if args.plot:
        plot(runs, args.plot)
        print(f"plot: {args.plot}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
