"""Contact that holds (not a test): slide under a steady push, crutch-tip creep, and mj_step/s, for the model's
contact settings against the old ones (pyramidal cones, impratio 1, 3 no-slip iterations), and the model with the
frontal-plane joints.

    python benchmarks/contact.py [--seconds 2]

1. A block on four foot spheres (40 kg) and on one crutch tip (8 kg), pushed sideways at 0.3/0.6/0.8 μN for
   3 s after settling: mm moved (the test suite asserts < 2 mm at 0.8 μN for the model's settings).
2. The whole body, every hinge held at the standing pose by stiff joint springs, the pelvis free only forward
   and up, pushed forward at the pelvis by 0.1–0.7 × body weight for 3 s: mm the ball of the right foot slid.
3. Quiet standing under a joint-spring hold: crutch-tip creep in 4 s, and single-thread mj_step/s.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

from exocrutch import model as M

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_model import _slide_under_push  # noqa: E402  (the test's own block model)

SETTINGS = {"model (elliptic, impratio 100)": M.ModelConfig(),
            "old (pyramidal, impratio 1, noslip 3)": M.ModelConfig(cone="pyramidal", impratio=1.0,
                                                                   noslip_iterations=3),
            "model + frontal-plane joints (frontal_plane=True)": M.ModelConfig(frontal_plane=True)}


def _held_body(cfg: M.ModelConfig, forward_and_up_only: bool):
    """The model with every hinge held at ``stand`` by stiff implicit springs; optionally the pelvis on two
    slides (forward, up) instead of the free joint."""
    spec = M.build_spec(cfg)
    stand = spec.copy().compile()
    key = stand.key("stand").id
    if forward_and_up_only:
        spec.delete(spec.joint("root"))
        for k in list(spec.keys):
            spec.delete(k)
        pelvis = spec.body("Pelvis")
        pelvis.add_joint(name="px", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[1, 0, 0])
        pelvis.add_joint(name="pz", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, 1])
    model = spec.compile()
    data = mujoco.MjData(model)
    for name in M.joint_names(model):
        j, j0 = model.joint(name), stand.joint(name)
        data.qpos[j.qposadr[0]] = stand.key_qpos[key][j0.qposadr[0]]
        model.jnt_stiffness[j.id] = 2.0e4
        model.qpos_spring[j.qposadr[0]] = data.qpos[j.qposadr[0]]
        model.dof_damping[j.dofadr[0]] = 200.0
    if forward_and_up_only:
        data.qpos[model.joint("pz").qposadr[0]] = stand.key_qpos[key][2] - model.body("Pelvis").pos[2]
    else:
        data.qpos[:7] = stand.key_qpos[key][:7]
    return model, data


def body_push(cfg: M.ModelConfig, share_of_weight: float) -> float:
    model, data = _held_body(cfg, forward_and_up_only=True)
    mujoco.mj_step(model, data, 1000)
    ball = model.geom("foot_r_ball_med").id
    x0 = data.geom_xpos[ball, 0]
    data.xfrc_applied[model.body("Pelvis").id, 0] = share_of_weight * M.total_mass(model) * 9.81
    mujoco.mj_step(model, data, 1500)
    return 1000 * abs(data.geom_xpos[ball, 0] - x0)


def standing(cfg: M.ModelConfig, seconds: float) -> tuple[float, float]:
    """(crutch-tip creep in 4 s [mm], mj_step/s) in quiet standing."""
    model, data = _held_body(cfg, forward_and_up_only=False)
    mujoco.mj_step(model, data, 250)
    tip = model.geom("crutch_r").id
    p0 = data.geom_xpos[tip, :2].copy()
    mujoco.mj_step(model, data, 2000)
    creep = 1000 * float(np.linalg.norm(data.geom_xpos[tip, :2] - p0))
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        mujoco.mj_step(model, data, 100)
        n += 100
    return creep, n / (time.perf_counter() - t0)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=2.0, help="timing per setting")
    args = ap.parse_args()
    for name, cfg in SETTINGS.items():
        print(f"== {name}")
        for kind, mass in (("foot", 40.0), ("crutch", 8.0)):
            moved = [_slide_under_push(cfg, kind, mass, f) for f in (0.3, 0.6, 0.8)]
            print(f"  {kind} block pushed at 0.3/0.6/0.8 μN for 3 s: " + " / ".join(f"{m:.1f}" for m in moved) + " mm")
        slid = [body_push(cfg, f) for f in (0.1, 0.3, 0.5, 0.7)]
        print("  whole body pushed at 0.1/0.3/0.5/0.7 × BW: ball of the right foot slid "
              + " / ".join(f"{s:.1f}" for s in slid) + " mm")
        creep, rate = standing(cfg, args.seconds)
        print(f"  quiet standing: crutch-tip creep {creep:.2f} mm in 4 s; {rate:,.0f} mj_step/s (1 thread)")


if __name__ == "__main__":
    main()
