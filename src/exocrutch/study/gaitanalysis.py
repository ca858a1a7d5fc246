"""Gait analysis of a recorded episode: does the policy walk as a person in an exoskeleton walks with crutches?

Everything here is read from two per-step arrays of a :class:`~exocrutch.study.evaluate.Trajectory`: the loads of
the ten contact springs (``contact_load``, ``k·max(d, 0)`` [N], order ``model.SPRINGS``) and the world positions of
the contact spheres' lowest points (``contact_position`` [m]); the joint angles (``joint_angle``) give the gait-cycle
curves. The four *supports* are the two feet (four spheres each) and the two crutch tips (one sphere each).

* **events** (:func:`contact_phase`): a support is loaded once its load rises above ``touchdown_bw`` of body
  weight and unloaded once it falls below ``liftoff_bw`` (hysteresis); contact or flight shorter than
  ``min_phase_s`` is merged into its neighbours, so chatter around a threshold is one event, not many; no event
  before ``settle_s``, while the body drops onto its springs after the reset.
* **feet** (:func:`foot_metrics`): step length from the feet's placement positions at successive foot landings,
  stride length, cadence, stance / swing / double-support shares, swing clearance, foot slip.
* **crutches** (:func:`crutch_metrics`): touchdowns per stride, tip placement relative to the pelvis and the feet,
  highest tip lift, share of time loaded, load per placement.
* **pattern** (:func:`name_pattern`): the crutch gait named from the order of the four supports' touchdowns.
* **verdict** (:func:`check_criteria`): ``crutch_gait`` is true when every threshold of :class:`GaitCriteria` holds.

Each default and its reason is recorded in docs/gait_analysis.md.
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Iterable, Sequence

import numpy as np

from exocrutch.model import JOINTS, SPRINGS

SUPPORTS = ("foot_r", "foot_l", "crutch_r", "crutch_l")
SUPPORT_LABEL = {"foot_r": "right foot", "foot_l": "left foot", "crutch_r": "right crutch", "crutch_l": "left crutch"}
SUPPORT_SHORT = {"foot_r": "RF", "foot_l": "LF", "crutch_r": "RC", "crutch_l": "LC"}
#: the contact spheres (indices into ``model.SPRINGS``) that make each support
SUPPORT_POINTS = {s: tuple(i for i, n in enumerate(SPRINGS) if n.startswith(s)) for s in SUPPORTS}
FEET = ("foot_r", "foot_l")
CRUTCHES = ("crutch_r", "crutch_l")
#: the crutch gaits, each a cycle of landings (sets of supports touching down together), as clinical texts teach
#: them: four-point (right crutch, left foot, left crutch, right foot), two-point (a crutch with the opposite
#: foot), and the swing gaits (both crutches, then both feet: swing-to lands the feet behind the tips,
#: swing-through ahead of them)
PATTERN_CYCLES = {
    "four-point": (frozenset({"crutch_r"}), frozenset({"foot_l"}), frozenset({"crutch_l"}), frozenset({"foot_r"})),
    "two-point": (frozenset({"crutch_r", "foot_l"}), frozenset({"crutch_l", "foot_r"})),
    "swing": (frozenset(CRUTCHES), frozenset(FEET)),
}
PATTERNS = ("four-point", "two-point", "swing-to", "swing-through", "none")
#: the criteria of a crutch gait, in the order :func:`check_criteria` checks and reports them
CRITERIA = ("no_fall", "speed", "step_length", "cadence", "swing_clearance", "foot_slip", "crutch_r_lands_ahead",
            "crutch_r_lift", "crutch_l_lands_ahead", "crutch_l_lift", "pattern")
#: URDF joint angles → the clinical convention of gait analysis (hip and knee flexion, ankle dorsiflexion
#: positive): the URDF's hinges turn about +y, which extends the hip, flexes the knee and plantarflexes the ankle
CLINICAL_SIGN = {"hip": -1.0, "knee": 1.0, "ankle": -1.0}
CLINICAL_NAME = {"hip": "hip flexion", "knee": "knee flexion", "ankle": "ankle dorsiflexion"}


class GaitCriteriaError(ValueError):
    """A bad gait-analysis setting (one-line message naming the value and what is allowed)."""


@dataclass(frozen=True)
class GaitCriteria:
    """How events are read and what counts as a crutch gait. Reasons and sources of each default: docs/gait_analysis.md."""

    # --- events
    touchdown_bw: float = 0.05  # a support touches down when its load rises above this share of body weight ...
    liftoff_bw: float = 0.02  # ... and lifts off when it falls below this one (hysteresis)
    min_phase_s: float = 0.05  # s: contact or flight shorter than this is merged into its neighbours
    #: cm: a flight in which the support's lowest point never rises this high above the floor ...
    min_lift_cm: float = 1.0
    #: cm: ... and the support never moves this far across the floor is no lift-off: it stayed planted while it
    #: unloaded, and the flight is merged into its contact (min_lift_cm 0: load alone decides)
    min_travel_cm: float = 10.0
    #: s: the body drops onto its springs after the reset; a support's contact state at this time is taken as
    #: its state from the start (no touchdown or lift-off before it)
    settle_s: float = 0.2
    same_time_s: float = 0.10  # s: touchdowns of different supports this close are one landing
    slip_load: float = 10.0  # N: a contact sphere carrying more than this is pressed to the floor
    mid_swing: tuple[float, float] = (0.4, 0.6)  # part of each swing (share of its duration) for the clearance
    # --- pattern
    pattern_share: float = 0.75  # share of successive landings that must follow a pattern's cycle to name it
    min_cycles: int = 2  # ... and at least this many of its cycles
    # --- verdict
    speed_tolerance: float = 0.05  # m/s: |mean CoM speed − the run's desired_velocity| at most this
    min_step_length: float = 0.20  # m
    max_cadence: float = 90.0  # steps/min
    min_swing_clearance_cm: float = 2.0
    max_foot_slip_cm_per_step: float = 1.0
    crutch_landing_share: float = 1.0  # share of strides in which each crutch lands ahead of the pelvis
    max_crutch_lift: float = 0.30  # m: a crutch tip higher above the floor than this is held in the air

    SHARES = ("touchdown_bw", "liftoff_bw", "pattern_share", "crutch_landing_share")

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == "mid_swing":
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
                raise GaitCriteriaError(f"gait criterion {f.name}={v!r} is not allowed: it must be a number >= 0")
            if f.name in self.SHARES and v > 1:
                raise GaitCriteriaError(f"gait criterion {f.name}={v!r} is not allowed: it is a share in [0, 1]")
        if not self.liftoff_bw < self.touchdown_bw:
            raise GaitCriteriaError(f"gait criteria liftoff_bw={self.liftoff_bw!r} must be below "
                                    f"touchdown_bw={self.touchdown_bw!r} (hysteresis)")
        try:
            lo, hi = (float(v) for v in self.mid_swing)
        except (TypeError, ValueError):
            lo = hi = float("nan")
        if not 0 <= lo < hi <= 1:
            raise GaitCriteriaError(f"gait criterion mid_swing={self.mid_swing!r} is not allowed: need 0 <= a < b <= 1")
        object.__setattr__(self, "mid_swing", (lo, hi))

    @classmethod
    def from_overrides(cls, items: Iterable[str] = ()) -> "GaitCriteria":
        """``["min_step_length=0.15", "mid_swing=0.3,0.7"]`` on top of the defaults; bad names or values fail in
        one line with what is allowed."""
        known = {f.name: f for f in dataclasses.fields(cls)}
        kw: dict[str, Any] = {}
        for item in items:
            name, sep, text = item.partition("=")
            name = name.strip()
            if not sep or name not in known:
                raise GaitCriteriaError(f"unknown gait criterion {item!r}; use NAME=VALUE with NAME one of "
                                        f"{', '.join(known)}")
            try:
                vals = [float(t) for t in text.split(",")]
                kw[name] = tuple(vals) if name == "mid_swing" else (int(vals[0]) if name == "min_cycles"
                                                                    else vals[0])
                if name != "mid_swing" and len(vals) != 1:
                    raise ValueError
            except ValueError:
                raise GaitCriteriaError(f"gait criterion {item!r}: {text!r} is not a number"
                                        + (" pair a,b" if name == "mid_swing" else "")) from None
        return cls(**kw)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


# =============================================================================================
# events
# =============================================================================================
def hysteresis(load, on: float, off: float) -> np.ndarray:
    """A Schmitt trigger: True from where ``load`` rises to ``>= on`` until it falls to ``<= off``; before the first
    decisive sample the state is whether the load is above the midpoint of the two."""
    x = np.asarray(load, np.float64)
    above, below = x >= on, x <= off
    last = np.maximum.accumulate(np.where(above | below, np.arange(x.size), -1))
    start = bool(x.size and x[0] >= 0.5 * (on + off))
    return np.where(last >= 0, above[np.maximum(last, 0)], start)


def runs(state) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run-length encoding of a bool series: (starts, lengths, values)."""
    s = np.asarray(state, bool)
    if s.size == 0:
        return np.zeros(0, int), np.zeros(0, int), np.zeros(0, bool)
    starts = np.r_[0, np.flatnonzero(s[1:] != s[:-1]) + 1]
    lengths = np.diff(np.r_[starts, s.size])
    return starts, lengths, s[starts]


def drop_short_runs(state, min_steps: int) -> np.ndarray:
    """Merge every run shorter than ``min_steps`` into its neighbours, shortest first, until none is left (a lone
    run, the whole series, stays)."""
    s = np.array(state, bool)
    while True:
        starts, lengths, values = runs(s)
        short = np.flatnonzero(lengths < min_steps)
        if len(starts) < 2 or short.size == 0:
            return s
        k = short[np.argmin(lengths[short])]
        s[starts[k]:starts[k] + lengths[k]] = not values[k]


def merge_planted_flights(phase, height, place, min_lift: float, min_travel: float) -> np.ndarray:
    """``phase`` with every flight between two contacts in which the support neither rises ``min_lift`` [m]
    (``height``, per step) nor moves ``min_travel`` [m] across the floor from where it was (``place``, per step x, y)
    made contact: a support that unloads where it stands and loads again has taken no step. A support that skims
    the floor to a new place has (its clearance is a criterion of its own)."""
    p = np.array(phase, bool)
    if min_lift <= 0:
        return p
    for a, n, v in zip(*runs(p)):
        if not v and 0 < a and a + n < p.size:
            lift, move = flight_reach(height, place, a, n)
            if lift < min_lift and move < min_travel:
                p[a:a + n] = True
    return p


def flight_reach(height, place, a: int, n: int) -> tuple[float, float]:
    """(highest point [m], farthest move across the floor from where it stood before [m]) of a support over its
    flight of ``n`` steps from step ``a`` (``a`` > 0; ``place`` per step x, y)."""
    h, xy = np.asarray(height, np.float64), np.asarray(place, np.float64)
    return float(h[a:a + n].max()), float(np.linalg.norm(xy[a:a + n + 1] - xy[a - 1], axis=-1).max())


def contact_phase(load, on: float, off: float, min_steps: int, settle_steps: int = 0, track=None,
                  min_lift: float = 0.0, min_travel: float = 0.0) -> np.ndarray:
    """Loaded (True) or not per step: :func:`hysteresis` between ``off`` and ``on``, then runs shorter than
    ``min_steps`` merged away (:func:`drop_short_runs`), then, given ``track`` = (the support's lowest point's
    height [m], its place x, y [m]) per step, flights in which it stayed where it stood merged into contact
    (:func:`merge_planted_flights`); the first ``settle_steps`` take the state at that step (the drop onto the
    springs after the reset is no touchdown)."""
    phase = drop_short_runs(hysteresis(load, on, off), min_steps)
    if track is not None:
        phase = merge_planted_flights(phase, *track, min_lift, min_travel)
    if 0 < settle_steps < phase.size:
        phase[:settle_steps] = phase[settle_steps]
    return phase


def transitions(phase) -> tuple[np.ndarray, np.ndarray]:
    """(touchdowns, lift-offs): the steps where ``phase`` turns True, and False. A support loaded from the first
    step has no touchdown there."""
    p = np.asarray(phase, np.int8)
    d = np.diff(p)
    return np.flatnonzero(d == 1) + 1, np.flatnonzero(d == -1) + 1


def support_loads(tr) -> dict[str, np.ndarray]:
    """Each support's load [N] per step: the sum over its contact spheres."""
    return {s: tr.contact_load[:, list(SUPPORT_POINTS[s])].sum(1) for s in SUPPORTS}


def support_phases(tr, c: GaitCriteria, loads: dict | None = None, settle: bool = True) -> dict[str, np.ndarray]:
    """Each support's :func:`contact_phase` under the criteria ``c`` (``settle``: skip ``settle_s`` after the reset)."""
    loads = loads or support_loads(tr)
    min_steps = max(1, int(round(c.min_phase_s / tr.dt)))
    settle_steps = int(round(c.settle_s / tr.dt)) if settle else 0
    return {s: contact_phase(loads[s], c.touchdown_bw * tr.body_weight, c.liftoff_bw * tr.body_weight, min_steps,
                             settle_steps, (sole_height(tr, s), support_place(tr, s)), 0.01 * c.min_lift_cm,
                             0.01 * c.min_travel_cm) for s in SUPPORTS}


def group_landings(touchdowns: dict[str, np.ndarray], window: int) -> list[dict[str, int]]:
    """Touchdowns of different supports within ``window`` steps of a landing's first one join that landing; each
    landing is ``{support: its touchdown step}``, in time order."""
    out: list[dict[str, int]] = []
    for step, s in sorted((int(i), s) for s, idx in touchdowns.items() for i in idx):
        if out and s not in out[-1] and step - min(out[-1].values()) <= window:
            out[-1][s] = step
        else:
            out.append({s: step})
    return out


# =============================================================================================
# feet
# =============================================================================================
def foot_x(tr, foot: str) -> np.ndarray:
    """Forward position of a foot per step: the mean x of its contact spheres [m]."""
    return tr.contact_position[:, list(SUPPORT_POINTS[foot]), 0].mean(1)


def support_place(tr, support: str) -> np.ndarray:
    """Where the support is on the floor per step: the mean x, y of its contact spheres [m]."""
    return tr.contact_position[:, list(SUPPORT_POINTS[support]), :2].mean(1)


def sole_height(tr, support: str) -> np.ndarray:
    """Height above the floor of the support's lowest contact point per step [m]."""
    return tr.contact_position[:, list(SUPPORT_POINTS[support]), 2].min(1)


def foot_slip(tr, slip_load: float) -> tuple[float, float]:
    """(slip, travel) [m]: the horizontal floor travel of the feet's contact spheres while they carry more than
    ``slip_load`` at both ends of a control step, and all their travel; each foot's is the mean over its spheres, the
    two feet summed."""
    slip = travel = 0.0
    for foot in FEET:
        pts = list(SUPPORT_POINTS[foot])
        moved = np.linalg.norm(np.diff(tr.contact_position[:, pts, :2], axis=0), axis=-1)
        load = tr.contact_load[:, pts]
        pressed = (load[1:] > slip_load) & (load[:-1] > slip_load)
        slip += float((moved * pressed).sum(0).mean())
        travel += float(moved.sum(0).mean())
    return slip, travel


def swing_clearances(tr, phase: np.ndarray, foot: str, mid_swing: tuple[float, float]) -> np.ndarray:
    """Per swing of ``foot`` (a flight between a lift-off and a touchdown): the lowest height of its sole over the
    ``mid_swing`` part of the swing [m]."""
    height = sole_height(tr, foot)
    starts, lengths, values = runs(phase)
    out = []
    for a, n, v in zip(starts, lengths, values):
        if v or a == 0 or a + n >= len(phase):  # stance, or a flight cut by the recording
            continue
        lo, hi = a + int(np.floor(mid_swing[0] * n)), a + int(np.ceil(mid_swing[1] * n))
        out.append(height[lo:max(hi, lo + 1)].min())
    return np.asarray(out)


def step_lengths(tr, landings: list[dict[str, int]]) -> np.ndarray:
    """Forward length of each foot landing's step [m]: the landing foot's position at its touchdown minus the
    other foot's at that moment -- the distance between successive placements while the standing foot does
    not slide, and a sliding foot does not lengthen a step. A landing of both feet at once (a swing gait) steps
    from the previous landing's placement (mean of its feet at their touchdowns)."""
    x = {f: foot_x(tr, f) for f in FEET}
    out = []
    for prev, land in zip([None] + landings[:-1], landings):
        if len(land) == 1:
            (foot, i), = land.items()
            other = FEET[1 - FEET.index(foot)]
            out.append(x[foot][i] - x[other][i])
        elif prev is not None:
            out.append(np.mean([x[f][i] for f, i in land.items()]) - np.mean([x[f][i] for f, i in prev.items()]))
    return np.asarray(out)


def foot_metrics(tr, phases: dict[str, np.ndarray], touchdowns: dict[str, np.ndarray],
                 criteria: GaitCriteria) -> dict[str, float]:
    """Steps, step length (:func:`step_lengths`) and stride length (a foot's advance between its successive
    touchdowns) [m], both medians; cadence [steps/min]; stance / swing / double-support shares; swing clearance
    [cm] (median over swings, :func:`swing_clearances`); foot slip [cm per step, share of the feet's travel]
    (:func:`foot_slip`). A step is a foot landing; both feet touching down within ``same_time_s`` are one."""
    landings = group_landings({f: touchdowns[f] for f in FEET}, int(round(criteria.same_time_s / tr.dt)))
    strides = np.concatenate([np.diff(foot_x(tr, f)[touchdowns[f]]) for f in FEET])
    clear = np.concatenate([swing_clearances(tr, phases[f], f, criteria.mid_swing) for f in FEET])
    slip, travel = foot_slip(tr, criteria.slip_load)
    n = len(landings)
    stance = float(np.mean([phases[f].mean() for f in FEET]))
    return {
        "foot_steps": float(n),
        "step_length": _median(step_lengths(tr, landings)),
        "stride_length": _median(strides),
        "cadence": 60.0 * n / tr.duration if tr.duration > 0 else float("nan"),
        "stance_share": stance,
        "swing_share": 1.0 - stance,
        "double_support_share": float(np.mean(phases["foot_r"] & phases["foot_l"])),
        "swing_clearance_cm": 100.0 * _median(clear),
        "foot_slip_cm_per_step": 100.0 * slip / n if n else float("nan"),
        "foot_slip_share": slip / travel if travel > 0 else float("nan"),
    }


# =============================================================================================
# crutches
# =============================================================================================
def crutch_metrics(tr, crutch: str, phase: np.ndarray, touchdowns: np.ndarray, load: np.ndarray,
                   stride_starts: np.ndarray) -> dict[str, float]:
    """One crutch's touchdowns per stride, share of strides in which it lands ahead of the pelvis, tip placement
    ahead of the pelvis and of the feet's midpoint at touchdown [m], highest tip [m], share of time loaded,
    and the mean over its placements of each placement's peak and mean load [N and % body weight].

    Strides run from one right-foot touchdown to the next (``stride_starts``)."""
    tip = tr.contact_position[:, SUPPORT_POINTS[crutch][0]]
    feet_mid = 0.5 * (foot_x(tr, "foot_r") + foot_x(tr, "foot_l"))
    ahead = tip[touchdowns, 0] - tr.x_position[touchdowns]
    per_stride, landed = [], []
    for a, b in zip(stride_starts[:-1], stride_starts[1:]):
        inside = (touchdowns >= a) & (touchdowns < b)
        per_stride.append(inside.sum())
        landed.append(bool(np.any(inside & (ahead > 0))))
    starts, lengths, values = runs(phase)
    peaks = [load[a:a + n].max() for a, n, v in zip(starts, lengths, values) if v]
    means = [load[a:a + n].mean() for a, n, v in zip(starts, lengths, values) if v]
    bw = tr.body_weight
    p = f"{crutch}_"
    return {
        p + "touchdowns": float(len(touchdowns)),
        p + "touchdowns_per_stride": mean_or_nan(per_stride),
        p + "landing_share": mean_or_nan(landed),
        p + "ahead_of_pelvis": mean_or_nan(ahead),
        p + "ahead_of_feet": mean_or_nan(tip[touchdowns, 0] - feet_mid[touchdowns]),
        p + "max_lift": float(np.max(tip[:, 2])) if len(tip) else float("nan"),
        p + "loaded_share": float(phase.mean()) if phase.size else float("nan"),
        p + "placement_peak_load": mean_or_nan(peaks),
        p + "placement_peak_load_bw": 100.0 * mean_or_nan(peaks) / bw,
        p + "placement_mean_load": mean_or_nan(means),
        p + "placement_mean_load_bw": 100.0 * mean_or_nan(means) / bw,
    }


# =============================================================================================
# pattern and verdict
# =============================================================================================
def name_pattern(tr, landings: list[dict[str, int]], criteria: GaitCriteria) -> str:
    """The crutch gait whose cycle (``PATTERN_CYCLES``) the successive landings follow: at least
    ``pattern_share`` of the pairs of successive landings are successive in the cycle, over at least
    ``min_cycles`` cycles, and each of the four supports lands at least ``min_cycles`` times; else ``"none"``.
    The swing gait is swing-through when most foot landings are ahead of the crutch tips of the landing
    before, else swing-to."""
    lands = Counter(s for land in landings for s in land)
    if any(lands[s] < criteria.min_cycles for s in SUPPORTS):
        return "none"
    sets = [frozenset(land) for land in landings]
    pairs = list(zip(sets, sets[1:]))
    best, best_fit = "none", 0
    for name, cycle in PATTERN_CYCLES.items():
        follows = {(cycle[i], cycle[(i + 1) % len(cycle)]) for i in range(len(cycle))}
        fit = sum(p in follows for p in pairs)
        if fit >= criteria.min_cycles * len(cycle) and fit >= criteria.pattern_share * len(pairs) and fit > best_fit:
            best, best_fit = name, fit
    if best != "swing":
        return best
    x = {f: foot_x(tr, f) for f in FEET}
    tip_x = {c: tr.contact_position[:, SUPPORT_POINTS[c][0], 0] for c in CRUTCHES}
    through = [np.mean([x[f][land[f]] for f in FEET]) > np.mean([tip_x[c][prev[c]] for c in CRUTCHES])
               for prev, land in zip(landings, landings[1:])
               if frozenset(prev) == PATTERN_CYCLES["swing"][0] and frozenset(land) == PATTERN_CYCLES["swing"][1]]
    return "swing-through" if np.mean(through) > 0.5 else "swing-to"


def check_criteria(tr, metrics: dict[str, float], pattern: str, criteria: GaitCriteria) -> dict[str, bool]:
    """Each threshold of a crutch gait, passed or not (an undefined figure, NaN, fails)."""
    c = criteria
    speed = float(np.mean(tr.x_velocity)) if tr.steps else float("nan")
    checks = {
        "no_fall": not tr.terminated,
        "speed": abs(speed - tr.desired_velocity) <= c.speed_tolerance,
        "step_length": metrics["step_length"] >= c.min_step_length,
        "cadence": metrics["cadence"] <= c.max_cadence,
        "swing_clearance": metrics["swing_clearance_cm"] >= c.min_swing_clearance_cm,
        "foot_slip": metrics["foot_slip_cm_per_step"] <= c.max_foot_slip_cm_per_step,
    }
    for k in CRUTCHES:
        checks[f"{k}_lands_ahead"] = metrics[f"{k}_landing_share"] >= c.crutch_landing_share
        checks[f"{k}_lift"] = metrics[f"{k}_max_lift"] <= c.max_crutch_lift
    checks["pattern"] = pattern != "none"
    assert tuple(checks) == CRITERIA
    return {k: bool(v) for k, v in checks.items()}


@dataclass
class GaitAnalysis:
    """The gait analysis of one episode (see :func:`analyse`)."""

    criteria: GaitCriteria
    loads: dict[str, np.ndarray]  # support -> load per step [N]
    phases: dict[str, np.ndarray]  # support -> loaded per step
    touchdowns: dict[str, np.ndarray]  # support -> steps
    liftoffs: dict[str, np.ndarray]
    landings: list[dict[str, int]]  # all four supports, grouped (``group_landings``)
    metrics: dict[str, float]
    pattern: str
    checks: dict[str, bool] = field(default_factory=dict)

    @property
    def crutch_gait(self) -> bool:
        return all(self.checks.values())

    @property
    def failed(self) -> list[str]:
        return [k for k, ok in self.checks.items() if not ok]

    def summary(self) -> dict[str, Any]:
        return {"pattern": self.pattern, "crutch_gait": self.crutch_gait, "gait_failed": self.failed}


def analyse(tr, criteria: GaitCriteria | None = None) -> GaitAnalysis:
    """Events, foot and crutch metrics, pattern and verdict of one recorded episode (a ``Trajectory`` with
    ``contact_load`` and ``contact_position``)."""
    c = criteria or GaitCriteria()
    if tr.contact_load is None or tr.contact_position is None:
        raise ValueError("the trajectory has no contact_load / contact_position (record it with study.rollout)")
    from .startstop import command_metrics, is_commanded, segment, walking_part

    if is_commanded(tr):  # a commanded speed: strides while walking, initiation and termination apart
        part = walking_part(tr)
        ga = analyse(segment(tr, *part) if part else segment(tr, 0, tr.steps), c)
        ga.metrics.update(command_metrics(tr, c))
        return ga
    loads = support_loads(tr)
    phases = support_phases(tr, c, loads)
    events = {s: transitions(p) for s, p in phases.items()}
    touchdowns = {s: e[0] for s, e in events.items()}
    metrics = foot_metrics(tr, phases, touchdowns, c)
    for k in CRUTCHES:
        metrics.update(crutch_metrics(tr, k, phases[k], touchdowns[k], loads[k], touchdowns["foot_r"]))
    landings = group_landings(touchdowns, int(round(c.same_time_s / tr.dt)))
    pattern = name_pattern(tr, landings, c)
    ga = GaitAnalysis(c, loads, phases, touchdowns, {s: e[1] for s, e in events.items()}, landings, metrics,
                      pattern)
    ga.checks = check_criteria(tr, metrics, pattern, c)
    return ga


def summarise(episodes: Sequence[dict[str, Any]], criteria: GaitCriteria) -> dict[str, Any]:
    """A policy's verdict from its episodes' :meth:`GaitAnalysis.summary`: a crutch gait when every episode is one;
    the most frequent pattern; how many episodes failed each criterion."""
    n = len(episodes)
    ok = sum(bool(e["crutch_gait"]) for e in episodes)
    patterns = Counter(e["pattern"] for e in episodes)
    failed = Counter(k for e in episodes for k in e["gait_failed"])
    return {"crutch_gait": bool(n) and ok == n, "crutch_gait_episodes": ok, "episodes": n,
            "pattern": patterns.most_common(1)[0][0] if n else "none", "patterns": dict(patterns),
            "failed": {k: failed[k] for k in CRITERIA if failed[k]}, "criteria": criteria.to_dict()}


# =============================================================================================
# gait-cycle curves
# =============================================================================================
def cycle_angles(tr, ga: GaitAnalysis, side: str, points: int = 101) -> dict[str, Any]:
    """Hip flexion, knee flexion and ankle dorsiflexion [deg] of one leg over its normalised gait cycle (touchdown
    to the next touchdown of that foot, ``points`` samples from 0 to 100 %): mean and std over cycles, the number
    of cycles and the mean toe-off [% of the cycle]."""
    foot = f"foot_{side}"
    td, lo = ga.touchdowns[foot], ga.liftoffs[foot]
    steps = np.arange(tr.steps)
    out: dict[str, Any] = {"cycle": np.linspace(0.0, 100.0, points), "cycles": max(0, len(td) - 1)}
    toe_off = [100.0 * (lo[(lo > a) & (lo < b)][0] - a) / (b - a)
               for a, b in zip(td[:-1], td[1:]) if np.any((lo > a) & (lo < b))]
    out["toe_off"] = mean_or_nan(toe_off)
    for joint, sign in CLINICAL_SIGN.items():
        angle = sign * np.degrees(tr.joint_angle[:, list(JOINTS).index(f"{joint}_{side}")])
        curves = np.array([np.interp(np.linspace(a, b, points), steps, angle) for a, b in zip(td[:-1], td[1:])])
        out[joint] = (curves.mean(0), curves.std(0)) if len(curves) else (np.full(points, np.nan),) * 2
    return out


def mean_or_nan(x) -> float:
    """The mean of ``x`` as a float; NaN when ``x`` is empty (no step, no touchdown: undefined, not 0)."""
    x = np.asarray(x, np.float64)
    return float(x.mean()) if x.size else float("nan")


def _median(x) -> float:
    x = np.asarray(x, np.float64)
    return float(np.median(x)) if x.size else float("nan")
