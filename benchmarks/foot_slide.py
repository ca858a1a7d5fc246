"""Where the gait analysis's foot slip comes from: the floor travel of the pressed foot spheres, split up.

The verdict's foot slip (``gaitanalysis.foot_slip``) sums, per control step, the horizontal travel of each foot
contact sphere that carries more than 10 N at both ends of the step. This script runs each policy's deterministic
episode (reset seed 10000, ``--steps`` control steps) and splits that sum:

- forward (|Δx|) and sideways (|Δy|) travel, per foot, in cm;
- the net displacement of each sphere over each pressed run (landing to lift-off), beside its summed travel:
  a slide back and forth sums far more travel than it nets;
- with ``--noslip 10``, the same episode with MuJoCo's post-solver no-slip iterations: they remove any sliding that
  the friction cones could hold, so slip that stays is at the cones' edge (friction saturated), not the soft
  contacts' creep;
- with ``--zero``, also the run's reference replayed with a zero residual (the PD tracking the reference alone);
- the share of steps at which each frontal-plane action is at its ±1 limit (the model with ``frontal_plane``).

    python benchmarks/foot_slide.py RUN_DIR... [--steps 2000] [--noslip 0,10] [--zero]
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from exocrutch.model import FRONTAL_JOINTS
from exocrutch.ppo.policy import load_policy
from exocrutch.study.evaluate import EVAL_SEED_BASE, make_eval_env, rollout
from exocrutch.study.gaitanalysis import FEET, SUPPORT_POINTS, GaitCriteria, analyse, runs

PRESSED_N = GaitCriteria.slip_load  # the verdict's pressed-sphere load


def split_slip(tr) -> dict[str, float]:
    """Per foot, in cm: the pressed spheres' summed |Δx|, |Δy| and travel, and the net displacement over pressed runs
    (each the mean over the foot's four spheres, as the verdict's)."""
    out = {}
    for foot in FEET:
        pts = list(SUPPORT_POINTS[foot])
        step = np.diff(tr.contact_position[:, pts, :2], axis=0)
        load = tr.contact_load[:, pts]
        both = (load[1:] > PRESSED_N) & (load[:-1] > PRESSED_N)
        net = 0.0
        for k, p in enumerate(pts):
            pos = tr.contact_position[:, p, :2]
            starts, lengths, pressed = runs(load[:, k] > PRESSED_N)
            for a, n in zip(starts[pressed], lengths[pressed]):
                net += np.linalg.norm(pos[a + n - 1] - pos[a])
        out[foot] = {"x": 100 * float((np.abs(step[..., 0]) * both).sum(0).mean()),
                     "y": 100 * float((np.abs(step[..., 1]) * both).sum(0).mean()),
                     "travel": 100 * float((np.linalg.norm(step, axis=-1) * both).sum(0).mean()),
                     "net": 100 * net / len(pts)}
    return out


class ZeroResidual:
    """The reference gait alone: a zero action is a zero residual about its PD targets."""

    def __init__(self, n: int):
        self.n = n

    def act(self, obs, deterministic: bool = True) -> np.ndarray:
        return np.zeros(self.n)


class Recording:
    """Wraps a policy and keeps its clipped actions."""

    def __init__(self, policy):
        self.policy, self.actions = policy, []

    def act(self, obs, deterministic: bool = True) -> np.ndarray:
        a = np.asarray(self.policy.act(obs, deterministic=deterministic))
        self.actions.append(np.clip(a, -1.0, 1.0))
        return a


def at_limit(env, actions: list) -> str:
    """Per frontal-plane actuator, the share of steps with its action at the ±1 limit."""
    sim = env.unwrapped.sim
    names = [sim.model.actuator(int(a)).name for a in sim.actuated]
    a = np.abs(np.asarray(actions))
    return ", ".join(f"{n} {np.mean(a[:, k] > 0.99):.2f}" for k, n in enumerate(names) if n in FRONTAL_JOINTS)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path, help="run folders with policy.pt")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--noslip", default="0", help="comma-separated noslip_iterations to run each episode with")
    ap.add_argument("--zero", action="store_true", help="also replay each run's reference with a zero residual")
    args = ap.parse_args()
    print("run | policy | noslip | steps | slip (cm/step) | foot: travel (|x|, |y|) / net over pressed runs [cm] "
          "| frontal actions at ±1 (share of steps)")
    for run in args.runs:
        kinds = ["policy"] + (["zero residual"] if args.zero else [])
        for kind in kinds:
            for noslip in (int(v) for v in args.noslip.split(",")):
                env = make_eval_env(run, max_steps=args.steps)
                env.unwrapped.sim.model.opt.noslip_iterations = noslip
                policy = Recording(load_policy(run / "policy.pt") if kind == "policy"
                                   else ZeroResidual(env.action_space.shape[0]))
                tr, _ = rollout(policy, env, seed=EVAL_SEED_BASE, max_steps=args.steps)
                slip = analyse(tr).metrics["foot_slip_cm_per_step"]
                feet = "; ".join(f"{f}: {s['travel']:.1f} ({s['x']:.1f}, {s['y']:.1f}) / {s['net']:.1f}"
                                 for f, s in split_slip(tr).items())
                limits = at_limit(env, policy.actions) if kind == "policy" else "-"
                print(f"{run} | {kind} | {noslip} | {len(tr.x_velocity)} | {slip:.2f} | {feet} | {limits}", flush=True)
                env.close()


if __name__ == "__main__":
    main()
