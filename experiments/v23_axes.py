"""Trial v23: the `exocrutch` CLI on a frontal-plane model whose frontal joint axes cannot turn a foot about the
vertical. This wrapper patches the model builder before anything compiles; it is what v23 was trained, chosen and
evaluated with. The model option that replaced it is ``ModelConfig.frontal_axes = "level"`` (v24): the same joints
and axes, but there the body named ``foot_r`` is the foot. Here the name stays on the massless link between the
ankle's two joints (the URDF's ``RightFoot_f1``, which carries the pitch joint after the swap), so the reference
holds the inversion at its standing value and the policy observes that link instead of the foot.

- Ankle: the URDF puts inversion (about x) before the ankle's pitch (about y), so the inversion axis follows the
  shank's pitch (4-44 deg from horizontal through stance) and turning it turns the foot about the vertical. Here
  the two are swapped, pitch first and inversion in the foot (the anatomical order: talocrural, then subtalar).
- Hip: the ab/adduction axis is the pelvis' x, tilted 20 deg down with the standing pose's trunk lean. Here it is
  turned up by ``HIP_TILT`` rad (default 0.35) about the pelvis' y: horizontal in the reference pose.

With both, the reference's feet keep their yaw exactly (0.00 deg over stance; the URDF's axes: 0.65 deg, and the
two feet's yaw differs by up to 0.89 deg over a double support): `python experiments/v23_axes.py --check`.

    python experiments/v23_axes.py train --preset gait ... (any exocrutch command; experiments/queue.sh v23)
    python experiments/v23_axes.py --help        (this text; `... train --help`: the command's own)
"""
import os
import sys

import numpy as np

import exocrutch.model as M

_load = M._load_human


def _anatomical(cfg):
    spec = _load(cfg)
    if not cfg.frontal_plane:
        return spec
    tilt = float(os.environ.get("HIP_TILT", "0.35"))
    for side in ("Right", "Left"):
        spec.joint(f"j{side}Hip_rotx").axis = [np.cos(tilt), 0.0, np.sin(tilt)]
        inv, pitch = spec.joint(f"j{side}Ankle_rotx"), spec.joint(f"j{side}Ankle_roty")
        r_inv, r_pitch = list(inv.range), list(pitch.range)
        inv.name, pitch.name = "swap", f"j{side}Ankle_rotx"  # the distal joint becomes the inversion
        inv.name = f"j{side}Ankle_roty"
        inv.axis, pitch.axis = [0, 1, 0], [1, 0, 0]
        inv.range, pitch.range = r_pitch, r_inv
    return spec


M._load_human = _anatomical


def check() -> None:
    """The reference's foot yaw over stance, and the two feet's yaw difference over double support."""
    import gymnasium as gym
    import mujoco

    import exocrutch  # noqa: F401
    from exocrutch.envs.reference import SUPPORTS, in_stance, pose
    env = gym.make("ExoCrutch-v0", preset="gait_frontal", frontal_axes="urdf")  # v23: the wrapper, not the option
    sim = env.unwrapped.sim
    d = mujoco.MjData(sim.model)
    yaw = []
    for p in sim.ref.phase:
        pose(sim.model, d, sim.ref, float(p))
        yaw.append([np.degrees(np.arctan2(*d.xmat[sim.model.body(f).id].reshape(3, 3)[[1, 0], 0]))
                    for f in ("foot_r", "foot_l")])
    yaw, st = np.array(yaw), in_stance(sim.ref.phase)
    for k, f in enumerate(("foot_r", "foot_l")):
        print(f"{f}: yaw range over stance {np.ptp(yaw[st[:, SUPPORTS.index(f)], k]):.2f} deg")
    both = st[:, 0] & st[:, 1]
    print(f"yaw difference over double support: {np.ptp((yaw[:, 0] - yaw[:, 1])[both]):.2f} deg")


if __name__ == "__main__":
    if sys.argv[1:] in (["-h"], ["--help"]):
        print(__doc__)
    elif sys.argv[1:] == ["--check"]:
        check()
    else:
        from exocrutch.cli import main
        sys.argv[0] = "exocrutch"
        main()
