"""The least crutch load a quasi-static balance needs along the `gait` preset's reference cycle.

At each phase of the reference four-point gait (the model posed kinematically on it, pelvis fixed), the body
weight must be carried by the supports the reference has on the ground: the eight foot spheres of the stance
feet and the crutch tips in their stance, each pushing up (>= 0), with the centre of mass over the centre of
pressure (force and the two horizontal moments balanced). The share the crutches must carry at the least is a
bounded least-squares problem (``scipy.optimize.lsq_linear``): minimise the crutch forces' squares (eq. 15's
d_r² + d_l², as F = k d) subject to that balance. Dynamics (accelerations, the arms' grip) are ignored, so this
is the share that the geometry alone asks of the crutches; a policy can only go below it by moving its centre
of mass off the reference.

    python benchmarks/static_crutch_share.py [--lateral 0.05,0.15,0.25] [--phases 200] [--runs RUN...] [--crutch-rise H]
                                             [--com-shift 0,0.02,0.04,0.06] [--sway 0,0.04,0.08] [--foot-shift 0]

Prints, per crutch-tip lateral offset (``EnvConfig.crutch_tip_lateral``), the minimum crutch load as % body
weight: mean over the cycle, mean over the feet's swings (one foot and two crutches on the ground) and peak.
With ``--runs`` (run folders with policy.pt, on the `gait` preset's 15 cm tips), each policy's measured crutch
load over one evaluation episode (reset seed 10000), per quarter of the gait cycle (which support the reference
swings), beside the static least share of that quarter, and each quarter's part of the Table V crutch cost;
and, in the steps with one crutch unloaded, how far the planted one's spring is compressed (eq. 17 asks 3 mm);
with ``--crutch-rise H`` also with the reference's planted crutch tips H metres above the floor
(``EnvConfig.crutch_rise``). ``--com-shift`` asks what frontal-plane
freedom would buy, which the paper's sagittal joints do not have (a hip ab/adduction or a sideways trunk lean):
the least share with the centre of mass moved the given distances sideways toward the stance foot while a foot
swings (never past the foot's centre), on the preset's 15 cm tips. ``--sway`` answers it on the model with the
frontal-plane joints (``frontal_plane``), posed on its reference with the pelvis swaying the given distances over
the stance foot (``lateral_sway``), the supports on their tracks; ``--foot-shift`` places the reference's feet
(``EnvConfig.foot_shift``, the `gait` preset's −0.06 m by default).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import mujoco
import numpy as np
from scipy.optimize import lsq_linear

from exocrutch.envs.config import EnvConfig
from exocrutch.envs.core import compiled_model, reference_gait
from exocrutch.envs.reference import SUPPORTS, SWING_START, in_stance, pose

FOOT_SPHERES = ("heel_med", "heel_lat", "ball_med", "ball_lat")
#: the balance rows outweigh the objective by this factor (equality constraints as heavy least-squares rows)
BALANCE_WEIGHT = 1e4
#: a small cost on the foot forces makes the split among a foot's four spheres unique
FOOT_REGULARISER = 1e-3


def support_points(model) -> list[list[int]]:
    """Geom ids of each support's contact points, in ``SUPPORTS`` order (four spheres per foot, one tip)."""
    out = []
    for s in SUPPORTS:
        names = [f"{s}_{p}" for p in FOOT_SPHERES] if s.startswith("foot") else [s]
        out.append([model.geom(n).id for n in names])
    return out


def least_crutch_share(points_xy: np.ndarray, is_crutch: np.ndarray, com_xy: np.ndarray) -> float:
    """Least total crutch force / body weight with which ``points_xy`` (M, 2) balance a unit weight at
    ``com_xy``: forces f >= 0, Σf = 1, Σ f·p = com, minimising Σ_crutch f²."""
    balance = np.vstack([np.ones(len(points_xy)), points_xy.T])  # (3, M)
    target = np.r_[1.0, com_xy]
    cost = np.diag(np.where(is_crutch, 1.0, FOOT_REGULARISER))
    a = np.vstack([BALANCE_WEIGHT * balance, cost])
    b = np.r_[BALANCE_WEIGHT * target, np.zeros(len(points_xy))]
    res = lsq_linear(a, b, bounds=(0.0, np.inf))
    residual = np.abs(balance @ res.x - target).max()
    if residual > 1e-3:  # the centre of mass is outside the support polygon: no static balance
        return float("nan")
    return float(res.x[is_crutch].sum())


def toward(com_y: float, foot_y: float, shift: float) -> float:
    """``com_y`` moved ``shift`` sideways toward ``foot_y``, never past it."""
    return com_y + np.clip(foot_y - com_y, -shift, shift)


def cycle_shares(lateral: float, phases: int, com_shift: float = 0.0, sway: float | None = None,
                 foot_shift: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Least crutch share at ``phases`` phases of the reference, and whether a foot swings there; with
    ``com_shift`` the centre of mass moved that far sideways toward the stance foot while the other swings; with
    ``sway`` the model with the frontal-plane joints on its reference swaying that far (``lateral_sway``); with
    ``foot_shift`` the reference's feet placed so (``EnvConfig.foot_shift``)."""
    frontal = {} if sway is None else {"frontal_plane": True, "lateral_sway": sway}
    if foot_shift is not None:
        frontal["foot_shift"] = foot_shift
    cfg = EnvConfig.from_preset("gait", crutch_tip_lateral=lateral, **frontal)
    model, ref = compiled_model(cfg), reference_gait(cfg)
    data = mujoco.MjData(model)
    groups = support_points(model)
    p = np.arange(phases) / phases
    stance = in_stance(p)
    shares = np.zeros(phases)
    for k in range(phases):
        pose(model, data, ref, p[k])
        mujoco.mj_comPos(model, data)
        ids = [g for s, grp in enumerate(groups) if stance[k, s] for g in grp]
        crutch = np.array([model.geom(g).name.startswith("crutch") for g in ids])
        com = data.subtree_com[0, :2].copy()
        if stance[k, :2].sum() == 1:  # one foot on the ground
            foot = groups[int(np.flatnonzero(stance[k, :2])[0])]
            com[1] = toward(com[1], data.geom_xpos[foot, 1].mean(), com_shift)
        shares[k] = least_crutch_share(data.geom_xpos[ids, :2], crutch, com)
    return shares, ~stance[:, :2].all(axis=1)


def quarter_of(phase: np.ndarray) -> np.ndarray:
    """Index into ``QUARTERS`` of the support that the reference swings at ``phase``."""
    return np.floor((np.asarray(phase) % 1.0) * 4).astype(int)


#: the support swinging in each quarter of the cycle, in phase order
QUARTERS = tuple(sorted(SWING_START, key=SWING_START.get))


def planted_compression(d: np.ndarray, force: np.ndarray, body_weight: float) -> tuple[float, float, float]:
    """Where eq. 17 binds: in the steps with exactly one crutch unloaded (below the gait analysis's lift-off
    share), the share of such steps and the other (planted) crutch's spring compression [m] at the median and the
    5th percentile. ``d``, ``force``: (T, 2)."""
    from exocrutch.study.gaitanalysis import GaitCriteria

    unloaded = force < GaitCriteria.liftoff_bw * body_weight
    one = unloaded[:, 0] ^ unloaded[:, 1]
    planted = np.where(unloaded[:, 0], d[:, 1], d[:, 0])[one]
    if planted.size == 0:
        return 0.0, float("nan"), float("nan")
    return float(one.mean()), float(np.median(planted)), float(np.percentile(planted, 5))


def measured_by_quarter(run_dir: str, seed: int = 10000, steps: int = 2000,
                        **env_kwargs) -> tuple[np.ndarray, np.ndarray, tuple[float, float, float]]:
    """A policy's mean crutch load (share of body weight) in each quarter of its gait clock, each quarter's part
    of its Table V crutch cost (the parts add up to the episode's cost) and :func:`planted_compression`, one
    episode, in its run's environment with ``env_kwargs`` changed."""
    from exocrutch.ppo import load_policy
    from exocrutch.study.evaluate import crutch_cost, make_eval_env

    policy, env = load_policy(f"{run_dir}/policy.pt"), make_eval_env(run_dir, steps, **env_kwargs)
    obs, _ = env.reset(seed=seed)
    sim, phase, d, force = env.unwrapped.sim, [], [], []
    for _ in range(steps):
        phase.append(float(sim.phase[0]))  # the phase the action is taken at
        obs, _, term, trunc, info = env.step(policy.act(np.asarray(obs), deterministic=True))
        d.append((info["crutch_displacement_r"], info["crutch_displacement_l"]))
        force.append((info["crutch_force_r"], info["crutch_force_l"]))
        if term or trunc:
            break
    env.close()
    q, d, force = quarter_of(np.array(phase)), np.array(d).reshape(-1, 2), np.array(force).reshape(-1, 2)
    load = force.sum(axis=1) / sim.body_weight
    cost = [crutch_cost(d[q == i, 0], d[q == i, 1]) * np.mean(q == i) for i in range(4)]
    planted = planted_compression(d, force, sim.body_weight)
    return np.array([load[q == i].mean() for i in range(4)]), np.array(cost), planted


def compare_runs(runs: list[str], phases: int, crutch_rise: float | None) -> None:
    shares, _ = cycle_shares(EnvConfig.from_preset("gait").crutch_tip_lateral, phases)
    floor = [np.nanmean(shares[quarter_of(np.arange(phases) / phases) == i]) for i in range(4)]
    print("\n| crutch load by quarter (% BW) | " + " | ".join(f"{s} swings" for s in QUARTERS) + " | mean |")
    print("|---|" + "---:|" * 5)
    print("| static least share | " + " | ".join(f"{100 * f:.1f}" for f in floor) + f" | {100 * np.mean(floor):.1f} |")
    costs, planted = {}, {}
    for r in runs:
        m, costs[r], planted[r] = measured_by_quarter(r)
        print(f"| {r} | " + " | ".join(f"{100 * x:.1f}" for x in m) + f" | {100 * np.mean(m):.1f} |")
        if crutch_rise is not None:  # the same policy with the planted tips raised in the reference
            m, _, _ = measured_by_quarter(r, crutch_rise=crutch_rise)
            print(f"| {r}, tips {1000 * crutch_rise:g} mm up | " + " | ".join(f"{100 * x:.1f}" for x in m)
                  + f" | {100 * np.mean(m):.1f} |")
    print("\n| crutch cost by quarter (Table V's, each quarter's part) | "
          + " | ".join(f"{s} swings" for s in QUARTERS) + " | episode |")
    print("|---|" + "---:|" * 5)
    for r, c in costs.items():
        print(f"| {r} | " + " | ".join(f"{x:.3f}" for x in c) + f" | {c.sum():.3f} |")
    print("\n| one crutch unloaded: the planted one's spring | share of steps | median compression (mm) | 5th percentile (mm) |")
    print("|---|---:|---:|---:|")
    for r, (share, median, p5) in planted.items():
        print(f"| {r} | {share:.2f} | {1000 * median:.2f} | {1000 * p5:.2f} |")


def print_com_shifts(shifts: list[float], phases: int) -> None:
    lateral = EnvConfig.from_preset("gait").crutch_tip_lateral
    print(f"\n| centre of mass moved toward the stance foot | least crutch load, cycle mean (% BW) | "
          f"in the feet's swings | peak |   (tips {100 * lateral:.0f} cm beside the feet)")
    print("|---|---:|---:|---:|")
    for shift in shifts:
        shares, foot_swing = cycle_shares(lateral, phases, shift)
        ok = ~np.isnan(shares)
        print(f"| {100 * shift:.0f} cm | {100 * np.mean(shares[ok]):.1f} | {100 * np.mean(shares[ok & foot_swing]):.1f} "
              f"| {100 * np.max(shares[ok]):.1f} |")


def print_sways(sways: list[float], phases: int, foot_shift: float | None) -> None:
    cfg = EnvConfig.from_preset("gait")
    lateral, feet = cfg.crutch_tip_lateral, cfg.foot_shift if foot_shift is None else foot_shift
    print(f"\n| frontal-plane model, pelvis sway over the stance foot | least crutch load, cycle mean (% BW) | "
          f"in the feet's swings | peak |   (tips {100 * lateral:.0f} cm beside the feet, foot_shift {feet:+.2f} m)")
    print("|---|---:|---:|---:|")
    for sway in sways:
        shares, foot_swing = cycle_shares(lateral, phases, sway=sway, foot_shift=foot_shift)
        ok = ~np.isnan(shares)
        print(f"| {100 * sway:.0f} cm | {100 * np.mean(shares[ok]):.1f} | {100 * np.mean(shares[ok & foot_swing]):.1f} "
              f"| {100 * np.max(shares[ok]):.1f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lateral", default="0.05,0.15,0.25", help="crutch-tip lateral offsets [m], comma-separated")
    ap.add_argument("--phases", type=int, default=200)
    ap.add_argument("--runs", nargs="*", default=[], help="run folders whose policies' crutch load to compare")
    ap.add_argument("--crutch-rise", type=float, default=None,
                    help="with --runs: also run each policy with the reference's planted tips this high [m]")
    ap.add_argument("--com-shift", default=None,
                    help="centre-of-mass shifts toward the stance foot [m], comma-separated, e.g. 0,0.02,0.04")
    ap.add_argument("--sway", default=None,
                    help="the frontal-plane model's reference sways [m] (lateral_sway), comma-separated, e.g. 0,0.04")
    ap.add_argument("--foot-shift", type=float, default=None,
                    help="with --sway: the reference's foot_shift [m] (default: the gait preset's)")
    args = ap.parse_args()
    try:
        laterals = [float(x) for x in args.lateral.split(",")]
    except ValueError:
        ap.error(f"--lateral {args.lateral!r}: give offsets in metres, comma-separated, e.g. 0.05,0.15")
    try:
        shifts = [float(x) for x in args.com_shift.split(",")] if args.com_shift is not None else []
    except ValueError:
        ap.error(f"--com-shift {args.com_shift!r}: give shifts in metres, comma-separated, e.g. 0,0.02,0.04")
    try:
        sways = [float(x) for x in args.sway.split(",")] if args.sway is not None else []
    except ValueError:
        ap.error(f"--sway {args.sway!r}: give sways in metres, comma-separated, e.g. 0,0.04,0.08")
    if any(x < 0 for x in sways):
        ap.error(f"--sway {args.sway!r}: sways must be >= 0")
    missing = [r for r in args.runs if not Path(r, "policy.pt").is_file()]
    if missing:
        ap.error(f"--runs {missing[0]}: no policy.pt there (a run folder after exocrutch select, or train)")
    print("| crutch tips beside the feet | least crutch load, cycle mean (% BW) | in the feet's swings | peak | "
          "phases without static balance |")
    print("|---|---:|---:|---:|---:|")
    for lateral in laterals:
        shares, foot_swing = cycle_shares(lateral, args.phases)
        ok = ~np.isnan(shares)
        print(f"| {100 * lateral:.0f} cm | {100 * np.mean(shares[ok]):.1f} | "
              f"{100 * np.mean(shares[ok & foot_swing]):.1f} | {100 * np.max(shares[ok]):.1f} | "
              f"{np.sum(~ok)} of {args.phases} |")
    if shifts:
        print_com_shifts(shifts, args.phases)
    if sways:
        print_sways(sways, args.phases, args.foot_shift)
    if args.runs:
        compare_runs(args.runs, args.phases, args.crutch_rise)


if __name__ == "__main__":
    main()
