"""A reference four-point crutch gait in joint space, solved by inverse kinematics on the model itself.

Exoskeletons in clinics replay reference joint trajectories; the ``gait`` preset's policy shapes one (residual
PD targets about it, an imitation term, reference-state initialisation as in DeepMimic). The reference is
planned in Cartesian space and solved for the ten joints:

* the pelvis moves forward at ``v = 2·step_length / period`` with the standing pose's trunk lean, lowered by
  ``pelvis_drop`` so the legs reach the longer steps with the knees slightly bent;
* the four supports swing one after another, each for a quarter of the cycle, in the four-point order
  (right crutch, left foot, left crutch, right foot; the crutch gaits in docs/gait_analysis.md, "pattern"); a support in
  stance stays where it landed, one in swing moves one stride (``2·step_length``) forward along a
  minimum-jerk path, lifted by ``sin²`` to ``foot_lift`` / ``crutch_lift`` at mid-swing;
* feet stay flat (eqs. 11–12: foot pitch 0) and the supports' mean positions relative to the pelvis are the
  ``stand`` keyframe's, so the gait oscillates about the fitted standing pose;
* with the frontal-plane joints (``ModelConfig.frontal_plane``) the pelvis also sways sideways, over the stance
  foot in each foot's swing (``lateral_sway``), the feet flat in roll too and every support keeping its track.

Damped Gauss–Newton on the joints (MuJoCo Jacobians) solves each of ``samples`` phases from the previous one.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from exocrutch.model import has_frontal_plane, joint_names

#: the supports in reference order, and where each one's swing starts in the cycle (four-point gait)
SUPPORTS = ("foot_r", "foot_l", "crutch_r", "crutch_l")
SWING_START = {"crutch_r": 0.0, "foot_l": 0.25, "crutch_l": 0.5, "foot_r": 0.75}
SWING_SHARE = 0.25
#: IK passes with the pelvis' surge (``even_com``): each takes the CoM's swing about the pelvis of the last
#: solution; the third leaves the CoM's speed within about 1 % of the asked one (tests/test_command.py)
EVEN_COM_PASSES = 3
#: the middle of the left foot's swing, where the sway has the pelvis furthest over the right foot
SWAY_PEAK_RIGHT = SWING_START["foot_l"] + SWING_SHARE / 2
#: rad, the IK's initial guess for elbows and knees: on the bent side of their singular straight position
ELBOW_START, KNEE_START = 0.9, 0.4


@dataclass(frozen=True)
class GaitReference:
    """One gait cycle sampled at ``phase`` (K,): joint angles and velocities in ``model.joint_names`` order
    (K, n_joints), the supports' places (K, 4, 2) in ``SUPPORTS`` order — forward from the pelvis and height
    above the floor of each foot's ankle and crutch tip's sphere centre [m] —, the pelvis height, its
    orientation (w, x, y, z), forward speed and sideways sway (``lateral_sway``)."""

    phase: np.ndarray
    joints: np.ndarray
    joint_velocities: np.ndarray
    points: np.ndarray
    root_height: float
    root_quat: np.ndarray
    velocity: float
    period: float
    sway: float = 0.0
    #: False for a transient (gait initiation or termination, :func:`build_transient`): ``phase`` runs 0 … 1
    #: inclusive, and phases outside are clamped to the ends instead of wrapping
    periodic: bool = True
    #: m the pelvis is lower than ``root_height`` at each of ``phase`` (``stance_knee``: it bobs over the planted
    #: feet as a walker's does); None: level
    root_drop: np.ndarray | None = None
    #: m the pelvis is ahead of its even advance at each of ``phase`` (``even_com``: it surges against the limbs'
    #: swings so that the whole body's CoM moves evenly); None: the pelvis moves evenly
    root_surge: np.ndarray | None = None

    def root_height_at(self, phase) -> np.ndarray:
        """The pelvis' height [m] at ``phase`` (N,)."""
        if self.root_drop is None:
            return np.full(np.shape(np.atleast_1d(phase)), self.root_height)
        return self.root_height - self._interpolate(self.root_drop, phase)

    def surge_at(self, phase) -> np.ndarray:
        """The pelvis' forward offset [m] from its even advance at ``phase`` (N,); 0 without ``even_com``."""
        if self.root_surge is None:
            return np.zeros(np.shape(np.atleast_1d(phase)))
        return self._interpolate(self.root_surge, phase)

    def root_speed_at(self, phase) -> np.ndarray:
        """The pelvis' forward speed [m/s] at ``phase`` (N,): the cycle's speed plus the surge's rate."""
        dphase = 1e-3
        return self.velocity + (self.surge_at(np.asarray(phase) + dphase) - self.surge_at(phase)) / (
            dphase * self.period)

    def pelvis_lateral(self, phase) -> tuple[np.ndarray, np.ndarray]:
        """The pelvis' sideways place [m] and speed [m/s] at ``phase`` (N,), relative to the feet's midline."""
        return lateral_sway(phase, self.sway), lateral_sway_rate(phase, self.sway) / self.period

    def at(self, phase) -> tuple[np.ndarray, np.ndarray]:
        """Joint angles and velocities at ``phase`` (array (N,) in [0, 1)), linearly interpolated, periodic."""
        return self.joints_at(phase), self._interpolate(self.joint_velocities, phase)

    def joints_at(self, phase) -> np.ndarray:
        """Joint angles (N, 10) at ``phase``: what the control loop needs every step (no velocities)."""
        return self._interpolate(self.joints, phase)

    def points_at(self, phase) -> np.ndarray:
        """The supports' places (N, 4, 2) at ``phase``, as ``points``."""
        return self._interpolate(self.points, phase)

    def _interpolate(self, table: np.ndarray, phase) -> np.ndarray:
        if not self.periodic:
            u = np.clip(np.asarray(phase, np.float64), 0.0, 1.0) * (len(self.phase) - 1)
            i0 = np.minimum(np.floor(u).astype(int), len(self.phase) - 2)
            w = (u - i0).reshape((-1,) + (1,) * (table.ndim - 1))
            return (1 - w) * table[i0] + w * table[i0 + 1]
        k = len(self.phase)
        u = (np.asarray(phase, np.float64) % 1.0) * k
        i0 = np.floor(u).astype(int) % k
        w = (u - np.floor(u)).reshape((-1,) + (1,) * (table.ndim - 1))
        return (1 - w) * table[i0] + w * table[(i0 + 1) % k]


def _since_swing_start(phase) -> np.ndarray:
    """(N, 4): each support's phase since its swing began, in cycles (``SUPPORTS`` order)."""
    p = np.asarray(phase, np.float64)[:, None] % 1.0
    start = np.array([SWING_START[s] for s in SUPPORTS])[None, :]
    return (p - start) % 1.0


def in_stance(phase) -> np.ndarray:
    """(N, 4) bool: which of ``SUPPORTS`` the reference has on the ground at ``phase``."""
    return _since_swing_start(phase) >= SWING_SHARE


def swing_lift(phase) -> np.ndarray:
    """(N, 4): each support's lift in the reference at ``phase`` as a share of its peak lift (``SUPPORTS``
    order): sin²(π τ) at τ ∈ [0, 1) through its swing, 0 in stance."""
    tau = _since_swing_start(phase) / SWING_SHARE
    return np.where(tau < 1.0, np.sin(np.pi * np.minimum(tau, 1.0)) ** 2, 0.0)


def lateral_sway(phase, amplitude: float) -> np.ndarray:
    """The pelvis' sideways place [m] relative to the feet's midline (+y left): −amplitude at the middle of the
    left foot's swing (over the right foot), +amplitude at the middle of the right foot's, a cosine between."""
    return -amplitude * np.cos(2 * np.pi * (np.asarray(phase, np.float64) - SWAY_PEAK_RIGHT))


def lateral_sway_rate(phase, amplitude: float) -> np.ndarray:
    """d lateral_sway / d phase [m per cycle]."""
    return 2 * np.pi * amplitude * np.sin(2 * np.pi * (np.asarray(phase, np.float64) - SWAY_PEAK_RIGHT))


def _swing_path(u: float, stride: float, lift: float) -> tuple[float, float]:
    """Forward offset from the stance mean and height of a support at ``u`` = phase since its swing began."""
    if u < SWING_SHARE:  # swing: minimum-jerk forward, sin² lift (swing_lift)
        tau = u / SWING_SHARE
        s = tau ** 3 * (10 - 15 * tau + 6 * tau ** 2)
        world = stride * s
        height = lift * np.sin(np.pi * tau) ** 2
    else:
        world, height = stride, 0.0
    pelvis = stride * u  # the pelvis moves one stride per cycle
    # relative to the stance mean: 0 at mid-stance (u = SWING_SHARE + (1 − SWING_SHARE)/2)
    mid = SWING_SHARE + 0.5 * (1 - SWING_SHARE)
    return world - pelvis - (stride - stride * mid), height


def _targets(phase: float, stand: dict, stride: float, cfg) -> dict:
    """Each support's place relative to the pelvis at ``phase``; the pelvis sways by ``cfg.lateral_sway`` [m],
    the supports keep their tracks."""
    out = {}
    dy = -lateral_sway(phase, cfg.lateral_sway)
    for s in SUPPORTS:
        u = (phase - SWING_START[s]) % 1.0
        lift = cfg.foot_lift if s.startswith("foot") else cfg.crutch_lift
        dx, dz = _swing_path(u, stride, lift)
        out[s] = stand[s] + np.array([dx, dy, dz])
    return out


def _points(model, data):
    """World positions of the supports' reference points: foot bodies, crutch-tip sphere centres."""
    return {s: (data.xpos[model.body(s).id] if s.startswith("foot") else data.geom_xpos[model.geom(s).id]).copy()
            for s in SUPPORTS}


def pose(model, data, ref: GaitReference, phase: float) -> None:
    """Put ``data`` in the reference's pose at ``phase``, kinematics computed: the pelvis at the ``stand``
    keyframe's place, at the reference's height and orientation (the supports relative to it as planned)."""
    mujoco.mj_resetDataKeyframe(model, data, model.key("stand").id)
    data.qpos[2], data.qpos[3:7] = ref.root_height, ref.root_quat
    data.qpos[[model.joint(n).qposadr[0] for n in joint_names(model)]] = ref.joints_at(np.array([phase]))[0]
    mujoco.mj_kinematics(model, data)


def support_places(model, data) -> np.ndarray:
    """(4, 2): each support's reference point forward of the pelvis and above the floor (``SUPPORTS`` order)."""
    pts = _points(model, data)
    pelvis_x = data.qpos[0]
    return np.array([[pts[s][0] - pelvis_x, pts[s][2]] for s in SUPPORTS])


def _solve(model, data, root, targets, q, joint_qpos, joint_dof, iters: int = 60) -> np.ndarray:
    """Joint angles putting each support's point on its (x, z) target — (x, y, z) with the frontal-plane joints,
    and the feet flat in roll too — with flat feet (damped Gauss–Newton)."""
    jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    lo, hi = model.jnt_range[[model.joint(n).id for n in joint_names(model)]].T
    legs = {"foot_r": [0, 1, 2], "foot_l": [3, 4, 5]}
    frontal = has_frontal_plane(model)
    axes = (0, 1, 2) if frontal else (0, 2)
    for _ in range(iters):
        data.qpos[:7] = root
        data.qpos[joint_qpos] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)  # the Jacobians need cdof
        pts = _points(model, data)
        rows, res = [], []
        for s in SUPPORTS:
            if s.startswith("foot"):
                mujoco.mj_jacBody(model, data, jacp, jacr, model.body(s).id)
            else:
                mujoco.mj_jacGeom(model, data, jacp, None, model.geom(s).id)
            for ax in axes:
                rows.append(jacp[ax, joint_dof].copy())
                res.append(targets[s][ax] - pts[s][ax])
            if frontal and s.startswith("foot"):  # flat in roll: the sole's normal has no sideways tilt
                R = data.xmat[model.body(s).id].reshape(3, 3)
                rows.append(jacr[0, joint_dof].copy())
                res.append(-np.arctan2(R[2, 1], R[2, 2]))
        pitch = 2 * np.arctan2(root[5], root[3])  # trunk pitch of a pure-pitch root quaternion
        for s, idx in legs.items():  # flat foot: trunk pitch + hip + knee + ankle = 0 (eqs. 11–12)
            row = np.zeros(len(q))
            row[idx] = 1.0
            rows.append(row)
            res.append(-(pitch + q[idx].sum()))
        J, r = np.array(rows), np.array(res)
        dq = np.linalg.solve(J.T @ J + 1e-3 * np.eye(len(q)), J.T @ r)
        q = np.clip(q + np.clip(dq, -0.05, 0.05), lo, hi)  # small steps: stay on the branch of the stand pose
        if np.abs(r).max() < 1e-5:
            break
    return q


def _standing(model: mujoco.MjModel, cfg) -> tuple:
    """The reference's standing solution: (data, joint qpos and dof addresses, the lowered root, each support's
    place relative to it, the joint angles with every support at its mean place)."""
    data = mujoco.MjData(model)
    key = model.key("stand").id
    mujoco.mj_resetDataKeyframe(model, data, key)
    mujoco.mj_kinematics(model, data)
    names = list(joint_names(model))
    if cfg.lateral_sway > 0 and not has_frontal_plane(model):
        raise ValueError(f"lateral_sway={cfg.lateral_sway} needs a model with the frontal-plane joints")
    joint_qpos = np.array([model.joint(n).qposadr[0] for n in names])
    joint_dof = np.array([model.joint(n).dofadr[0] for n in names])
    root = data.qpos[:7].copy()
    stand = {s: p - root[:3] for s, p in _points(model, data).items()}
    for s in SUPPORTS:  # the supports' mean places: crutches within the arms' reach, feet behind the CoM
        stand[s][0] += cfg.crutch_shift if s.startswith("crutch") else cfg.foot_shift
    q = data.qpos[joint_qpos].copy()
    # the crutch-tip distance from the shoulder is longest near 0.5 rad of elbow flexion; the standing pose
    # (0.35) is on the extended side, which cannot shorten the arm by a lowered pelvis: start bent (and the
    # knees, straight in the standing pose, where shortening the leg has no first-order solution)
    for s, sign in (("r", 1.0), ("l", -1.0)):
        q[names.index(f"elbow_{s}")] = sign * ELBOW_START
        q[names.index(f"knee_{s}")] = KNEE_START
    drop = cfg.pelvis_drop
    if getattr(cfg, "stance_knee", None) is not None:  # the drop that bends the standing knees as asked
        drop, q = _drop_for_knee(model, data, root, stand, q, joint_qpos, joint_dof, np.radians(cfg.stance_knee))
    lowered = root - np.r_[0, 0, drop, 0, 0, 0, 0]
    q = _solve(model, data, lowered, {s: root[:3] + p for s, p in stand.items()}, q, joint_qpos, joint_dof,
               iters=300)
    root[2] -= drop
    for s in SUPPORTS:  # targets are relative to the pelvis; the supports stay on the floor (tips: crutch_rise)
        stand[s][2] += drop + (cfg.crutch_rise if s.startswith("crutch") else 0.0)
    return data, joint_qpos, joint_dof, root, stand, q


def _drop_for_knee(model, data, root, stand, q, joint_qpos, joint_dof, knee: float) -> tuple[float, np.ndarray]:
    """The pelvis drop [m] below the standing pose at which the standing solution's knees flex by ``knee`` [rad]
    (bisection: flexion grows with the drop), and that solution."""
    names = list(joint_names(model))
    cols = [names.index("knee_r"), names.index("knee_l")]
    lo, hi = 0.0, 0.15
    for _ in range(14):  # 0.15 m / 2^14: 10 µm
        mid = 0.5 * (lo + hi)
        lowered = root - np.r_[0, 0, mid, 0, 0, 0, 0]
        q = _solve(model, data, lowered, {s: root[:3] + p for s, p in stand.items()}, q, joint_qpos, joint_dof,
                   iters=300)
        lo, hi = (mid, hi) if q[cols].mean() < knee else (lo, mid)
    return 0.5 * (lo + hi), q


def _leg_reach(model, data) -> dict:
    """Each support's reach in the current pose (world frame) [m]: hip to ankle, shoulder to crutch tip."""
    pts = _points(model, data)
    out = {}
    for s in SUPPORTS:
        joint = ("hip_" if s.startswith("foot") else "shoulder_") + s[-1]
        out[s] = pts[s] - data.xanchor[model.joint(joint).id]
    return out


def bob(targets: dict, stand: dict, reach: dict) -> float:
    """How far [m] the pelvis must sink below its standing height so that each support, ``targets[s] − stand[s]``
    away from its standing place (a swinging one lifted by that much), is reached with the limb no longer than
    standing (``reach``: each limb's standing vector, ``_leg_reach``) -- the stance knee (and elbow) no straighter
    than standing."""
    need = 0.0
    for s in SUPPORTS:
        r, offset = reach[s], targets[s] - stand[s]
        horizontal = r[:2] + offset[:2]
        vertical = np.sqrt(max(float(r @ r) - float(horizontal @ horizontal), 0.0))
        need = max(need, -r[2] - vertical - offset[2])
    return need


def build_reference(model: mujoco.MjModel, cfg, samples: int = 200) -> GaitReference:
    """Solve the reference cycle of ``cfg`` (an ``EnvConfig``) on ``model`` (its ``stand`` keyframe)."""
    data, joint_qpos, joint_dof, root, stand, q = _standing(model, cfg)
    reach = _reach(model, data, root, q, joint_qpos, cfg)
    stride = 2.0 * cfg.step_length
    period = stride / cfg.desired_velocity
    phases = np.arange(samples) / samples
    joints = np.zeros((samples, len(joint_qpos)))
    drops = np.zeros(samples)
    surge = np.zeros(samples)
    passes = 2 + (EVEN_COM_PASSES if getattr(cfg, "even_com", False) else 0)
    for n in range(passes):  # the second pass starts phase 0 from the end of the cycle: a periodic solution
        if n >= 2:  # even_com: the pelvis surges against the CoM's swing about it, then the legs are solved again
            surge = -_com_ahead_of_pelvis(model, data, root, joints, joint_qpos, drops)
            surge -= surge.mean()
        for k, p in enumerate(phases):
            plan = _targets(p, stand, stride, cfg)
            targets = {s: root[:3] + t - np.array([surge[k], 0.0, 0.0]) for s, t in plan.items()}
            drops[k] = drops[k] if n >= 2 else 0.0 if reach is None else bob(plan, stand, reach)
            q = joints[k] = _solve(model, data, _sunk(root, drops[k]), targets, q, joint_qpos, joint_dof)
    dphase = 1.0 / samples
    vel = (np.roll(joints, -1, 0) - np.roll(joints, 1, 0)) / (2 * dphase * period)
    points = _support_table(model, data, root, joints, joint_qpos, drops)
    return GaitReference(phase=phases, joints=joints, joint_velocities=vel, points=points, root_height=float(root[2]),
                         root_quat=root[3:7].copy(), velocity=float(cfg.desired_velocity), period=float(period),
                         sway=float(cfg.lateral_sway), root_drop=None if reach is None else drops,
                         root_surge=surge if passes > 2 else None)


def _com_ahead_of_pelvis(model, data, root, joints, joint_qpos, drops) -> np.ndarray:
    """(K,) m: how far the whole model's CoM is ahead of the pelvis in each solved pose of the cycle."""
    out = np.zeros(len(joints))
    for k, q in enumerate(joints):
        data.qpos[:7], data.qpos[joint_qpos] = _sunk(root, drops[k]), q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        out[k] = data.subtree_com[0][0] - data.qpos[0]
    return out


def _reach(model, data, root, q, joint_qpos, cfg) -> dict | None:
    """With ``stance_knee``: each leg's hip-to-ankle vector in the standing solution (``bob``); else None."""
    if getattr(cfg, "stance_knee", None) is None:
        return None
    data.qpos[:7], data.qpos[joint_qpos] = root, q
    mujoco.mj_kinematics(model, data)
    return _leg_reach(model, data)


def _sunk(root: np.ndarray, drop: float) -> np.ndarray:
    """The root ``drop`` [m] lower (the same array when 0)."""
    return root if drop == 0.0 else root - np.r_[0, 0, drop, 0, 0, 0, 0]


def _support_table(model, data, root, joints, joint_qpos, drops=None) -> np.ndarray:
    """(K, 4, 2): ``support_places`` in each of the K poses ``joints`` with the root at ``root`` (sunk by
    ``drops``)."""
    points = np.zeros((len(joints), len(SUPPORTS), 2))
    for k in range(len(joints)):
        data.qpos[:7] = root if drops is None else _sunk(root, drops[k])
        data.qpos[joint_qpos] = joints[k]
        mujoco.mj_kinematics(model, data)
        points[k] = support_places(model, data)
    return points


# =============================================================================================
# gait initiation and termination (docs/command.md)
# =============================================================================================
#: the transients: "start" from quiet standing to the cycle's phase 0, "stop" from the cycle's phase 0 to quiet
#: standing, each one cycle long with every support swinging once, in the cycle's order
TRANSIENTS = ("start", "stop")


def pelvis_advance(phase, kind: str) -> tuple[np.ndarray, np.ndarray]:
    """The pelvis' forward travel [strides] and speed [share of the cruising speed] at ``phase`` of a transient:
    "start" accelerates evenly from rest, a(φ) = φ²/2 (speed φ), "stop" is its mirror, a(φ) = φ − φ²/2 (speed
    1 − φ); each travels half a stride. A faster start (a smooth a(φ) = φ² − φ³/3) leaves the last foot behind the
    legs' reach (−0.42 strides) before it swings; this one keeps every planted support within the cycle's ±0.375."""
    p = np.asarray(phase, np.float64)
    if kind == "start":
        return p ** 2 / 2, p
    if kind == "stop":
        return p - p ** 2 / 2, 1 - p
    raise ValueError(f"transient {kind!r} is not one of {TRANSIENTS}")


def _transient_targets(phase: float, stand: dict, stride: float, cfg, kind: str) -> dict:
    """Each support's place relative to the pelvis at ``phase`` of a transient: a support waits where it stands,
    swings once in its quarter of the cycle (minimum jerk, sin² lift, as in the cycle) and waits again. Starting,
    each support swings from its standing place to its place at the cycle's phase 0; stopping, from there to its
    standing place beside the others; the sideways sway scales with the pelvis' speed."""
    travel, speed = pelvis_advance(phase, kind)
    end = pelvis_advance(1.0, kind)[0] * stride
    dy = -lateral_sway(phase, cfg.lateral_sway) * speed
    out = {}
    for s in SUPPORTS:
        cruise = _swing_path((0.0 - SWING_START[s]) % 1.0, stride, 0.0)[0]  # its offset at the cycle's phase 0
        x0, x1 = (0.0, end + cruise) if kind == "start" else (cruise, end)
        tau = float(np.clip((phase - SWING_START[s]) / SWING_SHARE, 0.0, 1.0))
        lift = cfg.foot_lift if s.startswith("foot") else cfg.crutch_lift
        x = x0 + (x1 - x0) * tau ** 3 * (10 - 15 * tau + 6 * tau ** 2)
        out[s] = stand[s] + np.array([x - travel * stride, dy, lift * np.sin(np.pi * tau) ** 2])
    return out


def build_transient(model: mujoco.MjModel, cfg, kind: str, samples: int = 100) -> GaitReference:
    """Solve gait initiation (``kind="start"``) or termination (``"stop"``) of ``cfg``'s cycle on ``model``: a
    non-periodic :class:`GaitReference` of one cycle's duration whose ``velocity`` is the cruising speed (the
    pelvis' at each phase: ``pelvis_advance``)."""
    if kind not in TRANSIENTS:
        raise ValueError(f"transient {kind!r} is not one of {TRANSIENTS}")
    data, joint_qpos, joint_dof, root, stand, q = _standing(model, cfg)
    reach = _reach(model, data, root, q, joint_qpos, cfg)
    stride = 2.0 * cfg.step_length
    period = stride / cfg.desired_velocity
    phases = np.linspace(0.0, 1.0, samples + 1)
    joints = np.zeros((len(phases), len(joint_qpos)))
    drops = np.zeros(len(phases))
    for k, p in enumerate(phases):
        plan = _transient_targets(p, stand, stride, cfg, kind)
        targets = {s: root[:3] + t for s, t in plan.items()}
        drops[k] = 0.0 if reach is None else bob(plan, stand, reach)
        q = joints[k] = _solve(model, data, _sunk(root, drops[k]), targets, q, joint_qpos, joint_dof,
                               iters=300 if k == 0 else 60)
    vel = np.gradient(joints, phases, axis=0) / period
    points = _support_table(model, data, root, joints, joint_qpos, drops)
    return GaitReference(phase=phases, joints=joints, joint_velocities=vel, points=points, root_height=float(root[2]),
                         root_quat=root[3:7].copy(), velocity=float(cfg.desired_velocity), period=float(period),
                         sway=float(cfg.lateral_sway), periodic=False, root_drop=None if reach is None else drops)


# =============================================================================================
# the closing step of a stop (docs/command.md "The closing step")
# =============================================================================================
#: m, the right foot's offsets from its standing place the closing step's table is solved at; an offset beyond
#: them is clipped (the stops measured leave the feet 8-12 cm apart, the reference alone 15 cm)
CLOSING_OFFSETS = tuple(np.linspace(-0.2, 0.2, 9))


@dataclass(frozen=True)
class ClosingStep:
    """The standing pose with the right foot ``offsets`` [m] forward of its standing place (K,), as changes from
    the standing pose: joint angles (K, n_joints) and support places (K, 4, 2), the pelvis sunk as the cycle's
    (``bob``) where the foot is further than the leg reaches standing."""

    offsets: np.ndarray
    joints: np.ndarray
    points: np.ndarray

    def at(self, offset) -> tuple[np.ndarray, np.ndarray]:
        """(N, n_joints), (N, 4, 2): the changes for each copy's ``offset`` (N,) [m], linear between the solved
        offsets, clipped to their range."""
        x = np.clip(np.asarray(offset, np.float64), self.offsets[0], self.offsets[-1])
        k = np.clip(np.searchsorted(self.offsets, x, side="right") - 1, 0, len(self.offsets) - 2)
        w = (x - self.offsets[k]) / (self.offsets[k + 1] - self.offsets[k])
        joints = (1 - w)[:, None] * self.joints[k] + w[:, None] * self.joints[k + 1]
        points = (1 - w)[:, None, None] * self.points[k] + w[:, None, None] * self.points[k + 1]
        return joints, points


def build_closing_step(model: mujoco.MjModel, cfg, offsets=CLOSING_OFFSETS) -> ClosingStep:
    """Solve the standing pose of ``cfg`` on ``model`` with the right foot moved forward by each of ``offsets``
    (increasing, 0 among them: the standing pose), every other support where it stands."""
    data, joint_qpos, joint_dof, root, stand, q0 = _standing(model, cfg)
    reach = _reach(model, data, root, q0, joint_qpos, cfg)
    offsets = np.asarray(offsets, np.float64)
    joints = np.zeros((len(offsets), len(joint_qpos)))
    drops = np.zeros(len(offsets))
    for side in (np.flatnonzero(offsets >= 0), np.flatnonzero(offsets < 0)[::-1]):  # outward from 0 (sorted)
        q = q0  # each offset solved from its inner neighbour's solution: the IK stays on the stand pose's branch
        for k in side:
            plan = {s: p + (np.array([offsets[k], 0.0, 0.0]) if s == "foot_r" else 0.0) for s, p in stand.items()}
            drops[k] = 0.0 if reach is None else bob(plan, stand, reach)
            q = joints[k] = _solve(model, data, _sunk(root, drops[k]), {s: root[:3] + t for s, t in plan.items()},
                                   q, joint_qpos, joint_dof, iters=300)
    points = _support_table(model, data, root, joints, joint_qpos, drops)
    zero = int(np.argmin(np.abs(offsets)))
    return ClosingStep(offsets=offsets, joints=joints - joints[zero], points=points - points[zero])
