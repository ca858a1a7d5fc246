"""Crutch load and crutch cost against the commanded speed, one curve per weight (issue 31): a table and a picture
from the `exocrutch evaluate RUN --speed V` files of a baseline run and an agent-1 run of `gait_command`.

Per speed: episodes with the gait verdict, falls, velocity MAPE, the feet's slip, crutch load [% BW] and crutch
cost (eq. 15 at w = 4·10⁴, Table V's metric) of each run, and agent 1's reduction of the crutch cost against the
baseline's with a 95 % bootstrap interval over the episodes (`table.bootstrap_reduction`).

    .venv/bin/python experiments/command_speeds.py BASELINE_RUN AGENT_RUN [--suffix _dt0.001] [--out DIR]

``--suffix`` picks the files of one simulation (``evaluation_v0.25_dt0.001.json``: `--physics-timestep 0.001`).
Writes ``DIR/speeds<suffix>.md`` and ``DIR/speeds<suffix>.png`` (DIR: the agent run's parent folder).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from exocrutch.study.table import bootstrap_reduction

SPEEDS = (0.15, 0.25, 0.35, 0.45)  # m/s: gait_command's solved speeds, the floors


def episodes(run: Path, speed: float, suffix: str) -> list[dict]:
    path = run / f"evaluation_v{speed:g}{suffix}.json"
    if not path.is_file():
        raise SystemExit(f"{path}: missing (exocrutch evaluate {run} --speed {speed:g} ...)")
    return json.loads(path.read_text())["episodes"]


def row(base: list[dict], agent: list[dict], speed: float) -> dict:
    cost = lambda eps: [e["crutch_cost"] for e in eps]  # noqa: E731
    red, lo, hi = bootstrap_reduction(cost(base), cost(agent))
    out = {"speed": speed, "reduction": red, "ci": (lo, hi)}
    for name, eps in (("base", base), ("agent", agent)):
        out[name] = {"verdict": sum(bool(e["crutch_gait"]) for e in eps), "episodes": len(eps),
                     "falls": sum(bool(e["fell"]) for e in eps),
                     **{k: float(np.mean([e[k] for e in eps])) for k in
                        ("velocity_mape", "foot_slip_cm_per_step", "crutch_force_mean_bw", "crutch_cost")},
                     "load_sd": float(np.std([e["crutch_force_mean_bw"] for e in eps])),
                     "cost_sd": float(np.std(cost(eps)))}
    return out


def markdown(rows: list[dict]) -> str:
    lines = ["| speed [m/s] | verdict: baseline / agent 1 | falls | velocity MAPE [%] | foot slip [cm/step] | "
             "crutch load [% BW] | crutch cost | reduction (95 % CI) |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        b, a = r["base"], r["agent"]
        lines.append(f"| {r['speed']:g} | {b['verdict']}/{b['episodes']} / {a['verdict']}/{a['episodes']} | "
                     f"{b['falls']} / {a['falls']} | {b['velocity_mape']:.1f} / {a['velocity_mape']:.1f} | "
                     f"{b['foot_slip_cm_per_step']:.2f} / {a['foot_slip_cm_per_step']:.2f} | "
                     f"{b['crutch_force_mean_bw']:.1f} / {a['crutch_force_mean_bw']:.1f} | "
                     f"{b['crutch_cost']:.2f} / {a['crutch_cost']:.2f} | {r['reduction']:.1f} % "
                     f"({r['ci'][0]:.1f} to {r['ci'][1]:.1f}) |")
    return "\n".join(lines) + "\n"


def picture(rows: list[dict], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    v = [r["speed"] for r in rows]
    for name, label, colour in (("base", "baseline (w = 0)", "tab:red"), ("agent", "agent 1 (w = 4·10⁴)", "tab:blue")):
        for ax, key, sd in ((axes[0], "crutch_force_mean_bw", "load_sd"), (axes[1], "crutch_cost", "cost_sd")):
            ax.errorbar(v, [r[name][key] for r in rows], yerr=[r[name][sd] for r in rows], marker="o",
                        capsize=3, color=colour, label=label)
    axes[0].set(xlabel="commanded speed [m/s]", ylabel="mean crutch load [% of body weight]")
    axes[1].set(xlabel="commanded speed [m/s]", ylabel="crutch cost (eq. 15, w = 4·10⁴)")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend()
    fig.suptitle(title + " (mean ± sd over the episodes, falls included)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("baseline", type=Path)
    ap.add_argument("agent", type=Path)
    ap.add_argument("--suffix", default="", help="the evaluation files' suffix, e.g. _dt0.001")
    ap.add_argument("--out", type=Path, help="folder for speeds<suffix>.md/.png (default: the agent run's parent)")
    a = ap.parse_args()
    rows = [row(episodes(a.baseline, v, a.suffix), episodes(a.agent, v, a.suffix), v) for v in SPEEDS]
    out = a.out or a.agent.parent
    out.mkdir(parents=True, exist_ok=True)
    text = markdown(rows)
    (out / f"speeds{a.suffix}.md").write_text(f"`{a.baseline.name}` against `{a.agent.name}`\n\n" + text)
    sim = f", evaluation files *{a.suffix}" if a.suffix else ""
    picture(rows, out / f"speeds{a.suffix}.png", f"{a.baseline.name} vs {a.agent.name}{sim}")
    print(text, end="")
    print(f"wrote {out / f'speeds{a.suffix}.md'} and {out / f'speeds{a.suffix}.png'}")


if __name__ == "__main__":
    main()
