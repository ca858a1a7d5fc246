"""``exocrutch play RUN``: watch a trained policy walk, with its loads shown (RL Zoo's ``enjoy``).

Live, in MuJoCo's viewer (``render_mode="human"``; needs a display): episodes one after another until
``seconds`` of simulated time have passed or the window is closed; the loads float above the walker as
labels of the viewer's user scene (its text overlay, ``Handle.set_texts``, spin-waits on the render thread and
can hang while the viewer is still starting). Headless, with ``video``: one episode rendered offscreen to an
MP4, the time, loads and CoM speed in the top right corner of every frame. The loads are what the model's
sensors read (``crutch_r_force`` ...), in newtons and in % of body weight.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from .evaluate import EVAL_SEED_BASE, EvaluationError, check_run, make_eval_env

#: (label, sensor) of the loads shown on every frame
LOADS = (("crutch R", "crutch_r_force"), ("crutch L", "crutch_l_force"), ("foot R", "foot_r_force"),
         ("foot L", "foot_l_force"))
CORNER = mujoco.mjtGridPos.mjGRID_TOPRIGHT  # the walker stays in the middle, a little left


def loads_text(data: mujoco.MjData, body_weight: float) -> tuple[str, str]:
    """(labels, values) columns: time, each load [N] and [% BW] (a spring in tension counts as 0), CoM speed."""
    labels, values = ["time"], [f"{data.time:.2f} s"]
    for label, sensor in LOADS:
        force = max(float(data.sensor(sensor).data[0]), 0.0)
        labels.append(label)
        values.append(f"{force:5.0f} N  {100 * force / body_weight:4.0f} % BW")
    labels.append("CoM speed")
    values.append(f"{data.sensor('com_velocity').data[0]:+.2f} m/s")
    return "\n".join(labels), "\n".join(values)


def _load(data: mujoco.MjData, sensor: str, body_weight: float) -> str:
    force = max(float(data.sensor(sensor).data[0]), 0.0)
    return f"{force:.0f} N ({100 * force / body_weight:.0f} % BW)"


def label_loads(scene: mujoco.MjvScene, data: mujoco.MjData, body_weight: float) -> None:
    """Make ``scene``'s geoms two text labels above the walker (starting half a metre behind it, labels run
    forward): the crutch loads and the foot loads."""
    com = data.subtree_com[0]
    lines = [("crutch", "crutch_r_force", "crutch_l_force"), ("foot", "foot_r_force", "foot_l_force")]
    scene.ngeom = 0
    for i, (what, right, left) in enumerate(lines):
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_SPHERE, np.array([0.005, 0.0, 0.0]),
                            np.array([com[0] - 0.5, com[1], 2.0 - 0.12 * i]), np.eye(3).ravel(),
                            np.array([1.0, 1.0, 1.0, 0.0], np.float32))
        geom.label = f"{what} R {_load(data, right, body_weight)}  L {_load(data, left, body_weight)}"
        scene.ngeom += 1


def parse_schedule(text: str) -> tuple[tuple[float, float], ...]:
    """``"0:0.25,8:0"`` → ((0.0, 0.25), (8.0, 0.0)): times [s] from 0 on, increasing, speeds [m/s] finite and >= 0
    (0 is "stop"); EvaluationError in one line otherwise. The run's own range is checked by :func:`run_schedule`."""
    pairs = []
    for item in str(text).split(","):
        t, sep, v = item.partition(":")
        try:
            pair = (float(t), float(v)) if sep else None
        except ValueError:
            pair = None
        if pair is None:
            raise EvaluationError(f"--schedule item {item.strip()!r} is not T:SPEED (seconds:m/s), e.g. 0:0.25,8:0")
        if not (np.isfinite(pair[1]) and pair[1] >= 0):
            raise EvaluationError(f"--schedule speed {v.strip()!r} is not allowed: a speed is a finite number >= 0 "
                                  "m/s (0 = stop)")
        pairs.append(pair)
    return tuple(pairs)


def run_schedule(run_dir: Path, text: str | None):
    """The command schedule ``text`` for ``run_dir``'s environment, checked against the speeds it was trained on
    (its ``command_reference_speeds``); None without ``text``. EvaluationError in one line if the run has no
    commanded speed or a speed is out of its range."""
    from exocrutch.envs.config import EnvConfigError, check_schedule
    from exocrutch.envs.exo_env import task_config

    from .evaluate import load_run_config

    if text is None:
        return None
    schedule = parse_schedule(text)
    kwargs = dict(load_run_config(run_dir).get("env_kwargs") or {})
    try:
        cfg = task_config(**kwargs)
        if not cfg.commanded:
            raise EvaluationError(f"--schedule needs a run trained with a commanded speed (preset gait_command); "
                                  f"{run_dir} has none")
        grid = cfg.command_reference_speeds
        return check_schedule(schedule, grid[0], grid[-1])
    except EnvConfigError as e:
        raise EvaluationError(str(e).replace("command_schedule", "--schedule")) from None


#: the live viewer's keys for a commanded speed (GLFW key codes): faster, slower, walk / stop
KEY_FASTER, KEY_SLOWER, KEY_WALK_STOP = 265, 264, 32  # up arrow, down arrow, space
SPEED_KEY_STEP = 0.05  # m/s per key press


def speed_after_key(key: int, command: float, walking_speed: float, lo: float, hi: float) -> float:
    """The command after ``key``: up/down change it by ``SPEED_KEY_STEP`` within [lo, hi] (from a stop, up walks at
    ``lo``), space stops a walk or walks again at ``walking_speed``; other keys leave it."""
    if key == KEY_WALK_STOP:
        return 0.0 if command > 0 else walking_speed
    if key == KEY_FASTER:
        return float(min(max(command + SPEED_KEY_STEP, lo), hi))
    if key == KEY_SLOWER and command > 0:
        return float(max(command - SPEED_KEY_STEP, lo))
    return command


def _policy(run_dir: Path):
    from exocrutch.ppo import load_policy

    try:
        return load_policy(run_dir / "policy.pt")
    except Exception as e:  # noqa: BLE001 - CheckpointError and friends: one line
        raise EvaluationError(f"{run_dir}: {e}") from None


def play_live(run_dir: str | Path, seconds: float = 20.0, seed: int = EVAL_SEED_BASE,
              schedule: str | None = None) -> dict[str, Any]:
    """Episodes (reset seeds ``seed``, ``seed + 1``, ...) in MuJoCo's viewer, paced to real time, until
    ``seconds`` of simulated time or the window closes; ``schedule`` ("T:SPEED,...") drives a commanded speed
    (docs/command.md). Returns {"steps", "episodes"}."""
    run_dir = check_run(run_dir)
    command = run_schedule(run_dir, schedule)
    policy = _policy(run_dir)
    env = make_eval_env(run_dir, render_mode="human", **({} if command is None else {"command_schedule": command}))
    base = env.unwrapped
    keys: list[int] = []  # pressed in the viewer's thread, applied here between steps
    if base.config.commanded:
        base.key_callback = keys.append
    steps = max(1, int(round(seconds / base.dt)))
    body_weight = float(base.sim.body_weight)
    episodes, t = 0, 0
    try:
        while t < steps:
            obs, _ = env.reset(seed=seed + episodes)  # opens the viewer at the first reset
            episodes += 1
            done = False
            while not done and t < steps and base.viewer.is_running():
                with base.viewer.lock():  # shown at the step's sync
                    label_loads(base.viewer.user_scn, base.data, body_weight)
                while keys:  # up/down: faster/slower, space: walk/stop (docs/command.md)
                    _apply_key(base.sim.commander, keys.pop(0))
                obs, _, term, trunc, _ = env.step(policy.act(np.asarray(obs), deterministic=True))
                done, t = term or trunc, t + 1
            if not base.viewer.is_running():
                break
    finally:
        env.close()
    return {"steps": t, "episodes": episodes}


def play_video(run_dir: str | Path, video: str | Path, seconds: float = 20.0, seed: int = EVAL_SEED_BASE,
               camera: str = "side", width: int = 640, height: int = 480, fps: int = 25,
               schedule: str | None = None) -> dict[str, Any]:
    """One episode rendered offscreen (``fps`` frames per simulated second) with the loads overlaid, written
    as an H.264 MP4 to ``video``; ``schedule`` ("T:SPEED,...") drives a commanded speed (docs/command.md): the
    episode begins standing. Returns {"video", "frames", "steps", "fell"}."""
    from .gait import write_video

    run_dir = check_run(run_dir)
    command = run_schedule(run_dir, schedule)
    policy = _policy(run_dir)
    probe = make_eval_env(run_dir, 10)
    dt = float(probe.unwrapped.dt)
    probe.close()
    steps = max(1, int(round(seconds / dt)))
    every = max(1, int(round(1.0 / (fps * dt))))
    env = make_eval_env(run_dir, steps, render_mode="rgb_array", width=width, height=height, camera=camera,
                        **({} if command is None else {"command_schedule": command}))
    base = env.unwrapped
    body_weight = float(base.sim.body_weight)
    frames, fell, t = [], False, 0
    try:
        obs, _ = env.reset(seed=seed)
        env.render()  # opens the offscreen renderer (base.viewer)
        for t in range(1, steps + 1):
            obs, _, term, trunc, _ = env.step(policy.act(np.asarray(obs), deterministic=True))
            done = term or trunc
            if t % every == 0 or done:
                base.viewer.set_overlay(CORNER, *loads_text(base.data, body_weight))
                frames.append(env.render())
            if done:
                fell = bool(term)
                break
    finally:
        env.close()
    video = Path(video)
    video.parent.mkdir(parents=True, exist_ok=True)
    write_video(video, frames, fps)
    return {"video": video, "frames": len(frames), "steps": t, "fell": fell}


def _apply_key(commander, key: int) -> None:
    grid = commander.grid
    new = speed_after_key(key, float(commander.command[0]), float(commander.speed[0]), grid[0], grid[-1])
    if new != commander.command[0]:
        commander.set_command(0, new)
