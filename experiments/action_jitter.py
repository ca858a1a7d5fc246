"""How much does late or noisy sensing shake the action, and the loaded feet?

Runs each policy in the nominal world and under the stress suite's sensor noise and control latency (the suite's
own batched episodes, ``stress.run_batch``: the same reset seeds 30000 onwards and ``Perturbation`` s) and prints,
per world, the step-to-step change of the action the policy commands, ``Σ_i (a_i,t − a_i,t−1)²`` (what
``rewards.r_action_rate`` penalises; mean and 90th percentile over the steps of the episodes still upright), and
the feet's slip per step of the gait analysis (the verdict's ``foot_slip`` criterion, mean over the upright
episodes) [cm]. A policy that passes noise to its motors shows it in both.

    python experiments/action_jitter.py RUN [RUN ...] [--episodes 3] [--seconds 8] [--noise 0.5,1] [--latency 1,2]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from exocrutch.envs.core import compiled_model
from exocrutch.envs.exo_env import task_config
from exocrutch.envs.perturb import Perturbation
from exocrutch.ppo import load_policy
from exocrutch.study.evaluate import load_run_config
from exocrutch.study.gaitanalysis import analyse
from exocrutch.study.stress import STRESS_SEED_BASE, run_batch, trajectory


class Recording:
    """``policy`` that keeps each batch of actions it commands (clipped to [−1, 1], as the motors take them)."""

    def __init__(self, policy):
        self.policy, self.actions = policy, []

    def act(self, obs, deterministic=True):
        a = self.policy.act(obs, deterministic=deterministic)
        self.actions.append(np.clip(a, -1.0, 1.0))
        return a


def jitter(run: Path, world: Perturbation, episodes: int, seconds: float) -> tuple[float, float, float, int]:
    """(mean and 90th percentile of Σ Δa² per step, mean slip per step [cm], episodes that fell)."""
    cfg = task_config(**dict(load_run_config(run).get("env_kwargs") or {}))
    policy = Recording(load_policy(run / "policy.pt"))
    seeds = [STRESS_SEED_BASE + i for i in range(episodes)]
    rngs = [np.random.default_rng([s, 1]) for s in seeds]  # as the suite: the world's draws apart from the reset's
    steps = int(round(seconds / (compiled_model(cfg).opt.timestep * cfg.frame_skip)))
    sim, rec, ends, fell, x0 = run_batch(policy, cfg, [world] * episodes, seeds, steps, rngs)
    a = np.stack(policy.actions)  # (steps, episodes, n_act)
    change = np.sum(np.diff(a, axis=0) ** 2, axis=2)
    kept = np.concatenate([change[:ends[i] - 1, i] for i in range(episodes)])
    slips = [analyse(trajectory(sim, rec, i, int(ends[i]), bool(fell[i]), seeds[i], float(x0[i]))).metrics.get(
        "foot_slip_cm_per_step") for i in range(episodes) if not fell[i]]
    slips = [x for x in slips if x is not None]
    return (float(kept.mean()), float(np.percentile(kept, 90)), float(np.mean(slips)) if slips else float("nan"),
            int(fell.sum()))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--noise", default="0.5,1", help="noise levels (× envs.perturb.NOISE_SCALES)")
    ap.add_argument("--latency", default="1,2", help="latencies in control steps (10 ms at 100 Hz)")
    a = ap.parse_args(argv)
    worlds = [("nominal", Perturbation())]
    worlds += [(f"noise {x}", Perturbation(noise_level=float(x))) for x in a.noise.split(",") if x]
    worlds += [(f"latency {int(x) * 10} ms", Perturbation(latency_steps=int(x))) for x in a.latency.split(",") if x]
    print("| run | world | Σ Δa² per step: mean | 90th pct | foot slip [cm/step] | fell |")
    print("|---|---|---|---|---|---|")
    for run in a.runs:
        for name, world in worlds:
            mean, p90, slip, fell = jitter(run, world, a.episodes, a.seconds)
            print(f"| {run.name} | {name} | {mean:.3f} | {p90:.3f} | {slip:.2f} | {fell}/{a.episodes} |")


if __name__ == "__main__":
    main()
