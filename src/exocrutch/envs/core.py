"""The batched simulator: N copies of the model stepped in native threads, observation and reward over the batch.

Physics runs in ``mujoco.rollout`` (C++ threads, no GIL): one call advances every copy by ``frame_skip`` steps.
The single environment is this same core with N = 1, so single and batched trajectories are the same by
construction (the test checks it anyway). Each control step starts MuJoCo's solver cold (zero warm-start),
so a copy's trajectory does not depend on which thread stepped it before.
"""

from __future__ import annotations

import dataclasses
import functools

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from exocrutch.envs.command import STAND
from exocrutch.envs.config import EnvConfig
from exocrutch.envs.reference import (build_closing_step, build_reference, build_transient, in_stance, support_places,
                                      swing_lift)
from exocrutch.envs.rewards import foot_flat, reward_terms
from exocrutch.model import (FRONTAL_JOINTS, JOINTS, SPRINGS, Indices, ModelConfig, arm_joint_names, build_model,
                             copy_model, joint_names, leg_joint_names, load_compiled, total_mass)

STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS


#: models and reference gaits kept per process: room for a population's users (``exocrutch.population``)
CACHE_SIZE = 32


def _user(cfg: EnvConfig) -> tuple:
    """The cache key of ``cfg``'s user: (height, mass, sex), all None for the subject."""
    return cfg.user_height, cfg.user_mass, cfg.user_sex


@functools.lru_cache(maxsize=CACHE_SIZE)
def _compiled(urdf: str | None, xml_file: str | None, crutch_tip_lateral: float | None = None,
              frontal_plane: bool = False, frontal_axes: str = "urdf", user: tuple = (None, None, None),
              timestep: float | None = None) -> mujoco.MjModel:
    if xml_file is not None:
        model = load_compiled(xml_file)
    else:
        model = build_model(_model_config(urdf, crutch_tip_lateral, frontal_plane, frontal_axes, user))
    if timestep is not None:  # a run-time option: nothing compiled depends on it
        model.opt.timestep = timestep
    return model


def _model_config(urdf: str | None, crutch_tip_lateral: float | None, frontal_plane: bool,
                  frontal_axes: str, user: tuple = (None, None, None)) -> ModelConfig:
    height, mass, sex = user
    cfg = ModelConfig(frontal_plane=frontal_plane, frontal_axes=frontal_axes, height=height, mass=mass, sex=sex)
    cfg = cfg if urdf is None else cfg.replace(urdf=urdf)
    if crutch_tip_lateral is not None:  # the crutch tips placed wider: the fit follows
        cfg = cfg.replace(crutch=dataclasses.replace(cfg.crutch, tip_lateral=crutch_tip_lateral))
    return cfg


def model_config(cfg: EnvConfig) -> ModelConfig | None:
    """The ``ModelConfig`` that builds ``cfg``'s model, or None for a compiled ``xml_file``."""
    if cfg.xml_file is not None:
        return None
    return _model_config(cfg.urdf, cfg.crutch_tip_lateral, cfg.frontal_plane, cfg.frontal_axes, _user(cfg))


def _subject_size(cfg: EnvConfig) -> tuple[float, float]:
    """The configured subject's stature [m] and mass [kg] (``observe_user`` without a user: the URDF's)."""
    from exocrutch.anthropometry import subject_measures
    from exocrutch.model import human_spec

    if cfg.xml_file is not None:
        return float("nan"), float("nan")
    spec = human_spec(model_config(cfg))
    return subject_measures(spec)["stature"], float(sum(b.mass for b in spec.bodies))


def compiled_model(cfg: EnvConfig) -> mujoco.MjModel:
    """The (cached, shared: copy before editing) compiled model of ``cfg``."""
    return _compiled(cfg.urdf, cfg.xml_file, cfg.crutch_tip_lateral, cfg.frontal_plane, cfg.frontal_axes, _user(cfg),
                     cfg.physics_timestep)


#: the EnvConfig fields the reference gait depends on (besides the model)
REFERENCE_FIELDS = ("reference", "step_length", "desired_velocity", "foot_lift", "crutch_lift", "pelvis_drop",
                    "crutch_shift", "foot_shift", "crutch_rise", "lateral_sway", "stance_knee", "even_com")


@functools.lru_cache(maxsize=CACHE_SIZE)
def _reference(urdf: str | None, xml_file: str | None, crutch_tip_lateral: float | None, frontal_plane: bool,
               frontal_axes: str, plan: tuple, user: tuple = (None, None, None), kind: str = "cycle"):
    cfg = EnvConfig(urdf=urdf, xml_file=xml_file, crutch_tip_lateral=crutch_tip_lateral,
                    frontal_plane=frontal_plane, frontal_axes=frontal_axes, action_mode="pd",
                    user_height=user[0], user_mass=user[1], user_sex=user[2], **dict(zip(REFERENCE_FIELDS, plan)))
    if kind == "close":  # the closing step of a stop (envs.command)
        return build_closing_step(compiled_model(cfg), cfg)
    if kind != "cycle":  # gait initiation or termination (envs.command)
        return build_transient(compiled_model(cfg), cfg, kind)
    return build_reference(compiled_model(cfg), cfg)


def reference_gait(cfg: EnvConfig, kind: str = "cycle"):
    """The reference gait of ``cfg`` (solved once per model and plan, then cached), or None; ``kind``: "cycle", or
    the transients "start" and "stop" (``reference.build_transient``), or "close": the closing step's table
    (``reference.build_closing_step``)."""
    if cfg.reference is None:
        return None
    return _reference(cfg.urdf, cfg.xml_file, cfg.crutch_tip_lateral, cfg.frontal_plane, cfg.frontal_axes,
                      tuple(getattr(cfg, f) for f in REFERENCE_FIELDS), _user(cfg), kind)


def load_model(cfg: EnvConfig) -> mujoco.MjModel:
    """A fresh copy of the configured model, with the arm PD installed as joint springs if asked for."""
    model = copy_model(compiled_model(cfg))
    if cfg.arm_control == "pd":  # springs about the standing pose, damping integrated implicitly
        key = model.key("stand").id
        for name in arm_joint_names(model):
            j = model.joint(name)
            model.jnt_stiffness[j.id] = cfg.arm_pd_stiffness
            model.dof_damping[j.dofadr[0]] = cfg.arm_pd_damping
            model.qpos_spring[j.qposadr[0]] = model.key_qpos[key][j.qposadr[0]]
    if cfg.action_mode == "pd":  # position servos: force = kp (target − q) − kd q̇, clipped to the torque limit
        legs = leg_joint_names(model)
        actuated = legs + (arm_joint_names(model) if cfg.arm_control == "policy" else ())
        for name in actuated:
            a = model.actuator(name).id
            leg = name in legs
            kp = cfg.pd_leg_stiffness if leg else cfg.pd_arm_stiffness
            kd = cfg.pd_leg_damping if leg else cfg.pd_arm_damping
            if name.startswith("ankle_inversion"):  # None: the legs' gains
                kp = kp if cfg.pd_ankle_inversion_stiffness is None else cfg.pd_ankle_inversion_stiffness
                kd = kd if cfg.pd_ankle_inversion_damping is None else cfg.pd_ankle_inversion_damping
            limit = model.actuator_ctrlrange[a, 1]
            model.actuator_gainprm[a, 0] = kp
            model.actuator_biastype[a] = mujoco.mjtBias.mjBIAS_AFFINE
            model.actuator_biasprm[a, :3] = [0.0, -kp, -kd]
            model.actuator_forcelimited[a] = 1
            model.actuator_forcerange[a] = [-limit, limit]
            model.actuator_ctrllimited[a] = 0
    return model


#: the bodies (segments) whose CoM-based inertia and velocity are observed (the contact spheres are left out)
OBSERVED_BODIES = ("Pelvis", "thigh_r", "shank_r", "foot_r", "thigh_l", "shank_l", "foot_l", "upper_arm_r",
                   "forearm_r", "upper_arm_l", "forearm_l")


def observation_layout(n_act: int, gait_clock: bool = False,
                       joints: tuple[str, ...] = tuple(JOINTS), user: bool = False,
                       command: bool = False) -> list[tuple[str, int, str]]:
    """(name, size, units) of each observation slice, in order (§II-C, plus root height and linear velocity,
    and the gait clock with a reference gait); ``joints``: the model's ``joint_names``."""
    n_bodies, n_joints = len(OBSERVED_BODIES), len(joints)
    clock = [("gait_clock", 2, "sin, cos of 2π·phase of the reference gait")] if gait_clock else []
    return [
        ("root_quaternion", 4, "unit quaternion (w, x, y, z), world frame"),
        ("root_height", 1, "m"),
        ("joint_angles", n_joints, "rad, order " + ", ".join(joints)),
        ("spring_displacements", 10, "m, compression positive, order " + ", ".join(SPRINGS)),
        ("root_linear_velocity", 3, "m/s, world frame"),
        ("root_angular_velocity", 3, "rad/s, pelvis frame"),
        ("joint_velocities", n_joints, "rad/s"),
        ("spring_velocities", 10, "m/s"),
        ("com_inertia", 10 * n_bodies, "MuJoCo cinert of " + ", ".join(OBSERVED_BODIES) + " (kg·m², kg·m, kg)"),
        ("com_velocity", 6 * n_bodies, "MuJoCo cvel of the same bodies (rad/s, m/s)"),
        ("actuator_forces", n_act, "N·m, the motor torques applied in the last step"),
    ] + clock + ([("user", 2, "the user's stature [m] and body mass [kg / 100] (observe_user)")] if user else []) + (
        [("command", 2, "the commanded speed and the speed the reference asks now [m/s] (docs/command.md)")]
        if command else [])


class Sim:
    """N copies of the model; the state lives in one ``(N, nstate)`` array."""

    def __init__(self, cfg: EnvConfig, num_envs: int = 1, num_threads: int = 1):
        if num_envs < 1 or num_threads < 1:
            raise ValueError(f"num_envs={num_envs}, num_threads={num_threads}: both must be >= 1")
        self.cfg = cfg
        self.model = load_model(cfg)
        self.n = num_envs
        self.idx = Indices.of(self.model)
        m = self.model
        self.joints = joint_names(m)
        self.actuated = self.idx.actuators if cfg.arm_control == "policy" else self.idx.actuators[:self.idx.n_leg_actuators]
        self.n_act = len(self.actuated)
        # torque limits (in pd mode the ctrlrange is free and the limit is the actuator's forcerange)
        self.limits = np.where(m.actuator_forcelimited[self.actuated] > 0, m.actuator_forcerange[self.actuated, 1],
                               m.actuator_ctrlrange[self.actuated, 1])
        self.pd = cfg.action_mode == "pd"
        if self.pd:
            jn = [m.actuator(int(a)).name for a in self.actuated]
            self._act_qpos = np.array([m.joint(n).qposadr[0] for n in jn])
            self._act_qvel = np.array([m.joint(n).dofadr[0] for n in jn])
            self._kp = m.actuator_gainprm[self.actuated, 0].copy()
            self._kd = -m.actuator_biasprm[self.actuated, 2].copy()
            self._target0 = m.key_qpos[m.key("stand").id][self._act_qpos]
            leg = cfg.pd_action_scale if cfg.pd_leg_action_scale is None else cfg.pd_leg_action_scale
            legs = leg_joint_names(m)
            scale = {n: leg if n in legs else cfg.pd_action_scale for n in jn}
            scale.update({n: cfg.pd_frontal_action_scale for n in jn if n in FRONTAL_JOINTS})
            self._action_scale = np.array([scale[n] for n in jn])
        self.dt = m.opt.timestep * cfg.frame_skip
        self.nstate = mujoco.mj_stateSize(m, STATE_SPEC)
        self.num_threads = min(num_threads, num_envs)
        # nthread=0 steps in the calling thread: the C++ loop is ~1/3 faster than stepping copies from Python
        self._rollout = mj_rollout.Rollout(nthread=self.num_threads if self.num_threads > 1 else 0)
        self._datas = [mujoco.MjData(m) for _ in range(self.num_threads)]
        self._scratch = mujoco.MjData(m)  # derived quantities (CoM inertia/velocity) are computed here
        self._models = [m] * self.n  # per copy: a perturbed copy gets its own model (set_copy_model)
        #: per copy, the controller's model of the body: the observation's CoM inertia and velocity are computed
        #: with it. A perturbed person is simulated with their true masses, but a device does not weigh its
        #: user's segments: it observes through the model it was configured with (docs/robustness.md)
        self._observed_models = [m] * self.n
        self.xfrc = None  # (N, nbody, 6) external forces on the bodies during the next step, or None (none)
        self.state = np.zeros((self.n, self.nstate))
        self._ctrl = np.zeros((self.n, cfg.frame_skip, m.nu))
        self._out = np.zeros((self.n, cfg.frame_skip, self.nstate))
        self._sens = np.zeros((self.n, cfg.frame_skip, m.nsensordata))
        self._warm = np.zeros((self.n, m.nv))  # rollout's input warm-start: always zero (cold solver start)
        self.torque = np.zeros((self.n, self.n_act))
        self.last_action = np.zeros((self.n, self.n_act))  # the clipped action of the last step (0 after a reset)
        self.action_change = np.zeros(self.n)  # Σ (a_t − a_t−1)² of the last step (the action-rate term)
        self.com = np.zeros((self.n, 3))
        self.com_before = np.zeros((self.n, 3))
        self._observed_ids = np.array([m.body(b).id for b in OBSERVED_BODIES])
        self.ref = reference_gait(cfg)
        self.phase = np.zeros(self.n)  # of the reference gait, in cycles
        self.support_places = np.zeros((self.n, 4, 2))  # feet and crutch tips: forward of the pelvis, height
        self.foot_sphere_xy = np.zeros((self.n, 8, 2))  # the foot spheres on the floor plane, now and a step ago
        self.foot_sphere_xy_before = np.zeros((self.n, 8, 2))
        self.sole_height = np.zeros((self.n, 2))  # right, left: the lowest point of each foot's contact spheres
        self._sphere_radius = m.geom_size[self.idx.spring_geoms[:8], 0]
        if self.ref is not None:  # reference columns of the actuated joints, in actuator order
            self._ref_cols = np.array([self.joints.index(m.actuator(int(a)).name) for a in self.actuated])
        self.has_clock = self.ref is not None and cfg.gait_clock
        self.observe_user = cfg.observe_user
        self.obs_dim = sum(size for _, size, _ in observation_layout(self.n_act, self.has_clock, self.joints,
                                                                      self.observe_user, cfg.commanded))
        self.body_weight = total_mass(m) * float(np.linalg.norm(m.opt.gravity))  # the nominal model's
        self.body_weights = np.full(self.n, self.body_weight)  # each copy's (its own model's): % BW, thresholds
        # state layout: [time, qpos, qvel, act, ...]
        self.q0, self.v0 = 1, 1 + m.nq
        key = m.key("stand").id
        d = self._scratch
        mujoco.mj_resetDataKeyframe(m, d, key)
        self._key_state = np.zeros(self.nstate)
        mujoco.mj_getState(m, d, self._key_state, STATE_SPEC)
        self._derived = np.zeros((self.n, 16 * len(OBSERVED_BODIES)))
        self._init_users(cfg)
        from exocrutch.envs.command import Commander

        self.commander = Commander(self) if cfg.commanded else None  # a commanded speed (docs/command.md)

    # ------------------------------------------------------------------ users (a population)
    def _init_users(self, cfg: EnvConfig) -> None:
        """The bodies the copies can be: the configured one, or every training user of ``cfg.population`` (each
        with its model, reference gait and standing state). Copy i is body ``self.user_index[i]``."""
        self.user_index = np.zeros(self.n, dtype=int)
        self.users = [None]  # exocrutch.population.User, or None: the configured body
        self._bodies = [(self.model, self.ref, self._key_state, getattr(self, "_target0", None))]
        #: per body, the EnvConfig that builds it (the training randomiser scales the person of each user's model)
        self.body_configs = [cfg]
        if cfg.population is not None:
            from exocrutch.population import population

            self.users = population(cfg.population, cfg.population_size, cfg.population_seed,
                                    cfg.population_held_out).train
            self.body_configs = [dataclasses.replace(cfg, population=None, **u.env_kwargs()) for u in self.users]
            self._bodies = [self._body(c) for c in self.body_configs]
        height, mass = (cfg.user_height, cfg.user_mass) if cfg.user_height is not None else (
            _subject_size(cfg) if cfg.observe_user else (0.0, 0.0))
        self._user_obs = np.tile([height, mass / 100.0], (self.n, 1))
        if cfg.population is not None:
            for i in range(self.n):
                self.set_user(i, 0)

    def _body(self, cfg: EnvConfig) -> tuple:
        model = load_model(cfg)
        ref = reference_gait(cfg)
        if ref is not None and self.ref is not None and ref.period != self.ref.period:
            raise ValueError("every user's reference gait must have the same period (one phase clock)")
        d = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, d, model.key("stand").id)
        state = np.zeros(self.nstate)
        mujoco.mj_getState(model, d, state, STATE_SPEC)
        target0 = model.key_qpos[model.key("stand").id][self._act_qpos] if self.pd else None
        return model, ref, state, target0

    def set_user(self, i: int, k: int) -> None:
        """Make copy ``i`` body ``k`` of ``self.users`` (its model, reference gait and standing state) from its
        next reset on."""
        self.user_index[i] = k
        self.set_copy_model(i, self._bodies[k][0])
        if self.users[k] is not None:
            self._user_obs[i] = [self.users[k].height, self.users[k].mass / 100.0]

    def _draw_user(self, rng: np.random.Generator) -> int:
        """A training user's index: uniformly, or with probability ∝ mass ** ``population_mass_power``."""
        power = self.cfg.population_mass_power
        if power == 0:
            return int(rng.integers(len(self._bodies)))  # as before the option: the same users from the same seed
        weights = np.array([u.mass for u in self.users]) ** power
        return int(rng.choice(len(weights), p=weights / weights.sum()))

    def body_model(self, i: int) -> mujoco.MjModel:
        """Copy ``i``'s unperturbed model: its user's (a population) or the configured body's; a perturbation
        edits a copy of it (``perturb.perturbed_model``)."""
        return self._bodies[self.user_index[i]][0]

    def _ref_of(self, i: int):
        return self._bodies[self.user_index[i]][1]

    def _per_body(self, phase: np.ndarray, table: str) -> np.ndarray:
        """``joints_at`` / ``points_at`` of each copy's own reference gait at its ``phase``."""
        if len(self._bodies) == 1:
            return getattr(self.ref, table)(phase)
        out = None
        for k, (_, ref, _, _) in enumerate(self._bodies):
            mine = self.user_index == k
            if mine.any():
                values = getattr(ref, table)(phase[mine])
                out = np.empty((self.n,) + values.shape[1:]) if out is None else out
                out[mine] = values
        return out

    # ------------------------------------------------------------------ state views
    def qpos(self):
        return self.state[:, self.q0:self.q0 + self.model.nq]

    def qvel(self):
        return self.state[:, self.v0:self.v0 + self.model.nv]

    # ------------------------------------------------------------------ reset / step
    def reset_state(self, i: int, rng: np.random.Generator) -> None:
        """Standing keyframe (or the reference gait's state) with uniform noise on the joint angles and
        velocities, drawn from ``rng``."""
        if len(self._bodies) > 1:  # a population: this episode's user, from the copy's own generator
            self.set_user(i, self._draw_user(rng))
        s = self._bodies[self.user_index[i]][2].copy()
        c = self.cfg.reset_noise_scale
        if self.commander is not None:
            self.commander.reset(i, s, rng)
        elif self.ref is not None:
            self._reference_state(i, s, rng)
        else:
            s[self.q0 + self.idx.joint_qpos] += rng.uniform(-c, c, len(self.idx.joint_qpos))
            s[self.v0 + self.idx.joint_qvel] += rng.uniform(-c, c, len(self.idx.joint_qvel))
        self.state[i] = s
        self.torque[i] = 0.0
        self.last_action[i], self.action_change[i] = 0.0, 0.0
        self._compute_derived(np.array([i]))
        self.com_before[i] = self.com[i]  # zero CoM velocity until the first step
        self.foot_sphere_xy_before[i] = self.foot_sphere_xy[i]

    def _reference_state(self, i: int, s: np.ndarray, rng: np.random.Generator) -> None:
        """Overwrite state ``s`` with the reference gait at a random phase (RSI) or phase 0, noise kept."""
        ref, c = self._ref_of(i), self.cfg.reset_noise_scale
        self.phase[i] = rng.uniform() if self.cfg.reference_state_init else 0.0
        q, qd = ref.at(self.phase[i:i + 1])
        s[self.q0 + self.idx.joint_qpos] = q[0] + rng.uniform(-c, c, q.shape[1])
        s[self.v0 + self.idx.joint_qvel] = qd[0] + rng.uniform(-c, c, q.shape[1])
        s[self.q0 + 2] = ref.root_height_at(self.phase[i])[0]
        s[self.q0 + 3:self.q0 + 7] = ref.root_quat
        s[self.v0] = ref.root_speed_at(self.phase[i:i + 1])[0]
        y, vy = ref.pelvis_lateral(self.phase[i])  # the feet's midline on y = 0
        s[self.q0 + 1], s[self.v0 + 1] = y, vy

    def pd_targets(self, action: np.ndarray) -> np.ndarray:
        """Joint-angle targets of the PD motors: the standing pose, or the reference gait one control step
        ahead, plus ``pd_action_scale`` (legs: ``pd_leg_action_scale``) rad per unit of the (clipped) action."""
        if self.commander is not None:
            base = self.commander.reference("joints_at", self.phase + self.commander.rate())[:, self._ref_cols]
        elif self.ref is not None:
            base = self._per_body(self.phase + self.dt / self.ref.period, "joints_at")[:, self._ref_cols]
        elif len(self._bodies) == 1:
            base = self._target0
        else:  # each copy's own standing pose
            base = np.stack([b[3] for b in self._bodies])[self.user_index]
        return base + self._action_scale * action

    def step(self, action: np.ndarray) -> np.ndarray:
        """Advance all copies by one control step with normalised actions (N, n_act) ∈ [−1, 1]. Returns a bool
        array flagging copies whose physics went unstable (MuJoCo reset them or produced non-finite values)."""
        a = np.clip(action, -1.0, 1.0)
        self.action_change = np.sum((a - self.last_action) ** 2, axis=1)
        self.last_action = a  # np.clip made a new array
        if self.pd:
            ctrl = self.pd_targets(a)
        else:
            ctrl = self.torque = a * self.limits
        self._ctrl[:] = 0.0
        self._ctrl[:, :, self.actuated] = ctrl[:, None, :]
        t0 = self.state[:, 0].copy()
        if self.xfrc is None:
            self._rollout.rollout(self._models, self._datas, self.state, self._ctrl, nstep=self.cfg.frame_skip,
                                  skip_checks=True, initial_warmstart=self._warm, state=self._out,
                                  sensordata=self._sens)
        else:  # external forces (a push): they ride in the control vector after the motors' controls
            control = np.concatenate([self._ctrl, np.broadcast_to(
                self.xfrc.reshape(self.n, 1, -1), (self.n, self.cfg.frame_skip, self.xfrc[0].size))], axis=2)
            spec = int(mujoco.mjtState.mjSTATE_CTRL) | int(mujoco.mjtState.mjSTATE_XFRC_APPLIED)
            self._rollout.rollout(self._models, self._datas, self.state, control, control_spec=spec,
                                  nstep=self.cfg.frame_skip, initial_warmstart=self._warm, state=self._out,
                                  sensordata=self._sens)
        self.state[:] = self._out[:, -1]
        if self.commander is not None:
            self.commander.advance()
        elif self.ref is not None:
            self.phase = (self.phase + self.dt / self.ref.period) % 1.0
        # MuJoCo resets a diverging simulation to qpos0 (time 0): a clock that did not advance flags it
        unstable = ~np.isfinite(self.state).all(axis=1) | (self.state[:, 0] < t0 + 0.5 * self.dt)
        if self.pd:  # the servo torque at the end of the step (what the motors are applying now)
            q, qd = self.qpos()[:, self._act_qpos], self.qvel()[:, self._act_qvel]
            self.torque = np.clip(self._kp * (ctrl - q) - self._kd * qd, -self.limits, self.limits)
        self.com_before = self.com.copy()
        self.foot_sphere_xy_before = self.foot_sphere_xy.copy()
        ok = np.flatnonzero(~unstable)
        self._compute_derived(ok)
        return unstable

    def set_copy_model(self, i: int, model: mujoco.MjModel, observed: mujoco.MjModel | None = None) -> None:
        """Simulate copy ``i`` with ``model`` (an edited copy of ``self.model``, same sizes; ``mj_setConst`` already
        called after mass edits) from the next step; its body weight follows the model's mass and gravity.
        ``observed``: the controller's model of the body, whose masses the observation's CoM inertia and velocity
        use (None: ``model`` itself, a controller configured for this body)."""
        self._models[i] = model
        self._observed_models[i] = model if observed is None else observed
        self.body_weights[i] = total_mass(model) * float(np.linalg.norm(model.opt.gravity))

    def model_of(self, i: int) -> mujoco.MjModel:
        """Copy ``i``'s model."""
        return self._models[i]

    def _compute_derived(self, which: np.ndarray) -> None:
        d = self._scratch
        for i in which:
            m = self._models[i]
            mujoco.mj_setState(m, d, self.state[i], STATE_SPEC)
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            mujoco.mj_comVel(m, d)
            self.com[i] = d.subtree_com[0]
            if self.ref is not None:
                self.support_places[i] = support_places(m, d)
                spheres = d.geom_xpos[self.idx.spring_geoms[:8]]
                self.foot_sphere_xy[i] = spheres[:, :2]
                self.sole_height[i] = (spheres[:, 2] - self._sphere_radius).reshape(2, 4).min(axis=1)
            if self._observed_models[i] is not m:  # the same state through the controller's model
                m = self._observed_models[i]
                mujoco.mj_kinematics(m, d)
                mujoco.mj_comPos(m, d)
                mujoco.mj_comVel(m, d)
            self._derived[i, :10 * len(OBSERVED_BODIES)] = d.cinert[self._observed_ids].ravel()
            self._derived[i, 10 * len(OBSERVED_BODIES):] = d.cvel[self._observed_ids].ravel()

    # ------------------------------------------------------------------ observation / quantities
    def observation(self) -> np.ndarray:
        qp, qv = self.qpos(), self.qvel()
        i = self.idx
        obs = np.concatenate([
            qp[:, 3:7], qp[:, 2:3], qp[:, i.joint_qpos], qp[:, i.spring_qpos],
            qv[:, 0:3], qv[:, 3:6], qv[:, i.joint_qvel], qv[:, i.spring_qvel],
            self._derived, self.torque, *self._clock(), *([self._user_obs] if self.observe_user else []),
            *([] if self.commander is None else [self.commander.observation()]),
        ], axis=1)
        return np.nan_to_num(obs, nan=0.0, posinf=1e6, neginf=-1e6).astype(np.float64)

    def _clock(self) -> list[np.ndarray]:
        if not self.has_clock:
            return []
        angle = 2 * np.pi * self.phase[:, None]
        return [np.sin(angle), np.cos(angle)]

    def _gait_quantities(self, qp: np.ndarray, forces: np.ndarray) -> dict:
        """Tracking of the reference gait: joint-angle error and the support schedule (zeros without one)."""
        if self.ref is None:
            zero = np.zeros(self.n)
            return {"phase": zero, "imitation_error": zero, "end_effector_error": zero, "support_match": zero,
                    "foot_support_match": zero, "foot_slip_speed": zero, "swing_clearance_shortfall": zero}
        c = self.commander
        q_ref = self._per_body(self.phase, "joints_at") if c is None else c.reference("joints_at", self.phase)
        error = np.mean((qp[:, self.idx.joint_qpos] - q_ref) ** 2, axis=1)
        p_ref = self._per_body(self.phase, "points_at") if c is None else c.reference("points_at", self.phase)
        places = np.sum((self.support_places - p_ref) ** 2, axis=2).mean(axis=1)
        threshold = self.cfg.support_load_bw * self.body_weights[:, None]
        loads = np.stack([forces[:, 0:4].sum(1), forces[:, 4:8].sum(1), forces[:, 8], forces[:, 9]], axis=1)
        stance = in_stance(self.phase) if c is None else c.stance(self.phase)  # planted: above the stance threshold; in swing: below the unloaded one
        planted = loads > self.cfg.support_stance_bw * self.body_weights[:, None]
        on_schedule = np.where(stance, planted, loads <= threshold)  # (N, 4) in SUPPORTS order: feet first
        # floor speed of the foot spheres that are pressed down (legged_gym's feet slip)
        pressed = forces[:, :8] > threshold
        speed = np.linalg.norm(self.foot_sphere_xy - self.foot_sphere_xy_before, axis=2) / self.dt
        wanted = self.cfg.swing_clearance * (swing_lift(self.phase) if c is None else c.lift(self.phase))[:, :2]  # the feet: SUPPORTS' first two
        # a foot on the floor sinks a few mm into its springs: heights below 0 count as 0 (no shortfall in stance)
        shortfall = np.maximum(wanted - np.maximum(self.sole_height, 0.0), 0.0).sum(axis=1)
        return {"phase": self.phase.copy(), "imitation_error": error, "end_effector_error": places,
                "support_match": on_schedule.mean(axis=1), "foot_support_match": on_schedule[:, :2].mean(axis=1),
                "foot_slip_speed": np.sum(pressed * speed, axis=1),
                "swing_clearance_shortfall": shortfall}

    def quantities(self) -> dict:
        """The raw quantities the reward and ``info`` are made of, each an ``(N,)`` array."""
        qp = self.qpos()
        w, x, y, z = qp[:, 3], qp[:, 4], qp[:, 5], qp[:, 6]
        # forward lean of the trunk: the pelvis z axis' tilt toward +x (rotation about +y), positive forward
        pitch = np.arctan2(2 * (x * z + w * y), 1 - 2 * (x * x + y * y))
        j = {name: qp[:, self.idx.joint_qpos[k]] for k, name in enumerate(self.joints)}
        d = qp[:, self.idx.spring_qpos]
        forces = d * self.idx.spring_stiffness
        crutch_force = forces[:, -2:]
        quantities = {
            "x_velocity": (self.com[:, 0] - self.com_before[:, 0]) / self.dt,
            # eq. 6's target at this step: the command's (docs/command.md) or the fixed desired_velocity
            "desired_velocity": (np.full(self.n, self.cfg.desired_velocity) if self.commander is None
                                 else self.commander.desired_velocity()),
            "x_position": qp[:, 0],
            "y_position": qp[:, 1],
            "z_position": qp[:, 2],
            "trunk_pitch": pitch,
            "foot_flat_r": foot_flat(pitch, j["hip_r"], j["knee_r"], j["ankle_r"]),
            "foot_flat_l": foot_flat(pitch, j["hip_l"], j["knee_l"], j["ankle_l"]),
            "foot_pitch_r": pitch + j["hip_r"] + j["knee_r"] + j["ankle_r"],
            "foot_pitch_l": pitch + j["hip_l"] + j["knee_l"] + j["ankle_l"],
            # the URDF's hip is extension-positive; the paper's hip angle is flexion-positive
            "hip_flexion_r": -j["hip_r"],
            "hip_flexion_l": -j["hip_l"],
            "crutch_displacement_r": d[:, -2],
            "crutch_displacement_l": d[:, -1],
            "crutch_force_r": np.maximum(crutch_force[:, 0], 0.0),
            "crutch_force_l": np.maximum(crutch_force[:, 1], 0.0),
            "foot_force_r": np.maximum(forces[:, 0:4], 0.0).sum(1),
            "foot_force_l": np.maximum(forces[:, 4:8], 0.0).sum(1),
            "action_change": self.action_change.copy(),
        }
        quantities["system_mass"] = self.body_weights / float(np.linalg.norm(self.model.opt.gravity))
        quantities["crutch_load_bw"] = (100.0 * (quantities["crutch_force_r"] + quantities["crutch_force_l"])
                                        / self.body_weights)
        quantities.update(self._gait_quantities(qp, np.maximum(forces, 0.0)))
        if self.commander is not None:
            quantities.update(self.commander.quantities())
        if self.commander is None:
            quantities["stand_feet_apart"] = np.zeros(self.n)
        else:
            feet_x = self.foot_sphere_xy[:, :, 0].reshape(self.n, 2, 4).mean(axis=2)  # right, left: as foot_x
            quantities["stand_feet_apart"] = np.where(self.commander.mode == STAND, feet_x[:, 0] - feet_x[:, 1], 0.0)
        return quantities

    def step_outcome(self, action: np.ndarray):
        """What a step taken with ``action`` gave: (weighted reward terms, :meth:`quantities`, healthy flags),
        each over the batch."""
        quantities = self.quantities()
        terms = reward_terms(quantities, np.clip(action, -1.0, 1.0), self.cfg)
        lo, hi = self.cfg.healthy_z_range
        healthy = (quantities["z_position"] > lo) & (quantities["z_position"] < hi)
        if self.cfg.healthy_pitch_range is not None:
            plo, phi = self.cfg.healthy_pitch_range
            healthy &= (quantities["trunk_pitch"] > plo) & (quantities["trunk_pitch"] < phi)
        return terms, quantities, healthy

    # ------------------------------------------------------------------ for the single env's MuJoCo surface
    @property
    def ctrl(self) -> np.ndarray:
        """(N, nu) the controls of the last step (MuJoCo's ``data.ctrl``)."""
        return self._ctrl[:, -1]

    def set_qpos_qvel(self, i: int, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Copy i's joint positions and velocities in, derived quantities recomputed; the CoM velocity is zero
        until the next step, as after a reset."""
        self.state[i, self.q0:self.q0 + self.model.nq] = qpos
        self.state[i, self.v0:self.v0 + self.model.nv] = qvel
        self._compute_derived(np.array([i]))
        self.com_before[i] = self.com[i]
