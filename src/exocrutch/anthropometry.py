"""A person from a few numbers: the bundled subject scaled segment by segment to a stature, mass and sex.

Source of every number in ``TABLE``: P. de Leva, "Adjustments to Zatsiorsky–Seluyanov's segment inertia
parameters", J. Biomech. 29(9):1223–1230, 1996, Table 4 (segment lengths of the reference subjects in mm, mass
as % of body mass, centre of mass as % of the segment length from the first endpoint, radii of gyration as % of
the segment length about the sagittal, transverse and longitudinal axes). The reference subjects are
Zatsiorsky's: 100 men, 1741 mm, and 15 women, 1735 mm (``REFERENCE_STATURE``). Where Table 4 gives several
endpoint choices we take the one matching the URDF's joints: the shank to the ankle joint centre (AJC, not the
lateral malleolus), the hand to the tip of the middle finger (the URDF's hand box reaches it), the head from the
vertex to C7 (the URDF's neck is part of it).

How the table is mapped on the human-gazebo links, what scales the widths, and why: docs/users.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np


@dataclass(frozen=True)
class Segment:
    """One row of de Leva (1996) Table 4 for one sex."""

    length_mm: float  # of the reference subject (``REFERENCE_STATURE``)
    mass_pct: float  # % of body mass
    com_pct: float  # % of the length from the first endpoint
    r_sagittal: float  # radii of gyration, % of the length
    r_transverse: float
    r_longitudinal: float


#: mm: the statures of de Leva's reference subjects (Zatsiorsky's samples)
REFERENCE_STATURE = {"m": 1741.0, "f": 1735.0}

#: de Leva 1996, Table 4 (endpoints in brackets; HJC/KJC/AJC/SJC/EJC/WJC = hip/knee/ankle/shoulder/elbow/wrist
#: joint centre, VERT vertex, CERV C7, DAC3 tip of the 3rd finger, MIDH mid-point of the hip joint centres,
#: OMPH omphalion, XYPH xiphion, SUPR suprasternale). Trunk rows: masses only (docs/users.md).
TABLE: dict[str, dict[str, Segment]] = {
    "m": {
        "head": Segment(242.9, 6.94, 50.02, 30.3, 31.5, 26.1),  # VERT-CERV
        "upper_trunk": Segment(170.7, 15.96, 29.99, 71.6, 45.4, 65.9),  # SUPR-XYPH
        "middle_trunk": Segment(215.5, 16.33, 45.02, 48.2, 38.3, 46.8),  # XYPH-OMPH
        "lower_trunk": Segment(145.7, 11.17, 61.15, 61.5, 55.1, 58.7),  # OMPH-MIDH
        "upper_arm": Segment(281.7, 2.71, 57.72, 28.5, 26.9, 15.8),  # SJC-EJC
        "forearm": Segment(268.9, 1.62, 45.74, 27.6, 26.5, 12.1),  # EJC-WJC
        "hand": Segment(187.9, 0.61, 36.24, 28.8, 23.5, 18.4),  # WJC-DAC3
        "thigh": Segment(422.2, 14.16, 40.95, 32.9, 32.9, 14.9),  # HJC-KJC
        "shank": Segment(440.3, 4.33, 43.95, 25.1, 24.6, 10.2),  # KJC-AJC
        "foot": Segment(258.1, 1.37, 44.15, 25.7, 24.5, 12.4),  # HEEL-TTIP
    },
    "f": {
        "head": Segment(243.7, 6.68, 48.41, 27.1, 29.5, 26.1),
        "upper_trunk": Segment(142.5, 15.45, 20.77, 74.6, 50.2, 71.8),
        "middle_trunk": Segment(205.3, 14.65, 45.12, 43.3, 35.4, 41.5),
        "lower_trunk": Segment(181.5, 12.47, 49.20, 43.3, 40.2, 44.4),
        "upper_arm": Segment(275.1, 2.55, 57.54, 27.8, 26.0, 14.8),
        "forearm": Segment(264.3, 1.38, 45.59, 26.1, 25.7, 9.4),
        "hand": Segment(170.1, 0.56, 34.27, 24.4, 20.8, 15.4),
        "thigh": Segment(368.5, 14.78, 36.12, 36.9, 36.4, 16.2),
        "shank": Segment(438.6, 4.81, 43.52, 26.7, 26.3, 9.2),
        "foot": Segment(228.3, 1.29, 40.14, 29.9, 27.9, 13.9),
    },
}
#: segments that appear twice (right and left)
PAIRED = ("upper_arm", "forearm", "hand", "thigh", "shank", "foot")
#: The URDF links each segment's mass goes to (``Right``/``Left`` prefixed for the paired ones), split among
#: them in the subject's own proportions. Upper trunk (SUPR–XYPH) takes the shoulder girdle: de Leva's arm
#: starts at the shoulder joint. The foot's mass, CoM and inertia go to the Foot link (toes included).
SEGMENT_LINKS: dict[str, tuple[str, ...]] = {
    "head": ("Neck", "Head"),
    "upper_trunk": ("T8", "RightShoulder", "LeftShoulder"),
    "middle_trunk": ("T12", "L3"),
    "lower_trunk": ("L5", "Pelvis"),
    "upper_arm": ("UpperArm",), "forearm": ("ForeArm",), "hand": ("Hand",),
    "thigh": ("UpperLeg",), "shank": ("LowerLeg",), "foot": ("Foot", "Toe"),
}
#: the segments whose length the table sets (the trunk and head close the stature instead: docs/users.md)
LENGTH_SEGMENTS = ("upper_arm", "forearm", "hand", "thigh", "shank", "foot")
#: the limb links given the table's centre of mass and radii of gyration; long axis in the link frame
#: (the URDF's T-pose: legs along -z, arms along ±y, the foot along +x)
TABLE_INERTIA_LINKS = {"UpperLeg": ("thigh", 2), "LowerLeg": ("shank", 2), "Foot": ("foot", 0),
                       "UpperArm": ("upper_arm", 1), "ForeArm": ("forearm", 1), "Hand": ("hand", 1)}
#: kg left on each Toe link (MuJoCo needs positive inertia), as the URDF's 1e-5 kg HandCOM marker links
TOE_MASS = 1e-5
TRUNK_LINKS = ("Pelvis", "L5", "L3", "T12", "T8", "Neck", "Head")

#: the allowed user: statures and masses of adult exoskeleton users with room on both sides (clinical devices
#: fit about 1.50–1.95 m, up to 100–136 kg), and a BMI band that excludes bodies the segment table was never
#: measured on (WHO: < 15 severe thinness; > 45 morbid obesity)
HEIGHT_RANGE = (1.40, 2.05)  # m
MASS_RANGE = (35.0, 150.0)  # kg
BMI_RANGE = (15.0, 45.0)  # kg/m²
SEXES = ("m", "f")


class UserError(ValueError):
    """A height, mass or sex outside what the scaling allows, named in one line."""


def check_user(height, mass, sex) -> None:
    """Raise ``UserError`` (one line: the bad value and what is allowed) unless the user is in range."""
    for name, v, (lo, hi), unit in (("height", height, HEIGHT_RANGE, "m"), ("mass", mass, MASS_RANGE, "kg")):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
            raise UserError(f"{name}={v!r} is not allowed: it must be a number in [{lo:g}, {hi:g}] {unit}")
    if sex not in SEXES:
        raise UserError(f"sex={sex!r} is not allowed: it must be one of {', '.join(SEXES)}")
    bmi = mass / height**2
    if not BMI_RANGE[0] <= bmi <= BMI_RANGE[1]:
        raise UserError(f"height={height:g} m and mass={mass:g} kg give BMI {bmi:.1f}, outside the allowed "
                        f"[{BMI_RANGE[0]:g}, {BMI_RANGE[1]:g}] kg/m²")


def table_length(segment: str, height: float, sex: str) -> float:
    """m: the table's length of ``segment`` for a person of ``height`` m (the reference ratio to stature)."""
    return TABLE[sex][segment].length_mm / REFERENCE_STATURE[sex] * height


def table_mass(segment: str, mass: float, sex: str) -> float:
    """kg: the table's mass of one ``segment`` (one side of the paired ones) for a body of ``mass`` kg."""
    return TABLE[sex][segment].mass_pct / 100.0 * mass


def segment_link_names(segment: str) -> list[str]:
    """The URDF links of one segment, both sides for the paired ones."""
    names = SEGMENT_LINKS[segment]
    return [p + n for p in ("Right", "Left") for n in names] if segment in PAIRED else list(names)


# --------------------------------------------------------------------------------------------- the subject
def _frames(spec: mujoco.MjSpec) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """World position and rotation of every body at zero joint angles (the spec's body tree, parents first)."""
    out = {"world": (np.zeros(3), np.eye(3))}
    for body in spec.bodies:
        if body.name == "world":
            continue
        p, R = out[body.parent.name]
        local = np.zeros(9)
        mujoco.mju_quat2Mat(local, np.asarray(body.quat, float))
        out[body.name] = (p + R @ np.asarray(body.pos), R @ local.reshape(3, 3))
    return out


def _geom(spec: mujoco.MjSpec, link: str, kind):
    return next(g for g in spec.body(link).geoms if g.type == kind)


def subject_measures(spec: mujoco.MjSpec) -> dict[str, float]:
    """m: the subject's stature (sole to the top of the head sphere, zero pose), the trunk's share of it
    (hip-joint level to the top of the head), and the right side's segment lengths between the table's endpoints."""
    box, sphere = mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_SPHERE
    frames = _frames(spec)
    head = _geom(spec, "Head", sphere)
    top = frames["Head"][0][2] + (frames["Head"][1] @ head.pos)[2] + head.size[0]
    foot = _geom(spec, "RightFoot", box)
    sole = frames["RightFoot"][0][2] + foot.pos[2] - foot.size[2]
    toe = _geom(spec, "RightToe", box)
    hand = _geom(spec, "RightHand", box)
    return dict(stature=float(top - sole), trunk=float(top - frames["Pelvis"][0][2]),
                thigh=float(np.linalg.norm(spec.body("RightLowerLeg_f1").pos)),
                shank=float(np.linalg.norm(spec.body("RightFoot_f1").pos)),
                upper_arm=float(np.linalg.norm(spec.body("RightForeArm_f1").pos)),
                forearm=float(np.linalg.norm(spec.body("RightHand_f1").pos)),
                hand=float(2 * hand.size[1]),
                foot=float(spec.body("RightToe").pos[0] + toe.pos[0] + toe.size[0] - (foot.pos[0] - foot.size[0])))


# --------------------------------------------------------------------------------------------- scaling
def _scale_inertia(full: np.ndarray, mass_ratio: float, g: np.ndarray) -> np.ndarray:
    """A link's inertia (ixx, iyy, izz, ixy, ixz, iyz) after its mass distribution is stretched by ``g`` along its
    axes and its mass multiplied by ``mass_ratio``: through the second moments S = tr(I)/2 − I, S' = r·G S G."""
    ixx, iyy, izz, ixy, ixz, iyz = full
    inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    second = np.trace(inertia) / 2 * np.eye(3) - inertia
    second = mass_ratio * (g[:, None] * second * g[None, :])
    out = np.trace(second) * np.eye(3) - second
    return np.array([out[0, 0], out[1, 1], out[2, 2], out[0, 1], out[0, 2], out[1, 2]])


def _scale_link(spec: mujoco.MjSpec, link: str, joints: np.ndarray, geometry: np.ndarray, long: int,
                mass: float) -> None:
    """Move the link's children by ``joints`` (per axis of the link frame), stretch its geoms and mass
    distribution by ``geometry``, and give it ``mass``."""
    body = spec.body(link)
    for child in spec.bodies:
        if child.parent is not None and child.parent.name == link:
            child.pos = np.asarray(child.pos) * joints
    for g in body.geoms:
        g.pos = np.asarray(g.pos) * geometry
        if g.type == mujoco.mjtGeom.mjGEOM_BOX:
            g.size = np.asarray(g.size) * geometry
        elif g.type == mujoco.mjtGeom.mjGEOM_CYLINDER:  # radius across, half-length along the link's long axis
            across = geometry[[i for i in range(3) if i != long]].mean()
            g.size = [g.size[0] * across, g.size[1] * geometry[long], 0.0]
        elif g.type == mujoco.mjtGeom.mjGEOM_SPHERE:
            g.size = [g.size[0] * geometry[long], 0.0, 0.0]
    if body.mass > 0:
        body.fullinertia = _scale_inertia(np.asarray(body.fullinertia), mass / body.mass, geometry)
        body.ipos = np.asarray(body.ipos) * geometry
    body.mass = mass


def _link_masses(spec: mujoco.MjSpec, mass: float, sex: str) -> dict[str, float]:
    """kg per URDF link: each segment's table mass, split among its links in the subject's proportions."""
    out = {}
    for segment in TABLE[sex]:
        sides = [[p + n for n in SEGMENT_LINKS[segment]] for p in ("Right", "Left")] if segment in PAIRED \
            else [list(SEGMENT_LINKS[segment])]
        for links in sides:
            m0 = np.array([spec.body(n).mass for n in links])
            total = table_mass(segment, mass, sex)
            if segment == "foot":  # the toes' mass in the Foot link (the table's foot includes them)
                out.update({links[0]: total - TOE_MASS, links[1]: TOE_MASS})
            else:
                out.update({n: total * share for n, share in zip(links, m0 / m0.sum())})
    return out


def _table_inertia(spec: mujoco.MjSpec, link: str, segment: str, long: int, length: float, mass: float,
                   sex: str) -> None:
    """The table's centre of mass (along the long axis from the proximal joint, or from the heel) and radii of
    gyration on a limb link: the mediolateral axis (y for legs and feet; z for the arms of the T-pose frame, the
    lateral axis once they hang) gets the sagittal radius, the long axis the longitudinal one."""
    row, body = TABLE[sex][segment], spec.body(link)
    lateral = 2 if long == 1 else 1
    radii = np.full(3, row.r_transverse)
    radii[long], radii[lateral] = row.r_longitudinal, row.r_sagittal
    ipos = np.zeros(3)
    if segment == "foot":
        box = _geom(spec, link, mujoco.mjtGeom.mjGEOM_BOX)
        ipos[0], ipos[2] = box.pos[0] - box.size[0] + row.com_pct / 100 * length, body.ipos[2]
    else:
        ipos[long] = np.sign(body.ipos[long]) * row.com_pct / 100 * length  # the subject's side of the joint
    body.mass, body.ipos = mass, ipos
    body.fullinertia = np.r_[mass * (radii / 100 * length) ** 2, 0.0, 0.0, 0.0]


def scale_human(spec: mujoco.MjSpec, height: float, mass: float, sex: str) -> dict[str, tuple[float, float]]:
    """Scale the subject in ``spec`` (URDF link names, before any renaming) to a person of ``height`` m, ``mass``
    kg and ``sex``, segment by segment (``TABLE``; docs/users.md). Returns each leg segment's (length, width)
    scale, for the exoskeleton's links that follow the legs."""
    check_user(height, mass, sex)
    before = subject_measures(spec)
    skeletal = height / before["stature"]  # breadths between joints, the ankle's height
    masses = _link_masses(spec, mass, sex)
    lengths = {s: table_length(s, height, sex) for s in LENGTH_SEGMENTS}
    scales = {s: lengths[s] / before[s] for s in LENGTH_SEGMENTS}
    out = {}
    limbs = {"UpperLeg": ("thigh", 2), "LowerLeg": ("shank", 2), "UpperArm": ("upper_arm", 1),
             "ForeArm": ("forearm", 1), "Hand": ("hand", 1), "Shoulder": (None, 1)}
    for side in ("Right", "Left"):
        for name, (segment, long) in limbs.items():
            link = side + name
            along = skeletal if segment is None else scales[segment]
            width = np.sqrt(masses[link] / spec.body(link).mass / along)  # soft tissue: mass per length
            joints, geometry = np.full(3, skeletal), np.full(3, width)
            joints[long] = geometry[long] = along
            _scale_link(spec, link, joints, geometry, long, masses[link])
            out[segment] = (float(along), float(width))
        foot = np.array([scales["foot"], scales["foot"], skeletal])  # breadth with length, height with stature
        for name in ("Foot", "Toe"):
            _scale_link(spec, side + name, foot, foot, 0, masses[side + name])
        out["foot"] = (float(scales["foot"]), float(skeletal))
        for name, (segment, long) in TABLE_INERTIA_LINKS.items():
            _table_inertia(spec, side + name, segment, long, lengths[segment], masses[side + name], sex)
    # the trunk and head stretch together to close the stature (the table's trunk lengths are between
    # surface landmarks, not a vertical stack: docs/users.md)
    legs = subject_measures(spec)
    along = 1.0 + (height - legs["stature"]) / legs["trunk"]
    for link in TRUNK_LINKS:
        width = np.sqrt(masses[link] / spec.body(link).mass / along)
        _scale_link(spec, link, np.array([skeletal, skeletal, along]), np.array([width, width, along]), 2,
                    masses[link])
    out["trunk"] = (float(along), float(skeletal))
    out.pop(None)
    return out
