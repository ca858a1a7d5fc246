"""Crutch load, crutch cost and the gait's step length and cadence against the commanded speed (issue 31): tables
and pictures from the `exocrutch evaluate RUN --speed V` files of one or more (baseline, agent 1) pairs of
`gait_command` runs, one pair per seed.

Per pair and speed: episodes with the gait verdict, falls, velocity MAPE, the feet's slip, crutch load [% BW] and
crutch cost (eq. 15 at w = 4·10⁴, Table V's metric) of each run, and agent 1's reduction of the crutch cost against
the baseline's with a 95 % bootstrap interval over the episodes (`table.bootstrap_reduction`).

    .venv/bin/python experiments/command_speeds.py BASELINE_RUN AGENT_RUN [BASELINE_RUN AGENT_RUN ...] \
        [--suffix _dt0.001] [--out DIR]

``--suffix`` picks the files of one simulation (``evaluation_v0.25_dt0.001.json``: `--physics-timestep 0.001`).
Writes ``DIR/speeds<suffix>.md``, ``DIR/speeds<suffix>.png`` (load and cost, one curve per run) and
``DIR/gait_vs_speed<suffix>.png`` (step length and cadence of every episode that stayed up, the reference's
relation, and published exoskeleton users) in DIR (default: the first agent run's parent folder).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from exocrutch.envs.command import step_length_at
from exocrutch.envs.config import EnvConfig
from exocrutch.study.table import bootstrap_reduction

SPEEDS = (0.15, 0.25, 0.35, 0.45)  # m/s: gait_command's solved speeds, the floors
#: exoskeleton users walking with forearm crutches, (speed [m/s], step length [m], cadence [steps/min]), from the
#: 10-m and 6-min walk tests of two users with complete SCI in a powered exoskeleton (J NeuroEng Rehabil 2018,
#: doi:10.1186/s12984-018-0355-1, Table 2: distance / steps and steps / time)
PUBLISHED_USERS = ((10 / 52, 10 / 25, 60 * 25 / 52), (10 / 76, 10 / 35, 60 * 35 / 76),
                   (69.33 / 360, 69.33 / 169, 169 / 6), (55.25 / 360, 55.25 / 183, 183 / 6))
PUBLISHED_SPEED = (0.26, 0.15)  # m/s, mean and sd: 84 users of powered exoskeletons (Louie et al. 2015)
COLOURS = {"base": "tab:red", "agent": "tab:blue"}
LABELS = {"base": "baseline (w = 0)", "agent": "agent 1 (w = 4·10⁴)"}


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
                     "cost_sd": float(np.std(cost(eps))),
                     "gait": [(e["mean_velocity"], e["step_length"], e["cadence"]) for e in eps if not e["fell"]]}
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


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def picture(pairs: list[tuple[str, list[dict]]], path: Path, title: str) -> None:
    """Crutch load and crutch cost against the commanded speed, one curve per run (marker: the pair)."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for (label, rows), marker in zip(pairs, "osD^v<>"):
        v = [r["speed"] for r in rows]
        for name in ("base", "agent"):
            for ax, key, sd in ((axes[0], "crutch_force_mean_bw", "load_sd"), (axes[1], "crutch_cost", "cost_sd")):
                ax.errorbar(v, [r[name][key] for r in rows], yerr=[r[name][sd] for r in rows], marker=marker,
                            capsize=3, color=COLOURS[name], alpha=0.85, label=f"{LABELS[name]}, {label}")
    axes[0].set(xlabel="commanded speed [m/s]", ylabel="mean crutch load [% of body weight]")
    axes[1].set(xlabel="commanded speed [m/s]", ylabel="crutch cost (eq. 15, w = 4·10⁴)")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(title + " (mean ± sd over the episodes, falls included)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def gait_picture(pairs: list[tuple[str, list[dict]]], cfg: EnvConfig, path: Path, title: str) -> None:
    """Step length and cadence of every episode that stayed up against its measured speed, beside the reference's
    relation (``command.step_length_at``) and the published exoskeleton users."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    v = np.linspace(0.05, 0.6, 200)
    length = np.array([step_length_at(cfg, x) for x in v])
    axes[0].plot(v, length, "k-", lw=1, label="the reference: L ∝ v^0.42 (Grieve 1968), capped")
    axes[1].plot(v, 60 * v / length, "k-", lw=1, label="the reference: 60·v / L(v)")
    pub = np.array(PUBLISHED_USERS)
    for ax, col in ((axes[0], 1), (axes[1], 2)):
        m, sd = PUBLISHED_SPEED
        ax.axvspan(max(m - sd, 0.0), m + sd, color="0.85", label="exoskeleton users' speed, mean ± sd (Louie 2015)")
        ax.plot(pub[:, 0], pub[:, col], "k*", ms=9, label="two exoskeleton users (JNER 2018, 10MWT / 6MWT)")
        for name in ("base", "agent"):
            pts = np.array([g for _, rows in pairs for r in rows for g in r[name]["gait"]]).reshape(-1, 3)
            ax.plot(pts[:, 0], pts[:, col], "o", color=COLOURS[name], alpha=0.5, ms=4,
                    label=f"{LABELS[name]}: each episode that stayed up")
        ax.grid(alpha=0.3)
    axes[0].set(xlabel="mean speed [m/s]", ylabel="step length [m]")
    axes[1].set(xlabel="mean speed [m/s]", ylabel="cadence [steps/min]")
    axes[0].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", type=Path, nargs="+", help="BASELINE_RUN AGENT_RUN, one pair per seed")
    ap.add_argument("--suffix", default="", help="the evaluation files' suffix, e.g. _dt0.001")
    ap.add_argument("--out", type=Path, help="folder for the files (default: the first agent run's parent)")
    a = ap.parse_args()
    if len(a.runs) % 2:
        ap.error(f"{len(a.runs)} runs given: they must be pairs BASELINE_RUN AGENT_RUN")
    pairs, text = [], ""
    for base, agent in zip(a.runs[::2], a.runs[1::2]):
        rows = [row(episodes(base, v, a.suffix), episodes(agent, v, a.suffix), v) for v in SPEEDS]
        pairs.append((f"{base.name} / {agent.name}", rows))
        text += f"`{base.name}` against `{agent.name}`\n\n" + markdown(rows) + "\n"
    out = a.out or a.runs[1].parent
    out.mkdir(parents=True, exist_ok=True)
    (out / f"speeds{a.suffix}.md").write_text(text)
    sim = f", evaluation files *{a.suffix}" if a.suffix else ""
    picture(pairs, out / f"speeds{a.suffix}.png", f"gait_command{sim}")
    env = json.loads((a.runs[1] / f"evaluation_v0.25{a.suffix}.json").read_text())["env_config"]
    cfg = EnvConfig.from_preset("gait_command", **{k: env[k] for k in
                                                  ("step_length", "desired_velocity", "step_length_exponent",
                                                   "step_length_max")})
    gait_picture(pairs, cfg, out / f"gait_vs_speed{a.suffix}.png", f"step length and cadence against speed{sim}")
    print(text, end="")
    print(f"wrote {out / f'speeds{a.suffix}.md'}, speeds{a.suffix}.png and gait_vs_speed{a.suffix}.png")


if __name__ == "__main__":
    main()
