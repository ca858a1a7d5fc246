"""A training checkpoint's policy on the population's held-out users, as `exocrutch users` does it for a run's
policy.pt: 5 deterministic 20 s episodes per user (reset seeds 10000...), each user's own model and reference
gait; one line per user (verdict episodes, falls, crutch cost and load in % of the user's weight, speed, the
criteria that failed). For a look at a run mid-training without exporting its policy.

    .venv/bin/python experiments/checkpoint_users.py runs/gait_population/knee20-w0-s0 ckpt_00000500.pt
"""

from __future__ import annotations

import argparse
from pathlib import Path

from exocrutch import EPISODE_STEPS
from exocrutch.population import population
from exocrutch.ppo.policy import checkpoint_policy
from exocrutch.study.evaluate import eval_seeds, make_eval_env
from exocrutch.study.gaitanalysis import GaitCriteria
from exocrutch.study.users import evaluate_user


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("checkpoint", help="a file name in RUN/checkpoints/")
    ap.add_argument("--episodes", type=int, default=5)
    a = ap.parse_args()
    env = make_eval_env(a.run, 10, population=None)
    policy = checkpoint_policy(a.run / "checkpoints" / a.checkpoint, env.action_space.low, env.action_space.high)
    env.close()
    for u in population().held_out:
        r = evaluate_user(policy, a.run, u, eval_seeds(a.episodes), EPISODE_STEPS, GaitCriteria())
        print(f"{a.run.name} {a.checkpoint} {u.name} {u.mass:.1f} kg: crutch gait {r['crutch_gait_episodes']}/"
              f"{r['episodes']}, falls {r['falls']}, crutch cost {r['crutch_cost']:.2f}, load "
              f"{r['crutch_load_user_bw']:.1f} % user BW, {r['mean_velocity']:.3f} m/s; failed: {r['failed']}",
              flush=True)


if __name__ == "__main__":
    main()
