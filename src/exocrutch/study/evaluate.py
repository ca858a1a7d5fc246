"""Evaluation of trained policies: the paper's Table V metrics (§III), a gait analysis and a few more.

The metrics are pure functions of a recorded trajectory (:class:`Trajectory`, a bundle of per-step arrays),
so they can be checked by hand; :func:`rollout` records a trajectory from a policy and an environment, and
:func:`evaluate_run` does the whole thing for a run folder and writes ``evaluation.json`` and
``evaluation.csv`` there. The gait analysis (is it a crutch gait or a skate?) is
:mod:`exocrutch.study.gaitanalysis`.

Table V as §III defines it, per episode of the registration's ``EPISODE_STEPS`` (``T`` = recorded steps), with the
run's own targets (its ``EnvConfig``):

* mean crutch reaction cost = ``1/T Σ_t w (max(d_r,0)² + max(d_l,0)²)`` -- eq. 15 (``r_crutch_reaction_force``)
  with the §III squares and the *fixed* test weight ``w = EVALUATION_CRUTCH_WEIGHT`` (4·10⁴), whatever weight the
  policy was trained with;
* mean absolute percentage error of the forward CoM velocity = ``100/T Σ_t |v_t − v_des| / v_des``;
* the same for the root orientation (trunk forward lean) against its target;
* mean absolute lateral displacement = ``1/T Σ_t |p_y,t|`` [m].
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from exocrutch import EPISODE_STEPS, EVALUATION_CRUTCH_WEIGHT
from exocrutch.envs.config import NOMINAL_WORLD, EnvConfig
from exocrutch.envs.rewards import r_crutch_reaction_force

from .gaitanalysis import GaitCriteria, analyse, mean_or_nan, summarise

EVAL_SEED_BASE = 10_000  # evaluation episode i is reset with seed EVAL_SEED_BASE + i

#: Table V columns, in the paper's order (key, heading)
TABLE_V = (("crutch_cost", "Mean crutch reaction cost"),
           ("velocity_mape", "Mean absolute percentage error for linear velocity (%)"),
           ("orientation_mape", "Mean absolute percentage error for root orientation (%)"),
           ("lateral_displacement", "Mean absolute displacement (m)"))


class EvaluationError(ValueError):
    """A run folder that cannot be evaluated (one-line message)."""


# =============================================================================================
# recorded trajectory
# =============================================================================================
@dataclass
class Trajectory:
    """One episode, one row per control step (after the step).

    ``torque`` and ``joint_velocity`` are ``(T, n_act)`` in the same actuator order; ``x0`` is the root's
    forward position at reset; ``terminated`` says the episode ended early (fall or unstable physics).
    For the gait analysis (optional, recorded by :func:`rollout`): ``contact_position`` ``(T, 10, 3)``, the world
    position of each contact sphere's lowest point [m], and ``contact_load`` ``(T, 10)``, its spring's load
    ``k·max(d, 0)`` [N], both in ``model.SPRINGS`` order; ``joint_angle`` ``(T, 10)`` [rad], ``model.JOINTS`` order.
    ``x_position`` is the root's, i.e. the pelvis'."""

    dt: float
    body_weight: float  # N (m g)
    x_velocity: np.ndarray
    x_position: np.ndarray
    y_position: np.ndarray
    trunk_pitch: np.ndarray
    crutch_displacement_r: np.ndarray
    crutch_displacement_l: np.ndarray
    crutch_force_r: np.ndarray
    crutch_force_l: np.ndarray
    foot_force_r: np.ndarray
    foot_force_l: np.ndarray
    torque: np.ndarray
    joint_velocity: np.ndarray
    x0: float = 0.0
    terminated: bool = False
    seed: int | None = None
    desired_velocity: float = EnvConfig.desired_velocity
    orientation_target: float = EnvConfig.orientation_target
    contact_position: np.ndarray | None = None
    contact_load: np.ndarray | None = None
    joint_angle: np.ndarray | None = None
    extra: dict = field(default_factory=dict)

    ARRAYS = ("x_velocity", "x_position", "y_position", "trunk_pitch", "crutch_displacement_r",
              "crutch_displacement_l", "crutch_force_r", "crutch_force_l", "foot_force_r", "foot_force_l",
              "torque", "joint_velocity")
    GAIT_ARRAYS = ("contact_position", "contact_load", "joint_angle")

    def __post_init__(self):
        present = [k for k in self.GAIT_ARRAYS if getattr(self, k) is not None]
        for k in self.ARRAYS + tuple(present):
            setattr(self, k, np.asarray(getattr(self, k), dtype=np.float64))
        T = len(self.x_velocity)
        for k in self.ARRAYS + tuple(present):
            if len(getattr(self, k)) != T:
                raise ValueError(f"trajectory array {k} has {len(getattr(self, k))} rows, x_velocity has {T}")
        if self.torque.ndim == 1:
            self.torque = self.torque[:, None]
        if self.joint_velocity.ndim == 1:
            self.joint_velocity = self.joint_velocity[:, None]

    @property
    def steps(self) -> int:
        return len(self.x_velocity)

    @property
    def duration(self) -> float:
        return self.steps * self.dt

    META = ("dt", "body_weight", "x0", "terminated", "seed", "desired_velocity", "orientation_target")

    def save_npz(self, path: Path) -> None:
        arrays = {k: getattr(self, k) for k in self.ARRAYS + self.GAIT_ARRAYS if getattr(self, k) is not None}
        np.savez_compressed(path, **arrays, meta=json.dumps({k: getattr(self, k) for k in self.META}))

    @classmethod
    def load_npz(cls, path: Path) -> "Trajectory":
        with np.load(path) as z:
            meta = json.loads(str(z["meta"]))
            return cls(**{k: z[k] for k in z.files if k != "meta"}, **meta)


# =============================================================================================
# Table V (§III)
# =============================================================================================
def crutch_cost(d_right, d_left, weight: float = EVALUATION_CRUTCH_WEIGHT) -> float:
    """Mean over steps of ``weight·(max(d_r,0)² + max(d_l,0)²)``: eq. 15 (the env's ``r_crutch_reaction_force``)
    with §III's squares, negated; d = crutch-tip spring compression [m] (an extended spring -- tip in the air --
    is no force and counts as 0)."""
    cost = -r_crutch_reaction_force(np.asarray(d_right, np.float64), np.asarray(d_left, np.float64), exponent=2)
    return mean_or_nan(weight * cost)


def crutch_contact_rate(d_right, d_left, threshold: float = EnvConfig.crutch_contact_threshold) -> float:
    """Share of steps with at least one crutch spring compressed by ``threshold`` (eq. 17 satisfied)."""
    d_r, d_l = np.asarray(d_right, float), np.asarray(d_left, float)
    return float(np.mean((d_r >= threshold) | (d_l >= threshold))) if d_r.size else float("nan")


def mape(values, target: float) -> float:
    """Mean absolute percentage error ``100·mean(|x − target|)/|target|``."""
    return mean_or_nan(np.abs(np.asarray(values, np.float64) - target)) * 100.0 / abs(target)


def velocity_mape(x_velocity, target, mode=None) -> float:
    """Table V's velocity error against the run's ``desired_velocity`` (eq. 6); with a commanded speed
    (docs/command.md) ``target`` is the speed asked at each step and ``mode`` the reference's mode per step: only
    the steps of steady walking count (``WALK``; standing, and the start and stop, whose asked speed passes
    through 0, are the gait analysis' initiation and termination)."""
    if np.ndim(target) == 0:
        return mape(x_velocity, target)
    from exocrutch.envs.command import WALK

    t, v = np.asarray(target, np.float64), np.asarray(x_velocity, np.float64)
    asked = (t > 0) if mode is None else (t > 0) & (np.asarray(mode) == WALK)
    return mean_or_nan(np.abs(v[asked] - t[asked]) / t[asked]) * 100.0


def orientation_mape(trunk_pitch, target: float) -> float:
    """Table V's orientation error against the run's ``orientation_target`` (eq. 9)."""
    return mape(trunk_pitch, target)


def lateral_displacement(y_position) -> float:
    """Mean absolute lateral displacement ``mean(|p_y|)`` [m]."""
    return mean_or_nan(np.abs(np.asarray(y_position, np.float64)))


# =============================================================================================
# beyond the paper
# =============================================================================================
def mechanical_work(torque, joint_velocity, dt: float) -> float:
    """Σ_t Σ_j |τ_j ω_j| dt [J]: positive and negative motor work both cost."""
    p = np.abs(np.asarray(torque, np.float64) * np.asarray(joint_velocity, np.float64))
    return float(p.sum() * dt)


def cost_of_transport(torque, joint_velocity, dt: float, body_weight: float, distance: float) -> float:
    """Mechanical cost of transport ``Σ|τ·ω|·dt / (m g · distance)`` (dimensionless); NaN when the model did
    not move forward."""
    if not distance > 1e-6:
        return float("nan")
    return mechanical_work(torque, joint_velocity, dt) / (body_weight * distance)


def episode_metrics(tr: Trajectory, weight: float = EVALUATION_CRUTCH_WEIGHT) -> dict[str, float]:
    """Table V, loads, locomotion and energy of one episode (the gait analysis: :func:`gaitanalysis.analyse`)."""
    bw = tr.body_weight
    crutch = tr.crutch_force_r + tr.crutch_force_l
    feet = tr.foot_force_r + tr.foot_force_l
    distance = float(tr.x_position[-1] - tr.x0) if tr.steps else 0.0
    m = {
        # Table V
        "crutch_cost": crutch_cost(tr.crutch_displacement_r, tr.crutch_displacement_l, weight),
        "velocity_mape": velocity_mape(tr.x_velocity, tr.extra.get("desired_velocity", tr.desired_velocity),
                                       tr.extra.get("command_mode")),
        "orientation_mape": orientation_mape(tr.trunk_pitch, tr.orientation_target),
        "lateral_displacement": lateral_displacement(tr.y_position),
        # loads
        "crutch_force_mean": mean_or_nan(crutch),
        "crutch_force_peak": _max(crutch),
        "crutch_force_mean_bw": 100.0 * mean_or_nan(crutch) / bw,
        "crutch_force_peak_bw": 100.0 * _max(crutch) / bw,
        "crutch_force_mean_r": mean_or_nan(tr.crutch_force_r),
        "crutch_force_mean_l": mean_or_nan(tr.crutch_force_l),
        "foot_force_mean": mean_or_nan(feet),
        "foot_force_peak": _max(feet),
        "foot_force_mean_bw": 100.0 * mean_or_nan(feet) / bw,
        "crutch_contact_rate": crutch_contact_rate(tr.crutch_displacement_r, tr.crutch_displacement_l),
        # locomotion
        "steps": float(tr.steps),
        "duration": tr.duration,
        "fell": float(bool(tr.terminated)),
        "distance": distance,
        "mean_velocity": mean_or_nan(tr.x_velocity),
        "mechanical_work": mechanical_work(tr.torque, tr.joint_velocity, tr.dt),
        "cost_of_transport": cost_of_transport(tr.torque, tr.joint_velocity, tr.dt, bw, distance),
    }
    if "reward" in tr.extra:  # the return under the run's own (training) reward
        m["episode_return"] = float(np.sum(tr.extra["reward"]))
    for k, v in tr.extra.items():  # each weighted term's share of that return (eq. 18: they sum to it)
        if k.startswith("reward_"):
            m["return_" + k[len("reward_"):]] = float(np.sum(v))
    return m


def aggregate(per_episode: Sequence[dict[str, Any]]) -> dict[str, float]:
    """Mean of every numeric metric over episodes (each episode weighs the same; NaNs skipped); ``fell`` becomes
    ``fall_rate``, a flag ``k`` (true/false) the share ``k_rate``; text and lists are left out."""
    if not per_episode:
        return {}
    out = {}
    for k, v0 in per_episode[0].items():
        if not isinstance(v0, (int, float)):
            continue
        vals = np.array([e[k] for e in per_episode], np.float64)
        name = "fall_rate" if k == "fell" else (f"{k}_rate" if isinstance(v0, bool) else k)
        out[name] = _nanmean(vals)
    out["episodes"] = float(len(per_episode))
    return out


def _max(x) -> float:
    x = np.asarray(x, np.float64)
    return float(x.max()) if x.size else float("nan")


def _nanmean(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else float("nan")


# =============================================================================================
# recording
# =============================================================================================
class ContactKinematics:
    """What the gait analysis needs from one simulator state, read through an MjData of its own
    (``mj_setState`` + ``mj_kinematics``): each contact sphere's lowest point in the world [m] and its spring's load
    ``k·max(d, 0)`` [N] (``model.SPRINGS`` order), and the ten joint angles [rad] (``model.JOINTS`` order)."""

    def __init__(self, model):
        import mujoco

        from exocrutch.model import Indices, spring_forces
        from exocrutch.envs.core import STATE_SPEC

        self.model, self.data, self.spec = model, mujoco.MjData(model), STATE_SPEC
        self.idx = Indices.of(model)
        self.radius = model.geom_size[self.idx.spring_geoms, 0]
        self._spring_forces = spring_forces

    def read(self, state: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        import mujoco

        mujoco.mj_setState(self.model, self.data, state, self.spec)
        mujoco.mj_kinematics(self.model, self.data)
        lowest = self.data.geom_xpos[self.idx.spring_geoms].copy()
        lowest[:, 2] -= self.radius
        load = np.maximum(self._spring_forces(self.model, self.data, self.idx), 0.0)
        return lowest, load, self.data.qpos[self.idx.joint_qpos].copy()


#: ``info`` keys of a commanded speed that ``rollout`` keeps in ``Trajectory.extra`` (only with a command)
COMMAND_KEYS = ("desired_velocity", "command", "command_mode")


def rollout(policy, env, seed: int, max_steps: int = EPISODE_STEPS, frame_every: int = 0,
            deterministic: bool = True) -> tuple[Trajectory, list[np.ndarray]]:
    """Run one episode of ``policy`` (``.act(obs, deterministic)``) in ``env`` (an ExoCrutch env, possibly
    wrapped) from ``env.reset(seed=seed)`` for at most ``max_steps`` steps. With ``frame_every`` > 0 the
    env's ``render()`` is called after every ``frame_every``-th step (and at reset); returns
    (trajectory, frames)."""
    base = env.unwrapped
    sim = base.sim
    obs, info0 = env.reset(seed=int(seed))
    frames = [env.render()] if frame_every else []
    keys = ("x_velocity", "x_position", "y_position", "trunk_pitch", "crutch_displacement_r",
            "crutch_displacement_l", "crutch_force_r", "crutch_force_l", "foot_force_r", "foot_force_l")
    rec: dict[str, list] = {k: [] for k in keys}
    tau, omega, rew = [], [], []
    terms: dict[str, list] = {}
    kinematics, contact = ContactKinematics(sim.model), []
    terminated = False
    for t in range(max_steps):
        action = policy.act(np.asarray(obs), deterministic=deterministic)
        obs, _r, term, trunc, info = env.step(action)
        for k in keys:
            rec[k].append(info[k])
        rew.append(float(_r))
        for k, v in info.items():
            if k.startswith("reward_"):
                terms.setdefault(k, []).append(float(v))
        if "command_mode" in info:  # a commanded speed (docs/command.md): what was asked at each step
            for k in COMMAND_KEYS:
                terms.setdefault(k, []).append(float(info[k]))
        tau.append(info["actuator_torque"])
        omega.append(info["joint_velocity"])
        contact.append(kinematics.read(sim.state[0]))
        if frame_every and (t + 1) % frame_every == 0:
            frames.append(env.render())
        if term:
            terminated = True
            break
        if trunc:
            break
    cfg = base.config
    lowest, load, angle = (np.asarray([c[i] for c in contact]) for i in range(3))
    tr = Trajectory(dt=float(sim.dt), body_weight=float(sim.body_weight), **{k: np.asarray(v) for k, v in rec.items()},
                    torque=np.asarray(tau).reshape(-1, sim.n_act), joint_velocity=np.asarray(omega).reshape(-1, sim.n_act),
                    x0=float(info0.get("x_position", 0.0)), terminated=terminated, seed=int(seed),
                    desired_velocity=float(cfg.desired_velocity), orientation_target=float(cfg.orientation_target),
                    contact_position=lowest.reshape(-1, sim.idx.spring_geoms.size, 3),
                    contact_load=load.reshape(-1, sim.idx.spring_geoms.size),
                    joint_angle=angle.reshape(-1, sim.idx.joint_qpos.size), extra={"reward": np.asarray(rew), **{k: np.asarray(v) for k, v in terms.items()}})
    return tr, frames


# =============================================================================================
# run folders
# =============================================================================================
def load_run_config(run_dir: Path) -> dict[str, Any]:
    import yaml

    p = Path(run_dir) / "config.yaml"
    if not p.is_file():
        raise EvaluationError(f"{run_dir}: no config.yaml (not a training run folder)")
    try:
        return yaml.safe_load(p.read_text()) or {}
    except yaml.YAMLError as e:
        raise EvaluationError(f"{p} is not valid YAML: {str(e).splitlines()[0]}") from None


def check_run(run_dir: Path) -> Path:
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise EvaluationError(f"run folder not found: {run_dir}")
    if not (run_dir / "policy.pt").is_file():
        raise EvaluationError(f"{run_dir}: no policy.pt (training not finished?)")
    return run_dir


def make_eval_env(run_dir: Path, max_steps: int = EPISODE_STEPS, **render_kwargs):
    """The run's own environment (env_id + env_kwargs of its config.yaml), ``max_steps`` time limit."""
    import gymnasium as gym

    import exocrutch  # noqa: F401  (registers ExoCrutch-v0)
    from exocrutch.ppo.config import ConfigError, check_trusted

    cfg = load_run_config(run_dir)
    env_id = cfg.get("env_id", "ExoCrutch-v0")
    try:  # a 'module:Env' id would import code the run folder names
        check_trusted({"env_id": env_id}, Path(run_dir) / "config.yaml", "evaluation opens registered ids only")
    except ConfigError as e:
        raise EvaluationError(str(e)) from None
    # the nominal world: a run trained with randomisation (rand_*, kicks) is evaluated as every other run
    kwargs = dict(cfg.get("env_kwargs") or {})
    if env_id == "ExoCrutch-v0" or set(NOMINAL_WORLD) & set(kwargs):  # its preset may randomise, too
        kwargs.update(NOMINAL_WORLD)
    kwargs.update(render_kwargs)
    try:
        env = gym.make(env_id, max_episode_steps=max_steps, disable_env_checker=True, **kwargs)
    except Exception as e:  # noqa: BLE001 - bad env config: one line
        raise EvaluationError(f"{run_dir}: cannot create env {env_id!r} with {kwargs}: "
                              f"{str(e).splitlines()[0]}") from None
    if not hasattr(env.unwrapped, "sim"):
        env.close()
        raise EvaluationError(f"{run_dir}: env {env_id!r} is not an ExoCrutch environment")
    return env


def command_options(run_dir: Path, speed: float | None = None, schedule=None) -> dict:
    """The env options that evaluate a commanded run (docs/command.md) walking at one ``speed`` from a random
    phase, or on a ``schedule`` ((t, speed), ...) from standing; {} for neither. EvaluationError in one line when the
    run has no command or a speed is outside the speeds it was trained on."""
    from exocrutch.envs.config import EnvConfigError, check_schedule
    from exocrutch.envs.exo_env import task_config

    if speed is None and schedule is None:
        return {}
    try:
        cfg = task_config(**dict(load_run_config(run_dir).get("env_kwargs") or {}))
        if not cfg.commanded:
            raise EvaluationError(f"{run_dir}: a speed or schedule needs a run trained with a commanded speed "
                                  "(preset gait_command)")
        lo, hi = cfg.command_reference_speeds[0], cfg.command_reference_speeds[-1]
        if schedule is not None:
            return {"command_schedule": check_schedule(schedule, lo, hi)}
        if not (math.isfinite(speed) and lo <= speed <= hi):
            raise EvaluationError(f"speed {speed!r} m/s is not allowed: it must be in [{lo:g}, {hi:g}] m/s (the "
                                  "speeds the run was trained on)")
        return {"command_speeds": (float(speed), float(speed)), "command_change_interval": None,
                "command_stand_share": 0.0, "command_stop_share": 0.0, "command_schedule": None}
    except EnvConfigError as e:
        raise EvaluationError(str(e)) from None


def physics_options(run_dir: Path, timestep: float | None) -> dict:
    """The env options that simulate a run at MuJoCo step ``timestep`` [s] with its own control rate
    (``EnvConfig.physics_timestep`` and the ``frame_skip`` that keeps the control step); {} for None.
    EvaluationError in one line when ``timestep`` is not a whole fraction of the run's control step."""
    from exocrutch.envs.config import EnvConfigError
    from exocrutch.envs.core import compiled_model
    from exocrutch.envs.exo_env import task_config

    if timestep is None:
        return {}
    try:
        cfg = task_config(**dict(load_run_config(run_dir).get("env_kwargs") or {}))
        control = compiled_model(cfg).opt.timestep * cfg.frame_skip
    except EnvConfigError as e:
        raise EvaluationError(str(e)) from None
    steps = round(control / timestep) if math.isfinite(timestep) and timestep > 0 else 0
    if steps < 1 or abs(steps * timestep - control) > 1e-9:
        raise EvaluationError(f"physics timestep {timestep!r} s is not allowed: it must divide the run's control "
                              f"step of {control:g} s into whole steps (e.g. {control / 2:g}, {control / 10:g})")
    return {"physics_timestep": float(timestep), "frame_skip": int(steps)}


def eval_seeds(episodes: int, seeds: Iterable[int] | None = None) -> list[int]:
    return [int(s) for s in seeds] if seeds else [EVAL_SEED_BASE + i for i in range(episodes)]


def evaluate_run(run_dir: str | Path, episodes: int = 5, seeds: Iterable[int] | None = None,
                 max_steps: int = EPISODE_STEPS, weight: float = EVALUATION_CRUTCH_WEIGHT, write: bool = True,
                 progress: bool = True, save_trajectories: bool = False,
                 criteria: GaitCriteria | None = None, command: dict | None = None) -> dict[str, Any]:
    """Evaluate ``run_dir/policy.pt`` deterministically (mean action, frozen observation normalisation) over
    ``episodes`` episodes with fixed reset seeds, each with the gait analysis under ``criteria``; write
    ``evaluation.json`` and ``evaluation.csv``. ``command``: env options of a commanded speed
    (:func:`command_options`) for a run trained with one."""
    from exocrutch.ppo import load_policy

    criteria = criteria or GaitCriteria()
    run_dir = check_run(run_dir)
    try:
        policy = load_policy(run_dir / "policy.pt")
    except Exception as e:  # noqa: BLE001 - CheckpointError and friends: one line
        raise EvaluationError(f"{run_dir}: {e}") from None
    env = make_eval_env(run_dir, max_steps, **(command or {}))
    seed_list = eval_seeds(episodes, seeds)
    per_ep = []
    try:
        it = seed_list
        if progress:
            from tqdm.auto import tqdm
            it = tqdm(seed_list, desc=f"evaluate {run_dir.name}", unit="ep", leave=False)
        for i, s in enumerate(it):
            tr, _ = rollout(policy, env, s, max_steps)
            gait = analyse(tr, criteria)
            per_ep.append({**episode_metrics(tr, weight), **gait.metrics, "seed": float(s), **gait.summary()})
            if save_trajectories:
                tr.save_npz(run_dir / f"eval_traj_{i}.npz")
        env_cfg = env.unwrapped.config.to_dict()
    finally:
        env.close()
    summary = aggregate([{k: v for k, v in e.items() if k != "seed"} for e in per_ep])
    result = {"run": str(run_dir), "metric_weight": weight, "max_steps": max_steps, "seeds": seed_list,
              "deterministic": True, "env_config": _jsonable(env_cfg),
              "trained_w_crutch_reaction_force": (env_cfg.get("scales") or {}).get("crutch_reaction_force"),
              "policy_iteration": policy.meta.get("iteration"), "metrics": summary,
              "gait": summarise(per_ep, criteria), "episodes": per_ep}
    if write:
        write_evaluation(run_dir, result)
    return result


#: the stem of the files ``exocrutch evaluate`` writes beside a committed (git-tracked) evaluation.json
LOCAL_STEM = "evaluation.local"


def tracked_by_git(path: Path) -> bool:
    """``path`` is a file git tracks (a committed result: ``exocrutch evaluate`` writes beside it); False outside a
    git work tree or without git."""
    import subprocess

    path = Path(path)
    if not path.is_file():
        return False
    try:
        r = subprocess.run(["git", "ls-files", "--error-unmatch", path.name], cwd=path.parent, capture_output=True,
                           timeout=10)
    except (OSError, subprocess.SubprocessError):
        return False
    return r.returncode == 0


def write_evaluation(run_dir: Path, result: dict[str, Any], stem: str = "evaluation") -> Path:
    """``<stem>.json`` (everything) and ``<stem>.csv`` (one row per episode, then the means); returns the JSON."""
    per_ep, summary = result["episodes"], result["metrics"]
    (run_dir / f"{stem}.json").write_text(json.dumps(_jsonable(result), indent=2))
    with (run_dir / f"{stem}.csv").open("w", newline="") as f:
        cols = ["episode"] + list(per_ep[0].keys())
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        for i, e in enumerate(per_ep):
            w.writerow({"episode": i, **e, "gait_failed": " ".join(e.get("gait_failed", []))})
        w.writerow({"episode": "mean", **{k: summary.get("fall_rate" if k == "fell" else k, "")
                                          for k in per_ep[0] if k != "seed"},
                    "pattern": result["gait"]["pattern"], "crutch_gait": summary.get("crutch_gait_rate", ""),
                    "gait_failed": ""})
    return run_dir / f"{stem}.json"


def read_evaluation(run_dir: Path) -> dict | None:
    p = Path(run_dir) / "evaluation.json"
    if not p.is_file():
        return None
    try:
        return json.loads(p.read_text())
    except json.JSONDecodeError:
        return None


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x
