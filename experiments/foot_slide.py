"""How a policy's loaded feet slide: sliding or rolling, translation or turning, when in the stance, and how fast
the policy's targets change.

The gait verdict's foot slip (`gaitanalysis.foot_slip`) is the floor travel of each loaded foot sphere's lowest
point. A sphere that rolls (the foot pitching on it) moves that point without sliding, so this script also
integrates the speed of the sphere's *material* contact point (``v + ω × (−r ẑ)``, MuJoCo's ``mj_objectVelocity``),
which is zero in pure rolling. It then splits the sliding of a foot into translation (the mean of its four spheres'
velocities) and the rest (turning), signed and unsigned (back-and-forth chatter sums to little signed travel),
into thirds of each stance, and prints the action rate |a_t − a_t−1| of the deterministic policy.

One 20 s episode, reset seed 10000, the user's own body and reference gait (as `exocrutch users`):

    .venv/bin/python experiments/foot_slide.py runs/gait_population/knee20-w0-s0 clinic-02
    .venv/bin/python experiments/foot_slide.py runs/gait_population/knee20-w0-s0 clinic-02 --smooth 0.5
    .venv/bin/python experiments/foot_slide.py runs/gait_population/knee20-w0-s0 clinic-02 --impratio 10
    .venv/bin/python experiments/foot_slide.py runs/gait_population/knee20-w0-s0 clinic-02 --friction 2
    .venv/bin/python experiments/foot_slide.py results/gait_population/runs/w0-s0-more clinic-02 --physics-timestep 0.0005
"""

from __future__ import annotations

import argparse
from pathlib import Path

import mujoco
import numpy as np

from exocrutch.population import population
from exocrutch.ppo import load_policy
from exocrutch.study.evaluate import ContactKinematics, make_eval_env, physics_options
from exocrutch.study.gaitanalysis import FEET as GAIT_FEET, SUPPORT_POINTS, GaitCriteria

#: each foot's columns among the eight foot spheres (model.FOOT_SPRINGS order), the gait analysis's own
FEET = tuple((name, list(SUPPORT_POINTS[foot])) for name, foot in zip(("right", "left"), GAIT_FEET))
PRESSED = GaitCriteria().slip_load  # N: a sphere carrying more is pressed to the floor, as the verdict counts it


def record(run: Path, user_name: str, seed: int, steps: int, smooth: float = 0.0, solver: dict | None = None,
           friction: float | None = None, solref: tuple[float, float] | None = None,
           physics_timestep: float | None = None):
    """Per control step: the foot spheres' lowest points [m], their material contact points' floor velocity
    [m/s], their spring loads [N]; and the actions. ``smooth`` > 0 low-passes the policy's actions
    (a ← smooth·a_before + (1 − smooth)·a); ``solver`` sets MuJoCo options (``impratio``, ``noslip_iterations``) on
    the simulated model, the policy unchanged; ``friction`` the foot spheres' sliding friction coefficient (the
    model's: 1; a contact takes the larger of its two geoms'); ``solref`` all contact spheres' MuJoCo solref (the
    model's: (0.008, 1); negative values are stiffness and damping directly); ``physics_timestep`` MuJoCo's step
    at the run's control rate (``EnvConfig.physics_timestep``; the model's: 2 ms)."""
    policy = load_policy(run / "policy.pt")
    user = {u.name: u for u in population().users}.get(user_name)
    env = make_eval_env(run, steps, population=None, **physics_options(run, physics_timestep),
                        **({} if user is None else user.env_kwargs()))
    sim = env.unwrapped.sim
    for model in {id(x): x for x in sim._models}.values():
        for k, v in (solver or {}).items():
            setattr(model.opt, k, v)
        if friction is not None:
            model.geom_friction[sim.idx.spring_geoms[:8], 0] = friction
        if solref is not None:
            model.geom_solref[sim.idx.spring_geoms] = solref
    m, d = env.unwrapped.model, env.unwrapped.data  # the env keeps them at its state and motor targets
    geoms = sim.idx.spring_geoms[:8]
    radius = m.geom_size[geoms, 0]
    kin, v6, f6, cone, geom_set = ContactKinematics(m), np.zeros(6), np.zeros(6), [], set(int(g) for g in geoms)
    obs, _ = env.reset(seed=seed)
    low, slide, load, acts = [], [], [], []
    for _ in range(steps):
        a = np.asarray(policy.act(np.asarray(obs), deterministic=True))
        a = a if not acts or smooth == 0 else smooth * acts[-1].reshape(a.shape) + (1 - smooth) * a
        obs, _, term, trunc, _ = env.step(a)
        velocity = []
        for g, r in zip(geoms, radius):
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_GEOM, int(g), v6, 0)
            velocity.append(v6[3:5] - r * np.array([v6[1], -v6[0]]))  # v + ω × (−r ẑ), its floor components
        for c in range(d.ncon):  # how close each loaded foot contact is to sliding: |F_t| / (μ F_n)
            con = d.contact[c]
            if (con.geom1 in geom_set or con.geom2 in geom_set):
                mujoco.mj_contactForce(m, d, c, f6)
                if f6[0] > PRESSED:
                    cone.append(np.linalg.norm(f6[1:3]) / (con.friction[0] * f6[0]))
        lowest, spring_load, _ = kin.read(sim.state[0])
        low.append(lowest[:8, :2]), slide.append(velocity), load.append(spring_load[:8])
        acts.append(np.asarray(a).ravel())
        if term or trunc:
            break
    env.close()
    return np.asarray(low), np.asarray(slide), np.asarray(load), np.asarray(acts), float(sim.dt), np.asarray(cone)


def report(low, slide, load, acts, dt, cone) -> None:
    pressed = (load[1:] > PRESSED) & (load[:-1] > PRESSED)
    lowest_travel = np.linalg.norm(np.diff(low, axis=0), axis=-1) * pressed
    sliding = np.linalg.norm(slide[1:], axis=-1) * dt * pressed
    print(f"{len(low) * dt:.1f} s; action rate |a_t - a_t-1| {np.abs(np.diff(acts, axis=0)).mean():.3f} mean; loaded foot "
          f"contacts at >= 90 % of the friction cone: {(cone >= 0.9).mean():.2f} of {cone.size}")
    for foot, s in FEET:
        loaded = (load[1:, s] > PRESSED).sum(1) >= 2
        v = slide[1:, s].mean(1)[loaded] * dt  # the foot's translation while it stands on >= 2 spheres
        vx = slide[1:, s].mean(1)[:, 0]
        flips = ((np.sign(vx[1:]) != np.sign(vx[:-1])) & loaded[1:] & loaded[:-1]).sum() / max(loaded.sum() * dt, dt)
        print(f"  {foot} foot: loaded lowest-point travel {100 * lowest_travel[:, s].sum(0).mean():.2f} cm (the verdict's "
              f"measure), material-point sliding {100 * sliding[:, s].sum(0).mean():.2f} cm (mean over its spheres)")
        print(f"    translation on >= 2 spheres {100 * np.linalg.norm(v, axis=1).sum():.2f} cm, against "
              f"{100 * (np.linalg.norm(slide[1:, s], axis=-1).mean(1) * dt)[loaded].sum():.2f} cm of sphere sliding; signed "
              f"x {100 * v[:, 0].sum():+.2f} y {100 * v[:, 1].sum():+.2f} cm, unsigned x {100 * np.abs(v[:, 0]).sum():.2f} "
              f"y {100 * np.abs(v[:, 1]).sum():.2f} cm; forward velocity changes sign {flips:.1f} times per s")
        on = load[:, s].sum(1) > PRESSED
        starts = [k + 1 for k in np.flatnonzero(np.diff(on.astype(int))) if not on[k]]
        thirds, n = np.zeros(3), 0
        for a in starts:
            b = a + int(np.argmin(on[a:])) if not on[a:].all() else len(on)
            if b >= len(on) or b - a < 6:
                continue
            thirds += [x.sum() for x in np.array_split(sliding[a:b - 1, s].mean(1), 3)]
            n += 1
        print(f"    {n} stances; sliding per stance in its first, middle and last third {np.round(100 * thirds / max(n, 1), 2)} cm")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("user", help="a user of the clinic population, or 'subject'")
    ap.add_argument("--seed", type=int, default=10000)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--smooth", type=float, default=0.0, help="low-pass the actions: 0 (off) ... <1")
    ap.add_argument("--impratio", type=float, help="MuJoCo's impratio for the simulation (the model's: 100)")
    ap.add_argument("--noslip", type=int, help="MuJoCo's noslip_iterations for the simulation (the model's: 0)")
    ap.add_argument("--friction", type=float, help="the foot spheres' friction coefficient (the model's: 1)")
    ap.add_argument("--cone", choices=("elliptic", "pyramidal"), help="MuJoCo's friction cone (the model's: elliptic)")
    ap.add_argument("--integrator", choices=("euler", "implicit", "implicitfast", "rk4"),
                    help="MuJoCo's integrator (the model's: implicitfast)")
    ap.add_argument("--solref", type=float, nargs=2, metavar=("A", "B"),
                    help="the contact spheres' solref (the model's: 0.008 1; negative: stiffness, damping)")
    ap.add_argument("--physics-timestep", type=float, help="MuJoCo's step [s] at the run's control rate (the model's: "
                    "0.002)")
    a = ap.parse_args()
    cone = None if a.cone is None else int(getattr(mujoco.mjtCone, f"mjCONE_{a.cone.upper()}"))
    integrator = None if a.integrator is None else int(getattr(mujoco.mjtIntegrator, f"mjINT_{a.integrator.upper()}"))
    solver = {k: v for k, v in (("impratio", a.impratio), ("noslip_iterations", a.noslip), ("cone", cone),
                                ("integrator", integrator)) if v is not None}
    report(*record(a.run, a.user, a.seed, a.steps, a.smooth, solver, a.friction, a.solref, a.physics_timestep))


if __name__ == "__main__":
    main()
