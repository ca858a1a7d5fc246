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
- the share of steps at which each frontal-plane action is at its ±1 limit (the model with ``frontal_plane``);
- with ``--torsion``, the yaw moment that the floor puts on each loaded foot (above 50 N) through its spheres'
  tangential forces, about the spheres' centre, median and 90th percentile over the episode's steps: a foot
  twisted on the floor slides its spheres in opposite directions, which sums travel but nets little.

- with ``--gain PREFIX=KP,KD`` (repeatable), the episodes run with those servo gains on the motors whose names start
  with PREFIX (e.g. ``ankle_inversion=300,15``), the trained policy unchanged, and ``--episodes N`` runs N
  episodes (reset seeds 10000, 10001, ...) and reports each one's verdict too.

    python benchmarks/foot_slide.py RUN_DIR... [--steps 2000] [--noslip 0,10] [--zero] [--torsion]
                                    [--gain PREFIX=KP,KD] [--episodes N]
"""
from __future__ import annotations

import argparse
from pathlib import Path

import mujoco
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


def foot_yaw_moments(model, data, geoms) -> list[float]:
    """|Mz| [N·m] of the floor's tangential forces on each foot's four spheres (``geoms``, feet in order) about
    their centre; NaN for a foot carrying under 50 N."""
    load, tangential = np.zeros(len(geoms)), np.zeros((len(geoms), 2))
    force = np.zeros(6)
    for c in range(data.ncon):
        con = data.contact[c]
        for k, g in enumerate(geoms):
            if g in (con.geom1, con.geom2):
                mujoco.mj_contactForce(model, data, c, force)  # in the contact frame, on geom2
                load[k] += force[0]
                tangential[k] += (force[:3] @ con.frame.reshape(3, 3))[:2] * (1 if con.geom2 == g else -1)
    out = []
    for f in range(len(geoms) // 4):
        part = slice(4 * f, 4 * f + 4)
        r = data.geom_xpos[geoms[part], :2] - data.geom_xpos[geoms[part], :2].mean(axis=0)
        moment = np.sum(r[:, 0] * tangential[part, 1] - r[:, 1] * tangential[part, 0])
        out.append(abs(moment) if load[part].sum() > 50.0 else np.nan)
    return out


def set_gains(env, gains: list[str]) -> None:
    """``PREFIX=KP,KD``: position-servo gains on the motors whose names start with PREFIX (force = kp·(target − q)
    − kd·q̇, as ``envs.core.load_model`` installs them)."""
    model = env.unwrapped.sim.model
    for g in gains:
        prefix, values = g.split("=")
        kp, kd = (float(v) for v in values.split(","))
        hit = [a for a in range(model.nu) if model.actuator(a).name.startswith(prefix)]
        if not hit:
            raise SystemExit(f"--gain {g}: no motor's name starts with {prefix!r}")
        for a in hit:
            model.actuator_gainprm[a, 0] = kp
            model.actuator_biasprm[a, 1:3] = [-kp, -kd]


def torsion(run: Path, steps: int, gains: list[str]) -> str:
    """The feet's yaw moments over the policy's deterministic episode: median and 90th percentile, per foot."""
    env = make_eval_env(run, max_steps=steps)
    set_gains(env, gains)
    sim, policy = env.unwrapped.sim, load_policy(run / "policy.pt")
    data = env.unwrapped.data  # the env keeps it at its state and motor targets
    geoms = list(sim.idx.spring_geoms[:8])  # the feet's spheres, right then left
    obs, _ = env.reset(seed=EVAL_SEED_BASE)
    moments = []
    for _ in range(steps):
        obs, _, terminated, truncated, _ = env.step(policy.act(obs, deterministic=True))
        if terminated or truncated:
            break
        moments.append(foot_yaw_moments(sim.model, data, geoms))
    env.close()
    m = np.array(moments)
    return "; ".join(f"{foot}: {np.nanmedian(m[:, k]):.1f} (p90 {np.nanpercentile(m[:, k], 90):.1f})"
                     for k, foot in enumerate(FEET))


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
    ap.add_argument("--torsion", action="store_true", help="also the feet's yaw moments [N·m] in the policy's episode")
    ap.add_argument("--gain", action="append", default=[], help="PREFIX=KP,KD: servo gains of the motors named PREFIX*")
    ap.add_argument("--episodes", type=int, default=1, help="episodes per policy (reset seeds 10000, 10001, ...)")
    args = ap.parse_args()
    print(f"servo gains: {', '.join(args.gain) or 'the runs own'}")
    print("run | policy | noslip | reset seed | steps | slip (cm/step) | foot: travel (|x|, |y|) / net over pressed "
          "runs [cm] | frontal actions at ±1 (share of steps) | verdict")
    for run in args.runs:
        kinds = ["policy"] + (["zero residual"] if args.zero else [])
        for kind in kinds:
            for noslip in (int(v) for v in args.noslip.split(",")):
                for episode in range(args.episodes):
                    episode_row(run, kind, noslip, EVAL_SEED_BASE + episode, args)
        if args.torsion:
            print(f"{run} | floor's yaw moment on each loaded foot, median (p90) [N·m]: "
                  f"{torsion(run, args.steps, args.gain)}", flush=True)


def episode_row(run: Path, kind: str, noslip: int, seed: int, args) -> None:
    """One episode of the run's policy (or its reference with a zero residual): its slip, split, and verdict."""
    env = make_eval_env(run, max_steps=args.steps)
    env.unwrapped.sim.model.opt.noslip_iterations = noslip
    set_gains(env, args.gain)
    policy = Recording(load_policy(run / "policy.pt") if kind == "policy"
                       else ZeroResidual(env.action_space.shape[0]))
    tr, _ = rollout(policy, env, seed=seed, max_steps=args.steps)
    gait = analyse(tr)
    feet = "; ".join(f"{f}: {s['travel']:.1f} ({s['x']:.1f}, {s['y']:.1f}) / {s['net']:.1f}"
                     for f, s in split_slip(tr).items())
    limits = at_limit(env, policy.actions) if kind == "policy" else "-"
    verdict = "crutch gait" if gait.crutch_gait else "no (" + ", ".join(gait.failed) + ")"
    print(f"{run} | {kind} | {noslip} | seed {seed} | {len(tr.x_velocity)} | "
          f"{gait.metrics['foot_slip_cm_per_step']:.2f} | {feet} | {limits} | {verdict}", flush=True)
    env.close()


if __name__ == "__main__":
    main()
