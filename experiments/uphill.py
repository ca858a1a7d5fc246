"""Why a policy falls uphill: trunk pitch, speed, action and knee-torque saturation on a slope.

Runs the policy of RUN deterministically for 8 s on each slope (two episodes each, the stress suite's reset seeds
30000-30001, the nominal world otherwise) and prints per episode: when it fell, the trunk pitch (mean, last), the
forward speed (mean, last second), and per leg motor the share of steps at >= 97 % of its torque limit and its rms
torque. Measured for docs/robustness.md ("Training a robust controller: the pilots").

    .venv/bin/python experiments/uphill.py results/gait_frontal/runs/w40000-s0 --slopes 0,4
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from exocrutch.envs.exo_env import task_config
from exocrutch.envs.perturb import Perturbation
from exocrutch.ppo import load_policy
from exocrutch.study.evaluate import load_run_config
from exocrutch.study.stress import STRESS_SEED_BASE, run_batch

STEPS = 800  # 8 s at 100 Hz, the suite's episode


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--slopes", default="0,4", help="deg, comma-separated; positive uphill")
    a = ap.parse_args()
    cfg = task_config(**dict(load_run_config(a.run).get("env_kwargs") or {}))
    policy = load_policy(a.run / "policy.pt")
    worlds = [Perturbation(slope_deg=float(s)) for s in a.slopes.split(",") for _ in range(2)]
    seeds = [STRESS_SEED_BASE + k % 2 for k in range(len(worlds))]
    sim, rec, ends, fell, _ = run_batch(policy, cfg, worlds, seeds, STEPS)
    names = [sim.model.actuator(int(i)).name for i in sim.actuated][:6]  # the sagittal leg motors
    limit = np.array([sim.model.actuator(int(i)).ctrlrange[1] * sim.model.actuator(int(i)).gear[0]
                      for i in sim.actuated])[:6]
    for i, w in enumerate(worlds):
        e = int(ends[i])
        pitch, v, tau = np.degrees(rec["trunk_pitch"][:e, i]), rec["x_velocity"][:e, i], np.abs(rec["torque"][:e, i, :6])
        saturated = {n: round(float((tau[:, j] >= 0.97 * limit[j]).mean()), 2) for j, n in enumerate(names)}
        print(f"slope {w.slope_deg:+.0f} deg, seed {seeds[i]}: {'fell at %.2f s' % (e * sim.dt) if fell[i] else 'upright'}; "
              f"trunk pitch mean {pitch.mean():+.1f}, last {pitch[-1]:+.1f} deg; speed mean {v.mean():.3f}, last 1 s "
              f"{v[-100:].mean():.3f} m/s\n  share of steps at the torque limit {saturated}; rms torque [N m] "
              f"{dict(zip(names, np.round(np.sqrt((tau ** 2).mean(0))).tolist()))}")


if __name__ == "__main__":
    main()
