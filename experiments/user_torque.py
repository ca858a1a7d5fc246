"""Why a policy falls on a user: motor saturation and how it falls, per user of the population.

Runs the policy of RUN deterministically on each named user (one 20 s episode, reset seed 10000, the user's own
model and reference gait, as `exocrutch users` does) and prints per user: seconds upright, the trunk pitch at the
end, and per leg motor the share of steps at >= 97 % of its torque limit and its rms torque. Measured for
docs/users.md ("One controller for many users").

    .venv/bin/python experiments/user_torque.py runs/gait_population/w40000-s0 clinic-02 clinic-14
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from exocrutch.population import population
from exocrutch.ppo import load_policy
from exocrutch.study.evaluate import make_eval_env, rollout


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("users", nargs="+", help="user names of the clinic population, or 'subject'")
    a = ap.parse_args()
    policy = load_policy(a.run / "policy.pt")
    by_name = {u.name: u for u in population().users}
    for name in a.users:
        user = None if name == "subject" else by_name[name]
        env = make_eval_env(a.run, 2000, population=None, **({} if user is None else user.env_kwargs()))
        sim = env.unwrapped.sim
        legs = [i for i in sim.actuated if sim.model.actuator(int(i)).name.startswith(("hip", "knee", "ankle"))]
        names = [sim.model.actuator(int(i)).name for i in sim.actuated]
        limit = np.array([sim.model.actuator(int(i)).ctrlrange[1] * sim.model.actuator(int(i)).gear[0]
                          for i in sim.actuated])
        tr, _ = rollout(policy, env, 10000, 2000)
        env.close()
        tau = np.abs(tr.torque)
        cols = [k for k, i in enumerate(sim.actuated) if i in legs]
        sat = {names[k]: round(float((tau[:, k] >= 0.97 * limit[k]).mean()), 2) for k in cols}
        rms = {names[k]: int(round(float(np.sqrt((tau[:, k] ** 2).mean())))) for k in cols}
        who = "subject" if user is None else f"{user.name} {user.height:.3f} m {user.mass:.1f} kg {user.sex}"
        print(f"{who}: {'fell at %.2f s' % tr.duration if tr.terminated else 'upright 20 s'}, trunk pitch last "
              f"{np.degrees(tr.trunk_pitch[-1]):+.1f} deg\n  at the torque limit {sat}\n  rms torque [N m] {rms}")


if __name__ == "__main__":
    main()
