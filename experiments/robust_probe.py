"""A quick look at what a training checkpoint survives: the stress suite on a small everyday set.

Writes the checkpoint's policy (what ``policy.pt`` would hold had training stopped there) with its run's
``config.yaml`` into OUT, then runs ``exocrutch stress OUT`` on slopes -4, -2, +2, +4 deg, a 0.3 m/s kick in each
of the 8 directions, the person's mass x 0.8 and x 1.2, and friction 0.5: 15 conditions + nominal, 4 episodes each
(64 episodes, about 1 min on one core). Prints the suite's line and each condition's upright and verdict counts.
The issue-30 pilots of docs/robustness.md ("Training a robust controller: the pilots") were judged with it; a
policy's real figures come from the full suite (``exocrutch stress RUN``).

    .venv/bin/python experiments/robust_probe.py RUN ITERATION OUT [--jobs N]
    .venv/bin/python experiments/robust_probe.py results/gait_frontal/runs/w40000-s0 0 /tmp/p   # ITERATION 0: RUN's policy.pt
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

FAMILIES = "slope,kick,person_mass,friction"
MAGNITUDES = "slope=-4,-2,2,4;kick=0.3;person_mass=0.8,1.2;friction=0.5"


def write_policy(run: Path, iteration: int, out: Path) -> None:
    """OUT/config.yaml and OUT/policy.pt: the run's, or its checkpoint's policy at ``iteration``."""
    from exocrutch.ppo import checkpoint_policy
    from exocrutch.study.evaluate import make_eval_env

    out.mkdir(parents=True, exist_ok=True)
    shutil.copy(run / "config.yaml", out / "config.yaml")
    if iteration == 0:
        shutil.copy(run / "policy.pt", out / "policy.pt")
        return
    ckpt = run / "checkpoints" / f"ckpt_{iteration:08d}.pt"
    if not ckpt.is_file():
        sys.exit(f"error: {ckpt}: no such checkpoint")
    space = make_eval_env(run).action_space  # the checkpoint does not store the action bounds
    checkpoint_policy(ckpt, space.low, space.high).save(out / "policy.pt")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("iteration", type=int, help="checkpoint iteration; 0: the run's policy.pt")
    ap.add_argument("out", type=Path)
    ap.add_argument("--jobs", type=int, default=1)
    a = ap.parse_args()
    write_policy(a.run, a.iteration, a.out)
    exe = Path(sys.executable).with_name("exocrutch")
    subprocess.run([str(exe), "stress", str(a.out), "--families", FAMILIES, "--magnitudes", MAGNITUDES,
                    "--episodes", "4", "--jobs", str(a.jobs), "--overwrite"], check=True,
                   stderr=subprocess.DEVNULL)
    result = json.loads((a.out / "stress.json").read_text())
    print(" ".join(f"{c['condition'].replace('kick/', '')}:{c['upright']}/{c['episodes']},"
                   f"gait {c['crutch_gait_share'] or 0:.2f}" for c in result["conditions"]))


if __name__ == "__main__":
    main()
