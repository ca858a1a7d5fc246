"""How much does late or noisy sensing shake the action, and the loaded feet?

Runs each policy in the nominal world and under the stress suite's sensor noise and control latency (the same
``Perturbation`` the suite applies; reset seeds 30000 onwards) and prints, per world, the step-to-step change of
the action the policy commands, ``Σ_i (a_i,t − a_i,t−1)²`` (what ``rewards.r_action_rate`` penalises; mean and
90th percentile over the steps), and the floor speed of the loaded foot spheres (``foot_slip_speed``, what
``rewards.r_foot_slip`` penalises) [m/s]. A policy that passes noise to its motors shows it in both.

    python experiments/action_jitter.py RUN [RUN ...] [--episodes 3] [--seconds 8] [--noise 0.5,1] [--latency 1,2]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from gymnasium.utils import seeding

from exocrutch.envs.core import Sim
from exocrutch.envs.exo_env import task_config
from exocrutch.envs.perturb import Perturbation, Perturber
from exocrutch.ppo import load_policy
from exocrutch.study.evaluate import load_run_config
from exocrutch.study.stress import STRESS_SEED_BASE


def jitter(run: Path, world: Perturbation, episodes: int, steps: int) -> tuple[float, float, float, int]:
    """(mean and 90th percentile of Σ Δa² per step, mean foot-slip speed [m/s], episodes that fell)."""
    cfg = task_config(**dict(load_run_config(run).get("env_kwargs") or {}))
    policy = load_policy(run / "policy.pt")
    sim = Sim(cfg, num_envs=episodes)
    perturber = Perturber(sim)
    for i in range(episodes):
        sim.reset_state(i, seeding.np_random(STRESS_SEED_BASE + i)[0])
        perturber.reset(i, world, np.random.default_rng([STRESS_SEED_BASE + i, 1]))
    alive = np.ones(episodes, dtype=bool)
    change, slip, previous = [], [], None
    for _ in range(steps):
        commanded = np.clip(policy.act(perturber.observe(sim.observation()), deterministic=True), -1.0, 1.0)
        if previous is not None:
            change.append(np.sum((commanded - previous) ** 2, axis=1)[alive])
        previous = commanded
        perturber.before_step()
        unstable = sim.step(perturber.action(commanded))
        perturber.after_step()
        _, q, healthy = sim.step_outcome(commanded)
        slip.append(q["foot_slip_speed"][alive])
        alive &= healthy & ~unstable
        if not alive.any():
            break
    change = np.concatenate(change)
    return float(change.mean()), float(np.percentile(change, 90)), float(np.concatenate(slip).mean()), \
        int((~alive).sum())


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--noise", default="0.5,1", help="noise levels (× envs.perturb.NOISE_SCALES)")
    ap.add_argument("--latency", default="1,2", help="latencies in control steps of 10 ms")
    a = ap.parse_args(argv)
    worlds = [("nominal", Perturbation())]
    worlds += [(f"noise {x}", Perturbation(noise_level=float(x))) for x in a.noise.split(",") if x]
    worlds += [(f"latency {int(x) * 10} ms", Perturbation(latency_steps=int(x))) for x in a.latency.split(",") if x]
    steps = int(round(a.seconds / 0.01))
    print("| run | world | Σ Δa² per step: mean | 90th pct | foot slip speed [m/s] | fell |")
    print("|---|---|---|---|---|---|")
    for run in a.runs:
        for name, world in worlds:
            mean, p90, slip, fell = jitter(run, world, a.episodes, steps)
            print(f"| {run.name} | {name} | {mean:.3f} | {p90:.3f} | {slip:.4f} | {fell}/{a.episodes} |")


if __name__ == "__main__":
    main()
