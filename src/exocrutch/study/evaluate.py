"""Evaluation of trained policies: the paper's Table V metrics (§III) and a few more.

The metrics are pure functions of a recorded trajectory (:class:`Trajectory`, a bundle of per-step arrays),
so they can be checked by hand; :func:`rollout` records a trajectory from a policy and an environment, and
:func:`evaluate_run` does the whole thing for a run folder and writes ``evaluation.json`` and
``evaluation.csv`` there.

Table V as §III defines it, per 2000-step episode (``T`` = number of recorded steps):

* mean crutch reaction cost = ``1/T Σ_t 4·10⁴ (max(d_r,0)² + max(d_l,0)²)`` -- eq. 15 with the §III squares
  and the *fixed* test weight 4·10⁴, whatever weight the policy was trained with;
* mean absolute percentage error of the forward CoM velocity = ``100/T Σ_t |v_t − 0.25| / 0.25``;
* the same for the root orientation (trunk forward lean) against its target 0.35 rad;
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

#: §III: the crutch cost of every agent is computed with this weight
METRIC_WEIGHT = 4.0e4
DESIRED_VELOCITY = 0.25  # m/s, eq. 6
ORIENTATION_TARGET = 0.35  # rad, eq. 9
EPISODE_STEPS = 2000  # the registration's time limit; §III sums over 2000 time steps
EVAL_SEED_BASE = 10_000  # evaluation episode i is reset with seed EVAL_SEED_BASE + i
#: a foot strike: the vertical spring force of a foot rises through this fraction of body weight ...
STRIKE_THRESHOLD_BW = 0.10
#: ... after having fallen below ``STRIKE_REARM`` times that threshold (hysteresis against chatter)
STRIKE_REARM = 0.5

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
    forward position at reset; ``terminated`` says the episode ended early (fall or unstable physics)."""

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
    desired_velocity: float = DESIRED_VELOCITY
    orientation_target: float = ORIENTATION_TARGET
    extra: dict = field(default_factory=dict)

    ARRAYS = ("x_velocity", "x_position", "y_position", "trunk_pitch", "crutch_displacement_r",
              "crutch_displacement_l", "crutch_force_r", "crutch_force_l", "foot_force_r", "foot_force_l",
              "torque", "joint_velocity")

    def __post_init__(self):
        for k in self.ARRAYS:
            setattr(self, k, np.asarray(getattr(self, k), dtype=np.float64))
        T = len(self.x_velocity)
        for k in self.ARRAYS:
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

    def save_npz(self, path: Path) -> None:
        np.savez_compressed(path, **{k: getattr(self, k) for k in self.ARRAYS},
                            meta=json.dumps({"dt": self.dt, "body_weight": self.body_weight, "x0": self.x0,
                                             "terminated": self.terminated, "seed": self.seed}))


# =============================================================================================
# Table V (§III)
# =============================================================================================
def crutch_cost(d_right, d_left, weight: float = METRIC_WEIGHT) -> float:
    """Mean over steps of ``weight·(max(d_r,0)² + max(d_l,0)²)``; d = crutch-tip spring compression [m]
    (an extended spring -- tip in the air -- is no force and counts as 0)."""
    dr = np.maximum(np.asarray(d_right, np.float64), 0.0)
    dl = np.maximum(np.asarray(d_left, np.float64), 0.0)
    return _mean(weight * (dr ** 2 + dl ** 2))


def crutch_contact_rate(d_right, d_left, threshold: float = 0.003) -> float:
    """Share of steps with at least one crutch spring compressed by ``threshold`` (eq. 17 satisfied)."""
    d_r, d_l = np.asarray(d_right, float), np.asarray(d_left, float)
    return float(np.mean((d_r >= threshold) | (d_l >= threshold))) if d_r.size else float("nan")


def mape(values, target: float) -> float:
    """Mean absolute percentage error ``100·mean(|x − target|)/|target|``."""
    return _mean(np.abs(np.asarray(values, np.float64) - target)) * 100.0 / abs(target)


def velocity_mape(x_velocity, target: float = DESIRED_VELOCITY) -> float:
    return mape(x_velocity, target)


def orientation_mape(trunk_pitch, target: float = ORIENTATION_TARGET) -> float:
    return mape(trunk_pitch, target)


def lateral_displacement(y_position) -> float:
    """Mean absolute lateral displacement ``mean(|p_y|)`` [m]."""
    return _mean(np.abs(np.asarray(y_position, np.float64)))


# =============================================================================================
# beyond the paper
# =============================================================================================
def foot_strikes(force, threshold: float, rearm: float = STRIKE_REARM) -> np.ndarray:
    """Indices of foot strikes: steps where ``force`` rises to ``>= threshold`` from below, after it had
    been below ``rearm·threshold`` (so a foot that is loaded at the start, or a force that chatters around
    the threshold, counts once per contact)."""
    f = np.asarray(force, np.float64)
    low = rearm * threshold
    armed = False
    out = []
    for i, v in enumerate(f):
        if v < low:
            armed = True
        elif v >= threshold and armed:
            out.append(i)
            armed = False
    return np.asarray(out, dtype=np.int64)


def gait_metrics(foot_force_r, foot_force_l, dt: float, distance: float, threshold: float) -> dict:
    """Cadence (steps/min, both feet) and step length (distance walked / number of strikes) [m]."""
    sr = foot_strikes(foot_force_r, threshold)
    sl = foot_strikes(foot_force_l, threshold)
    n = len(sr) + len(sl)
    duration = len(np.asarray(foot_force_r)) * dt
    return {"strikes": int(n), "strikes_r": int(len(sr)), "strikes_l": int(len(sl)),
            "cadence": 60.0 * n / duration if duration > 0 else float("nan"),
            "step_length": distance / n if n > 0 else float("nan")}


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


def episode_metrics(tr: Trajectory, weight: float = METRIC_WEIGHT,
                    strike_threshold: float | None = None) -> dict[str, float]:
    """All metrics of one episode. ``strike_threshold`` [N] defaults to STRIKE_THRESHOLD_BW of body weight."""
    bw = tr.body_weight
    crutch = tr.crutch_force_r + tr.crutch_force_l
    feet = tr.foot_force_r + tr.foot_force_l
    distance = float(tr.x_position[-1] - tr.x0) if tr.steps else 0.0
    thr = STRIKE_THRESHOLD_BW * bw if strike_threshold is None else strike_threshold
    m = {
        # Table V
        "crutch_cost": crutch_cost(tr.crutch_displacement_r, tr.crutch_displacement_l, weight),
        "velocity_mape": velocity_mape(tr.x_velocity, tr.desired_velocity),
        "orientation_mape": orientation_mape(tr.trunk_pitch, tr.orientation_target),
        "lateral_displacement": lateral_displacement(tr.y_position),
        # loads
        "crutch_force_mean": _mean(crutch),
        "crutch_force_peak": _max(crutch),
        "crutch_force_mean_bw": 100.0 * _mean(crutch) / bw,
        "crutch_force_peak_bw": 100.0 * _max(crutch) / bw,
        "crutch_force_mean_r": _mean(tr.crutch_force_r),
        "crutch_force_mean_l": _mean(tr.crutch_force_l),
        "foot_force_mean": _mean(feet),
        "foot_force_peak": _max(feet),
        "foot_force_mean_bw": 100.0 * _mean(feet) / bw,
        "crutch_contact_rate": crutch_contact_rate(tr.crutch_displacement_r, tr.crutch_displacement_l),
        # locomotion
        "steps": float(tr.steps),
        "duration": tr.duration,
        "fell": float(bool(tr.terminated)),
        "distance": distance,
        "mean_velocity": _mean(tr.x_velocity),
        "mechanical_work": mechanical_work(tr.torque, tr.joint_velocity, tr.dt),
        "cost_of_transport": cost_of_transport(tr.torque, tr.joint_velocity, tr.dt, bw, distance),
    }
    g = gait_metrics(tr.foot_force_r, tr.foot_force_l, tr.dt, distance, thr)
    m.update({k: float(v) for k, v in g.items()})
    if "reward" in tr.extra:  # the return under the run's own (training) reward
        m["episode_return"] = float(np.sum(tr.extra["reward"]))
    return m


def aggregate(per_episode: Sequence[dict[str, float]]) -> dict[str, float]:
    """Mean of every metric over episodes (each episode weighs the same; NaNs skipped); ``fell`` becomes
    ``fall_rate``."""
    if not per_episode:
        return {}
    out = {}
    for k in per_episode[0]:
        vals = np.array([e[k] for e in per_episode], np.float64)
        out["fall_rate" if k == "fell" else k] = _nanmean(vals)
    out["episodes"] = float(len(per_episode))
    return out


def _mean(x) -> float:
    x = np.asarray(x, np.float64)
    return float(x.mean()) if x.size else float("nan")


def _max(x) -> float:
    x = np.asarray(x, np.float64)
    return float(x.max()) if x.size else float("nan")


def _nanmean(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else float("nan")


# =============================================================================================
# recording
# =============================================================================================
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
    tau, omega, rew, rew_crutch = [], [], [], []
    terminated = False
    for t in range(max_steps):
        action = policy.act(np.asarray(obs), deterministic=deterministic)
        obs, _r, term, trunc, info = env.step(action)
        for k in keys:
            rec[k].append(info[k])
        rew.append(float(_r))
        rew_crutch.append(float(info.get("reward_crutch_reaction_force", np.nan)))
        tau.append(info["actuator_torque"])
        omega.append(info["joint_velocity"])
        if frame_every and (t + 1) % frame_every == 0:
            frames.append(env.render())
        if term:
            terminated = True
            break
        if trunc:
            break
    cfg = base.config
    tr = Trajectory(dt=float(sim.dt), body_weight=float(sim.body_weight), **{k: np.asarray(v) for k, v in rec.items()},
                    torque=np.asarray(tau).reshape(-1, sim.n_act), joint_velocity=np.asarray(omega).reshape(-1, sim.n_act),
                    x0=float(info0.get("x_position", 0.0)), terminated=terminated, seed=int(seed),
                    desired_velocity=float(cfg.desired_velocity), orientation_target=float(cfg.orientation_target),
                    extra={"reward": np.asarray(rew), "reward_crutch_reaction_force": np.asarray(rew_crutch)})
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
    kwargs = dict(cfg.get("env_kwargs") or {})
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


def eval_seeds(episodes: int, seeds: Iterable[int] | None = None) -> list[int]:
    return [int(s) for s in seeds] if seeds else [EVAL_SEED_BASE + i for i in range(episodes)]


def evaluate_run(run_dir: str | Path, episodes: int = 5, seeds: Iterable[int] | None = None,
                 max_steps: int = EPISODE_STEPS, weight: float = METRIC_WEIGHT, write: bool = True,
                 progress: bool = True, save_trajectories: bool = False) -> dict[str, Any]:
    """Evaluate ``run_dir/policy.pt`` deterministically (mean action, frozen observation normalisation) over
    ``episodes`` episodes with fixed reset seeds; write ``evaluation.json`` and ``evaluation.csv``."""
    from exocrutch.ppo import load_policy

    run_dir = check_run(run_dir)
    try:
        policy = load_policy(run_dir / "policy.pt")
    except Exception as e:  # noqa: BLE001 - CheckpointError and friends: one line
        raise EvaluationError(f"{run_dir}: {e}") from None
    env = make_eval_env(run_dir, max_steps)
    seed_list = eval_seeds(episodes, seeds)
    per_ep = []
    try:
        it = seed_list
        if progress:
            from tqdm.auto import tqdm
            it = tqdm(seed_list, desc=f"evaluate {run_dir.name}", unit="ep", leave=False)
        for i, s in enumerate(it):
            tr, _ = rollout(policy, env, s, max_steps)
            m = episode_metrics(tr, weight)
            m["seed"] = float(s)
            per_ep.append(m)
            if save_trajectories:
                tr.save_npz(run_dir / f"eval_traj_{i}.npz")
        env_cfg = env.unwrapped.config.to_dict()
    finally:
        env.close()
    summary = aggregate([{k: v for k, v in e.items() if k != "seed"} for e in per_ep])
    result = {"run": str(run_dir), "metric_weight": weight, "max_steps": max_steps, "seeds": seed_list,
              "deterministic": True, "env_config": _jsonable(env_cfg),
              "trained_w_crutch_reaction_force": (env_cfg.get("scales") or {}).get("crutch_reaction_force"),
              "policy_iteration": policy.meta.get("iteration"), "metrics": summary, "episodes": per_ep}
    if write:
        (run_dir / "evaluation.json").write_text(json.dumps(_jsonable(result), indent=2))
        with (run_dir / "evaluation.csv").open("w", newline="") as f:
            cols = ["episode"] + list(per_ep[0].keys())
            w = csv.DictWriter(f, fieldnames=cols)
            w.writeheader()
            for i, e in enumerate(per_ep):
                w.writerow({"episode": i, **e})
            w.writerow({"episode": "mean", **{k: summary.get("fall_rate" if k == "fell" else k, "")
                                              for k in per_ep[0] if k != "seed"}})
    return result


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
