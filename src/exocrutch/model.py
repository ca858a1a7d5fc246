"""The human–exoskeleton–crutch model (paper §II-A, §II-B), built with ``mujoco.MjSpec``.

The human is a human-gazebo URDF (the paper's "subject 2" is ``humanSubject01_48dof.urdf``, see
``docs/paper.md``). We keep the ten sagittal joints the paper names, fix every other joint, lower the arms
from the URDF's T-pose, give the pelvis a free joint, add an exoskeleton (links along pelvis, thighs, shanks
and feet; torque motors at hips, knees and ankles) and two forearm crutches fitted as a clinician would.

Ground contact happens only through small spheres, each on a sprung prismatic ("slide") joint: four under each
foot and one at each crutch tip. A spring's displacement ``d`` (positive = compressed) measures the force along
its axis, ``F = k d`` — the paper's GRF sensing.

Sign conventions (the URDF's, kept as they are; all about the lateral axis +y / its mirror):

====================  =========================  ===========================
joint                 positive direction          limits [rad]
====================  =========================  ===========================
hip_{r,l}             extension (flexion < 0)     -2.0944 .. 0.2618
knee_{r,l}            flexion                     0 .. 2.3562
ankle_{r,l}           plantarflexion (toes down)  -0.5236 .. 0.8727
shoulder_r            flexion (arm forward)       -0.7854 .. 3.1416
shoulder_l            extension (mirrored)        -3.1416 .. 0.7854
elbow_r               flexion                     0 .. 2.5307
elbow_l               extension (mirrored)        -2.5307 .. 0
====================  =========================  ===========================

With ``ModelConfig(frontal_plane=True)`` six more, each about the URDF's +x (forward) axis, after these ten in
every joint array (``joint_names(model)``; with ``frontal_axes="level"`` the hip's axis is turned up by the trunk
lean and each ankle pitches before it inverts):

====================  =========================  ===========================
hip_abduction_r       adduction                   -0.7854 .. 0.5236
hip_abduction_l       abduction (mirrored)        -0.5236 .. 0.7854
ankle_inversion_r     inversion                   -0.6109 .. 0.7854
ankle_inversion_l     eversion (mirrored)         -0.7854 .. 0.6109
shoulder_abduction_r  adduction (0: arm lowered)  -3.9270 .. 0.5200
shoulder_abduction_l  abduction (mirrored)        -0.5200 .. 3.9270
====================  =========================  ===========================
"""

from __future__ import annotations

import copy
import dataclasses
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import mujoco
import numpy as np

from exocrutch import anthropometry

ASSETS = resources.files("exocrutch") / "assets"
DEFAULT_URDF = Path(str(ASSETS / "humanSubject01_48dof.urdf"))

#: Our short joint names → the URDF's joint names. Order = qpos order of the hinge joints.
JOINTS: dict[str, str] = {
    "hip_r": "jRightHip_roty",
    "knee_r": "jRightKnee_roty",
    "ankle_r": "jRightAnkle_roty",
    "hip_l": "jLeftHip_roty",
    "knee_l": "jLeftKnee_roty",
    "ankle_l": "jLeftAnkle_roty",
    "shoulder_r": "jRightShoulder_rotz",
    "elbow_r": "jRightElbow_rotz",
    "shoulder_l": "jLeftShoulder_rotz",
    "elbow_l": "jLeftElbow_rotz",
}
LEG_JOINTS = ("hip_r", "knee_r", "ankle_r", "hip_l", "knee_l", "ankle_l")
ARM_JOINTS = ("shoulder_r", "elbow_r", "shoulder_l", "elbow_l")
#: The frontal-plane joints (``ModelConfig.frontal_plane``), after the sagittal ones in every joint array. Each
#: turns about the URDF's +x (forward) axis: positive is the right limb's adduction / inversion and the left
#: limb's abduction / eversion. The shoulders' zero is the lowered arm (``ARM_LOWERING_JOINTS``).
FRONTAL_JOINTS: dict[str, str] = {
    "hip_abduction_r": "jRightHip_rotx",
    "ankle_inversion_r": "jRightAnkle_rotx",
    "hip_abduction_l": "jLeftHip_rotx",
    "ankle_inversion_l": "jLeftAnkle_rotx",
    "shoulder_abduction_r": "jRightShoulder_rotx",
    "shoulder_abduction_l": "jLeftShoulder_rotx",
}
#: ``ModelConfig.frontal_axes``: the subject's axes, or axes that cannot turn a planted foot about the vertical
FRONTAL_AXES = ("urdf", "level")
#: rad about the pelvis' y: the standing pose's trunk lean, which tilts the pelvis' x 20 deg down; the hip
#: ab/adduction axis turned up by it is level in the reference gait's pose (frontal_axes="level")
HIP_ABDUCTION_AXIS_TILT = 0.35
FRONTAL_LEG_JOINTS = ("hip_abduction_r", "ankle_inversion_r", "hip_abduction_l", "ankle_inversion_l")
FRONTAL_ARM_JOINTS = ("shoulder_abduction_r", "shoulder_abduction_l")
#: Fixed at ±90° (as a rotated body frame) so the arms hang down instead of the URDF's T-pose.
ARM_LOWERING_JOINTS = {"jRightShoulder_rotx": +np.pi / 2, "jLeftShoulder_rotx": -np.pi / 2}
#: rad of adduction past the lowered arm, when the shoulders' abduction is a joint: the URDF's limit is the arm
#: against the trunk in its T-pose frame, but an arm flexed forward on a crutch crosses in front of it (30°)
ARM_ADDUCTION_ROOM = 0.52
REQUIRED_JOINTS = tuple(JOINTS.values()) + tuple(ARM_LOWERING_JOINTS)
REQUIRED_LINKS = ("Pelvis", "RightUpperLeg", "LeftUpperLeg", "RightLowerLeg", "LeftLowerLeg", "RightFoot",
                  "LeftFoot", "RightForeArm", "LeftForeArm")
SIDES = {"r": "Right", "l": "Left"}
#: The contact springs, in a fixed order used everywhere (observation, info, tests).
FOOT_SPRINGS = tuple(f"foot_{s}_{p}" for s in "rl" for p in ("heel_med", "heel_lat", "ball_med", "ball_lat"))
CRUTCH_SPRINGS = ("crutch_r", "crutch_l")
SPRINGS = FOOT_SPRINGS + CRUTCH_SPRINGS

FLOOR_GROUP = 2  # conaffinity bit of the floor; only the contact spheres carry the matching contype


class ModelError(ValueError):
    """A subject file that cannot be turned into the model (missing, malformed, lacking a joint)."""


@dataclass(frozen=True)
class ExoConfig:
    """Exoskeleton masses [kg] and motor torque limits [N·m].

    Masses: assumption, in the range of commercial devices (Indego ≈ 12 kg, ReWalk/Ekso ≈ 23 kg); Co-Ex's
    own mass is not public. Torque limits: peak sagittal moments of level walking are ≈1 N·m/kg at the hip,
    0.5–1 N·m/kg at the knee and ≈1.5 N·m/kg at the ankle (Winter); for the 78 kg human+exo+crutch system
    that is ≈60–120 N·m, and commercial exoskeleton drives are 40–120 N·m peak.
    """

    pelvis_mass: float = 6.0  # hip frame, battery and electronics pack behind the pelvis
    thigh_mass: float = 2.5  # each side: thigh bar + hip motor
    shank_mass: float = 1.5  # each side: shank bar + knee motor
    foot_mass: float = 0.7  # each side: foot plate / stirrup + ankle motor
    hip_torque: float = 100.0
    knee_torque: float = 100.0
    ankle_torque: float = 80.0
    #: the frontal-plane motors (``ModelConfig.frontal_plane``): peak hip abduction moments of level walking are
    #: ≈1 N·m/kg, ankle inversion ≈0.3 N·m/kg (Winter); exoskeletons that actuate them (Atalante) are of this size
    hip_abduction_torque: float = 100.0
    ankle_inversion_torque: float = 40.0

    @property
    def total_mass(self) -> float:
        return self.pelvis_mass + 2 * (self.thigh_mass + self.shank_mass + self.foot_mass)


@dataclass(frozen=True)
class CrutchConfig:
    """Two forearm crutches, fitted by the clinical rule (handgrip at wrist height with the arm hanging, cuff
    2.5–5 cm below the elbow, tip ≈15 cm anterior and ≈5 cm lateral to the toes), held with the elbow flexed.
    Mass: catalogue aluminium forearm crutches weigh 0.5–0.8 kg (assumption)."""

    mass: float = 0.6
    tip_forward: float = 0.15  # tip ahead of the toes [m]
    tip_lateral: float = 0.05  # tip beside the foot's outer edge [m]
    elbow_flexion: float = 0.35  # elbow flexion when gripping [rad] (clinical 15–30°: 20°)
    cuff_below_elbow: float = 0.04  # [m]
    shaft_radius: float = 0.011


@dataclass(frozen=True)
class SpringConfig:
    """Contact spheres on sprung slide joints. Stiffness is chosen so that the displacements have the size the
    paper's numbers imply: its contact threshold is 3 mm and Table V's baseline crutch cost
    4·10⁴·(d_r²+d_l²) = 0.769 means d ≈ 3–4 mm per loaded crutch; at 2.5·10⁴ N/m, 3 mm is 75 N (≈10 % of body
    weight), a typical crutch load. Foot springs (four per foot) are stiffer so that quiet standing compresses
    each by ≈1–2 mm. Damping ≈0.1 of critical for the body's mass on the springs keeps impacts from ringing."""

    foot_stiffness: float = 5.0e4  # N/m, per sphere
    foot_damping: float = 300.0  # N·s/m
    crutch_stiffness: float = 2.5e4  # N/m
    crutch_damping: float = 150.0  # N·s/m
    foot_radius: float = 0.012  # m
    crutch_radius: float = 0.015  # m
    sphere_mass: float = 0.02  # kg; the slide's moving mass
    #: kg; added inertia on each slide. The sphere alone (20 g) on a 5·10⁴ N/m spring rings at 1.6 kHz, beyond
    #: what a 2 ms step resolves, and its tiny mass makes MuJoCo's mass-scaled soft contact very soft.
    armature: float = 0.5
    contact_timeconst: float = 0.008  # s; solref of the spheres' contacts (≥ 2 timesteps, MuJoCo's advice)
    travel: float = 0.04  # m; slide range is [-travel/4, travel]
    friction: float = 1.0  # rubber on floor


@dataclass(frozen=True)
class PoseConfig:
    """The default standing pose. The trunk leans forward by the paper's orientation target (0.35 rad, §II-E
    eq. 9; ``EnvConfig.orientation_target`` takes its default from here), the hips flex by the same amount so the
    legs stay vertical and the feet flat (eq. 10–12)."""

    trunk_pitch: float = 0.35
    knee_flexion: float = 0.05
    #: where the centre of mass stands, as a fraction of the way from the feet's support centre to the crutch
    #: tips; statics then puts about this share of the weight on the crutches
    com_to_crutches: float = 0.12


@dataclass(frozen=True)
class ModelConfig:
    """Everything the model builder needs; the subject is a parameter (any human-gazebo-style URDF)."""

    urdf: str = str(DEFAULT_URDF)
    timestep: float = 0.002  # s; 5 physics steps per 0.01 s control step in the environment
    integrator: str = "implicitfast"  # damping of springs and joints integrated implicitly: stable at 2 ms
    arm_shoulder_torque: float = 40.0  # N·m, human shoulder flexion strength is 40–60 N·m
    arm_elbow_torque: float = 30.0  # N·m
    joint_damping: float | None = None  # None keeps the URDF's (0.1 N·m·s/rad)
    #: Friction that holds a loaded foot. MuJoCo's friction is a soft velocity constraint: under a steady
    #: sideways force a contact creeps at a speed ∝ force / impratio, and pyramidal cones slide well inside the
    #: Coulomb cone (measured, a 40 kg block on four foot spheres pushed at 0.6 μN for 3 s: pyramidal + 3
    #: no-slip iterations 136 mm; elliptic, impratio 100: 0.5 mm). MuJoCo's modelling guide for no-slip
    #: contacts: elliptic cones, large impratio, Newton solver. The old setting (pyramidal, impratio 1, 3 no-slip
    #: iterations) is ``cone="pyramidal", impratio=1, noslip_iterations=3``.
    cone: str = "elliptic"
    impratio: float = 100.0
    #: post-solver no-slip iterations; not needed with elliptic cones at impratio 100 (crutch-tip creep in 4 s
    #: of quiet standing 0.07 mm without), and 0 keeps the physics ~40 % faster
    noslip_iterations: int = 0
    #: False: the paper's ten sagittal joints. True: also hip ab/adduction and ankle inversion/eversion
    #: (exoskeleton motors, as Atalante's) and shoulder ab/adduction (the arm's motor), ``FRONTAL_JOINTS``: the
    #: body can shift its weight over the stance foot and place the crutches wider (docs/presets.md, "frontal plane")
    frontal_plane: bool = False
    #: the frontal joints' axes (with ``frontal_plane``). "urdf": the subject's, inversion before the ankle's pitch
    #: and the hip ab/adduction axis in the pelvis' x, so that turning either turns a planted foot about the
    #: vertical (the inversion axis follows the shank's pitch, the hip's the trunk lean). "level": the ankle's
    #: pitch first and the inversion in the foot (the anatomical order, talocrural then subtalar), the hip
    #: ab/adduction axis turned up by ``HIP_ABDUCTION_AXIS_TILT``: the frontal joints no longer twist a planted
    #: foot (docs/presets.md, "frontal plane")
    frontal_axes: str = "urdf"
    exo: ExoConfig = field(default_factory=ExoConfig)
    crutch: CrutchConfig = field(default_factory=CrutchConfig)
    springs: SpringConfig = field(default_factory=SpringConfig)
    pose: PoseConfig = field(default_factory=PoseConfig)
    #: a person from a few numbers (docs/users.md): stature [m], body mass [kg] and sex ("m" | "f"; None: "m")
    #: scale the subject segment by segment with de Leva's table (``exocrutch.anthropometry``). None: the
    #: subject as it is
    height: float | None = None
    mass: float | None = None
    sex: str | None = None

    def __post_init__(self):
        self._check_user()
        _check_field_types(self)
        allowed = ("euler", "implicit", "implicitfast", "rk4")
        if self.integrator not in allowed:
            raise ModelError(f"integrator={self.integrator!r} is not one of {allowed}")
        if self.frontal_axes not in FRONTAL_AXES:
            raise ModelError(f"frontal_axes={self.frontal_axes!r} is not one of {FRONTAL_AXES}")
        if self.frontal_axes != "urdf" and not self.frontal_plane:
            raise ModelError(f"frontal_axes={self.frontal_axes!r} needs frontal_plane=True")
        if self.cone not in ("elliptic", "pyramidal"):
            raise ModelError(f"cone={self.cone!r} is not one of ('elliptic', 'pyramidal')")
        if not self.impratio >= 1:
            raise ModelError(f"impratio={self.impratio} must be >= 1")
        if not self.timestep > 0:
            raise ModelError(f"timestep={self.timestep} must be > 0")
        for name, cfg in (("exo", self.exo), ("crutch", self.crutch), ("springs", self.springs)):
            for f in dataclasses.fields(cfg):
                v = getattr(cfg, f.name)
                if isinstance(v, (int, float)) and v < 0:
                    raise ModelError(f"{name}.{f.name}={v} must be >= 0")

    def _check_user(self) -> None:
        if self.height is None and self.mass is None and self.sex is None:
            return
        if self.height is None or self.mass is None:
            raise ModelError(f"height={self.height!r}, mass={self.mass!r}: a user needs both (or neither)")
        try:
            anthropometry.check_user(self.height, self.mass, self.user_sex)
        except anthropometry.UserError as e:
            raise ModelError(str(e)) from None

    @property
    def user_sex(self) -> str:
        """The sex whose table columns scale the subject: ``sex``, or "m" when it is None."""
        return "m" if self.sex is None else self.sex

    def replace(self, **kw) -> "ModelConfig":
        return dataclasses.replace(self, **kw)


def _check_field_types(cfg, prefix: str = "") -> None:
    """Booleans must be booleans (a non-empty string such as "no" would be true) and numbers finite, in ``cfg``
    and its nested configs (exo, crutch, springs, pose)."""
    for f in dataclasses.fields(cfg):
        v, name = getattr(cfg, f.name), prefix + f.name
        if dataclasses.is_dataclass(v):
            _check_field_types(v, name + ".")
        elif str(f.type) == "bool" and not isinstance(v, bool):
            raise ModelError(f"{name}={v!r} is not allowed: it must be true or false")
        elif isinstance(v, (int, float)) and not isinstance(v, bool) and not np.isfinite(v):
            raise ModelError(f"{name}={v!r} is not allowed: it must be a finite number")
        elif str(f.type).startswith("float") and not (v is None and "None" in str(f.type)) and (
                isinstance(v, bool) or not isinstance(v, (int, float))):
            raise ModelError(f"{name}={v!r} is not allowed: it must be a number")


# --------------------------------------------------------------------------------------------- loading
def bundled_subjects() -> list[str]:
    """File names of the subject URDFs bundled in ``exocrutch/assets``."""
    return sorted(p.name for p in ASSETS.iterdir() if p.name.endswith(".urdf"))


def resolve_urdf(urdf: str | Path) -> Path:
    """The subject file ``urdf`` names: a path as given if it exists, else a bundled subject's bare file name
    (``"humanSubject02_48dof.urdf"``); anything else is a one-line ModelError listing the bundled subjects."""
    path = Path(urdf)
    if path.is_file():
        return path
    if path.name == str(urdf) and path.name in bundled_subjects():
        return Path(str(ASSETS / path.name))
    raise ModelError(f"{urdf}: subject URDF not found (a path, or a bundled subject: "
                     f"{', '.join(bundled_subjects())})")


def check_subject(urdf: str | Path) -> Path:
    """The resolved subject file, checked (exists, parses, has the required joints and links) without MuJoCo."""
    path = resolve_urdf(urdf)
    _check_urdf(path)
    return path


def load_compiled(xml_file: str | Path) -> mujoco.MjModel:
    """A compiled MJCF (``exocrutch model --out``); a missing or broken file is a one-line ModelError."""
    path = Path(xml_file)
    if not path.is_file():
        raise ModelError(f"{path}: model XML not found")
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except ValueError as e:
        raise ModelError(f"{path}: MuJoCo cannot load it ({str(e).strip().splitlines()[0]})") from None


def _check_urdf(path: Path) -> None:
    """Fail with one line naming the file and the problem, before MuJoCo's multi-line messages."""
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        raise ModelError(f"{path}: malformed URDF ({e})") from None
    if root.tag != "robot":
        raise ModelError(f"{path}: not a URDF (root element <{root.tag}>, expected <robot>)")
    joints = {j.get("name") for j in root.iter("joint")}
    missing = [j for j in REQUIRED_JOINTS if j not in joints]
    if missing:
        raise ModelError(f"{path}: subject lacks required joint(s) {', '.join(missing)}")
    links = {link.get("name") for link in root.iter("link")}
    missing = [name for name in REQUIRED_LINKS if name not in links]
    if missing:
        raise ModelError(f"{path}: subject lacks required link(s) {', '.join(missing)}")


def _quat_axis(axis, angle) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_axisAngle2Quat(q, np.asarray(axis, float), float(angle))
    return q


def _load_human(cfg: ModelConfig) -> mujoco.MjSpec:
    path = check_subject(cfg.urdf)
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except Exception as e:  # MuJoCo's parser error: keep its first line
        raise ModelError(f"{path}: MuJoCo cannot parse the URDF ({str(e).splitlines()[0]})") from None
    spec.modelname = f"exocrutch_{path.stem}"
    kept = {**JOINTS, **(FRONTAL_JOINTS if cfg.frontal_plane else {})}
    missing = [n for n in kept.values() if spec.joint(n) is None]
    if missing:
        raise ModelError(f"{path}: subject lacks joint(s) {', '.join(missing)} (frontal_plane=True needs them)")
    for joint in list(spec.joints):
        name = joint.name
        if name in ARM_LOWERING_JOINTS:  # a rotated frame: arms hang down (and turn from there if kept)
            joint.parent.quat = _quat_axis([1, 0, 0], ARM_LOWERING_JOINTS[name])
            lo, hi = np.asarray(joint.range) - ARM_LOWERING_JOINTS[name]
            joint.range = [lo, hi + ARM_ADDUCTION_ROOM] if hi <= 1e-3 else [lo - ARM_ADDUCTION_ROOM, hi]
        if name not in kept.values():
            spec.delete(joint)
        elif name in FRONTAL_JOINTS.values() and joint.parent.mass == 0:  # a massless link between two axes
            joint.parent.mass, joint.parent.inertia = 1e-3, [1e-6, 1e-6, 1e-6]
            joint.parent.explicitinertial = True
    for short, name in kept.items():
        j = spec.joint(name)
        # the URDF's effort="30" becomes actfrcrange=±30 and would silently cap the exoskeleton motors
        j.actfrclimited = mujoco.mjtLimited.mjLIMITED_FALSE
        if cfg.joint_damping is not None:
            j.damping[0] = cfg.joint_damping
    for geom in spec.geoms:  # the human's geoms never touch anything: contact is through the spheres only
        geom.contype, geom.conaffinity = 0, 0
        geom.rgba = [0.85, 0.7, 0.6, 1]
    spec.body("Pelvis").add_freejoint(name="root")
    return spec


def _human(cfg: ModelConfig) -> tuple[mujoco.MjSpec, dict | None]:
    """The subject, scaled to ``cfg``'s user if it names one; and the legs' scales (None: the subject's)."""
    spec = _load_human(cfg)
    if cfg.height is None:
        return spec, None
    return spec, anthropometry.scale_human(spec, cfg.height, cfg.mass, cfg.user_sex)


def human_spec(cfg: ModelConfig | None = None) -> mujoco.MjSpec:
    """The human alone (URDF link names, joints kept as ``cfg`` asks, scaled to its user), before the exoskeleton."""
    return _human(cfg or ModelConfig())[0]


# --------------------------------------------------------------------------------------------- building
def _add_static(parent, name, mass, geoms, rgba):
    """A welded child body (fused into its parent at compile time) carrying mass through its geoms."""
    body = parent.add_body(name=name)
    for kind, kw in geoms:
        # equal mass share per geom keeps the assumption readable; inertia follows from the geom shapes
        body.add_geom(type=kind, contype=0, conaffinity=0, rgba=rgba, mass=mass / len(geoms), **kw)
    return body


def _add_exoskeleton(spec: mujoco.MjSpec, exo: ExoConfig, legs: dict | None = None) -> None:
    """The exoskeleton's links on the pelvis and legs; ``legs`` (``anthropometry.scale_human``): each leg
    segment's (length, width) scale, which the bars' lengths and lateral offsets follow (None: the subject's)."""
    legs = legs or {}
    thigh, shank = legs.get("thigh", (1.0, 1.0)), legs.get("shank", (1.0, 1.0))
    foot_len, foot_height = legs.get("foot", (1.0, 1.0))
    grey = [0.25, 0.3, 0.35, 1]
    cap, box = mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_BOX
    pelvis = spec.body("Pelvis")
    _add_static(pelvis, "exo_pelvis", exo.pelvis_mass, [
        (box, dict(size=[0.04, 0.16, 0.06], pos=[-0.11, 0, 0.05])),  # backpack: battery, electronics
        (cap, dict(size=[0.015, 0], fromto=[-0.08, -0.14, 0, -0.08, 0.14, 0])),  # hip belt frame
    ], grey)
    for s, side in SIDES.items():
        sign = -1.0 if s == "r" else 1.0
        y = sign * 0.075 * thigh[1]  # bars on the lateral side of the limb (limb radius ≈ 0.04–0.06 m)
        upper = spec.body(f"{side}UpperLeg")
        _add_static(upper, f"exo_thigh_{s}", exo.thigh_mass, [
            (cap, dict(size=[0.018, 0], fromto=[0, y, -0.03 * thigh[0], 0, y, -0.42 * thigh[0]])),
            (mujoco.mjtGeom.mjGEOM_CYLINDER, dict(size=[0.045, 0.025], pos=[0, y, 0],
                                                   quat=_quat_axis([1, 0, 0], np.pi / 2))),  # hip motor
        ], grey)
        y = sign * 0.075 * shank[1]
        lower = spec.body(f"{side}LowerLeg")
        _add_static(lower, f"exo_shank_{s}", exo.shank_mass, [
            (cap, dict(size=[0.015, 0], fromto=[0, 0.9 * y, -0.03 * shank[0], 0, 0.9 * y, -0.36 * shank[0]])),
            (mujoco.mjtGeom.mjGEOM_CYLINDER, dict(size=[0.04, 0.022], pos=[0, y, 0],
                                                   quat=_quat_axis([1, 0, 0], np.pi / 2))),  # knee motor
        ], grey)
        foot = spec.body(f"{side}Foot")
        _add_static(foot, f"exo_foot_{s}", exo.foot_mass, [
            (box, dict(size=[0.07 * foot_len, 0.006, 0.02], pos=[0.03 * foot_len, 0.7 * y, -0.05 * foot_height])),  # stirrup / foot plate side
            (mujoco.mjtGeom.mjGEOM_CYLINDER, dict(size=[0.035, 0.02], pos=[0, 0.75 * y, 0],
                                                   quat=_quat_axis([1, 0, 0], np.pi / 2))),  # ankle motor
        ], grey)


def _foot_geometry(spec: mujoco.MjSpec, side: str):
    """Sole plane (z), heel/ball x and half width of a foot from its URDF box."""
    geom = next(g for g in spec.body(f"{side}Foot").geoms if g.type == mujoco.mjtGeom.mjGEOM_BOX)
    half = np.asarray(geom.size)
    pos = np.asarray(geom.pos)
    return dict(sole=pos[2] - half[2], heel=pos[0] - half[0], ball=pos[0] + half[0], half_width=half[1])


def _add_spring(parent, name, pos, quat, stiffness, damping, radius, sc: SpringConfig):
    body = parent.add_body(name=name, pos=pos, quat=quat)
    body.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, 1], stiffness=[stiffness, 0, 0],
                   damping=[damping, 0, 0], armature=sc.armature, limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                   range=[-sc.travel / 4, sc.travel])
    # slide axis +z points into the foot / up the crutch, so compression gives positive displacement
    body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[radius, 0, 0], mass=sc.sphere_mass,
                  contype=FLOOR_GROUP, conaffinity=0, condim=3, friction=[sc.friction, 0.005, 0.0001],
                  solref=[sc.contact_timeconst, 1.0],
                  rgba=[0.9, 0.2, 0.1, 1])
    return body


def _add_foot_springs(spec: mujoco.MjSpec, sc: SpringConfig, feet_geometry) -> None:
    for s, side in SIDES.items():
        g = feet_geometry[s]
        r = sc.foot_radius
        lateral = -1.0 if s == "r" else 1.0
        z = g["sole"] + r  # sphere bottom on the sole plane: standing heights stay the URDF's
        for name in FOOT_SPRINGS:
            if not name.startswith(f"foot_{s}_"):
                continue
            x = g["heel"] + r if "heel" in name else g["ball"] - r
            y = (g["half_width"] - r) * (lateral if name.endswith("lat") else -lateral)
            _add_spring(spec.body(f"{side}Foot"), name, [x, y, z], [1, 0, 0, 0], sc.foot_stiffness,
                        sc.foot_damping, r, sc)


def set_options(spec: mujoco.MjSpec, cfg: ModelConfig) -> None:
    """Timestep, integrator and the contact solver's settings of ``cfg`` on ``spec``."""
    spec.option.timestep = cfg.timestep
    spec.option.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{cfg.integrator.upper()}")
    spec.option.noslip_iterations = cfg.noslip_iterations
    spec.option.cone = getattr(mujoco.mjtCone, f"mjCONE_{cfg.cone.upper()}")
    spec.option.impratio = cfg.impratio


def _add_world(spec: mujoco.MjSpec, cfg: ModelConfig) -> None:
    set_options(spec, cfg)
    spec.compiler.fusestatic = True
    spec.compiler.discardvisual = False
    tex = spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                           builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, width=512, height=512,
                           rgb1=[0.32, 0.36, 0.42], rgb2=[0.22, 0.25, 0.3])
    mat = spec.add_material(name="grid", texrepeat=[8, 8])
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = tex.name
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, width=256, height=256,
                     rgb1=[0.6, 0.75, 0.9], rgb2=[0.1, 0.15, 0.2])
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05],
                            material="grid", contype=0, conaffinity=FLOOR_GROUP, condim=3)
    spec.worldbody.add_light(pos=[0, 0, 4], dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, diffuse=[0.8, 0.8, 0.8])
    pelvis = spec.body("Pelvis")
    pelvis.add_camera(name="side", mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM, pos=[0.3, -3.2, 0.2],
                      xyaxes=[1, 0, 0, 0, 0, 1])
    pelvis.add_camera(name="front", mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM, pos=[3.2, 0, 0.2],
                      xyaxes=[0, 1, 0, 0, 0, 1])
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 960


def _pose_qpos(model: mujoco.MjModel, pose: PoseConfig, shoulder: float, elbow: float,
               leg_incline: float = 0.0) -> np.ndarray:
    """qpos of a standing pose (root at the origin, not yet lifted onto the floor). ``leg_incline`` > 0 puts the
    feet ahead of the hips; the ankles keep the feet flat: foot pitch a_z + hip + knee + ankle = 0 (eq. 11–12)."""
    q = model.qpos0.copy()
    q[3:7] = _quat_axis([0, 1, 0], pose.trunk_pitch)
    angles = {"hip": -pose.trunk_pitch - leg_incline - pose.knee_flexion / 2, "knee": pose.knee_flexion,
              "ankle": leg_incline - pose.knee_flexion / 2}
    for s in "rl":
        for j in ("hip", "knee", "ankle"):
            q[model.joint(f"{j}_{s}").qposadr[0]] = angles[j]
        mirror = 1.0 if s == "r" else -1.0  # left arm joints are mirrored in the URDF
        q[model.joint(f"shoulder_{s}").qposadr[0]] = mirror * shoulder
        q[model.joint(f"elbow_{s}").qposadr[0]] = mirror * elbow
    return q


#: Joint kind -> the moving segment (child body) it turns, the body that survives fusing (+ "_r"/"_l").
JOINT_CHILD_SEGMENT = {"hip": "thigh", "knee": "shank", "ankle": "foot", "shoulder": "upper_arm", "elbow": "forearm"}


def _rename_joints(spec: mujoco.MjSpec) -> None:
    """Short joint names, and the moving bodies named after their segment (thigh_r, shank_r, foot_r, ...)."""
    for short, name in FRONTAL_JOINTS.items():
        if spec.joint(name) is not None:
            spec.joint(name).name = short
    for short, name in JOINTS.items():
        joint = spec.joint(name)
        joint.name = short
        kind, side = short.split("_")
        joint.parent.name = f"{JOINT_CHILD_SEGMENT[kind]}_{side}"


def _level_frontal_axes(spec: mujoco.MjSpec) -> None:
    """``frontal_axes="level"``: each hip ab/adduction axis turned up by ``HIP_ABDUCTION_AXIS_TILT``, and each
    ankle's two joints trading axes, ranges and names, so that the joint next to the shank pitches and the one in
    the foot inverts."""
    cos_tilt, sin_tilt = np.cos(HIP_ABDUCTION_AXIS_TILT), np.sin(HIP_ABDUCTION_AXIS_TILT)
    for side in SIDES:
        hip = spec.joint(f"hip_abduction_{side}")  # about ±x: turned about y, keeping its sense
        hip.axis = [cos_tilt * hip.axis[0], 0.0, sin_tilt * hip.axis[0]]
        shank_side, foot_side = spec.joint(f"ankle_inversion_{side}"), spec.joint(f"ankle_{side}")
        axes = [shank_side.axis.copy(), foot_side.axis.copy()]
        ranges = [shank_side.range.copy(), foot_side.range.copy()]
        shank_side.name, foot_side.name = "swap", f"ankle_inversion_{side}"
        shank_side.name = f"ankle_{side}"
        shank_side.axis, foot_side.axis = axes[1], axes[0]
        shank_side.range, foot_side.range = ranges[1], ranges[0]


def _add_actuators(spec: mujoco.MjSpec, cfg: ModelConfig) -> None:
    limits = {"hip": cfg.exo.hip_torque, "knee": cfg.exo.knee_torque, "ankle": cfg.exo.ankle_torque,
              "shoulder": cfg.arm_shoulder_torque, "elbow": cfg.arm_elbow_torque,
              "hip_abduction": cfg.exo.hip_abduction_torque, "ankle_inversion": cfg.exo.ankle_inversion_torque,
              "shoulder_abduction": cfg.arm_shoulder_torque}
    frontal = (FRONTAL_LEG_JOINTS + FRONTAL_ARM_JOINTS) if cfg.frontal_plane else ()
    for short in LEG_JOINTS + ARM_JOINTS + frontal:
        lim = limits[short.rsplit("_", 1)[0]]
        spec.add_actuator(name=short, target=short, trntype=mujoco.mjtTrn.mjTRN_JOINT,
                          ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE, ctrlrange=[-lim, lim], gear=[1, 0, 0, 0, 0, 0])


def _lift_onto_floor(model, data, qpos, bodies) -> np.ndarray:
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    lowest = min(data.xpos[model.body(b).id][2] - model.geom_size[model.body(b).geomadr[0]][0] for b in bodies)
    qpos = qpos.copy()
    qpos[2] -= lowest
    return qpos


def _bisect(f, lo, hi, iters=40):
    """Root of a monotone f on [lo, hi] (either direction)."""
    flo = f(lo)
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        if (f(mid) > 0) == (flo > 0):
            lo, flo = mid, f(mid)
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _fit_crutches(spec: mujoco.MjSpec, cfg: ModelConfig, feet_geometry):
    """Fit the crutches and the standing pose together.

    Clinical fitting: the handgrip-to-tip length equals the wrist height with the arm hanging; with the elbow at
    ``crutch.elbow_flexion`` and the tip at its place by the toes, that fixes the shoulder flexion. The legs'
    incline then puts the centre of mass ``pose.com_to_crutches`` of the way from the feet's support centre to
    the crutch tips, so the crutches carry a share of the weight in quiet standing."""
    cc, pose = cfg.crutch, cfg.pose
    model = spec.copy().compile()  # compiling with fusestatic edits a spec in place: fit on a copy
    data = mujoco.MjData(model)
    g = feet_geometry
    foot_bodies = {s: [model.body(n).id for n in FOOT_SPRINGS if n.startswith(f"foot_{s}")] for s in "rl"}

    def frames(shoulder, elbow, pose, incline):
        q = _lift_onto_floor(model, data, _pose_qpos(model, pose, shoulder, elbow, incline), FOOT_SPRINGS)
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        out = {"com": data.subtree_com[0].copy(), "q": q}
        for s in "rl":
            fid = model.body(f"forearm_{s}").id
            R = data.xmat[fid].reshape(3, 3)
            fore_len = float(np.abs(model.body(f"forearm_{s}").ipos[1]) * 2)
            sign = -1.0 if s == "r" else 1.0  # forearm extends along local ∓y; the fist is ≈6 cm past the wrist
            foot = data.xpos[model.body(f"foot_{s}").id]
            lateral = -1.0 if s == "r" else 1.0
            out[s] = dict(
                x=data.xpos[fid].copy(), R=R.copy(),
                grip=data.xpos[fid] + R @ np.array([0.0, sign * (fore_len + 0.06), 0.0]),
                cuff=data.xpos[fid] + R @ np.array([0.0, sign * cc.cuff_below_elbow, 0.0]),
                tip=np.array([foot[0] + g[s]["ball"] + 0.06 + cc.tip_forward,  # toes ≈ 6 cm past the ball
                              foot[1] + lateral * (g[s]["half_width"] + cc.tip_lateral), 0.0]),
                support=data.xpos[foot_bodies[s]].mean(0))
        return out

    upright = PoseConfig(trunk_pitch=0.0, knee_flexion=0.0)
    hang = frames(0.0, 0.0, upright, 0.0)
    # handgrip at wrist-crease height with the arm hanging (the fist, where the grip sits, is 6 cm lower)
    fit_length = float(np.mean([hang[s]["grip"][2] for s in "rl"])) + 0.06
    shoulder, incline = 0.3, 0.0
    for _ in range(4):  # the two fits interact weakly: a few alternations converge
        shoulder = _bisect(lambda sh: np.linalg.norm((fr := frames(sh, cc.elbow_flexion, pose, incline))["r"]["grip"]
                                                     - fr["r"]["tip"]) - fit_length, pose.trunk_pitch, 1.5)  # from the arm vertical forward

        def com_error(inc):
            fr = frames(shoulder, cc.elbow_flexion, pose, inc)
            support = 0.5 * (fr["r"]["support"][0] + fr["l"]["support"][0])
            tips = 0.5 * (fr["r"]["tip"][0] + fr["l"]["tip"][0])
            return fr["com"][0] - (support + pose.com_to_crutches * (tips - support))

        incline = _bisect(com_error, -0.4, 0.4)
    fr = frames(shoulder, cc.elbow_flexion, pose, incline)
    return dict(shoulder=shoulder, elbow=cc.elbow_flexion, incline=incline, fit_length=fit_length,
                crutches={s: fr[s] for s in "rl"})


def _add_crutches(spec: mujoco.MjSpec, cfg: ModelConfig, fit) -> None:
    cc, sc = cfg.crutch, cfg.springs
    metal, rubber = [0.7, 0.72, 0.75, 1], [0.1, 0.1, 0.1, 1]
    cap = mujoco.mjtGeom.mjGEOM_CAPSULE
    for s, side in SIDES.items():
        f = fit["crutches"][s]
        to_local = lambda p: f["R"].T @ (np.asarray(p) - f["x"])  # noqa: E731
        tip_world = f["tip"]
        axis_world = (f["grip"] - tip_world) / np.linalg.norm(f["grip"] - tip_world)
        # sphere centre: touching the floor at the tip point
        centre_world = tip_world + np.array([0, 0, sc.crutch_radius])
        shaft_bottom = centre_world + axis_world * sc.crutch_radius
        handle_end = f["grip"] + np.array([0.11, 0, 0])
        cuff = f["cuff"]
        forearm = spec.body(f"forearm_{s}")
        body = forearm.add_body(name=f"crutch_{s}_frame")
        geoms = [
            dict(type=cap, size=[cc.shaft_radius, 0], fromto=np.r_[to_local(shaft_bottom), to_local(f["grip"])]),
            dict(type=cap, size=[cc.shaft_radius, 0], fromto=np.r_[to_local(f["grip"]), to_local(cuff)]),
            dict(type=cap, size=[0.016, 0], fromto=np.r_[to_local(f["grip"] - [0.01, 0, 0]), to_local(handle_end)]),
        ]
        for i, kw in enumerate(geoms):
            body.add_geom(name=f"crutch_{s}_part{i}", contype=0, conaffinity=0,
                          rgba=rubber if i == 2 else metal, mass=cc.mass / len(geoms), **kw)
        quat = np.zeros(4)
        mujoco.mju_quatZ2Vec(quat, f["R"].T @ axis_world)  # slide axis along the shaft
        _add_spring(body, f"crutch_{s}", to_local(centre_world), quat, sc.crutch_stiffness, sc.crutch_damping,
                    sc.crutch_radius, sc)


#: The named sensors (``data.sensor(name).data``), computed by MuJoCo with every step:
#:
#: ==========================  ====  =======================================================================
#: name                        size  value
#: ==========================  ====  =======================================================================
#: ``<spring>_force``          1     each contact spring's force k·d [N], compression positive (SPRINGS)
#: ``foot_r/l_force``          1     a foot's load: the sum of its four springs' k·d [N]
#: ``crutch_r/l_force``        1     a crutch's load: its tip spring's k·d [N] (one of the ``<spring>_force``)
#: ``trunk_orientation``       4     the trunk's (pelvis') orientation, unit quaternion (w, x, y, z), world
#: ``com_velocity``            3     the whole body's centre-of-mass velocity [m/s], world frame
#: ==========================  ====  =======================================================================
#:
#: A spring's force is a fixed tendon ``<spring>_force`` of coefficient k on its slide joint (a tendon's
#: "length" is Σ coef·q), read by a ``tendonpos`` sensor; the tendons have no stiffness, damping or limit,
#: so they do not change the dynamics. Negative values are a spring in tension (sphere in the air).
SENSORS = tuple(f"{s}_force" for s in SPRINGS) + ("foot_r_force", "foot_l_force", "trunk_orientation",
                                                   "com_velocity")


def _add_sensors(spec: mujoco.MjSpec) -> None:
    """The named sensors of ``SENSORS``, appended after everything else (addresses of the rest unchanged)."""
    springs = {j.name: j for j in spec.joints if j.name in SPRINGS}
    groups = {f"{s}_force": [s] for s in SPRINGS}
    groups.update({f"foot_{side}_force": [s for s in FOOT_SPRINGS if s.startswith(f"foot_{side}_")]
                   for side in "rl"})
    for name, members in groups.items():
        tendon = spec.add_tendon(name=name)
        for s in members:
            tendon.wrap_joint(s, springs[s].stiffness[0])
        spec.add_sensor(name=name, type=mujoco.mjtSensor.mjSENS_TENDONPOS, objtype=mujoco.mjtObj.mjOBJ_TENDON,
                        objname=name)
    spec.add_sensor(name="trunk_orientation", type=mujoco.mjtSensor.mjSENS_FRAMEQUAT,
                    objtype=mujoco.mjtObj.mjOBJ_XBODY, objname="Pelvis")
    spec.add_sensor(name="com_velocity", type=mujoco.mjtSensor.mjSENS_SUBTREELINVEL,
                    objtype=mujoco.mjtObj.mjOBJ_BODY, objname="Pelvis")


def build_spec(cfg: ModelConfig | None = None) -> mujoco.MjSpec:
    """The full model as an ``MjSpec`` (edit it further before compiling if you like)."""
    cfg = cfg or ModelConfig()
    spec, legs = _human(cfg)
    _rename_joints(spec)
    if cfg.frontal_axes == "level":
        _level_frontal_axes(spec)
    _add_world(spec, cfg)
    _add_exoskeleton(spec, cfg.exo, legs)
    feet = {s: _foot_geometry(spec, side) for s, side in SIDES.items()}
    _add_foot_springs(spec, cfg.springs, feet)
    fit = _fit_crutches(spec, cfg, feet)
    _add_crutches(spec, cfg, fit)
    _add_actuators(spec, cfg)
    _add_sensors(spec)
    model = spec.copy().compile()
    data = mujoco.MjData(model)
    q = _pose_qpos(model, cfg.pose, fit["shoulder"], fit["elbow"], fit["incline"])
    q = _lift_onto_floor(model, data, q, FOOT_SPRINGS)
    spec.add_key(name="stand", qpos=q)
    return spec


def build_model(cfg: ModelConfig | None = None) -> mujoco.MjModel:
    """Compiled model with a ``stand`` keyframe (the default standing pose, feet just on the floor)."""
    return build_spec(cfg).compile()


# --------------------------------------------------------------------------------------------- indices
@dataclass(frozen=True)
class Indices:
    """Addresses into qpos/qvel/ctrl of the named joints and springs of a compiled model."""

    joint_qpos: np.ndarray  # the hinge joints, order of joint_names(model): the 10 of JOINTS first
    joint_qvel: np.ndarray
    spring_qpos: np.ndarray  # the 10 slides, order of SPRINGS
    spring_qvel: np.ndarray
    spring_stiffness: np.ndarray
    spring_geoms: np.ndarray
    actuators: np.ndarray  # order leg_joint_names(model) + arm_joint_names(model)
    n_leg_actuators: int  # the first this many of ``actuators`` drive the legs

    @classmethod
    def of(cls, model: mujoco.MjModel) -> "Indices":
        j = [model.joint(n) for n in joint_names(model)]
        s = [model.joint(n) for n in SPRINGS]
        legs = leg_joint_names(model)
        return cls(
            joint_qpos=np.array([x.qposadr[0] for x in j]), joint_qvel=np.array([x.dofadr[0] for x in j]),
            spring_qpos=np.array([x.qposadr[0] for x in s]), spring_qvel=np.array([x.dofadr[0] for x in s]),
            spring_stiffness=np.array([model.jnt_stiffness[x.id] for x in s]),
            spring_geoms=np.array([model.geom(n).id for n in SPRINGS]),
            actuators=np.array([model.actuator(n).id for n in legs + arm_joint_names(model)]),
            n_leg_actuators=len(legs),
        )


def has_frontal_plane(model: mujoco.MjModel) -> bool:
    """Whether a compiled model has the frontal-plane joints (``ModelConfig.frontal_plane``)."""
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, FRONTAL_LEG_JOINTS[0]) >= 0


def joint_names(model: mujoco.MjModel) -> tuple[str, ...]:
    """The model's hinge joints in the order of every joint array: ``JOINTS``, then ``FRONTAL_JOINTS`` if any."""
    return tuple(JOINTS) + (tuple(FRONTAL_JOINTS) if has_frontal_plane(model) else ())


def leg_joint_names(model: mujoco.MjModel) -> tuple[str, ...]:
    """The exoskeleton's motors: ``LEG_JOINTS``, then the frontal leg joints if the model has them."""
    return LEG_JOINTS + (FRONTAL_LEG_JOINTS if has_frontal_plane(model) else ())


def arm_joint_names(model: mujoco.MjModel) -> tuple[str, ...]:
    """The arms' motors: ``ARM_JOINTS``, then the shoulders' abduction if the model has it."""
    return ARM_JOINTS + (FRONTAL_ARM_JOINTS if has_frontal_plane(model) else ())


def spring_forces(model: mujoco.MjModel, data: mujoco.MjData, idx: Indices | None = None) -> np.ndarray:
    """Force [N] along each contact spring's axis, k·d, in SPRINGS order (positive = compressed)."""
    idx = idx or Indices.of(model)
    return idx.spring_stiffness * data.qpos[idx.spring_qpos]


def contact_normal_forces(model: mujoco.MjModel, data: mujoco.MjData, idx: Indices | None = None) -> np.ndarray:
    """MuJoCo's own contact normal force on each spring's sphere (``mj_contactForce``), in SPRINGS order."""
    idx = idx or Indices.of(model)
    out = np.zeros(len(SPRINGS))
    where = {g: i for i, g in enumerate(idx.spring_geoms)}
    f6 = np.zeros(6)
    for c in range(data.ncon):
        con = data.contact[c]
        for g in (con.geom1, con.geom2):
            if g in where:
                mujoco.mj_contactForce(model, data, c, f6)
                out[where[g]] += f6[0]
    return out


def total_mass(model: mujoco.MjModel) -> float:
    return float(model.body_subtreemass[0])


# --------------------------------------------------------------------------------------------- standing
def stand(model: mujoco.MjModel, seconds: float = 5.0, kp=(1500.0, 300.0), kd=(60.0, 15.0)):
    """Hold the ``stand`` keyframe with a PD controller on the ten joints for ``seconds``.

    The PD (gains ``kp``/``kd`` for legs, arms) runs inside MuJoCo as joint springs and dampers about the
    standing pose, so the damping is integrated implicitly: an explicit PD in Python at 2 ms rings on the light
    foot and forearm unless its damping is too small to settle the body's slow rocking on the crutches.
    Returns the final MjData and a record per physics step: time, root height, spring forces [N] (SPRINGS
    order), MuJoCo's contact normal forces on the spheres [N], and the PD torques [N·m] (LEG+ARM order)."""
    m = copy_model(model)
    idx = Indices.of(m)
    key = m.key("stand").id
    legs, arms = leg_joint_names(m), arm_joint_names(m)
    order = [list(joint_names(m)).index(n) for n in legs + arms]
    ids = [m.joint(n).id for n in legs + arms]
    m.jnt_stiffness[ids] = [kp[0]] * len(legs) + [kp[1]] * len(arms)
    m.dof_damping[idx.joint_qvel[order]] = [kd[0]] * len(legs) + [kd[1]] * len(arms)
    m.qpos_spring[idx.joint_qpos] = m.key_qpos[key][idx.joint_qpos]
    data = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, data, key)
    n = int(round(seconds / m.opt.timestep))
    k = len(SPRINGS)
    rec = np.zeros((n, 2 + 2 * k + len(order)))
    for i in range(n):
        mujoco.mj_step(m, data)
        rec[i, 0], rec[i, 1] = data.time, data.qpos[2]
        rec[i, 2:2 + k] = spring_forces(m, data, idx)
        rec[i, 2 + k:2 + 2 * k] = contact_normal_forces(m, data, idx)
        rec[i, 2 + 2 * k:] = data.qfrc_passive[idx.joint_qvel[order]]
    return data, rec


def copy_model(model: mujoco.MjModel) -> mujoco.MjModel:
    """An independent copy of a compiled model (edit its arrays without touching the original)."""
    return copy.copy(model)


# --------------------------------------------------------------------------------------------- summary
def summary(model: mujoco.MjModel, cfg: ModelConfig | None = None) -> str:
    """Human-readable summary: masses, joints with ranges, actuators, springs, standing heights."""
    cfg = cfg or ModelConfig()
    lines = []
    m_total = total_mass(model)
    lines.append(f"total mass {m_total:.2f} kg (weight {m_total * 9.81:.1f} N), nq={model.nq} nv={model.nv} "
                 f"nu={model.nu} bodies={model.nbody}")
    parts = {"exoskeleton": cfg.exo.total_mass, "crutches": 2 * cfg.crutch.mass,
             "contact spheres": len(SPRINGS) * cfg.springs.sphere_mass}
    lines.append(f"  human {m_total - sum(parts.values()):.2f} kg + " + " + ".join(
        f"{k} {v:.2f} kg" for k, v in parts.items()))
    if cfg.height is not None:
        lines.append(f"  user: {cfg.height:.3f} m, {cfg.mass:.1f} kg, sex {cfg.user_sex}, the subject scaled segment by "
                     "segment with de Leva (1996) Table 4 (docs/users.md)")
    lines.append(f"timestep {model.opt.timestep} s, integrator "
                 f"{mujoco.mjtIntegrator(model.opt.integrator).name.removeprefix('mjINT_').lower()}")
    lines.append("bodies (after fusing static children): " + ", ".join(
        f"{model.body(i).name}={model.body_mass[i]:.2f}" for i in range(1, model.nbody)))
    lines.append("joints:")
    for short in joint_names(model):
        j = model.joint(short)
        lo, hi = model.jnt_range[j.id]
        lines.append(f"  {short:11s} range [{lo:+.4f}, {hi:+.4f}] rad ([{np.degrees(lo):+.0f}, {np.degrees(hi):+.0f}]°)"
                     f" damping {model.dof_damping[j.dofadr[0]]:.2f}")
    lines.append("actuators (torque motors):")
    for i in range(model.nu):
        lo, hi = model.actuator_ctrlrange[i]
        lines.append(f"  {model.actuator(i).name:11s} ±{hi:.0f} N·m")
    lines.append("contact springs:")
    for n in SPRINGS:
        j = model.joint(n)
        lines.append(f"  {n:18s} k={model.jnt_stiffness[j.id]:.3g} N/m  c={model.dof_damping[j.dofadr[0]]:.3g} N·s/m"
                     f"  radius {model.geom_size[model.geom(n).id][0] * 1000:.0f} mm")
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("stand").id)
    mujoco.mj_kinematics(model, data)
    h = lambda b: data.xpos[model.body(b).id][2]  # noqa: E731
    lines.append("standing pose (keyframe 'stand'): "
                 f"root {data.qpos[2]:.3f} m, knee joint {h('shank_r'):.3f} m, "
                 f"ankle {h('foot_r'):.3f} m, shoulder {h('upper_arm_r'):.3f} m, "
                 f"trunk pitch {2 * np.arcsin(data.qpos[5]):.3f} rad")
    return "\n".join(lines)
