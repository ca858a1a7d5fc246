"""``ExoCrutch-v0``: walk at 0.25 m/s in a lower-limb exoskeleton with two forearm crutches (paper §II-C, §II-E)."""

from __future__ import annotations

import time

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from exocrutch import EPISODE_STEPS
from exocrutch.envs.config import EnvConfig
from exocrutch.envs.core import STATE_SPEC, Sim, observation_layout
from exocrutch.envs.perturb import Randomiser


#: env_kwargs that set up the batched simulator (``ExoCrutchVectorEnv``), not the task: the single env ignores them
#: so that one env_kwargs dict serves both envs
SIMULATOR_KWARGS = ("num_threads",)


def task_config(preset: str = "paper", **kwargs) -> EnvConfig:
    """The ``EnvConfig`` that an env_kwargs dict describes (simulator options dropped); EnvConfigError if bad."""
    return EnvConfig.from_preset(preset, **{k: v for k, v in kwargs.items() if k not in SIMULATOR_KWARGS})


def _info(terms: dict, quantities: dict, i: int, unstable: bool) -> dict:
    info = {f"reward_{k}": float(v[i]) for k, v in terms.items()}
    info.update({k: float(v[i]) for k, v in quantities.items()})
    info["unstable"] = bool(unstable)
    return info


class ExoCrutchEnv(gym.Env):
    """A person in a powered lower-limb exoskeleton walking with two forearm crutches.

    Every weight, range, target and the model file are keyword arguments (see ``EnvConfig``); ``preset`` picks a
    named set of them first (``"paper"``: the paper's values; ``"tuned"``: learnable on a CPU budget).

    **Action** (``Box(-1, 1, (n,))``), torques normalised by each motor's limit:

    ====  ===============  ==========  =======================================
    idx   motor            limit       note
    ====  ===============  ==========  =======================================
    0–2   hip, knee, ankle  100/100/80  right leg, exoskeleton motors [N·m]
    3–5   hip, knee, ankle  100/100/80  left leg
    6–7   shoulder, elbow   40/30       right arm (``arm_control="policy"``)
    8–9   shoulder, elbow   40/30       left arm; absent with ``arm_control="pd"``
    ====  ===============  ==========  =======================================

    With ``action_mode="pd"`` (the ``tuned`` preset) each action is instead a joint-angle target,
    ``q_stand + pd_action_scale·a`` [rad], tracked by a PD inside the motor and clipped to the same torque limit.
    With ``frontal_plane=True`` six motors follow: hip ab/adduction and ankle inversion (10–13, ±100/±40 N·m,
    right then left) and the shoulders' abduction (14–15, ±40 N·m), ``pd_frontal_action_scale`` rad per unit.

    **Observation** (``Box(-inf, inf, (237,))`` with arm torques, 233 without); ``observation_layout()``
    gives each slice's name, size and units: root quaternion (4), root height (1), the ten joint angles (10),
    the ten contact springs' displacements (10), root linear (3) and angular (3) velocity, joint velocities (10),
    spring velocities (10), CoM-based inertia ``cinert`` (110) and velocity ``cvel`` (66) of the eleven
    segments, and the motor torques (10). With ``frontal_plane=True``: 16 joint angles, joint velocities and
    motor torques (257 with the gait clock).

    **Reward** (eq. 18): the sum of nine terms, each in ``info["reward_<term>"]``:

    =========================  ==========================================================  ==================
    term                       value                                                       paper
    =========================  ==========================================================  ==================
    walk                       ``w_walk·exp(−c_walk (v_x − 0.25)²)``, v_x of the CoM        eq. 6
    walk_straight              ``−w_walk_straight·|p_y|``                                   eq. 7
    dont_fall                  5 while 0.65 < p_z < 3.0 m                                   eq. 8
    action                     ``−w_action·Σ a²``                                           missing in paper
    orientation                ``−8 (a_z − 0.35)²``, a_z = trunk forward lean                eq. 9
    flat_contact               ``−10 (pitch_r² + pitch_l²)²``, foot pitch = a_z+hip+knee+ankle eqs. 10–12
    crutch_reaction_force      ``−w_crutch_reaction_force (d_r² + d_l²)`` (exponent 1 or 2)  eq. 15, §III
    hip_angle                  −2 when both hips are extended                               eq. 16
    ensure_crutch_contact      −2 when both crutch springs are compressed < 3 mm            eq. 17
    =========================  ==========================================================  ==================

    ``info`` also has the raw quantities: ``x_velocity``, ``y_position``, ``z_position``, ``trunk_pitch``,
    ``foot_pitch_r/l``, ``crutch_displacement_r/l`` [m], ``crutch_force_r/l`` and ``foot_force_r/l`` [N],
    ``crutch_load_bw`` [% body weight] and ``unstable`` (MuJoCo diverged: the episode ends); and, as arrays in
    actuator order (the action's), ``actuator_torque`` [N·m] (what the motors apply now) and ``joint_velocity``
    [rad/s] of the actuated joints.

    **The MuJoCo surface** (as Gymnasium's ``MujocoEnv``):

    ======================  ===================================================================================
    attribute               value
    ======================  ===================================================================================
    ``model``               the ``mujoco.MjModel`` that is simulated (edits take effect from the next step)
    ``data``                a ``mujoco.MjData`` set to the simulator's state after every reset, step and
                            ``set_state`` (``mj_forward``: positions, contacts, sensors, ``ctrl`` of the step);
                            a mirror: write the state through ``set_state``, not into ``data``
    ``dt``                  seconds per step: ``model.opt.timestep · frame_skip``
    ``frame_skip``          MuJoCo steps per env step
    ``init_qpos/qvel``      the standing keyframe the resets perturb (``reset_noise_scale``), and zeros (with
                            a reference gait, resets start from the gait instead)
    ``set_state(qp, qv)``   joint positions (``nq``) and velocities (``nv``); the next step starts there
    ``state_vector()``      ``concatenate([data.qpos, data.qvel])``
    ``viewer``              the open viewer: ``mujoco.viewer``'s handle (human; ``exocrutch.render.ViewerWindow``)
                            or the offscreen renderer (``exocrutch.render.Offscreen``); None before ``render``
    ======================  ===================================================================================

    Named sensors (``data.sensor("crutch_r_force").data``): every spring's force ``<spring>_force``, the loads
    ``foot_r/l_force`` and ``crutch_r/l_force`` [N], ``trunk_orientation`` and ``com_velocity``
    (``exocrutch.model.SENSORS``).

    **Rendering** (``render_mode``): ``"rgb_array"`` an ``(height, width, 3)`` frame of ``camera``
    (``"side"`` or ``"front"``, both following the body); ``"depth_array"`` the ``(height, width)`` distance
    from the camera plane [m]; ``"human"`` MuJoCo's own viewer (``mujoco.viewer.launch_passive``, needs a
    display), updated at every reset and step and paced to real time. The viewer shows the simulator; its mouse
    perturbations are not fed back into it.

    **Episode end**: the root leaves the height band (``terminate_when_unhealthy``), the physics diverges, or
    the 2000-step time limit of the registration.
    """

    metadata = {"render_modes": ["human", "rgb_array", "depth_array"], "render_fps": 100}

    def __init__(self, preset: str = "paper", render_mode: str | None = None, width: int = 640, height: int = 480,
                 camera: str = "side", **kwargs):
        self.config = task_config(preset, **kwargs)
        self.sim = Sim(self.config, num_envs=1, num_threads=1)
        # a varied world (rand_* ranges, kicks), drawn again at every reset; episodes of the registered length
        self.randomiser = Randomiser(self.sim, EPISODE_STEPS) if self.config.randomised else None
        self.model = self.sim.model
        self.data = mujoco.MjData(self.model)
        self.frame_skip = self.config.frame_skip
        self.init_qpos = self.model.key_qpos[self.model.key("stand").id].copy()
        self.init_qvel = np.zeros(self.model.nv)
        # the velocity address of each actuated joint, in actuator (= action) order
        self._actuated_qvel = np.array([self.model.joint(self.model.actuator(int(a)).name).dofadr[0]
                                        for a in self.sim.actuated])
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / self.dt))}
        n = self.sim.n_act
        self.action_space = spaces.Box(-1.0, 1.0, (n,), np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, (self.sim.obs_dim,), np.float64)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode={render_mode!r} is not one of {self.metadata['render_modes']}")
        from exocrutch.glbackend import has_display

        if not has_display():  # the modes this machine serves: a headless check_env skips the viewer window, and
            # render_mode="human" still fails at its first frame, in one line saying what to use instead
            self.metadata = {**self.metadata, "render_modes": [m for m in self.metadata["render_modes"] if m != "human"]}
        if camera not in ("side", "front"):
            raise ValueError(f"camera={camera!r} is not one of 'side', 'front'")
        self.render_mode = render_mode
        self._render_args = (width, height, camera)
        self.viewer = None
        self._last_sync = 0.0

    @property
    def dt(self) -> float:
        return float(self.sim.dt)

    @property
    def observation_layout(self):
        return observation_layout(self.sim.n_act, self.sim.has_clock, self.sim.joints, self.sim.observe_user,
                                  self.config.commanded)

    # ------------------------------------------------------------------ the MuJoCo state
    def set_state(self, qpos, qvel) -> None:
        """Set the joint positions ``qpos`` (``model.nq``) and velocities ``qvel`` (``model.nv``); the next step
        starts from them. Time, controls, the last motor torques and the reference gait's phase stay as they
        were."""
        qpos, qvel = np.asarray(qpos, np.float64), np.asarray(qvel, np.float64)
        if qpos.shape != (self.model.nq,) or qvel.shape != (self.model.nv,):
            raise ValueError(f"set_state: qpos has shape {qpos.shape} and qvel {qvel.shape}; expected "
                             f"({self.model.nq},) and ({self.model.nv},)")
        self.sim.set_qpos_qvel(0, qpos, qvel)
        self._sync_data()

    def state_vector(self) -> np.ndarray:
        return np.concatenate([self.data.qpos.flat, self.data.qvel.flat])

    def _sync_data(self) -> None:
        mujoco.mj_setState(self.model, self.data, self.sim.state[0], STATE_SPEC)
        self.data.ctrl[:] = self.sim.ctrl[0]
        mujoco.mj_forward(self.model, self.data)

    def _motor_info(self) -> dict:
        return {"actuator_torque": self.sim.torque[0].copy(),
                "joint_velocity": self.sim.qvel()[0, self._actuated_qvel].copy()}

    # ------------------------------------------------------------------ Gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.sim.reset_state(0, self.np_random)
        if self.randomiser is not None:
            self.randomiser.reset(0, self.np_random)
        self.sim.ctrl[0] = 0.0
        self._sync_data()
        quantities = self.sim.quantities()
        if self.render_mode == "human":
            self.render()
        return self._observation(), {**{k: float(v[0]) for k, v in quantities.items()}, **self._motor_info()}

    def step(self, action):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action has shape {a.shape}; expected {self.action_space.shape}")
        unstable = self.sim.step(a[None]) if self.randomiser is None else self.randomiser.step(a[None])
        terms, quantities, healthy = self.sim.step_outcome(a[None])
        if unstable[0]:
            terms = {k: np.zeros(1) for k in terms}
        self._sync_data()
        reward = float(sum(v[0] for v in terms.values()))
        terminated = bool(unstable[0] or (self.config.terminate_when_unhealthy and not healthy[0]))
        if self.render_mode == "human":
            self.render()
        info = {**_info(terms, quantities, 0, unstable[0]), **self._motor_info()}
        return self._observation(), reward, terminated, False, info

    def _observation(self) -> np.ndarray:
        obs = self.sim.observation()
        return (obs if self.randomiser is None else self.randomiser.observe(obs))[0]

    def render(self):
        """The frame of ``render_mode`` (None for ``"human"``, which updates the viewer window instead)."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; make the env with render_mode='rgb_array', "
                            "'depth_array' or 'human'")
            return None
        from exocrutch.render import offscreen, open_viewer

        width, height, camera = self._render_args
        if self.render_mode == "human":
            if self.viewer is None:
                # the scene alone, as Gymnasium's viewer; Tab / Shift+Tab show MuJoCo's panels
                keys = getattr(self, "key_callback", None)  # set by `exocrutch play` (a commanded speed)
                self.viewer = open_viewer(self.model, self.data, show_left_ui=False, show_right_ui=False,
                                          **({} if keys is None else {"key_callback": keys}))
                self._show()  # the first frame: the viewer has set up its own camera by then
                self._aim_viewer(camera)
            else:
                self._show()
            return None
        if self.viewer is None:
            self.viewer = offscreen(self.model, self.data, width, height)
        return self.viewer.rgb(camera) if self.render_mode == "rgb_array" else self.viewer.depth(camera)

    def _aim_viewer(self, camera: str) -> None:
        """The viewer's camera follows the pelvis from the side (or the front), as the named camera does; the
        mouse still turns and zooms it."""
        with self.viewer.lock():
            cam = self.viewer.cam
            cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
            cam.trackbodyid = self.model.body("Pelvis").id
            cam.distance, cam.elevation = 3.5, -10.0
            cam.azimuth = 90.0 if camera == "side" else 180.0

    def _show(self) -> None:
        """Hand ``data`` to the viewer window and wait out the rest of ``dt`` (real time)."""
        if not self.viewer.is_running():
            return
        self.viewer.sync()
        wait = self.dt - (time.perf_counter() - self._last_sync)
        if wait > 0:
            time.sleep(wait)
        self._last_sync = time.perf_counter()

    def close(self):
        if self.viewer is not None:
            self.viewer.close()
            self.viewer = None
