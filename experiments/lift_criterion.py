"""Does a lift-off need a lift? The same recorded episodes analysed with and without ``min_lift_cm``.

Rolls out each run's evaluation episodes once (the seeds ``exocrutch evaluate`` uses) and reads each trajectory twice:
with load alone deciding contact (``min_lift_cm=0``, the analysis before 23 Dec 2026) and with the default lift
criterion, so that any change of a verdict comes from the criterion, not from a new rollout. Prints one row per run:
crutch gaits, patterns and crutch touchdowns per stride under each, the episodes whose verdict changed, and for the
feet and the crutches how many of load's flights were planted (the support neither rose ``min_lift_cm`` nor moved
``min_travel_cm``: their highest lift and farthest move [cm]), how many skimmed the floor to a new place (below the
lift, moved farther: their shortest move) and the lowest lift of the others [cm].

    python experiments/lift_criterion.py results/gait_frontal/runs/w0-s0 ... [--episodes 5] [--speed 0.25]
    [--json OUT]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from exocrutch.ppo import load_policy
from exocrutch.study.evaluate import EPISODE_STEPS, command_options, eval_seeds, load_run_config, make_eval_env, rollout
from exocrutch.study.gaitanalysis import SUPPORTS, GaitCriteria, analyse, flight_reach, runs, sole_height, support_place

CRITERIA = {"load only": GaitCriteria(min_lift_cm=0.0), "with lift": GaitCriteria()}


def commanded(run: Path) -> bool:
    return load_run_config(run).get("env_kwargs", {}).get("preset") == "gait_command"


def flight_lifts(tr, ga) -> dict[str, list[list[float]]]:
    """Per support kind (feet, crutches): [highest point, farthest move across the floor] [cm] of the support in
    each flight between two contacts that load alone reads (``ga`` analysed with ``min_lift_cm=0``)."""
    out: dict[str, list[list[float]]] = {"feet": [], "crutches": []}
    for s in SUPPORTS:
        h, xy = sole_height(tr, s), support_place(tr, s)
        phase = ga.phases[s]
        for a, n, v in zip(*runs(phase)):
            if not v and a > 0 and a + n < phase.size:
                out["feet" if s.startswith("foot") else "crutches"].append(
                    [100.0 * x for x in flight_reach(h, xy, a, n)])
    return out


def compare_run(run: Path, episodes: int, speed: float) -> dict:
    policy = load_policy(run / "policy.pt")
    env = make_eval_env(run, EPISODE_STEPS, **(command_options(run, speed=speed) if commanded(run) else {}))
    rows = []
    try:
        for seed in eval_seeds(episodes):
            tr, _ = rollout(policy, env, seed)
            row = {"seed": seed}
            for name, c in CRITERIA.items():
                ga = analyse(tr, c)
                if c.min_lift_cm == 0:
                    row["flight_lift_cm"] = flight_lifts(tr, ga)
                row[name] = {"crutch_gait": ga.crutch_gait, "pattern": ga.pattern, "failed": ga.failed,
                             "crutch_touchdowns_per_stride": float(np.nanmean(
                                 [ga.metrics[f"{k}_touchdowns_per_stride"] for k in ("crutch_r", "crutch_l")]))}
            rows.append(row)
    finally:
        env.close()
    return {"run": str(run), "episodes": rows}


def line(result: dict) -> str:
    eps = result["episodes"]
    cells = []
    for name in CRITERIA:
        gaits = sum(e[name]["crutch_gait"] for e in eps)
        patterns = "/".join(sorted({e[name]["pattern"] for e in eps}))
        tps = np.mean([e[name]["crutch_touchdowns_per_stride"] for e in eps])
        cells.append(f"{gaits}/{len(eps)} {patterns} {tps:.2f}")
    changed = [e["seed"] for e in eps if e["load only"]["crutch_gait"] != e["with lift"]["crutch_gait"]]
    lifts = []
    c = CRITERIA["with lift"]
    for kind in ("feet", "crutches"):
        f = np.array([x for e in eps for x in e["flight_lift_cm"][kind]]).reshape(-1, 2)
        low = f[:, 0] < c.min_lift_cm
        planted = low & (f[:, 1] < c.min_travel_cm)
        cell = f"{planted.sum()} planted of {len(f)}"
        if planted.any():
            cell += f" (lift ≤ {f[planted, 0].max():.2f}, move ≤ {f[planted, 1].max():.1f})"
        if (low & ~planted).any():
            cell += f"; {(low & ~planted).sum()} skim (move ≥ {f[low & ~planted, 1].min():.1f})"
        lifts.append(cell + (f"; lowest lift {f[~low, 0].min():.1f}" if (~low).any() else ""))
    return f"| {result['run']} | {cells[0]} | {cells[1]} | {changed or '-'} | {lifts[0]} | {lifts[1]} |"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--speed", type=float, default=0.25, help="commanded speed of gait_command runs [m/s]")
    ap.add_argument("--json", type=Path, help="write every episode's verdicts here")
    args = ap.parse_args()
    print("| run | load only: crutch gaits, patterns, crutch touchdowns/stride | with lift | verdict changed (seeds) | "
          "feet: flights [cm] | crutches: flights [cm] |")
    print("|---|---|---|---|---|---|")
    results = []
    for run in args.runs:
        results.append(compare_run(run, args.episodes, args.speed))
        print(line(results[-1]), flush=True)
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
