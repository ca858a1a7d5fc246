"""How close to sliding the feet stand: each foot sphere's floor friction against its normal force in quiet standing.

The `tuned` model with the frontal-plane joints (gait_frontal's body), held at its standing pose by the PD servos
with a zero action for 4 s, then per foot sphere the floor's forward force over its normal force, |F_x| / F_n (the
elliptic cone allows up to the friction coefficient, 1): at 1 the contact is at the edge of sliding. Repeated at
several values of MuJoCo's ``impratio`` (the model's: 100); the normal forces barely change. Measured for
docs/command.md ("Why a straighter stance slides").

    .venv/bin/python experiments/standing_friction.py 1 3 10 30 100
"""

from __future__ import annotations

import argparse

import mujoco
import numpy as np

from exocrutch.envs import ExoCrutchEnv


def standing_friction(impratio: float, steps: int = 400) -> dict[str, tuple[float, float]]:
    """Per foot sphere: (normal force [N], |F_x| / F_n) after ``steps`` control steps of quiet standing."""
    env = ExoCrutchEnv(preset="tuned", frontal_plane=True, frontal_axes="level")
    env.reset(seed=0)
    sim = env.sim
    for model in {id(x): x for x in sim._models}.values():
        model.opt.impratio = impratio
    for _ in range(steps):
        if env.step(np.zeros(env.action_space.shape))[2]:
            raise SystemExit(f"impratio {impratio}: the standing model fell")
    m, d = env.model, env.data  # kept at the env's state and motor targets: without the targets, another body's forces
    spheres, f6, out = set(int(g) for g in sim.idx.spring_geoms[:8]), np.zeros(6), {}
    for c in range(d.ncon):
        con = d.contact[c]
        g = con.geom1 if con.geom1 in spheres else con.geom2
        if g in spheres:
            mujoco.mj_contactForce(m, d, c, f6)
            world = con.frame.reshape(3, 3).T @ f6[:3]
            out[m.geom(g).name] = (float(f6[0]), float(abs(world[0]) / max(f6[0], 1e-9)))
    env.close()
    return dict(sorted(out.items()))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("impratio", type=float, nargs="+")
    for ip in ap.parse_args().impratio:
        rows = standing_friction(ip)
        print(f"impratio {ip:g}: " + ", ".join(f"{k.removeprefix('foot_')} {n:.0f} N {r:.2f}" for k, (n, r) in rows.items()))


if __name__ == "__main__":
    main()
