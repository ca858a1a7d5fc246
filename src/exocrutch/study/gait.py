"""Pictures of the gait: Fig. 5's gait-sequence strip (annotated with time and the loaded supports), an MP4, the
footfall (support) diagram and the hip / knee / ankle angles over the normalised gait cycle, headless."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from exocrutch import EPISODE_STEPS
from exocrutch.envs.command import STAND, START, STOP

from .gaitanalysis import (CLINICAL_NAME, CLINICAL_SIGN, SUPPORT_LABEL, SUPPORT_SHORT, SUPPORTS, GaitAnalysis,
                           GaitCriteria, analyse, cycle_angles, runs, sole_height)
from .evaluate import EVAL_SEED_BASE, EvaluationError, check_run, make_eval_env, rollout
from .plots import pyplot, save_figure
from .startstop import is_commanded, segment

#: colours of the four supports in every gait figure
SUPPORT_COLOR = {"foot_r": "C0", "foot_l": "C2", "crutch_r": "C1", "crutch_l": "C3"}
#: top to bottom in the footfall diagram: the crutches outside the feet, left above right
FOOTFALL_ROWS = ("crutch_l", "foot_l", "foot_r", "crutch_r")


def strip_indices(n_frames: int, count: int, span: int | None) -> list[int]:
    """``count`` evenly spaced indices in the first ``span`` (default all) of ``n_frames`` frames."""
    if n_frames <= 0:
        return []
    last = n_frames - 1 if span is None else min(n_frames - 1, span)
    count = max(1, min(count, last + 1))
    return sorted(set(np.linspace(0, last, count).round().astype(int).tolist()))


def loaded_supports(ga: GaitAnalysis, step: int) -> list[str]:
    """The supports loaded at ``step`` (``gaitanalysis.SUPPORTS`` order)."""
    return [s for s in SUPPORTS if ga.phases[s][step]]


#: a body pixel: red above blue by this much (the skin-coloured segments; sky, floor and crutches are grey-blue)
BODY_RED_EXCESS = 25
#: the margin kept around the body in a strip frame, as a share of the body's height (the crutches, the shadow)
BODY_MARGIN = 0.2


def body_crop(frames: list[np.ndarray]) -> tuple[slice, slice]:
    """Rows and columns of the frames that hold the body in all of them, with :data:`BODY_MARGIN` around it and
    down to the floor: the strip shows the figure, not the sky (the whole frame if no body pixel is found)."""
    stack = np.stack(frames).astype(np.int16)
    mask = ((stack[..., 0] - stack[..., 2]) > BODY_RED_EXCESS).any(axis=0)
    if not mask.any():
        return slice(None), slice(None)
    ys, xs = np.nonzero(mask)
    pad = int(BODY_MARGIN * (ys.max() - ys.min()))
    h, w = mask.shape
    return slice(max(0, ys.min() - pad), h), slice(max(0, xs.min() - pad), min(w, xs.max() + pad + 1))


def plot_strip(frames: list[np.ndarray], times: list[float], loaded: list[list[str]], out: Path,
               title: str = "") -> Path:
    """Frames side by side, cropped to the body (:func:`body_crop`), each titled with its time and, below it, the
    supports loaded at that moment."""
    plt = pyplot()
    rows, cols = body_crop(frames)
    frames = [f[rows, cols] for f in frames]
    n = len(frames)
    h, w = frames[0].shape[:2]
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n * w / h, 5.0), squeeze=False)
    for ax, frame, t, sup in zip(axes[0], frames, times, loaded):
        ax.imshow(frame)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(f"t = {t:.2f} s", fontsize=10)
        ax.set_xlabel(" ".join(SUPPORT_SHORT[s] for s in sup) or "no support", fontsize=10)
    fig.suptitle((title + "\n" if title else "") + "below each frame: the loaded supports (RF/LF right/left foot, "
                 "RC/LC right/left crutch tip)", fontsize=9)
    fig.tight_layout()
    return save_figure(plt, fig, out)


def footfall_window(tr, ga: GaitAnalysis, cycles: int = 3, fallback_s: float = 5.0) -> tuple[int, int]:
    """Steps [a, b) of the footfall diagram: ``cycles`` right-foot gait cycles from its second touchdown (the
    first step from standing left out), or the first ``fallback_s`` seconds where the feet do not cycle. An
    episode that starts from standing and is told to stop (a commanded schedule): all of it, start to stop."""
    mode = np.asarray(tr.extra["command_mode"]) if is_commanded(tr) else np.zeros(0)
    if mode.size and mode[0] in (STAND, START) and (mode == STOP).any():  # a walk command at 0 starts at once
        return 0, tr.steps
    td = ga.touchdowns["foot_r"]
    if len(td) >= cycles + 2:
        return int(td[1]), int(td[1 + cycles])
    return 0, min(tr.steps, int(round(fallback_s / tr.dt)))


def plot_footfall(tr, ga: GaitAnalysis, out: Path, title: str = "") -> Path:
    """The support diagram: when each of the four supports is loaded (bars) over a few gait cycles, and below it
    the height of each support's lowest point above the floor."""
    plt = pyplot()
    verdict = ga  # the episode's (for a commanded one, its walking part's)
    if is_commanded(tr):  # the analysis holds the walking part only; the diagram shows the steps of all of it
        ga = analyse(segment(tr, 0, tr.steps), ga.criteria)
    a, b = footfall_window(tr, ga)
    t = np.arange(tr.steps) * tr.dt + tr.dt
    fig, (ax, ax_h) = plt.subplots(2, 1, figsize=(9.5, 5.6), sharex=True, gridspec_kw={"height_ratios": [1.1, 1]})
    for row, s in enumerate(FOOTFALL_ROWS):
        starts, lengths, values = runs(ga.phases[s][a:b])
        bars = [(t[a + i] - 0.5 * tr.dt, n * tr.dt) for i, n, v in zip(starts, lengths, values) if v]
        ax.broken_barh(bars, (row - 0.35, 0.7), color=SUPPORT_COLOR[s])
        ax_h.plot(t[a:b], 100.0 * sole_height(tr, s)[a:b], color=SUPPORT_COLOR[s], lw=1.2,
                  label=SUPPORT_LABEL[s])
    ax.set_yticks(range(len(FOOTFALL_ROWS)), [SUPPORT_LABEL[s] for s in FOOTFALL_ROWS])
    ax.set_ylim(-0.6, len(FOOTFALL_ROWS) - 0.4)
    ax.invert_yaxis()
    ax.grid(axis="x", alpha=0.3)
    c = ga.criteria
    ax.set_title((title + "\n" if title else "") + f"loaded (bars): load above {100 * c.touchdown_bw:g} % body "
                 f"weight, until below {100 * c.liftoff_bw:g} %; pattern: {verdict.pattern}; crutch gait: "
                 f"{'yes' if verdict.crutch_gait else 'no'}" + (" (while walking)" if verdict is not ga else ""),
                 fontsize=9)
    ax_h.axhline(0.0, color="0.3", lw=0.8)
    ax_h.axhline(100.0 * c.max_crutch_lift, color="0.4", ls=":", lw=1.0, label="highest crutch tip allowed")
    ax_h.axhline(c.min_swing_clearance_cm, color="0.4", ls="--", lw=0.8, label="least swing clearance")
    ax_h.set_ylabel("lowest point above\nthe floor (cm)")
    ax_h.set_xlabel("time (s)")
    ax_h.grid(alpha=0.3)
    ax_h.legend(fontsize=8, ncol=3, loc="upper left")
    fig.tight_layout()
    return save_figure(plt, fig, out)


def plot_gait_cycle(tr, ga: GaitAnalysis, out: Path, title: str = "") -> Path:
    """Hip flexion, knee flexion and ankle dorsiflexion over the normalised gait cycle of each leg, mean ± std
    over its cycles, with the mean toe-off."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(11.5, 4.0), sharex=True)
    curves = {side: cycle_angles(tr, ga, side) for side in "rl"}
    for ax, joint in zip(axes, CLINICAL_SIGN):
        for side, colour in (("r", "C0"), ("l", "C2")):
            cv = curves[side]
            if not cv["cycles"]:
                continue
            m, s = cv[joint]
            name = "right" if side == "r" else "left"
            ax.plot(cv["cycle"], m, color=colour, lw=1.5, label=f"{name} leg, mean of {cv['cycles']} cycles")
            ax.fill_between(cv["cycle"], m - s, m + s, color=colour, alpha=0.2, lw=0, label=f"{name}: ± std")
            if np.isfinite(cv["toe_off"]):
                ax.axvline(cv["toe_off"], color=colour, ls="--", lw=0.8, label=f"{name}: mean toe-off")
        ax.set_title(CLINICAL_NAME[joint], fontsize=10)
        ax.set_xlabel("gait cycle (% from touchdown to touchdown)")
        ax.set_ylabel("angle (deg)")
        ax.set_xlim(0, 100)
        ax.grid(alpha=0.3)
    if any(curves[s]["cycles"] for s in "rl"):
        handles, labels = axes[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="lower center", ncol=6, fontsize=8, frameon=False)
    else:
        for ax in axes:
            ax.set_yticks([])
            ax.text(0.5, 0.5, "no complete gait cycle:\nthe feet do not lift off\nand land again",
                    transform=ax.transAxes, ha="center", va="center", fontsize=10, color="0.3")
    fig.suptitle((title + ": " if title else "") + "joint angles over the gait cycle (flexion / dorsiflexion "
                 "positive)", fontsize=10)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    return save_figure(plt, fig, out)


def gait_figures(tr, ga: GaitAnalysis, out_dir: Path, title: str = "") -> dict[str, Path]:
    """``footfall.png`` and ``gait_cycle.png`` of one analysed episode in ``out_dir``."""
    out_dir = Path(out_dir)
    return {"footfall": plot_footfall(tr, ga, out_dir / "footfall.png", title),
            "gait_cycle": plot_gait_cycle(tr, ga, out_dir / "gait_cycle.png", title)}


def analyse_run(run_dir: str | Path, out_dir: str | Path | None = None, seed: int = EVAL_SEED_BASE,
                steps: int = EPISODE_STEPS, criteria: GaitCriteria | None = None) -> dict[str, Path]:
    """Roll out the deterministic policy of ``run_dir`` (no rendering) for one evaluation episode and write its
    :func:`gait_figures` into ``out_dir`` (default the run)."""
    run_dir = check_run(run_dir)
    policy = _load_policy(run_dir)
    env = make_eval_env(run_dir, steps)
    try:
        tr, _ = rollout(policy, env, seed, steps)
    finally:
        env.close()
    ga = analyse(tr, criteria)
    return gait_figures(tr, ga, Path(out_dir) if out_dir is not None else run_dir, _title(run_dir, seed))


def render_run(run_dir: str | Path, out_dir: str | Path | None = None, seed: int = EVAL_SEED_BASE,
               seconds: float = 20.0, strip_frames: int = 8, strip_seconds: float = 2.0,
               strip_start: float = 0.0, camera: str = "side", width: int = 480, height: int = 480,
               fps: int = 25, video: bool = True, progress: bool = True,
               criteria: GaitCriteria | None = None) -> dict[str, Any]:
    """Roll out the deterministic policy of ``run_dir`` (evaluation seed ``seed``) for ``seconds`` and write
    ``gait_strip.png`` (``strip_frames`` frames over ``strip_seconds`` from ``strip_start``, annotated),
    ``episode.mp4`` (``fps`` frames per second of simulated time) and the episode's :func:`gait_figures` into
    ``out_dir`` (default the run)."""
    run_dir = check_run(run_dir)
    policy = _load_policy(run_dir)
    out = Path(out_dir) if out_dir is not None else run_dir
    out.mkdir(parents=True, exist_ok=True)
    probe = make_eval_env(run_dir, 10)
    dt = float(probe.unwrapped.sim.dt)
    probe.close()
    steps = max(1, int(round(seconds / dt)))
    every = max(1, int(round(1.0 / (fps * dt))))  # one frame per `every` control steps
    env = make_eval_env(run_dir, steps, render_mode="rgb_array", width=width, height=height, camera=camera)
    try:
        policy_it = _Progress(policy, steps, progress)
        tr, frames = rollout(policy_it, env, seed, steps, frame_every=every)
        policy_it.close()
    finally:
        env.close()
    if not frames:
        raise EvaluationError(f"{run_dir}: rendering produced no frame")
    ga = analyse(tr, criteria)
    first = min(int(round(strip_start / (every * dt))), len(frames) - 1)
    idx = [first + i for i in strip_indices(len(frames) - first, strip_frames,
                                            int(round(strip_seconds / (every * dt))))]
    rows = [max(0, min(tr.steps - 1, k * every - 1)) for k in idx]  # frame k shows the state after step k·every
    paths = {"strip": plot_strip([frames[k] for k in idx], [k * every * dt for k in idx],
                                 [loaded_supports(ga, r) for r in rows], out / "gait_strip.png",
                                 _title(run_dir, seed)),
             **gait_figures(tr, ga, out, _title(run_dir, seed))}
    if video:
        paths["video"] = out / "episode.mp4"
        write_video(paths["video"], frames, fps)
    return {**paths, "frames": len(frames), "steps": tr.steps}


def write_video(path: Path, frames: list[np.ndarray], fps: int) -> Path:
    """H.264 MP4 through imageio-ffmpeg (yuv420p: plays everywhere)."""
    import imageio.v2 as iio2

    with iio2.get_writer(path, format="FFMPEG", mode="I", fps=fps, codec="libx264", quality=7,
                         pixelformat="yuv420p", macro_block_size=2) as w:
        for f in frames:
            w.append_data(np.asarray(f, np.uint8))
    return Path(path)


def _title(run_dir: Path, seed: int) -> str:
    return f"{Path(run_dir).name}, evaluation episode seed {seed}"


def _load_policy(run_dir: Path):
    from exocrutch.ppo import load_policy

    try:
        return load_policy(run_dir / "policy.pt")
    except Exception as e:  # noqa: BLE001
        raise EvaluationError(f"{run_dir}: {e}") from None


class _Progress:
    """Wraps a policy to tick a tqdm bar once per action."""

    def __init__(self, policy, total: int, enabled: bool):
        self.policy = policy
        self.bar = None
        if enabled:
            from tqdm.auto import tqdm
            self.bar = tqdm(total=total, desc="render", unit="step", leave=False)

    def act(self, obs, deterministic: bool = True):
        if self.bar is not None:
            self.bar.update(1)
        return self.policy.act(obs, deterministic=deterministic)

    def close(self):
        if self.bar is not None:
            self.bar.close()
