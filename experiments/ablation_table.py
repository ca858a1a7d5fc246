"""Issue 30's ablation: which randomisation buys which margin. One row per run trained without one of
``gait_robust``'s randomisations (read from its ``config.yaml``), beside the run of the full recipe.

    .venv/bin/python experiments/ablation_table.py FULL_RUN ABLATED_RUN [ABLATED_RUN ...] [--out FILE]

Each run folder needs the ``evaluation.json`` of ``exocrutch evaluate RUN --episodes 5`` and the ``stress.json`` of
the full suite (``exocrutch stress RUN``). The first table: the nominal evaluation and the everyday range; the
second, per suite family, the shares of its episodes upright and passing the gait verdict over all its magnitudes
(finer than the margin, which moves in the suite's steps) and, in brackets, its margin. The cell of the family a run was trained without is bold.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import yaml

from exocrutch.envs.config import PRESETS

#: a training randomisation (``EnvConfig`` field) → the suite's families it is meant to buy
FAMILIES_OF = {"rand_person_mass": ("person_mass",), "rand_friction": ("friction",), "rand_slope_deg": ("slope",),
               "rand_motor_strength": ("motor_strength",), "rand_latency_steps": ("latency",),
               "rand_noise_level": ("noise",), "kick_speed": ("kick", "kick_repeated", "push")}
UNITS = {"kick": " m/s", "kick_repeated": " m/s", "push": " N·s", "person_mass": " ×", "friction": " μ", "slope": "°",
         "latency": " ms", "noise": " ×", "motor_strength": " ×"}
COLUMNS = ("kick", "kick_repeated", "push", "person_mass", "friction", "slope", "latency", "noise", "motor_strength")


def trained_without(run: Path) -> str | None:
    """The randomisation the run's config turns off against its preset (None: the full recipe)."""
    env = (yaml.safe_load((run / "config.yaml").read_text()) or {}).get("env_kwargs") or {}
    preset = PRESETS.get(env.get("preset", ""), {})
    off = [f for f in FAMILIES_OF if f in env and env[f] in (None, 0, 0.0) and preset.get(f) not in (None, 0, 0.0)]
    if len(off) > 1:
        raise SystemExit(f"{run}: trained without {', '.join(off)}; one at a time")
    return off[0] if off else None


def family_shares(stress: dict, family: str) -> tuple[float, float]:
    """(share upright, share passing the gait verdict) over all the family's episodes."""
    conds = [c for c in stress["conditions"] if c["family"] == family]
    n = max(1, sum(c["episodes"] for c in conds))
    return sum(c["upright"] for c in conds) / n, sum(c["crutch_gait_share"] * c["episodes"] for c in conds) / n


def margin(stress: dict, family: str) -> str:
    m, unit = stress["margins"].get(family), UNITS[family]
    if isinstance(m, list):
        return f"{m[0]:g} … {m[1]:g}{unit}" if m[0] != m[1] else f"{m[0]:g}{unit} only"
    return "—" if m is None else f"{m:g}{unit}"


def load(run: Path) -> dict:
    for name in ("evaluation.json", "stress.json"):
        if not (run / name).is_file():
            raise SystemExit(f"{run / name}: missing")
    ev, st = (json.loads((run / n).read_text()) for n in ("evaluation.json", "stress.json"))
    if st.get("quick"):
        raise SystemExit(f"{run / 'stress.json'}: the quick suite; the ablation reads the full one")
    eps = ev["episodes"]
    return {"name": run.name, "without": trained_without(run), "stress": st,
            "verdict": f"{sum(bool(e['crutch_gait']) for e in eps)}/{len(eps)}",
            "falls": sum(bool(e["fell"]) for e in eps), "load": ev["metrics"]["crutch_force_mean_bw"],
            "cost": ev["metrics"]["crutch_cost"], "speed": ev["metrics"]["mean_velocity"]}


def markdown(rows: list[dict]) -> str:
    out = ["| run | trained without | nominal verdict, falls | speed | crutch load, cost | everyday upright | "
           "everyday crutch gait |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        st = r["stress"]
        out.append(f"| {r['name']} | {r['without'] or '(full recipe)'} | {r['verdict']}, {r['falls']} | "
                   f"{r['speed']:.3f} m/s | {r['load']:.1f} % BW, {r['cost']:.3f} | "
                   f"{100 * st['everyday_upright']:.0f} % | {100 * st['everyday_crutch_gait']:.0f} % |")
    out += ["", "Per family, over all its magnitudes: the share of its episodes upright, the share passing the gait "
            "verdict, and (in brackets) its margin:", "",
            "| run | " + " | ".join(COLUMNS) + " |", "|---|" + "---|" * len(COLUMNS)]
    for r in rows:
        mine = FAMILIES_OF.get(r["without"], ())
        cells = []
        for fam in COLUMNS:
            up, gait = family_shares(r["stress"], fam)
            cell = f"{100 * up:.0f} %, {100 * gait:.0f} % ({margin(r['stress'], fam)})"
            cells.append(f"**{cell}**" if fam in mine else cell)
        out.append(f"| {r['name']} | " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--out", type=Path)
    a = ap.parse_args()
    text = markdown([load(r) for r in a.runs])
    print(text, end="")
    if a.out:
        a.out.write_text(text)


if __name__ == "__main__":
    main()
