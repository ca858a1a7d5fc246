"""A commanded walking speed, gait initiation from quiet standing and termination to it (issue 31, docs/command.md).

With ``EnvConfig.command_speeds`` or ``command_schedule`` set, each copy of a :class:`~exocrutch.envs.core.Sim` has a
command (its speed [m/s]; 0 is "stop") and a reference gait that follows it, in one of four modes:

* ``STAND``: quiet standing, every support at its mean place (the reference's standing solution);
* ``START``: gait initiation (``reference.build_transient(kind="start")``), one cycle from standing to the cycle's
  phase 0: right crutch, left foot, left crutch, right foot, the pelvis accelerating to the cruising speed;
* ``WALK``: the cycle, its tables interpolated between the speeds they were solved at
  (``command_reference_speeds``), step length from ``step_length_at`` and the phase rate ``v / (2 L(v))``; a new
  speed is followed at ``command_acceleration``;
* ``STOP``: termination, from the cycle's phase 0 to standing with the feet side by side and both crutches planted;
  with ``command_closing_step`` its last swing, the right foot's, lands beside the left foot where it stands
  (``Commander.closing_weight``).

A "stop" command is taken at the end of the current cycle; a walk command in ``STAND`` starts at once. The speed the
reference asks at a step (``desired_velocity``: the ramp of a transient, the cruising speed, 0 standing) is the
target of eq. 6 and of the evaluation's velocity MAPE.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from exocrutch import EPISODE_STEPS
from exocrutch.envs.reference import SUPPORTS, SWING_SHARE, SWING_START, in_stance, pelvis_advance, swing_lift

STAND, START, WALK, STOP = 0, 1, 2, 3
MODE_NAMES = ("stand", "start", "walk", "stop")
#: s of quiet standing simulated once to find the loaded standing state the standing episodes begin in
SETTLE_S = 1.0


def step_length_at(cfg, speed: float) -> float:
    """Step length [m] at ``speed``: ``cfg.step_length·(speed / cfg.desired_velocity)^β``, capped at
    ``cfg.step_length_max`` (Grieve 1968, Kuo 2001: β = 0.42; docs/command.md)."""
    return min(cfg.step_length * (speed / cfg.desired_velocity) ** cfg.step_length_exponent, cfg.step_length_max)


def speed_config(cfg, speed: float):
    """``cfg`` as a fixed-speed config at ``speed``: its step length from :func:`step_length_at`."""
    return dataclasses.replace(cfg, desired_velocity=float(speed), step_length=step_length_at(cfg, speed),
                               command_speeds=None, command_schedule=None)


def draw_schedule(cfg, rng: np.random.Generator, horizon_s: float) -> tuple[list[tuple[float, float]], bool]:
    """One episode's command from ``rng``: ([(t, speed), ...], begins standing). A first speed, then with
    ``command_change_interval`` a change every drawn interval, a stop with ``command_stop_share``."""
    if cfg.command_schedule is not None:
        return list(cfg.command_schedule), True
    standing = bool(rng.uniform() < cfg.command_stand_share)
    schedule = [(0.0, float(rng.uniform(*cfg.command_speeds)))]
    if cfg.command_change_interval is not None:
        t = float(rng.uniform(*cfg.command_change_interval))
        while t < horizon_s:
            stop = schedule[-1][1] > 0 and rng.uniform() < cfg.command_stop_share
            schedule.append((t, 0.0 if stop else float(rng.uniform(*cfg.command_speeds))))
            t += float(rng.uniform(*cfg.command_change_interval))
    return schedule, standing


class Commander:
    """Each copy's command, mode and reference speed; the reference quantities the simulator needs from them."""

    def __init__(self, sim):
        from exocrutch.envs.core import reference_gait

        self.sim, cfg = sim, sim.cfg
        self.grid = np.array(cfg.command_reference_speeds)
        configs = [speed_config(cfg, v) for v in self.grid]
        self.tables = {"walk": [reference_gait(c) for c in configs]}
        self.closing = None  # reference.ClosingStep with command_closing_step (the stops need the transients)
        # the transients only where an episode can begin standing or stop (each costs an IK solve per speed)
        if cfg.command_schedule is not None or cfg.command_stand_share > 0 or cfg.command_stop_share > 0:
            for kind in ("start", "stop"):
                self.tables[kind] = [reference_gait(c, kind) for c in configs]
            stand = self.tables["start"][0]
            self.stand_joints, self.stand_points = stand.joints[0], stand.points[0]
            if cfg.command_closing_step:  # the standing pose's, the same at every speed
                self.closing = reference_gait(configs[0], "close")
        else:
            self.stand_joints, self.stand_points = self.tables["walk"][0].joints[0], self.tables["walk"][0].points[0]
        self.periods = np.array([t.period for t in self.tables["walk"]])
        n = sim.n
        self.mode = np.full(n, WALK)
        self.command = np.zeros(n)  # what is asked [m/s]; 0: stop
        self.speed = np.full(n, self.grid[0])  # the reference's cruising speed
        self.elapsed = np.zeros(n, dtype=int)
        self.closing_offset = np.zeros(n)  # m: the right foot's place in the closing step, from its standing place
        self._times = [np.zeros(1)] * n  # each copy's schedule: control steps and speeds
        self._speeds = [np.zeros(1)] * n
        self._stand_state = None

    # ------------------------------------------------------------------ tables
    def period(self, speed) -> np.ndarray:
        """s per cycle at ``speed``: 2·L(v)/v, L interpolated as the tables are."""
        return np.interp(speed, self.grid, self.periods)

    def _blend(self, kind: str, what: str, phase, speed) -> np.ndarray:
        """``what`` ("joints_at", "points_at") of the ``kind`` tables at ``phase``, linear in speed between the two
        solved speeds around each copy's ``speed``."""
        tables, phase, speed = self.tables[kind], np.asarray(phase, float), np.asarray(speed, float)
        if len(tables) == 1:
            return getattr(tables[0], what)(phase)
        k = np.clip(np.searchsorted(self.grid, speed, side="right") - 1, 0, len(self.grid) - 2)
        w = np.clip((speed - self.grid[k]) / (self.grid[k + 1] - self.grid[k]), 0.0, 1.0)
        out = None
        for j in np.unique(k):
            sel = k == j
            a, b = getattr(tables[j], what)(phase[sel]), getattr(tables[j + 1], what)(phase[sel])
            ww = w[sel].reshape((-1,) + (1,) * (a.ndim - 1))
            out = np.empty((len(phase),) + a.shape[1:]) if out is None else out
            out[sel] = (1 - ww) * a + ww * b
        return out

    def reference(self, what: str, phase) -> np.ndarray:
        """Every copy's reference ``what`` ("joints_at" or "points_at") at ``phase`` in its mode."""
        phase = np.asarray(phase, float)
        stand = self.stand_joints if what == "joints_at" else self.stand_points
        out = np.broadcast_to(stand, (self.sim.n,) + stand.shape).copy()
        for mode, kind in ((START, "start"), (WALK, "walk"), (STOP, "stop")):
            sel = self.mode == mode
            if sel.any():
                out[sel] = self._blend(kind, what, phase[sel], self.speed[sel])
        if self.closing is not None:
            joints, points = self.closing.at(self.closing_weight(phase) * self.closing_offset)
            out += joints if what == "joints_at" else points
        return out

    def closing_weight(self, phase) -> np.ndarray:
        """How much of the closing step each copy's reference has at ``phase``: rising over the right foot's
        swing in ``STOP`` (minimum jerk, as the swing), whole in ``STAND``, falling over its swing in ``START``
        (which carries the foot back to the cycle's place), none walking."""
        tau = np.clip((np.asarray(phase, float) - SWING_START["foot_r"]) / SWING_SHARE, 0.0, 1.0)
        rise = tau ** 3 * (10 - 15 * tau + 6 * tau ** 2)
        return np.select([self.mode == STOP, self.mode == STAND, self.mode == START], [rise, 1.0, 1.0 - rise], 0.0)

    def rate(self) -> np.ndarray:
        """Cycles per control step of each copy's reference (0 standing)."""
        return np.where(self.mode == STAND, 0.0, self.sim.dt / self.period(self.speed))

    def stance(self, phase) -> np.ndarray:
        """(N, 4) the supports the reference has on the ground (all of them standing)."""
        return in_stance(phase) | (self.mode == STAND)[:, None]

    def lift(self, phase) -> np.ndarray:
        return swing_lift(phase) * (self.mode != STAND)[:, None]

    def desired_velocity(self) -> np.ndarray:
        """The forward speed the reference asks at this step [m/s] (eq. 6's target)."""
        phase = self.sim.phase
        share = np.select([self.mode == START, self.mode == STOP, self.mode == WALK],
                          [pelvis_advance(phase, "start")[1], pelvis_advance(phase, "stop")[1], np.ones_like(phase)],
                          0.0)
        return share * self.speed

    def quantities(self) -> dict:
        """``info``'s command quantities: the command [m/s] and the reference's mode (``MODE_NAMES`` index)."""
        return {"command": self.command.copy(), "command_mode": self.mode.astype(np.float64)}

    def observation(self) -> np.ndarray:
        """(N, 2): the command [m/s] and the speed the reference asks now [m/s]."""
        return np.stack([self.command, self.desired_velocity()], axis=1)

    # ------------------------------------------------------------------ reset / step
    def reset(self, i: int, s: np.ndarray, rng: np.random.Generator) -> None:
        """Draw copy ``i``'s command (``draw_schedule``) and overwrite state ``s`` with standing or walking."""
        sim, cfg = self.sim, self.sim.cfg
        schedule, standing = draw_schedule(cfg, rng, EPISODE_STEPS * sim.dt)
        self._times[i] = np.array([int(round(t / sim.dt)) for t, _ in schedule])
        self._speeds[i] = np.array([v for _, v in schedule])
        self.elapsed[i] = 0
        self.closing_offset[i] = 0.0
        self.command[i] = self._command_at(i)
        c = cfg.reset_noise_scale
        if standing:
            self.mode[i], sim.phase[i] = STAND, 0.0
            self.speed[i] = np.clip(self.command[i] or self.grid[0], self.grid[0], self.grid[-1])
            s[:] = self.stand_state()
            s[sim.q0 + sim.idx.joint_qpos] += rng.uniform(-c, c, len(sim.idx.joint_qpos))  # angles only: quiet
            return
        self.mode[i], self.speed[i] = WALK, self.command[i]
        sim.phase[i] = rng.uniform() if cfg.reference_state_init else 0.0
        k = int(np.clip(np.searchsorted(self.grid, self.speed[i]), 0, len(self.grid) - 1))
        ref = self.tables["walk"][k]  # the root's height and orientation are the same at every speed
        q = self._blend("walk", "joints_at", sim.phase[i:i + 1], self.speed[i:i + 1])[0]
        dq = (self._blend("walk", "joints_at", sim.phase[i:i + 1] + 1e-3, self.speed[i:i + 1])[0] - q) / (
            1e-3 * self.period(self.speed[i]))
        s[sim.q0 + sim.idx.joint_qpos] = q + rng.uniform(-c, c, q.shape[0])
        s[sim.v0 + sim.idx.joint_qvel] = dq + rng.uniform(-c, c, q.shape[0])
        s[sim.q0 + 2], s[sim.q0 + 3:sim.q0 + 7] = ref.root_height_at(sim.phase[i])[0], ref.root_quat
        surge = self._blend("walk", "surge_at", sim.phase[i:i + 1] + np.array([0.0, 1e-3]), self.speed[[i, i]])
        s[sim.v0] = self.speed[i] + (surge[1] - surge[0]) / (1e-3 * self.period(self.speed[i]))  # even_com's surge
        y, vy = ref.pelvis_lateral(sim.phase[i])
        s[sim.q0 + 1], s[sim.v0 + 1] = y, vy * ref.period / self.period(self.speed[i])

    def set_command(self, i: int, speed: float) -> None:
        """Copy ``i``'s command is ``speed`` [m/s] (0: stop; else within ``command_reference_speeds``) from its
        current step on, its schedule dropped (the live viewer's keys, ``study.play``)."""
        lo, hi = self.grid[0], self.grid[-1]
        if not (speed == 0 or lo <= speed <= hi):
            raise ValueError(f"speed {speed!r} m/s is not 0 or in [{lo:g}, {hi:g}] m/s")
        self._times[i], self._speeds[i] = np.array([self.elapsed[i]]), np.array([float(speed)])
        self.command[i] = float(speed)

    def _command_at(self, i: int) -> float:
        """Copy ``i``'s command at its current step: the last schedule entry at or before it (0 before the first)."""
        k = np.searchsorted(self._times[i], self.elapsed[i], side="right") - 1
        return float(self._speeds[i][k]) if k >= 0 else 0.0

    def advance(self) -> None:
        """One control step: the phase moves at the mode's rate, modes change at the ends of transients and cycles,
        then the command of the new step applies."""
        sim = self.sim
        if self.closing is not None:  # the last swing aims beside the left foot as it stands (frozen standing)
            aiming = (self.mode == STOP) & (sim.phase >= SWING_START["foot_r"])
            left = SUPPORTS.index("foot_l")
            self.closing_offset = np.where(
                aiming, sim.support_places[:, left, 0] - self.stand_points[left, 0], self.closing_offset)
        phase = sim.phase + self.rate()
        done = phase >= 1.0
        stop_now = done & (self.mode == WALK) & (self.command == 0)
        self.mode[done & (self.mode == START)] = WALK
        self.mode[done & (self.mode == STOP)] = STAND
        self.mode[stop_now] = STOP
        phase = np.where(self.mode == STAND, 0.0, phase % 1.0)
        self.elapsed += 1
        self.command = np.array([self._command_at(i) for i in range(sim.n)])
        go = (self.mode == STAND) & (self.command > 0)
        self.mode[go] = START
        self.speed[go] = np.clip(self.command[go], self.grid[0], self.grid[-1])
        walking = (self.mode == WALK) & (self.command > 0)  # the cruising speed follows the command
        most = sim.cfg.command_acceleration * sim.dt
        step = np.clip(self.command - self.speed, -most, most)
        self.speed = np.where(walking, self.speed + step, self.speed)
        sim.phase = phase

    # ------------------------------------------------------------------ quiet standing
    def stand_state(self) -> np.ndarray:
        """The standing state the standing episodes begin in: the reference's standing pose held by the PD motors
        for ``SETTLE_S`` on a copy of the model, velocities then set to zero (so every support carries its load)."""
        if self._stand_state is None:
            self._stand_state = _settled_standing(self.sim, self.stand_joints, self.tables["start"][0])
        return self._stand_state.copy()


def _settled_standing(sim, joints: np.ndarray, ref) -> np.ndarray:
    import mujoco

    from exocrutch.envs.core import STATE_SPEC

    m = sim.model
    d = mujoco.MjData(m)
    mujoco.mj_setState(m, d, sim._key_state, STATE_SPEC)
    d.qpos[sim.idx.joint_qpos] = joints
    d.qpos[2], d.qpos[3:7] = ref.root_height, ref.root_quat
    d.qvel[:] = 0.0
    targets = joints[sim._ref_cols]
    for _ in range(int(round(SETTLE_S / m.opt.timestep))):
        d.ctrl[sim.actuated] = targets
        mujoco.mj_step(m, d)
    d.qvel[:] = 0.0
    d.time = 0.0
    state = np.zeros(sim.nstate)
    mujoco.mj_getState(m, d, state, STATE_SPEC)
    return state
