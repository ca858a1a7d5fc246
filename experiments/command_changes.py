"""Episodes of a `gait_command` run on its own training distribution of commands (issue 31): a random speed,
changed every 5-10 s, stops and walks again (``EnvConfig.command_*``), deterministic policy, the nominal world.
Prints per episode whether it stayed up and the command sequence, to find which changes a policy falls on.

    .venv/bin/python experiments/command_changes.py RUN [RUN ...] [--episodes 5]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from exocrutch.ppo import load_policy
from exocrutch.study.evaluate import eval_seeds, make_eval_env, rollout


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", type=Path, nargs="+")
    ap.add_argument("--episodes", type=int, default=5)
    a = ap.parse_args()
    for run in a.runs:
        policy, env = load_policy(run / "policy.pt"), make_eval_env(run)
        falls = 0
        for seed in eval_seeds(a.episodes):
            tr, _ = rollout(policy, env, seed=seed)
            command = np.asarray(tr.extra["command"])
            changes = np.flatnonzero(np.r_[True, command[1:] != command[:-1]])
            falls += bool(tr.terminated)
            print(f"{run.name} seed {seed}: {'fell at %.2f s' % (tr.steps * tr.dt) if tr.terminated else 'up 20 s'}; "
                  "commands " + ", ".join(f"{k * tr.dt:.1f} s: {command[k]:.2f} m/s" for k in changes))
        env.close()
        print(f"{run.name}: {falls} of {a.episodes} fell")


if __name__ == "__main__":
    main()
