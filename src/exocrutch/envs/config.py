"""The environment's configuration: one scale per reward term, every range and target, named presets."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from exocrutch.anthropometry import UserError, check_user
from exocrutch.model import FRONTAL_AXES, PoseConfig


class EnvConfigError(ValueError):
    """A bad environment configuration value, named in one line with what is allowed."""


#: Eq. 18's terms, in the paper's order. ``info["reward_<term>"]`` carries each one, weighted.
PAPER_TERMS = ("walk", "walk_straight", "dont_fall", "action", "orientation", "flat_contact",
               "crutch_reaction_force", "hip_angle", "ensure_crutch_contact")
#: Terms beyond the paper, for the reference gait (``reference="four_point"``); weight 0 unless a preset sets it
GAIT_TERMS = ("imitation", "end_effector", "support", "foot_slip", "swing_clearance", "foot_support", "stand_feet")
#: Terms beyond the paper for a varied world (issue 30, docs/robustness.md "An action-rate penalty"); weight 0
#: unless a preset or an override sets it
ROBUST_TERMS = ("action_rate",)
TERMS = PAPER_TERMS + GAIT_TERMS + ROBUST_TERMS

#: The paper's weights (§II-E): eq. 6 w_walk = 1, eq. 7 1, eq. 8 the alive bonus 5, the action cost 0.1, eq. 9
#: 8, eq. 10 10, eq. 15 4·10⁴ (Table IV agent 1; 0 = the baseline), eq. 16 and eq. 17 the penalties 2.
PAPER_SCALES = {"walk": 1.0, "walk_straight": 1.0, "dont_fall": 5.0, "action": 0.1, "orientation": 8.0,
                "flat_contact": 10.0, "crutch_reaction_force": 4.0e4, "hip_angle": 2.0,
                "ensure_crutch_contact": 2.0, "imitation": 0.0, "end_effector": 0.0, "support": 0.0,
                "foot_slip": 0.0, "swing_clearance": 0.0, "foot_support": 0.0, "stand_feet": 0.0,
                "action_rate": 0.0}


def _is_number(v) -> bool:
    """A finite real number (not a bool: a YAML ``no`` is False, and False is no weight)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _check_nonnegative(name: str, v) -> None:
    if not _is_number(v) or v < 0:
        raise EnvConfigError(f"{name}={v!r} is not allowed: it must be a finite number >= 0")


def _check_types(cfg) -> None:
    """Every field of the type its annotation names: booleans true or false, numbers finite (nan, inf and
    1e400 would train a policy of NaNs), ranges pairs of finite numbers; ``None`` where the annotation allows."""
    for f in dataclasses.fields(cfg):
        v, t = getattr(cfg, f.name), str(f.type)
        if v is None and "None" in t:
            continue
        if t == "bool" and not isinstance(v, bool):
            raise EnvConfigError(f"{f.name}={v!r} is not allowed: it must be true or false")
        if t.startswith(("float", "int")) and not _is_number(v):
            raise EnvConfigError(f"{f.name}={v!r} is not allowed: it must be a finite number")
        if t.startswith("tuple[float, float]") and not (
                isinstance(v, (tuple, list)) and len(v) == 2 and all(_is_number(x) for x in v)):
            raise EnvConfigError(f"{f.name}={v!r} is not allowed: it must be a pair of finite numbers (min, max)")


@dataclass(frozen=True)
class EnvConfig:
    """All of ``ExoCrutch-v0``'s knobs. Names follow the paper (eqs. 6–18); see docs/paper.md for each choice."""

    # --- model and simulation
    urdf: str | None = None  # subject URDF; None = the paper's subject, bundled
    xml_file: str | None = None  # a compiled MJCF (``exocrutch model --out``) instead of building from the URDF
    #: m between each crutch tip and the foot's outer edge; None: the model's clinical fit (5 cm). Wider
    #: tips (the tripod position) widen the support triangle when a foot is lifted
    crutch_tip_lateral: float | None = None
    #: the model's frontal-plane joints (``ModelConfig.frontal_plane``: hip ab/adduction, ankle inversion, shoulder
    #: abduction, each a motor the policy drives); False: the paper's ten sagittal joints
    frontal_plane: bool = False
    #: the frontal joints' axes (``ModelConfig.frontal_axes``): "urdf" (the subject's) or "level" (axes that
    #: cannot turn a planted foot about the vertical; needs ``frontal_plane``)
    frontal_axes: str = "urdf"
    frame_skip: int = 5  # physics steps of 2 ms per action: 100 Hz control
    #: s; MuJoCo's step instead of the model's 2 ms (``ModelConfig.timestep``), for a finer simulation of the same
    #: body: ``frame_skip`` then counts steps of this size, so keep frame_skip × physics_timestep = 0.01 s for the
    #: 100 Hz control. At 2 ms the sprung soft contacts let loaded feet slide about 3× as far
    #: as the converged physics does (docs/command.md, "Why the feet slide: the time step"). None: 2 ms
    physics_timestep: float | None = None
    arm_control: str = "policy"  # "policy": the action includes the 4 arm torques; "pd": arms held by a PD
    #: "torque": the action is the motor torques (the paper). "pd": the action is joint-angle targets about the
    #: standing pose, tracked by a PD inside each motor (still clipped to the motor's torque limit)
    action_mode: str = "torque"
    pd_leg_stiffness: float = 300.0  # N·m/rad (action_mode="pd")
    pd_leg_damping: float = 20.0  # N·m·s/rad
    pd_arm_stiffness: float = 100.0
    pd_arm_damping: float = 5.0
    pd_action_scale: float = 1.0  # rad of target offset per unit action
    #: rad per unit action for the six leg motors; None: ``pd_action_scale``. A small leg residual about a
    #: reference gait keeps the steps the reference's (the policy cannot cancel a swing), as an exoskeleton
    #: replaying its trajectory, while the arms keep ``pd_action_scale`` to balance on the crutches
    pd_leg_action_scale: float | None = None
    #: rad per unit action for the frontal-plane joints (``frontal_plane``), legs and arms: small, since a
    #: sideways sway of the targets at 100 Hz rolls the body off its feet
    pd_frontal_action_scale: float = 0.02
    #: N·m/rad and N·m·s/rad of the ankle inversion servos (``frontal_plane``); None: the legs' gains. A compliant
    #: inversion lets a loaded sole stay flat on the floor when the shank tilts sideways, as the spring-loaded
    #: ankles of clinical exoskeletons do; the legs' 1000 N·m/rad roll it onto an edge, and the feet slide
    #: (docs/presets.md, "ankle inversion servo")
    pd_ankle_inversion_stiffness: float | None = None
    pd_ankle_inversion_damping: float | None = None
    arm_pd_stiffness: float = 300.0  # N·m/rad, only with arm_control="pd"
    arm_pd_damping: float = 15.0  # N·m·s/rad
    reset_noise_scale: float = 0.01  # uniform noise on joint angles [rad] and velocities [rad/s] at reset
    # --- eq. 6 r_walk
    desired_velocity: float = 0.25  # m/s
    c_walk: float = 5.0e5
    # --- eq. 8 r_dont_fall
    healthy_z_range: tuple[float, float] = (0.65, 3.0)  # root (pelvis) height band [m]
    terminate_when_unhealthy: bool = True  # the episode ends when the root leaves the band
    #: optional trunk-pitch band [rad] that also counts as fallen (None: only the height band, as the paper)
    healthy_pitch_range: tuple[float, float] | None = None
    # --- eq. 9 r_orientation
    #: rad of forward trunk lean: the paper's 0.35, defined once as the lean of the model's standing pose
    orientation_target: float = PoseConfig.trunk_pitch
    # --- eq. 15 r_crutch_reaction_force
    crutch_force_exponent: int = 2  # §III squares the displacements; eq. 15 as printed is linear (1)
    #: kg; beyond the paper (docs/users.md, "Crutch penalty per body weight"): eq. 15's displacements scaled by this
    #: mass over the copy's whole mass (user + exoskeleton + crutches), so a heavy user's crutch load costs what the
    #: same share of body weight costs the paper's subject (79.0 kg with its device) instead of (m / 79)² more.
    #: None: the paper's penalty on the displacement itself
    crutch_force_reference_mass: float | None = None
    # --- eq. 17 r_ensure_crutch_contact
    crutch_contact_threshold: float = 0.003  # m
    # --- the reference gait (beyond the paper; docs/presets.md "A real crutch gait")
    #: None: the paper's task. "four_point": PD targets are a reference four-point crutch gait plus the
    #: policy's residual (``pd_action_scale`` rad per unit action), the observation gains the gait clock
    reference: str | None = None
    step_length: float = 0.24  # m; the gait period follows: 2·step_length / desired_velocity
    foot_lift: float = 0.10  # m, lift of the swinging foot's ankle at mid-swing (its toes hang lower: the sole clears 7 cm)
    crutch_lift: float = 0.05  # m, crutch-tip lift at mid-swing
    pelvis_drop: float = 0.05  # m below the standing pose: the legs reach the steps with bent knees
    crutch_shift: float = -0.03  # m; the crutch tips' mean place relative to the standing fit (arm reach)
    #: m; the feet's mean place relative to the standing pose: behind it, the CoM is inside the triangle of the
    #: stance foot and the crutch tips when the other foot lifts
    foot_shift: float = -0.06
    #: m; the crutch tips' height above the floor in their stance, in the reference (0: on the floor, springs
    #: uncompressed, as the feet). A probe of whether the feet's sink under load presses the planted tips into
    #: their springs (docs/presets.md, "frontal plane": it hardly does; the arms' PD is compliant)
    crutch_rise: float = 0.0
    #: m; with ``frontal_plane``, the reference shifts the pelvis sideways over the stance foot, by this much at
    #: the middle of each foot's swing (``reference.lateral_sway``), so the stance foot carries the weight the
    #: crutches carry in the sagittal model (docs/presets.md, "frontal plane")
    lateral_sway: float = 0.0
    reference_state_init: bool = True  # reset at a random phase of the reference (DeepMimic's RSI)
    #: with a reference: the observation ends with sin, cos of the gait phase (False: the policy must infer
    #: the phase from the body's state; for the ablation)
    gait_clock: bool = True
    imitation_sigma: float = 0.2  # rad; r_imitation = exp(−mean (q − q_ref)² / σ²)
    end_effector_sigma: float = 0.05  # m; r_end_effector = exp(−mean |p − p_ref|² / σ²) over the four supports
    support_load_bw: float = 0.01  # a support carrying more than this share of body weight (8 N) is loaded
    #: in its stance a support counts as planted only above this share (39 N): the gait analysis's touchdown
    #: threshold (GaitCriteria.touchdown_bw), so a crutch that merely touches, or taps twice, does not pass
    support_stance_bw: float = 0.05
    #: m; the sole height r_swing_clearance asks of a swinging foot at mid-swing (twice the gait analysis's
    #: 2 cm floor), shaped over the swing as the reference's lift (``reference.swing_lift``)
    swing_clearance: float = 0.04
    #: the weight of each reward term (eq. 18: reward = Σ scales[k]·r_k); the paper's values by default. Any
    #: ``w_<term>=`` keyword of ``from_preset`` / ``gym.make`` sets ``scales[<term>]``.
    scales: dict = field(default_factory=lambda: dict(PAPER_SCALES))
    preset: str = field(default="paper", compare=False)
    # --- the user (docs/users.md): the subject scaled segment by segment to this stature [m], body mass [kg] and
    # sex ("m" | "f"; None: "m") with de Leva's table (``ModelConfig.height/mass/sex``); None: the subject
    user_height: float | None = None
    user_mass: float | None = None
    user_sex: str | None = None
    #: a population (``exocrutch.population.POPULATIONS``): every episode of every copy is one of its training users
    #: (drawn from the copy's reset seed), with that user's model and reference gait; None: one body
    population: str | None = None
    population_size: int = 20
    population_seed: int = 0
    population_held_out: int = 5
    #: a training user is drawn with probability ∝ mass ** this (0: uniformly, every preset): the heaviest users,
    #: few in a clinic and the ones whose knees saturate, drawn more often (docs/users.md, "People in the varied world, then
    #: the heaviest users drawn more often")
    population_mass_power: float = 0.0
    #: the observation ends with the user's stature [m] and body mass [kg / 100], as a clinician types them in
    observe_user: bool = False
    # --- training in a varied world (docs/robustness.md, "Training randomisation"): each range is drawn uniformly
    # per episode from the episode's random generator (so from the seed) and applied by ``envs.perturb``, the
    # stress suite's engine; None / 0 is off, as in every preset but ``gait_robust``. Evaluation, selection and
    # the stress suite run the nominal world (``NOMINAL_WORLD``)
    rand_person_mass: tuple[float, float] | None = None  # × the human segments' mass and inertia
    rand_friction: tuple[float, float] | None = None  # sliding friction of the floor, feet and crutch tips
    rand_slope_deg: tuple[float, float] | None = None  # floor slope along the walk, positive uphill [deg]
    rand_motor_strength: tuple[float, float] | None = None  # × the torque of every motor
    rand_latency_steps: int = 0  # control latency drawn from 0 … this many control steps (10 ms each)
    rand_noise_level: float = 0.0  # sensor noise drawn from 0 … this level (× ``envs.perturb.NOISE_SCALES``)
    kick_speed: float = 0.0  # m/s; the whole body kicked by up to this, in a random horizontal direction
    kick_interval: tuple[float, float] = (3.0, 5.0)  # s between kicks, drawn uniformly (the first one too)
    # --- a commanded speed, gait initiation and termination (docs/command.md; issue 31): off (None) in every
    # preset but ``gait_command``. The command is drawn per episode from the episode's generator; the reference
    # gait follows it (``envs.command``), eq. 6 and the velocity MAPE are taken against it, and the observation
    # ends with it. Needs ``reference``
    command_speeds: tuple[float, float] | None = None  # m/s: the walking speed drawn uniformly per episode
    #: s between mid-episode changes of the command, drawn uniformly; None: one command per episode
    command_change_interval: tuple[float, float] | None = None
    command_stand_share: float = 0.0  # share of episodes that begin in quiet standing (the rest walking, RSI)
    command_stop_share: float = 0.0  # share of the mid-episode changes that are "stop" (speed 0)
    #: ((t [s], speed [m/s]), ...): a fixed command instead of the draws, for tests, evaluation and videos; the
    #: episode begins in quiet standing, speed 0 is "stop"
    command_schedule: tuple | None = None
    #: m/s: the speeds at which the reference gait is solved; between them the tables are interpolated
    command_reference_speeds: tuple = (0.15, 0.25, 0.35, 0.45)
    #: step length L(v) = step_length·(v / desired_velocity)^β (Grieve 1968, Kuo 2001: β = 0.42, valid down to
    #: 0.1 m/s, Wu et al. 2019), capped at ``step_length_max``, beyond which the legs cannot reach (the IK fails);
    #: cadence does the rest
    step_length_exponent: float = 0.42
    step_length_max: float = 0.33  # m
    command_acceleration: float = 0.2  # m/s²: how fast the reference follows a new speed while walking
    #: a stop's last swing (the right foot) lands beside the left foot where that foot actually stands, not at its
    #: standing place relative to the pelvis (``Commander``; docs/command.md "The closing step"); off in every preset
    command_closing_step: bool = False
    #: deg; the reference's stance knee: the pelvis set at the height where the standing knees flex this much, and
    #: sinking where a foot or crutch tip is ahead or behind so the limb reaches it no straighter (``reference.bob``);
    #: None: ``pelvis_drop`` and the IK decide it (gait_frontal: 35 deg mean in stance). docs/command.md, "Posture"
    stance_knee: float | None = None
    #: the reference's pelvis surges against the limbs' swings so that the whole body's CoM, which eq. 6 and the
    #: velocity MAPE measure, moves at the asked speed; False: the pelvis moves evenly and the CoM's speed swings
    #: 21–23 % about it (MAPE; docs/command.md, "The CoM's speed in the reference")
    even_com: bool = False

    NONNEGATIVE = ("frame_skip", "arm_pd_stiffness", "arm_pd_damping", "pd_leg_stiffness", "pd_leg_damping",
                   "pd_arm_stiffness", "pd_arm_damping", "pd_action_scale", "pd_frontal_action_scale",
                   "reset_noise_scale", "c_walk",
                   "crutch_contact_threshold", "step_length", "foot_lift", "crutch_lift", "pelvis_drop",
                   "imitation_sigma", "end_effector_sigma", "support_load_bw",
                   "support_stance_bw", "swing_clearance", "lateral_sway")

    def __post_init__(self):
        _check_types(self)
        if not isinstance(self.scales, dict):
            raise EnvConfigError(f"scales={self.scales!r} is not allowed: it must be a mapping of term to weight")
        for name in self.NONNEGATIVE:
            _check_nonnegative(name, getattr(self, name))
        for name in ("pd_ankle_inversion_stiffness", "pd_ankle_inversion_damping"):  # None: the legs' gains
            if getattr(self, name) is not None:
                _check_nonnegative(name, getattr(self, name))
        unknown = sorted(set(self.scales) - set(TERMS))
        if unknown:
            raise EnvConfigError(f"unknown reward term(s) {', '.join(unknown)} in scales; allowed: {', '.join(TERMS)}")
        for k, v in self.scales.items():
            _check_nonnegative(f"w_{k}", v)
        object.__setattr__(self, "scales", {k: float(self.scales.get(k, PAPER_SCALES[k])) for k in TERMS})
        if self.frame_skip < 1 or int(self.frame_skip) != self.frame_skip:
            raise EnvConfigError(f"frame_skip={self.frame_skip!r} is not allowed: it must be an integer >= 1")
        lo, hi = self.healthy_z_range
        if not lo < hi:
            raise EnvConfigError(f"healthy_z_range={self.healthy_z_range!r} is inverted: need min < max")
        if self.arm_control not in ("policy", "pd"):
            raise EnvConfigError(f"arm_control={self.arm_control!r} is not one of 'policy', 'pd'")
        if self.action_mode not in ("torque", "pd"):
            raise EnvConfigError(f"action_mode={self.action_mode!r} is not one of 'torque', 'pd'")
        if self.healthy_pitch_range is not None:
            plo, phi = self.healthy_pitch_range
            if not plo < phi:
                raise EnvConfigError(f"healthy_pitch_range={self.healthy_pitch_range!r} is inverted: need min < max")
            object.__setattr__(self, "healthy_pitch_range", (float(plo), float(phi)))
        if self.pd_leg_action_scale is not None:
            _check_nonnegative("pd_leg_action_scale", self.pd_leg_action_scale)
        if self.reference not in (None, "four_point"):
            raise EnvConfigError(f"reference={self.reference!r} is not one of None, 'four_point'")
        if self.reference is not None and (self.action_mode != "pd" or self.arm_control != "policy"):
            raise EnvConfigError("reference='four_point' needs action_mode='pd' and arm_control='policy' "
                                 f"(got {self.action_mode!r}, {self.arm_control!r})")
        if self.reference is not None and not (self.step_length > 0 and self.imitation_sigma > 0):
            raise EnvConfigError(f"step_length={self.step_length} and imitation_sigma={self.imitation_sigma} "
                                 "must be > 0")
        if self.even_com and self.reference is None:
            raise EnvConfigError("even_com=True needs a reference gait (reference='four_point')")
        if self.lateral_sway > 0 and not self.frontal_plane:
            raise EnvConfigError(f"lateral_sway={self.lateral_sway} needs frontal_plane=True (the sagittal model "
                                 "cannot move sideways)")
        if self.frontal_axes not in FRONTAL_AXES:
            raise EnvConfigError(f"frontal_axes={self.frontal_axes!r} is not one of {FRONTAL_AXES}")
        if self.frontal_axes != "urdf" and not self.frontal_plane:
            raise EnvConfigError(f"frontal_axes={self.frontal_axes!r} needs frontal_plane=True")
        if not isinstance(self.frontal_plane, bool):
            raise EnvConfigError(f"frontal_plane={self.frontal_plane!r} is not allowed: it must be true or false")
        if self.crutch_force_reference_mass is not None and not self.crutch_force_reference_mass > 0:  # typed above
            raise EnvConfigError(f"crutch_force_reference_mass={self.crutch_force_reference_mass!r} is not allowed: "
                                 "it must be None or a mass > 0 kg")
        if self.physics_timestep is not None and not 0 < self.physics_timestep <= 0.01:  # typed above; NaN fails
            raise EnvConfigError(f"physics_timestep={self.physics_timestep!r} is not allowed: it must be None or a "
                                 "time step in (0, 0.01] s")
        if self.crutch_force_exponent not in (1, 2):
            raise EnvConfigError(f"crutch_force_exponent={self.crutch_force_exponent!r} is not 1 or 2")
        object.__setattr__(self, "healthy_z_range", (float(lo), float(hi)))
        self._check_user()
        self._check_population()
        self._check_randomisation()
        self._check_command()

    @property
    def commanded(self) -> bool:
        """Whether the speed is commanded (``command_speeds`` or ``command_schedule`` set; docs/command.md)."""
        return self.command_speeds is not None or self.command_schedule is not None

    def _check_command(self) -> None:
        """The command's speeds positive, finite and inside the reference's speeds; a schedule of (t, speed)."""
        grid = self.command_reference_speeds
        if not (isinstance(grid, (tuple, list)) and len(grid) >= 1 and all(_is_number(v) and v > 0 for v in grid)
                and list(grid) == sorted(set(grid))):
            raise EnvConfigError(f"command_reference_speeds={grid!r} is not allowed: it must be increasing speeds > 0")
        object.__setattr__(self, "command_reference_speeds", tuple(float(v) for v in grid))
        lo, hi = self.command_reference_speeds[0], self.command_reference_speeds[-1]
        for name in ("command_stand_share", "command_stop_share"):
            v = getattr(self, name)
            if not 0 <= v <= 1:
                raise EnvConfigError(f"{name}={v!r} is not allowed: it must be a share in [0, 1]")
        if self.stance_knee is not None and not 0 < self.stance_knee < 60:
            raise EnvConfigError(f"stance_knee={self.stance_knee!r} is not allowed: it must be in (0, 60) deg")
        for name in ("step_length_exponent", "step_length_max", "command_acceleration"):
            _check_nonnegative(name, getattr(self, name))
        if self.command_speeds is not None:
            a, b = (float(v) for v in self.command_speeds)
            if not lo <= a <= b <= hi:
                raise EnvConfigError(f"command_speeds={self.command_speeds!r} is not allowed: it must be a range "
                                     f"(min, max) with {lo:g} <= min <= max <= {hi:g} m/s (command_reference_speeds)")
            object.__setattr__(self, "command_speeds", (a, b))
        for name in ("command_change_interval",):
            r = getattr(self, name)
            if r is not None and not 0 < r[0] <= r[1]:
                raise EnvConfigError(f"{name}={r!r} is not allowed: it must be a range (min, max) with 0 < min <= max")
        if self.command_schedule is not None:
            object.__setattr__(self, "command_schedule", check_schedule(self.command_schedule, lo, hi))
        if self.commanded and (self.reference is None or self.population is not None):
            raise EnvConfigError("a commanded speed (command_speeds / command_schedule) needs reference='four_point' "
                                 "and no population")

    def _check_randomisation(self) -> None:
        """Each randomisation range ordered and within what the perturbation engine applies."""
        allowed = {"rand_person_mass": (0.0, None), "rand_friction": (0.0, None), "rand_slope_deg": (-45.0, 45.0),
                   "rand_motor_strength": (0.0, None), "kick_interval": (0.0, None)}
        for name, (lo_ok, hi_ok) in allowed.items():
            r = getattr(self, name)
            if r is None:
                continue
            lo, hi = float(r[0]), float(r[1])
            if not (lo <= hi and lo > lo_ok and (hi_ok is None or hi < hi_ok)):
                bound = f"{lo_ok:g} < min <= max" + ("" if hi_ok is None else f" < {hi_ok:g}")
                raise EnvConfigError(f"{name}={r!r} is not allowed: it must be a range (min, max) with {bound}")
            object.__setattr__(self, name, (lo, hi))
        if int(self.rand_latency_steps) != self.rand_latency_steps or self.rand_latency_steps < 0:
            raise EnvConfigError(f"rand_latency_steps={self.rand_latency_steps!r} is not allowed: it must be an "
                                 "integer >= 0")
        _check_nonnegative("rand_noise_level", self.rand_noise_level)
        _check_nonnegative("kick_speed", self.kick_speed)

    @property
    def randomised(self) -> bool:
        """Whether episodes are drawn from a varied world (any ``rand_*`` range or kicks set)."""
        return any(getattr(self, f) not in (None, 0, 0.0) for f in RANDOMISATION_FIELDS if f != "kick_interval")

    def _check_user(self) -> None:
        """The user's height, mass and sex: both numbers or neither, in ``anthropometry``'s ranges."""
        if self.user_height is None and self.user_mass is None and self.user_sex is None:
            return
        if self.xml_file is not None:
            raise EnvConfigError("user_height/user_mass/user_sex scale the subject URDF: not with xml_file")
        if self.user_height is None or self.user_mass is None:
            raise EnvConfigError(f"user_height={self.user_height!r}, user_mass={self.user_mass!r}: a user needs both "
                                 "(or neither)")
        try:
            check_user(self.user_height, self.user_mass, "m" if self.user_sex is None else self.user_sex)
        except UserError as e:
            raise EnvConfigError(f"user_{e}") from None
        if self.population is not None:
            raise EnvConfigError("user_height/user_mass/user_sex name one user: not with a population "
                                 f"({self.population!r}; set population=None)")

    def _check_population(self) -> None:
        _check_nonnegative("population_mass_power", self.population_mass_power)
        if self.population is None:
            return
        from exocrutch.population import PopulationError, population

        if self.xml_file is not None:
            raise EnvConfigError("population scales the subject URDF: not with xml_file")
        try:
            population(self.population, self.population_size, self.population_seed, self.population_held_out)
        except PopulationError as e:  # population_size / _seed / _held_out are its n, seed, held_out
            raise EnvConfigError(f"population: {e}") from None

    @classmethod
    def from_preset(cls, preset: str = "paper", **overrides) -> "EnvConfig":
        """The named preset with ``overrides`` on top; ``w_<term>=x`` sets ``scales[<term>]``; unknown names
        fail with the allowed ones."""
        if preset not in PRESETS:
            raise EnvConfigError(f"unknown preset {preset!r}; allowed: {', '.join(PRESETS)}")
        fields = {**PRESETS[preset]}
        scales = {**PAPER_SCALES, **fields.pop("scales", {}), **(overrides.pop("scales", None) or {})}
        for name in [k for k in overrides if k.startswith("w_") and k[2:] in TERMS]:
            scales[name[2:]] = overrides.pop(name)
        known = {f.name for f in dataclasses.fields(cls)}
        bad = sorted(set(overrides) - known)
        if bad:
            allowed = sorted(known | {f"w_{t}" for t in TERMS})
            raise EnvConfigError(f"unknown environment option(s) {', '.join(bad)}; allowed: {', '.join(allowed)}")
        return cls(**{**fields, **overrides, "scales": scales, "preset": preset})

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @property
    def w_crutch_reaction_force(self) -> float:
        """The eq. 15 weight (Table IV's experiment variable)."""
        return self.scales["crutch_reaction_force"]


def check_schedule(schedule, lo: float, hi: float) -> tuple[tuple[float, float], ...]:
    """A command schedule ``((t, speed), ...)``: times finite, >= 0 and increasing [s], each speed 0 (stop) or in
    ``[lo, hi]`` m/s; returned as a tuple of float pairs. EnvConfigError names the bad entry."""
    try:
        pairs = [(float(t), float(v)) for t, v in schedule]
    except (TypeError, ValueError):
        raise EnvConfigError(f"command_schedule={schedule!r} is not allowed: it must be pairs (t [s], speed [m/s])") \
            from None
    if not pairs:
        raise EnvConfigError("command_schedule=() is not allowed: it needs at least one (t, speed) pair")
    for k, (t, v) in enumerate(pairs):
        if not (math.isfinite(t) and t >= 0 and (k == 0 or t > pairs[k - 1][0])):
            raise EnvConfigError(f"command_schedule time {t!r} is not allowed: times must be finite, >= 0 and "
                                 "increasing")
        if not (v == 0 or lo <= v <= hi):
            raise EnvConfigError(f"command_schedule speed {v!r} m/s is not allowed: it must be 0 (stop) or in "
                                 f"[{lo:g}, {hi:g}] m/s")
    return tuple(pairs)


#: the fields of training randomisation; ``NOMINAL_WORLD`` sets them off (evaluation, selection, stress suite)
RANDOMISATION_FIELDS = ("rand_person_mass", "rand_friction", "rand_slope_deg", "rand_motor_strength",
                        "rand_latency_steps", "rand_noise_level", "kick_speed", "kick_interval")
NOMINAL_WORLD = {f.name: f.default for f in dataclasses.fields(EnvConfig) if f.name in RANDOMISATION_FIELDS}

#: Named presets: overrides of the dataclass defaults. Each differs from ``paper`` for a stated reason.
PRESETS: dict[str, dict] = {
    # The paper's values, literally, where it gives them; its gaps closed as recorded in docs/paper.md.
    "paper": {},
    # Learnable on a CPU budget. c_walk = 5e5 makes r_walk vanish unless |v − 0.25| < ~2 mm/s, so an agent
    # never sees a walking gradient; c_walk = 100 gives r_walk > 0.5 within ±8 cm/s. r_walk is weighted up so
    # that walking pays more than standing still on the alive bonus (5 per step).
    # The policy sets joint-angle targets tracked by PD loops inside the exoskeleton's motors (torque-limited as
    # before) instead of raw torques: raw-torque PPO needs tens of millions of steps just to stand, which a
    # 2-core machine cannot give. A trunk pitched outside (-0.3, 1.2) rad counts as a fall, so diving forward
    # for r_walk ends the episode.
    "tuned": {"c_walk": 100.0, "scales": {"walk": 5.0}, "action_mode": "pd", "healthy_pitch_range": (-0.3, 1.2)},
    # A real crutch gait: ``tuned`` plus residual PD targets about a reference four-point gait, the gait clock
    # in the observation, reset at random phases, and five terms (GAIT_TERMS): imitation of the reference joint
    # angles and support places, a support schedule (each foot and crutch loaded when the reference has it on the
    # ground, unloaded in its swing), foot slip and swing clearance. Weights and reasons in docs/presets.md.
    "gait": {"c_walk": 100.0, "action_mode": "pd", "healthy_pitch_range": (-0.3, 1.2), "reference": "four_point",
             "pd_action_scale": 0.3, "pd_leg_action_scale": 0.1, "pd_leg_stiffness": 1000.0, "pd_leg_damping": 50.0, "pd_arm_stiffness": 300.0,
             "pd_arm_damping": 10.0, "crutch_tip_lateral": 0.15,
             "scales": {"walk": 5.0, "imitation": 5.0, "end_effector": 5.0, "support": 8.0, "foot_slip": 30.0,
                        "swing_clearance": 300.0}},  # v10 (docs/history.md)
}
# The main crutch-gait preset since 18 Dec 2026 (v26, docs/history.md; seeds 0-4 of the
# baseline and agent 1 all walk, results/gait_frontal): ``gait`` on the model with hip
# ab/adduction, ankle inversion and shoulder abduction, the reference swaying the pelvis 3 cm over the stance foot
# with the feet under the pelvis and 0.28 m steps; the foot term raised (v12), eq. 17's threshold at 5 % of body
# weight (v14), the foot-slip weight 45 (v20), frontal axes that cannot turn a planted foot (v24) and compliant
# ankle inversion servos, 300 N·m/rad and 15 N·m·s/rad, which keep the loaded soles from sliding (v25).
PRESETS["gait_frontal"] = {
    **PRESETS["gait"], "frontal_plane": True, "frontal_axes": "level", "lateral_sway": 0.03, "foot_shift": 0.0,
    "step_length": 0.28, "crutch_contact_threshold": 0.0016, "pd_ankle_inversion_stiffness": 300.0,
    "pd_ankle_inversion_damping": 15.0,
    "scales": {**PRESETS["gait"]["scales"], "foot_support": 6.0, "foot_slip": 45.0}}
# A crutch gait for the everyday world (issue 30, docs/robustness.md "Training randomisation"): ``gait_frontal``
# trained in a varied world, each range a little wider than the stress suite's everyday range (kicks <= 0.3 m/s,
# person mass 0.8-1.2, friction >= 0.5, slopes -4...+4 deg, latency <= 20 ms, realistic noise) so that its edges
# are inside what the policy saw: the person's mass 0.75-1.25, friction 0.4-1.25, slopes -5...+5 deg, motors
# 0.85-1.15, 0-20 ms latency, sensor noise up to legged_gym's level, a kick of up to 0.4 m/s every 3-5 s.
PRESETS["gait_robust"] = {
    **PRESETS["gait_frontal"], "rand_person_mass": (0.75, 1.25), "rand_friction": (0.4, 1.25),
    "rand_slope_deg": (-5.0, 5.0), "rand_motor_strength": (0.85, 1.15), "rand_latency_steps": 2,
    "rand_noise_level": 1.0, "kick_speed": 0.4, "kick_interval": (3.0, 5.0)}
# One controller for many users (issue 29, docs/users.md): ``gait_frontal`` with a user of the "clinic" population's
# training part (15 of 20) drawn for every episode, each with the reference gait solved on that body, and the
# user's stature and mass at the end of the observation
PRESETS["gait_population"] = {**PRESETS["gait_frontal"], "population": "clinic", "observe_user": True}
# Walk as a user walks (issue 31, docs/command.md): ``gait_frontal`` with a commanded speed of 0.15-0.45 m/s
# (exoskeleton users walk at 0.26 ± 0.15 m/s, Louie et al. 2015), drawn per episode and again every 5-10 s; 30 % of
# the episodes begin in quiet standing, and 30 % of the changes are a stop. The reference gait follows the command:
# step length L(v) = 0.28 m·(v / 0.25)^0.42 up to 0.33 m, initiation and termination solved as the cycle is; the
# stance knee at 20 deg (gait_frontal's reference: 35 deg mean in stance; normal gait 15-20 at mid-stance), the pelvis
# bobbing over the planted supports
PRESETS["gait_command"] = {
    **PRESETS["gait_frontal"], "command_speeds": (0.15, 0.45), "command_change_interval": (5.0, 10.0),
    "command_stand_share": 0.3, "command_stop_share": 0.3, "stance_knee": 20.0}
