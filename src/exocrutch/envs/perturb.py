"""The perturbation engine: every way the world can differ from the one a policy was trained in, in one place.

A :class:`Perturbation` describes one copy's world; its identity values (factors 1, zeros, ``None``) are the
nominal world. Two kinds of change:

* **model edits**, made once at reset on the copy's own ``MjModel`` (:func:`perturbed_model`, applied to copy i of
  a :class:`~exocrutch.envs.core.Sim` by :meth:`Perturber.reset`): the person's mass and inertia
  (``person_mass``: the human segments only, the exoskeleton's and crutches' parts unchanged), every body's
  (``body_mass``), the sliding friction of the floor, feet and crutch tips (``friction``), a slope
  (``slope_deg``: gravity tilted, see :func:`tilt_gravity`) and the motors' strength (``motor_strength``).
  ``mujoco.mj_setConst`` follows every edit, and the copy's body weight (% BW, the rewards' and the gait analysis'
  load thresholds) follows its model (``Sim.set_copy_model``).
* **per-step hooks** (:class:`Perturber`): velocity kicks of the whole body (``kicks``), force pulses on the
  pelvis (``pushes``), control latency (``latency_steps``) and sensor noise (``noise_level`` × :data:`NOISE_SCALES`).

A zero perturbation leaves every array of an episode bit for bit as without the engine (tests/test_stress.py).
The stress suite (``exocrutch.study.stress``) draws its conditions from here; training randomisation can reuse
:meth:`Perturber.reset` with a Perturbation drawn per episode.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import mujoco
import numpy as np

from exocrutch.envs.core import Sim, model_config, observation_layout
from exocrutch.model import SPRINGS, build_spec, copy_model

#: Sensor noise at level 1 [units of each observation slice]: half-widths of uniform noise, legged_gym's
#: ``LeggedRobotCfg.noise.noise_scales`` (noise_level 1): joint angles 0.01 rad, joint velocities 1.5 rad/s, the
#: trunk IMU's orientation 0.05 rad (legged_gym's projected gravity) and angular velocity 0.2 rad/s, the
#: estimated trunk velocity 0.1 m/s. The rest of the observation (springs, CoM inertia and velocity, torques,
#: clock) is what the simulator knows and a real device would estimate; it is left exact. docs/robustness.md.
NOISE_SCALES = {"joint_angles": 0.01, "joint_velocities": 1.5, "root_quaternion": 0.05,
                "root_angular_velocity": 0.2, "root_linear_velocity": 0.1}
#: the bodies the push acts on (its centre of mass): the pelvis, where a hand or a bump meets the exoskeleton
PUSH_BODY = "Pelvis"


class PerturbationError(ValueError):
    """A perturbation that cannot be applied (one-line message)."""


@dataclass(frozen=True)
class Kick:
    """The whole body's velocity changed by (vx, vy) [m/s, world frame] before control step ``step``."""

    step: int
    vx: float
    vy: float


@dataclass(frozen=True)
class Push:
    """A horizontal force (fx, fy) [N] on the pelvis' centre of mass during control steps
    ``step … step + steps − 1``; its impulse is ``F · steps · dt`` [N·s]."""

    step: int
    steps: int
    fx: float
    fy: float


@dataclass(frozen=True)
class Perturbation:
    """One copy's world. Defaults: the nominal world."""

    person_mass: float = 1.0  # × the human segments' mass and inertia (exoskeleton and crutches unchanged)
    body_mass: float = 1.0  # × every body's mass and inertia
    friction: float | None = None  # sliding friction of the floor, foot spheres and crutch tips; None: the model's
    slope_deg: float = 0.0  # floor slope along the walking direction, positive uphill [deg]
    motor_strength: float = 1.0  # × the torque every motor delivers (its gear)
    latency_steps: int = 0  # control steps (10 ms each) between the policy's action and the motors
    noise_level: float = 0.0  # × NOISE_SCALES on the observation
    kicks: tuple[Kick, ...] = ()
    pushes: tuple[Push, ...] = ()

    def __post_init__(self):
        for name in ("person_mass", "body_mass", "motor_strength"):
            if not getattr(self, name) > 0:
                raise PerturbationError(f"{name}={getattr(self, name)!r} must be > 0")
        if self.friction is not None and not self.friction > 0:
            raise PerturbationError(f"friction={self.friction!r} must be > 0 (or None: the model's)")
        if not -45.0 < self.slope_deg < 45.0:
            raise PerturbationError(f"slope_deg={self.slope_deg!r} must be within (-45, 45)")
        if int(self.latency_steps) != self.latency_steps or self.latency_steps < 0:
            raise PerturbationError(f"latency_steps={self.latency_steps!r} must be an integer >= 0")
        if not self.noise_level >= 0:
            raise PerturbationError(f"noise_level={self.noise_level!r} must be >= 0")

    @property
    def edits_model(self) -> bool:
        """Whether the copy needs its own model (mass, friction, slope or motor strength differ)."""
        return (self.person_mass != 1.0 or self.body_mass != 1.0 or self.friction is not None
                or self.slope_deg != 0.0 or self.motor_strength != 1.0)


# =============================================================================================
# model edits
# =============================================================================================
def _second_moment(mass: float, com: np.ndarray, inertia: np.ndarray) -> np.ndarray:
    """The inertia tensor about the frame origin of a mass with centre ``com`` and tensor ``inertia`` about it
    (parallel axes)."""
    return inertia + mass * (com @ com * np.eye(3) - np.outer(com, com))


def _body_tensor(m: mujoco.MjModel, b: int) -> np.ndarray:
    """Body ``b``'s inertia tensor about its centre of mass, in the body frame."""
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, m.body_iquat[b])
    rot = rot.reshape(3, 3)
    return rot @ np.diag(m.body_inertia[b]) @ rot.T


@functools.lru_cache(maxsize=32)  # a population's 20 users and the subject, each compiled once
def _device_parts(mcfg) -> dict[str, tuple[float, np.ndarray, np.ndarray]]:
    """The exoskeleton's and crutches' rigid parts that the compiler fuses into the human's moving bodies: per
    moving body name, (mass, first moment, second moment about the body origin), in the body frame. Read from
    the model compiled without fusing (``fusestatic`` off), where each part is its own body."""
    spec = build_spec(mcfg)
    spec.compiler.fusestatic = False
    m = spec.compile()
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    parts: dict[str, list] = {}
    for b in range(1, m.nbody):
        name = m.body(b).name
        if not (name.startswith("exo_") or name.endswith("_frame")):
            continue
        anc = int(m.body_parentid[b])
        while m.body_jntnum[anc] == 0 and anc != 0:  # the moving body it is fused into
            anc = int(m.body_parentid[anc])
        r_anc = d.xmat[anc].reshape(3, 3)
        com = r_anc.T @ (d.xipos[b] - d.xpos[anc])
        r = r_anc.T @ d.ximat[b].reshape(3, 3)
        mass = float(m.body_mass[b])
        inertia = r @ np.diag(m.body_inertia[b]) @ r.T
        parts.setdefault(m.body(anc).name, []).append((mass, mass * com, _second_moment(mass, com, inertia)))
    return {k: (sum(p[0] for p in v), sum(p[1] for p in v), sum(p[2] for p in v)) for k, v in parts.items()}


def device_parts(sim: Sim, body: int = 0) -> dict[str, tuple[float, np.ndarray, np.ndarray]]:
    """:func:`_device_parts` of ``sim``'s body ``body`` (a population's user: its exoskeleton follows its legs)."""
    mcfg = model_config(sim.body_configs[body])
    if mcfg is None:
        raise PerturbationError("person_mass needs a model built from a URDF (xml_file models do not say which "
                                "mass is the exoskeleton's)")
    return _device_parts(mcfg)


def scale_person(m: mujoco.MjModel, parts: dict, factor: float) -> None:
    """Scale the human share of every moving body's mass and inertia by ``factor``, the exoskeleton's and
    crutches' parts (``parts``, :func:`device_parts`) and the contact springs' bodies unchanged; the body's centre
    of mass and principal axes follow."""
    for b in range(1, m.nbody):
        name = m.body(b).name
        if name in SPRINGS:
            continue
        mass, com = float(m.body_mass[b]), m.body_ipos[b].copy()
        p_mass, p_first, p_second = parts.get(name, (0.0, np.zeros(3), np.zeros((3, 3))))
        h_mass, h_first = mass - p_mass, mass * com - p_first
        h_second = _second_moment(mass, com, _body_tensor(m, b)) - p_second
        new_mass = factor * h_mass + p_mass
        new_com = (factor * h_first + p_first) / new_mass
        tensor = factor * h_second + p_second - (_second_moment(new_mass, new_com, np.zeros((3, 3))))
        values, axes = np.linalg.eigh(tensor)
        if np.linalg.det(axes) < 0:
            axes[:, 0] *= -1.0
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, axes.ravel())
        m.body_mass[b], m.body_ipos[b], m.body_inertia[b], m.body_iquat[b] = new_mass, new_com, values, quat


def tilt_gravity(m: mujoco.MjModel, slope_deg: float) -> None:
    """A floor sloping up by ``slope_deg`` along +x (the walking direction), as gravity tilted by that angle in the
    x–z plane: g = |g| (−sin θ, 0, −cos θ). Exact for an infinite plane and needs no rebuild: the floor, the
    contact normals, the height band and the reference gait stay in the floor's frame."""
    g = float(np.linalg.norm(m.opt.gravity))
    theta = np.radians(slope_deg)
    m.opt.gravity[:] = [-g * np.sin(theta), 0.0, -g * np.cos(theta)]


def set_friction(m: mujoco.MjModel, friction: float) -> None:
    """The sliding friction of the floor and of every contact sphere (feet, crutch tips). MuJoCo takes the larger
    of two geoms' friction, so both sides are set."""
    floor = m.geom("floor").id
    spheres = [m.geom(i).id for i in range(m.ngeom) if int(m.geom_contype[i]) != 0]
    m.geom_friction[[floor, *spheres], 0] = friction


def perturbed_model(sim: Sim, p: Perturbation, i: int = 0) -> mujoco.MjModel:
    """A copy of copy ``i``'s unperturbed model (``sim.body_model(i)``: its user's, in a population) with ``p``'s
    model edits, its constants recomputed (``mj_setConst``)."""
    m = copy_model(sim.body_model(i))
    if p.person_mass != 1.0:
        scale_person(m, device_parts(sim, int(sim.user_index[i])), p.person_mass)
    if p.body_mass != 1.0:
        m.body_mass[:] *= p.body_mass
        m.body_inertia[:] *= p.body_mass
    if p.friction is not None:
        set_friction(m, p.friction)
    if p.slope_deg != 0.0:
        tilt_gravity(m, p.slope_deg)
    if p.motor_strength != 1.0:
        m.actuator_gear[:, 0] *= p.motor_strength
    mujoco.mj_setConst(m, mujoco.MjData(m))
    return m


# =============================================================================================
# per-step hooks
# =============================================================================================
class Perturber:
    """Applies one :class:`Perturbation` per copy of a :class:`Sim`. Per control step, in this order::

        a = perturber.action(policy.act(perturber.observe(obs)))   # noise, then latency
        perturber.before_step()                                    # kicks and pushes due now
        sim.step(a); perturber.after_step()
    """

    def __init__(self, sim: Sim, level_imu: bool = True):
        self.sim = sim
        self.level_imu = level_imu  # the IMU reports orientation relative to gravity (:meth:`_level`)
        n = sim.n
        self.perturbations = [Perturbation()] * n
        self.t = np.zeros(n, dtype=np.int64)  # control steps since the copy's reset
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._tilt = np.tile([1.0, 0.0], (n, 1))  # per copy (cos, sin) of half its slope, for the IMU
        self._history = np.zeros((n, 1, sim.n_act))  # the last actions, newest first (latency)
        self._pelvis = sim.model.body(PUSH_BODY).id
        starts = np.cumsum([0] + [size for _, size, _ in observation_layout(sim.n_act, sim.has_clock, sim.joints)])
        names = [name for name, _, _ in observation_layout(sim.n_act, sim.has_clock, sim.joints)]
        self._slices = {k: slice(starts[names.index(k)], starts[names.index(k) + 1]) for k in NOISE_SCALES}
        # additive noise: the observation columns and their level-1 half-widths; the quaternion gets a rotation
        additive = [k for k in NOISE_SCALES if k != "root_quaternion"]
        self._noise_cols = np.concatenate([np.arange(self._slices[k].start, self._slices[k].stop) for k in additive])
        self._noise_scale = np.concatenate([np.full(self._slices[k].stop - self._slices[k].start, NOISE_SCALES[k])
                                            for k in additive])

    def reset(self, i: int, p: Perturbation, rng: np.random.Generator | None = None) -> None:
        """Copy ``i`` runs in world ``p`` from now (call after ``sim.reset_state(i, ...)``); ``rng`` draws its
        sensor noise (needed when ``p.noise_level`` > 0)."""
        if p.noise_level > 0 and rng is None:
            raise PerturbationError("sensor noise needs a random generator")
        self.perturbations[i] = p
        self.t[i] = 0
        self._rngs[i] = rng
        half = -0.5 * np.radians(p.slope_deg)
        self._tilt[i] = np.cos(half), np.sin(half)  # the IMU's turn on a slope (:meth:`_level`)
        # the controller observes through the body's unperturbed model (its user's, in a population): it is not
        # told the person's mass, the floor or the motors (only the CoM inertia and velocity depend on the model,
        # and of the edits only the masses change it)
        base = self.sim.body_model(i)
        self.sim.set_copy_model(i, perturbed_model(self.sim, p, i) if p.edits_model else base,
                                observed=base)
        need = max(q.latency_steps for q in self.perturbations) + 1
        if need > self._history.shape[1]:
            self._history = np.concatenate(
                [self._history, np.zeros((self.sim.n, need - self._history.shape[1], self.sim.n_act))], axis=1)
        self._history[i] = 0.0  # before its first command a motor holds the reference (zero residual)
        sim = self.sim  # the same state again: the derived quantities (CoM inertia) now of the copy's own model
        sim.set_qpos_qvel(i, sim.qpos()[i].copy(), sim.qvel()[i].copy())

    def observe(self, obs: np.ndarray) -> np.ndarray:
        """The observation as the sensors report it: on a slope the trunk IMU's orientation relative to gravity
        (:meth:`_level`); uniform noise of ``noise_level × NOISE_SCALES`` on the joint angles and velocities and
        the root's velocities, and the measured orientation turned by a rotation vector of uniform components
        (half-width ``noise_level × NOISE_SCALES["root_quaternion"]`` rad)."""
        obs = self._level(obs)
        noisy = [i for i, p in enumerate(self.perturbations) if p.noise_level > 0]
        if not noisy:
            return obs
        obs = obs.copy()
        k = self._noise_cols.size
        levels = np.array([self.perturbations[i].noise_level for i in noisy])[:, None]
        u = np.stack([self._rngs[i].uniform(-1.0, 1.0, k + 3) for i in noisy])  # one draw per copy and step
        obs[np.ix_(noisy, self._noise_cols)] += levels * self._noise_scale * u[:, :k]
        sl, turn = self._slices["root_quaternion"], levels * NOISE_SCALES["root_quaternion"] * u[:, k:]
        for row, i in enumerate(noisy):  # a small rotation of the measured orientation
            q = obs[i, sl].copy()
            mujoco.mju_quatIntegrate(q, turn[row], 1.0)
            obs[i, sl] = q
        return obs

    def _level(self, obs: np.ndarray) -> np.ndarray:
        """The measured orientation of copies on a slope turned from the floor's frame (the simulator's world:
        the slope is tilted gravity) into the gravity-aligned frame an IMU measures: uphill θ leans a body that
        is upright on the floor back by θ. ``level_imu`` False: the floor's frame (the first pass)."""
        sloped = np.flatnonzero(self._tilt[:, 1])
        if not self.level_imu or sloped.size == 0:
            return obs
        obs, sl = obs.copy(), self._slices["root_quaternion"]
        (c, s), (w, x, y, z) = self._tilt[sloped].T, obs[sloped, sl].T
        # (c, 0, s, 0) ⊗ (w, x, y, z): the floor pitched nose-up about y by the slope
        obs[sloped, sl] = np.stack([c * w - s * y, c * x + s * z, c * y + s * w, c * z - s * x], axis=1)
        return obs

    def action(self, action: np.ndarray) -> np.ndarray:
        """The actions the motors receive this step: each copy's action of ``latency_steps`` steps ago."""
        if self._history.shape[1] == 1:
            return action
        self._history[:, 1:] = self._history[:, :-1].copy()
        self._history[:, 0] = action
        lat = np.array([p.latency_steps for p in self.perturbations])
        return self._history[np.arange(self.sim.n), lat]

    def before_step(self) -> None:
        """Kicks due at this step change the root's velocity; pushes due set the pelvis' external force."""
        sim, v0 = self.sim, self.sim.v0
        pushing = None
        for i, p in enumerate(self.perturbations):
            for k in p.kicks:
                if k.step == self.t[i]:
                    sim.state[i, v0:v0 + 2] += (k.vx, k.vy)  # the free joint's linear velocity, world frame
            for u in p.pushes:
                if u.step <= self.t[i] < u.step + u.steps:
                    if pushing is None:
                        pushing = np.zeros((sim.n, sim.model.nbody, 6))
                    pushing[i, self._pelvis, :2] += (u.fx, u.fy)
        sim.xfrc = pushing

    def after_step(self) -> None:
        self.t += 1
        self.sim.xfrc = None


# =============================================================================================
# training randomisation (issue 30): one Perturbation drawn per episode from EnvConfig's ranges
# =============================================================================================
#: the value each randomised quantity takes in the nominal world, from which a curriculum widens its range
NOMINAL_VALUES = {"person_mass": 1.0, "friction": 1.0, "slope_deg": 0.0, "motor_strength": 1.0}


def draw(cfg, rng: np.random.Generator, episode_steps: int, dt: float, scale: float = 1.0) -> Perturbation:
    """The world of one training episode: each of ``cfg``'s ``rand_*`` ranges drawn uniformly, and kicks of up to
    ``kick_speed`` m/s in uniformly random horizontal directions, ``kick_interval`` s apart, over the episode's
    ``episode_steps`` control steps of ``dt`` s. Ranges that are off are not drawn, so they take nothing from
    ``rng``. ``scale`` in [0, 1] (a curriculum, ``PPOConfig.randomisation_ramp``) shrinks every range towards its
    nominal value (:data:`NOMINAL_VALUES`; latency, noise and kick speed towards 0); 1: the ranges as set."""
    values = {}
    for name, field_name in (("person_mass", "rand_person_mass"), ("friction", "rand_friction"),
                             ("slope_deg", "rand_slope_deg"), ("motor_strength", "rand_motor_strength")):
        r = getattr(cfg, field_name)
        if r is not None:
            nominal = NOMINAL_VALUES[name]
            values[name] = float(rng.uniform(*(nominal + scale * (x - nominal) for x in r)))
    if cfg.rand_latency_steps > 0:
        values["latency_steps"] = int(rng.integers(0, int(round(scale * cfg.rand_latency_steps)) + 1))
    if cfg.rand_noise_level > 0:
        values["noise_level"] = float(rng.uniform(0.0, scale * cfg.rand_noise_level))
    if cfg.kick_speed > 0:
        values["kicks"] = _random_kicks(cfg, rng, episode_steps, dt, scale * cfg.kick_speed)
    return Perturbation(**values)


def _random_kicks(cfg, rng: np.random.Generator, episode_steps: int, dt: float, top_speed: float) -> tuple[Kick, ...]:
    kicks, t = [], float(rng.uniform(*cfg.kick_interval))
    while t < episode_steps * dt:
        speed, angle = rng.uniform(0.0, top_speed), rng.uniform(0.0, 2 * np.pi)
        kicks.append(Kick(int(round(t / dt)), float(speed * np.cos(angle)), float(speed * np.sin(angle))))
        t += float(rng.uniform(*cfg.kick_interval))
    return tuple(kicks)


class Randomiser:
    """A :class:`Perturber` whose copies get a fresh :func:`draw` at every reset: the env's varied world.
    ``step`` applies the latency, kicks and pushes around ``sim.step``; ``observe`` adds the sensor noise."""

    def __init__(self, sim: Sim, episode_steps: int):
        self.perturber = Perturber(sim)
        self.episode_steps = int(episode_steps)
        self.scale = 1.0  # a curriculum's share of the ranges (:func:`draw`); the trainer sets it per iteration

    def reset(self, i: int, rng: np.random.Generator) -> None:
        """Copy ``i`` was just reset with ``rng``: draw its world from the same generator."""
        sim = self.perturber.sim
        self.perturber.reset(i, draw(sim.cfg, rng, self.episode_steps, sim.dt, self.scale), rng)

    def step(self, action: np.ndarray) -> np.ndarray:
        """``sim.step`` with the motors receiving the (late) actions; returns its unstable flags."""
        late = self.perturber.action(action)
        self.perturber.before_step()
        unstable = self.perturber.sim.step(late)
        self.perturber.after_step()
        return unstable

    def observe(self, obs: np.ndarray) -> np.ndarray:
        return self.perturber.observe(obs)
