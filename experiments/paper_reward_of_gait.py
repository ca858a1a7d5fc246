"""What the paper's own reward (eq. 18, Tables II-III weights) pays a gait that walks, next to what it paid the
paper-preset agents: does the reward rank walking above what PPO found?

Replays a run's policy on its evaluation episodes (reset seeds 10000-...), records every reward term the env
reports, and re-weights them with the paper's scales; the walk term (eq. 6) is recomputed from the measured
forward speed with the paper's c_walk = 5e5 and with the gait preset's c_walk = 100. The terms beyond the paper
count zero. Prints one Markdown table per run.

    .venv/bin/python experiments/paper_reward_of_gait.py [RUN ...] [--episodes N]

Its output for results/paper_budget: results/paper_budget/paper_reward_of_gait.md (COMMANDS.md there).

Default runs: results/gait/runs/w40000-s0 (v10 gait preset, walks) and results/gait/runs/w0-s0. Note: a gait-preset
policy acts through PD servos, so its normalised action (hence the action cost) is a joint target, not a torque.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from exocrutch.envs.config import PAPER_SCALES, PAPER_TERMS, EnvConfig
from exocrutch.envs.rewards import r_walk
from exocrutch.ppo import load_policy
from exocrutch.study.evaluate import EVAL_SEED_BASE, make_eval_env, rollout

CRUTCH_WEIGHT = 4e4  # Table IV agent 1
PAPER_C_WALK = EnvConfig.c_walk  # 5e5, eq. 6 as printed
WALK_BAND = np.sqrt(np.log(2.0) / PAPER_C_WALK)  # |v - v_des| below which r_walk(5e5) > 0.5 [m/s]


def paper_reward_per_step(tr, run_scales: dict) -> dict[str, float]:
    """Per-step means of each paper term, weighted as in the paper; the total for the baseline (crutch weight 0)
    and for Table IV's agent 1 (4e4)."""
    v = tr.x_velocity
    out = {"speed (m/s)": float(v.mean()), "speed sd within episode": float(v.std()),
           f"steps within ±{1000 * WALK_BAND:.1f} mm/s of 0.25": float(np.mean(np.abs(v - 0.25) < WALK_BAND)),
           "r_walk at c_walk=100": float(r_walk(v, 0.25, 100.0).mean())}
    d_r, d_l = np.maximum(tr.crutch_displacement_r, 0.0), np.maximum(tr.crutch_displacement_l, 0.0)
    for k in PAPER_TERMS:
        if k == "walk":
            val = PAPER_SCALES["walk"] * r_walk(v, 0.25, PAPER_C_WALK)
        elif k == "crutch_reaction_force":  # eq. 15 unweighted (p = 2), shown at 4e4
            val = -CRUTCH_WEIGHT * (d_r**2 + d_l**2)
        else:  # the run logged scales[k]·r_k: back to the paper's weight
            w_run = run_scales[k]
            val = tr.extra[f"reward_{k}"] / w_run * PAPER_SCALES[k] if w_run else np.full(tr.steps, np.nan)
        out[k if k != "crutch_reaction_force" else f"{k} (w = {CRUTCH_WEIGHT:g})"] = float(np.mean(val))
    rest = sum(out[k] for k in PAPER_TERMS if k != "crutch_reaction_force")
    out["total per step, baseline (w = 0)"] = rest
    out[f"total per step, w = {CRUTCH_WEIGHT:g}"] = rest + out[f"crutch_reaction_force (w = {CRUTCH_WEIGHT:g})"]
    out["episode length (steps)"] = float(tr.steps)
    return out


def replay(run: Path, episodes: int) -> list[dict[str, float]]:
    policy, env = load_policy(run / "policy.pt"), make_eval_env(run)
    scales = env.unwrapped.config.scales
    rows = []
    try:
        for i in range(episodes):
            tr, _ = rollout(policy, env, EVAL_SEED_BASE + i)
            rows.append(paper_reward_per_step(tr, scales))
    finally:
        env.close()
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="*", type=Path,
                    default=[Path("results/gait/runs/w40000-s0"), Path("results/gait/runs/w0-s0")])
    ap.add_argument("--episodes", type=int, default=5)
    a = ap.parse_args(argv)
    if a.episodes < 1:
        ap.error(f"--episodes {a.episodes}: need at least 1")
    for r in a.runs:
        if not (r / "policy.pt").is_file():
            ap.error(f"{r}: no policy.pt there (a run folder is needed)")
    for r in a.runs:
        rows = replay(r, a.episodes)
        keys = list(rows[0])
        print(f"\n### {r} — the paper's reward per step, {a.episodes} episodes\n")
        print("| quantity | " + " | ".join(f"ep {i}" for i in range(len(rows))) + " | mean |")
        print("|---|" + "---:|" * (len(rows) + 1))
        for k in keys:
            vals = [row[k] for row in rows]
            print(f"| {k} | " + " | ".join(f"{v:.4g}" for v in vals) + f" | {np.mean(vals):.4g} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
