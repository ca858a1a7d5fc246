"""The `gait_robust` table of issue 30: per seed, the nominal verdict, crutch load and cost of a (baseline, agent 1)
pair of runs, the everyday-range survival of their stress suite, and agent 1's crutch-cost reduction against the
baseline's with a 95 % bootstrap interval, per seed (over its episodes) and over the seeds (`table.bootstrap_reduction`,
the seeds of each weight resampled independently, as Table IV's reduction).

    .venv/bin/python experiments/robust_table.py BASELINE_RUN AGENT_RUN [BASELINE_RUN AGENT_RUN ...] [--out FILE]

Each run folder needs the `evaluation.json` of `exocrutch evaluate RUN --episodes 5` and, for the everyday columns,
the `stress.json` of `exocrutch stress RUN [--quick]` (a dash where it is missing). The crutch cost is eq. 15 at
w = 4·10⁴ (Table V's metric). Over the seeds, a second line keeps only the seeds whose baseline holds the gait
verdict in every episode, so that a baseline that falls does not make agent 1 look better than it is.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from exocrutch.study.table import bootstrap_reduction


def load(run: Path) -> dict:
    ev_path = run / "evaluation.json"
    if not ev_path.is_file():
        raise SystemExit(f"{ev_path}: missing (exocrutch evaluate {run} --episodes 5)")
    ev = json.loads(ev_path.read_text())
    st_path = run / "stress.json"
    stress = json.loads(st_path.read_text()) if st_path.is_file() else None
    eps = ev["episodes"]
    return {"name": run.name, "episodes": len(eps), "verdict": sum(bool(e["crutch_gait"]) for e in eps),
            "falls": sum(bool(e["fell"]) for e in eps), "costs": [float(e["crutch_cost"]) for e in eps],
            "cost": float(ev["metrics"]["crutch_cost"]), "load": float(ev["metrics"]["crutch_force_mean_bw"]),
            "speed": float(ev["metrics"]["mean_velocity"]), "mape": float(ev["metrics"]["velocity_mape"]),
            "step": float(ev["metrics"]["step_length"]), "stress": stress}


def everyday_cell(r: dict) -> str:
    s = r["stress"]
    if s is None:
        return "–"
    suite = "quick" if s.get("quick") else "full"
    return (f"{100 * s['everyday_upright']:.0f} %, {100 * s['everyday_crutch_gait']:.0f} % "
            f"({s['everyday_episodes']} eps, {suite})")


def policy_row(seed: str, label: str, r: dict) -> str:
    return (f"| {seed} | {label} `{r['name']}` | {r['verdict']}/{r['episodes']}, {r['falls']} fell | "
            f"{r['speed']:.3f} m/s, {r['mape']:.1f} % | {r['step']:.3f} m | {r['load']:.1f} % BW | "
            f"{r['cost']:.3f} | {everyday_cell(r)} |")


def reduction_text(base: list[float], agent: list[float]) -> str:
    p, lo, hi = bootstrap_reduction(base, agent)
    return f"{p:.1f} % ({lo:.1f} to {hi:.1f})" if np.isfinite(lo) else f"{p:.1f} % (one sample: no interval)"


def markdown(pairs: list[tuple[dict, dict]]) -> str:
    lines = ["| pair | policy | nominal verdict, falls | speed, velocity MAPE | step | crutch load | crutch cost | "
             "everyday upright, crutch gait |", "|---|---|---|---|---|---|---|---|"]
    for i, (b, a) in enumerate(pairs):
        lines += [policy_row(str(i), "baseline", b), policy_row(str(i), "agent 1", a)]
    lines += ["", "Agent 1's crutch-cost reduction against the baseline (95 % bootstrap interval):", ""]
    for i, (b, a) in enumerate(pairs):
        lines.append(f"- pair {i} (`{a['name']}` against `{b['name']}`), over its episodes: "
                     f"{reduction_text(b['costs'], a['costs'])}")
    base, agent = [b["cost"] for b, _ in pairs], [a["cost"] for _, a in pairs]
    if len(pairs) > 1:
        lines.append(f"- over the {len(pairs)} seeds: {reduction_text(base, agent)}")
    held = [(b, a) for b, a in pairs if b["verdict"] == b["episodes"]]
    if 0 < len(held) < len(pairs):
        lines.append(f"- over the {len(held)} seeds whose baseline holds the verdict in every episode: "
                     f"{reduction_text([b['cost'] for b, _ in held], [a['cost'] for _, a in held])}")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", type=Path, help="BASELINE_RUN AGENT_RUN pairs, one pair per seed")
    ap.add_argument("--out", type=Path, help="write the table here too (markdown)")
    args = ap.parse_args()
    if len(args.runs) % 2:
        raise SystemExit(f"{len(args.runs)} run folders: give them in (baseline, agent) pairs")
    runs = [load(r) for r in args.runs]
    md = markdown(list(zip(runs[0::2], runs[1::2])))
    print(md, end="")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(md)


if __name__ == "__main__":
    main()
