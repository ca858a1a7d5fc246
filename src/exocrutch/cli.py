"""The ``exocrutch`` command line.

Every bad input -- a usage error (unknown option, a value of the wrong type, a missing argument) or a value the
command cannot use -- is one line on stderr, ``error: ...``, and exit status 2, before anything is written.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Optional

import typer

from exocrutch import EPISODE_STEPS, EVALUATION_CRUTCH_WEIGHT

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="Learn exoskeleton walking controllers that minimise the force on the crutches.")


@app.callback()
def _root():
    """exocrutch: model, environment, training and the paper's study."""
    from exocrutch.glbackend import RenderError, check_mujoco_gl

    try:  # MuJoCo reads MUJOCO_GL when it is imported and fails on a value it cannot use
        check_mujoco_gl()
    except RenderError as e:
        _fail(str(e))


def _env_presets() -> str:
    """The environment presets (envs.config.PRESETS) for help texts: "paper | tuned | ..."."""
    from exocrutch.glbackend import RenderError, check_mujoco_gl

    try:  # importing MuJoCo with a bad MUJOCO_GL fails: the callback above reports that in one line
        check_mujoco_gl()
    except RenderError:
        return "see exocrutch.envs.config.PRESETS"
    from exocrutch.envs.config import PRESETS

    return " | ".join(PRESETS)


#: the command line's PPO preset: the one that walks (results/gait_frontal); ``--preset paper`` is the paper's
DEFAULT_PRESET = "gait_frontal"


def _fail(msg: str) -> None:
    typer.secho(f"error: {' '.join(str(msg).split())}", err=True, fg=typer.colors.RED)
    raise typer.Exit(2)


def _at_least(**values) -> None:
    """``--name`` must be >= its bound: ``_at_least(episodes=(episodes, 1))``."""
    for name, (value, bound) in values.items():
        if not math.isfinite(value) or value < bound:
            _fail(f"--{name.replace('_', '-')} {value:g} must be " + (f">= {bound:g}" if math.isfinite(value) else
                                                                        f"a finite number >= {bound:g}"))


def _positive(**values) -> None:
    for name, value in values.items():
        if not (math.isfinite(value) and value > 0):
            _fail(f"--{name.replace('_', '-')} {value:g} must be " + ("> 0" if math.isfinite(value) else
                                                                        "a finite number > 0"))


def _suffix(path: Optional[Path], option: str, allowed: tuple[str, ...]) -> None:
    """An output file of one of the ``allowed`` suffixes, not a folder."""
    if path is None:
        return
    if path.is_dir():
        _fail(f"--{option} {path} is a folder; give a file name ({', '.join(allowed)})")
    if path.suffix.lower() not in allowed:
        _fail(f"--{option} {path}: the file name must end in {' or '.join(allowed)}")


@app.command()
def model(
    urdf: Optional[Path] = typer.Option(None, help="subject URDF (default: the paper's subject, bundled)"),
    out: Optional[Path] = typer.Option(None, help="write the compiled model as MJCF XML here"),
    image: Optional[Path] = typer.Option(None, help="render a PNG of the standing model (front and side)"),
    stand_seconds: float = typer.Option(5.0, help="simulate quiet standing this long and report the loads"),
    frontal_plane: bool = typer.Option(False, help="also the frontal-plane joints: hip ab/adduction, ankle "
                                                   "inversion, shoulder abduction (ModelConfig.frontal_plane)"),
    frontal_axes: str = typer.Option("urdf", help="the frontal joints' axes: urdf (the subject's) or level (none "
                                                 "turns a planted foot; ModelConfig.frontal_axes)"),
    height: Optional[float] = typer.Option(None, help="a user's stature [m], 1.40-2.05: the subject scaled segment "
                                                      "by segment (de Leva 1996; docs/users.md); with --mass"),
    mass: Optional[float] = typer.Option(None, help="the user's body mass [kg], 35-150 (BMI 15-45); with --height"),
    sex: Optional[str] = typer.Option(None, help="the user's sex for the segment table: m or f (default m)"),
):
    """Build the human–exoskeleton–crutch model; print its summary and quiet-standing loads."""
    import numpy as np

    from exocrutch.model import SPRINGS, ModelConfig, ModelError, build_spec, stand, summary, total_mass
    from exocrutch.render import RenderError

    _at_least(stand_seconds=(stand_seconds, 0))
    _suffix(out, "out", (".xml",))
    _suffix(image, "image", (".png", ".jpg"))
    if image is not None:
        from exocrutch.glbackend import requested_backend

        try:
            requested_backend()
        except RenderError as e:
            _fail(str(e))
    try:
        cfg = ModelConfig(frontal_plane=frontal_plane, frontal_axes=frontal_axes, height=height, mass=mass, sex=sex)
        cfg = cfg if urdf is None else cfg.replace(urdf=str(urdf))
        spec = build_spec(cfg)
        mdl = spec.compile()
    except ModelError as e:
        _fail(str(e))
    typer.echo(summary(mdl, cfg))
    if stand_seconds > 0:
        data, rec = stand(mdl, stand_seconds)
        k = len(SPRINGS)
        last = rec[-max(1, int(1.0 / mdl.opt.timestep)):]
        forces = last[:, 2:2 + k].mean(0)
        weight = total_mass(mdl) * float(np.linalg.norm(mdl.opt.gravity))
        share = forces[-2:].sum() / weight
        typer.echo(f"quiet standing ({stand_seconds:g} s, PD hold; mean of the last second): springs carry "
                   f"{forces.sum():.1f} N of {weight:.1f} N weight; feet {forces[:-2].sum():.1f} N, crutches "
                   f"{forces[-2:].sum():.1f} N = {100 * share:.1f} % of body weight")
    if image is not None:  # first: rendering is what can still fail, and then nothing is written
        from exocrutch.render import standing_image

        try:
            typer.echo(f"wrote {standing_image(mdl, image)}")
        except RenderError as e:
            _fail(str(e))
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(spec.to_xml())
        typer.echo(f"wrote {out}")


@app.command()
def train(
    preset: str = typer.Option(DEFAULT_PRESET, help="PPO preset (configs/ppo_<name>.yaml: gait_frontal walks; "
                               "paper is the paper's exact setup) or a YAML file"),
    w_crutch: Optional[float] = typer.Option(None, help="w_crutch_reaction_force (Table IV); 0 = baseline "
                                             "(default: the preset's; 4e4 = agent 1)"),
    seed: int = typer.Option(0, help="random seed"),
    run_dir: Optional[Path] = typer.Option(None, help="run folder (default runs/<preset>-w<w>-s<seed>-<time>)"),
    resume: Optional[Path] = typer.Option(None, help="continue this run folder from its last checkpoint (also a "
                                          "finished run, with --set total_iterations=N)"),
    set_: list[str] = typer.Option([], "--set", help="config override key=value (env_kwargs.name=value too)"),
    trust_config: bool = typer.Option(False, "--trust-config", help="let a YAML preset or resumed run name its own "
                                      "vec_env_fn / env_id module (imports and runs that code)"),
):
    """Train a controller with the paper's PPO (Tables II–III)."""
    from exocrutch.ppo import TrainingInterrupted
    from exocrutch.ppo.cli import train_command

    if w_crutch is not None:
        _at_least(w_crutch=(w_crutch, 0))
    if resume is not None and not resume.is_dir():
        _fail(f"--resume {resume}: run folder not found")
    try:
        path = train_command(preset, w_crutch, seed, run_dir, resume, set_, trust_config)
    except _study_errors() as e:
        _fail(str(e))
    except TrainingInterrupted as e:
        typer.secho(str(e), err=True, fg=typer.colors.YELLOW)
        raise typer.Exit(130) from None
    typer.echo(f"policy: {path}")


@app.command()
def export(
    run: Path = typer.Argument(..., help="run folder or policy.pt"),
    onnx: Path = typer.Option(..., help="write the ONNX policy here"),
):
    """Export the deterministic policy, observation normalisation included, to ONNX."""
    from exocrutch.ppo import CheckpointError, ConfigError
    from exocrutch.ppo.cli import export_command

    _suffix(onnx, "onnx", (".onnx",))
    if not (run / "policy.pt" if run.is_dir() else run).is_file():
        _fail(f"{run}: no policy.pt (a run folder with a finished training, or a policy.pt file)")
    try:
        typer.echo(f"wrote {export_command(run, onnx)}")
    except (ConfigError, CheckpointError, FileNotFoundError) as e:
        _fail(str(e))


@app.command()
def convert(
    paths: list[Path] = typer.Argument(..., help="policy.pt / checkpoint files or run folders"),
):
    """Rewrite old pickle-based policy and checkpoint files once in the safe format (tensors + JSON).

    They are read with torch's restricted unpickler: a file holding anything but tensors, arrays and plain data is
    refused and nothing in it runs. Convert only files whose origin you know."""
    from exocrutch.ppo import CheckpointError
    from exocrutch.ppo.cli import convert_command

    try:
        for path, converted in convert_command(paths):
            typer.echo(f"converted {path}" if converted else f"{path}: already in the safe format")
    except CheckpointError as e:
        _fail(str(e))


# ---------------------------------------------------------------------------------------------
# the study (§II-F, §III): sweep, evaluate, table, plot, render, report  (exocrutch.study)
# ---------------------------------------------------------------------------------------------
def _numbers(text: Optional[str], kind=float, what: str = "value") -> Optional[list]:
    """'0,1e4,2e4' -> [0.0, 10000.0, 20000.0]; None stays None; bad text -> one line, exit 2.

    Not Typer's list options: those are repeated flags (--weights 0 --weights 1e4); the comma lists here are the
    documented interface (README, scripts/main.sh, Table IV's grid in one argument)."""
    if text is None:
        return None
    try:
        vals = [kind(float(t)) if kind is int else kind(t) for t in text.replace(" ", "").split(",") if t]
    except (ValueError, OverflowError):  # int('inf') overflows
        _fail(f"--{what}: {text!r} is not a comma-separated list of numbers")
    if kind is int and any(float(t) != int(float(t)) for t in text.split(",") if t.strip()):
        _fail(f"--{what}: {text!r} must be integers")
    if not vals:
        _fail(f"--{what}: empty list")
    if not all(math.isfinite(v) for v in vals):
        _fail(f"--{what}: {text!r} must be finite numbers (not nan or inf)")
    return vals


def _study_errors():
    """The one-line errors of bad input (configs, run and sweep folders, subject files, rendering)."""
    from exocrutch.envs import EnvConfigError
    from exocrutch.model import ModelError
    from exocrutch.ppo import CheckpointError, ConfigError
    from exocrutch.render import RenderError
    from exocrutch.study import EvaluationError, GaitCriteriaError, SweepError

    return (SweepError, EvaluationError, ConfigError, CheckpointError, EnvConfigError, ModelError, RenderError,
            GaitCriteriaError)


@app.command()
def sweep(
    sweep_dir: Path = typer.Argument(..., help="sweep folder (created; re-running continues it)"),
    weights: Optional[str] = typer.Option(None, help="w_crutch_reaction_force values, comma-separated (Table IV; "
                                          "0 = baseline; default: 0,40000; with --preset paper the paper's "
                                          "0,10000,20000,30000,40000)"),
    seeds: Optional[str] = typer.Option(None, help="seeds, the same for every weight (default: 0; with --preset "
                                        "paper 0,1,2,3,4)"),
    preset: str = typer.Option(DEFAULT_PRESET, help="PPO preset (configs/ppo_<name>.yaml: gait_frontal walks and "
                               "asks for select; paper is the paper's exact setup, 25 runs x 8000 iterations) or a "
                               "YAML file"),
    env_preset: Optional[str] = typer.Option(None, help=f"environment preset ({_env_presets()}) -> "
                                             "env_kwargs.preset (default: the PPO preset's)"),
    set_: list[str] = typer.Option([], "--set", help="config override key=value (env_kwargs.name=value too)"),
    small: bool = typer.Option(False, "--small", help="tiny budget (3 iterations x 256 steps) for smoke tests"),
    jobs: Optional[int] = typer.Option(None, help="runs at a time (default: number of CPU cores)"),
    ray: Optional[str] = typer.Option(None, "--ray", help="run as Ray tasks: 'local' (start Ray here), 'auto' or "
                                      "a cluster ADDRESS (the sweep folder must be shared)"),
    trust_config: bool = typer.Option(False, "--trust-config", help="let a YAML preset name its own vec_env_fn / "
                                      "env_id module (imports and runs that code)"),
):
    """Train the Table IV grid: every weight x every seed, one PPO run each, then `select` on each run whose
    preset asks for it (gait_frontal does); resumable. `exocrutch table SWEEP` then makes Table V."""
    from exocrutch.study import SweepSpec, run_sweep
    from exocrutch.study.sweep import default_grid

    if jobs is not None and jobs < 1:
        _fail("--jobs must be >= 1")
    grid_weights, grid_seeds = default_grid(Path(preset).stem if preset.endswith((".yaml", ".yml")) else preset)
    weight_list = list(grid_weights) if weights is None else _numbers(weights, float, "weights")
    seed_list = list(grid_seeds) if seeds is None else _numbers(seeds, int, "seeds")
    try:
        spec = SweepSpec(str(sweep_dir), weight_list, seed_list, preset, env_preset, list(set_), small, trust_config)
        man = run_sweep(spec, jobs=jobs, ray_address=ray, echo=typer.echo)
    except _study_errors() as e:
        _fail(str(e))
    except KeyboardInterrupt as e:  # SweepInterrupted: each run kept its resume point
        typer.secho(str(e) or "stopped; run the same command to continue", err=True, fg=typer.colors.YELLOW)
        raise typer.Exit(130) from None
    if any(r["status"] != "done" for r in man["runs"]):
        raise typer.Exit(1)


@app.command()
def evaluate(
    runs: list[Path] = typer.Argument(..., help="run folder(s) with policy.pt and config.yaml"),
    episodes: int = typer.Option(5, help="evaluation episodes (reset seeds 10000, 10001, ...)"),
    seeds: Optional[str] = typer.Option(None, help="explicit reset seeds instead, comma-separated"),
    steps: int = typer.Option(EPISODE_STEPS, help="steps per episode (the paper: 2000)"),
    weight: float = typer.Option(EVALUATION_CRUTCH_WEIGHT, help="weight of the crutch cost metric (§III: the same for "
                                 "every agent)"),
    gait: list[str] = typer.Option([], "--gait", help="gait criterion NAME=VALUE (exocrutch.study.GaitCriteria, "
                                   "e.g. min_step_length=0.15); repeatable"),
    overwrite: bool = typer.Option(False, "--overwrite", help="replace a committed (git-tracked) evaluation.json "
                                   "instead of writing evaluation.local.json beside it"),
    speed: Optional[float] = typer.Option(None, help="a run trained with a commanded speed (gait_command): walk at "
                                          "this speed [m/s]; writes evaluation_v<SPEED>.json"),
    schedule: Optional[str] = typer.Option(None, help="a commanded run: this schedule T:SPEED,... from standing "
                                           "(0 = stop), e.g. 0:0.25,8:0; writes evaluation_schedule.json"),
    physics_timestep: Optional[float] = typer.Option(None, "--physics-timestep", help="simulate at this MuJoCo "
                                                     "step [s] (default: the run's own, 0.002 in most presets) "
                                                     "with the run's control rate; "
                                                     "writes evaluation[...]_dt<STEP>.json"),
):
    """Table V metrics and the gait analysis of each run (deterministic policy); writes evaluation.json/.csv in
    the run folder, or evaluation.local.json/.csv beside a committed evaluation.json (results/...)."""
    from exocrutch.study import GaitCriteria, evaluate_run
    from exocrutch.study.evaluate import (LOCAL_STEM, check_run, command_options, physics_options, tracked_by_git,
                                          write_evaluation)
    from exocrutch.study.play import parse_schedule

    _at_least(episodes=(episodes, 1), steps=(steps, 1), weight=(weight, 0))
    seed_list = _numbers(seeds, int, "seeds")
    if speed is not None and schedule is not None:
        _fail("--speed and --schedule: give one of them")
    stem = "evaluation" if speed is None and schedule is None else (
        f"evaluation_v{speed:g}" if schedule is None else "evaluation_schedule")
    stem += "" if physics_timestep is None else f"_dt{physics_timestep:g}"
    try:
        criteria = GaitCriteria.from_overrides(gait)
        plan = None if schedule is None else parse_schedule(schedule)
        commands = {}
        for r in runs:
            check_run(r)
            commands[r] = {**command_options(Path(r), speed, plan), **physics_options(Path(r), physics_timestep)}
        for r in runs:
            res = evaluate_run(r, episodes=episodes, seeds=seed_list, max_steps=steps, weight=weight,
                               criteria=criteria, write=False, command=commands[r])
            committed = not overwrite and tracked_by_git(Path(r) / f"{stem}.json")
            written = write_evaluation(Path(r), res, stem.replace("evaluation", LOCAL_STEM, 1) if committed else stem)
            m, g = res["metrics"], res["gait"]
            typer.echo(f"{r}: crutch cost {m['crutch_cost']:.4f}, velocity error {m['velocity_mape']:.2f} %, "
                       f"orientation error {m['orientation_mape']:.2f} %, lateral {m['lateral_displacement']:.3f} m, "
                       f"crutch load {m['crutch_force_mean_bw']:.1f} % BW, fall rate {m['fall_rate']:.2f}, "
                       f"distance {m['distance']:.2f} m  -> {written}"
                       + (" (beside the committed evaluation.json; --overwrite replaces it)" if committed else ""))
            typer.echo(f"  gait: step {m['step_length']:.3f} m, cadence {m['cadence']:.0f} steps/min, clearance "
                       f"{m['swing_clearance_cm']:.2f} cm, slip {m['foot_slip_cm_per_step']:.1f} cm/step, pattern "
                       f"{g['pattern']}; crutch gait: {'yes' if g['crutch_gait'] else 'no'} "
                       f"({g['crutch_gait_episodes']}/{g['episodes']} episodes)"
                       + (f"; failed: {', '.join(g['failed'])}" if g["failed"] else ""))
    except _study_errors() as e:
        _fail(str(e))


@app.command()
def select(
    runs: list[Path] = typer.Argument(..., help="run folder(s) with checkpoints/ and config.yaml"),
    episodes: Optional[int] = typer.Option(None, help="validation episodes per checkpoint (reset seeds 20000, "
                                           "20001, ...; default: the run's validation_episodes, 5 unless its preset says)"),
    seeds: Optional[str] = typer.Option(None, help="explicit validation reset seeds instead, comma-separated"),
    steps: int = typer.Option(EPISODE_STEPS, help="steps per episode"),
    gait: list[str] = typer.Option([], "--gait", help="gait criterion NAME=VALUE; repeatable"),
    rule: Optional[str] = typer.Option(None, help="tie-break among the checkpoints passing the most episodes: "
                                       "latest or steadiest (default: the run's selection_rule, latest unless "
                                       "its preset says)"),
):
    """Gait verdict of every kept checkpoint on validation episodes; the best one becomes policy.pt (then
    run evaluate). Writes gait_checks.csv and selection.json (with the time to gait)."""
    from exocrutch.ppo.config import SELECTION_RULES
    from exocrutch.study import GaitCriteria
    from exocrutch.study.selection import describe, select_policy

    if episodes is not None:
        _at_least(episodes=(episodes, 1))
    _at_least(steps=(steps, 1))
    if rule is not None and rule not in SELECTION_RULES:
        _fail(f"--rule {rule!r} must be one of: {', '.join(SELECTION_RULES)}")
    seed_list = _numbers(seeds, int, "seeds")
    try:
        criteria = GaitCriteria.from_overrides(gait)
        for r in runs:
            if not r.is_dir() or not any((r / "checkpoints").glob("ckpt_*.pt")):
                _fail(f"{r}: not a run folder with checkpoints (checkpoints/ckpt_*.pt)")
        for r in runs:
            sel = select_policy(r, episodes=episodes, seeds=seed_list, max_steps=steps, criteria=criteria, rule=rule)
            typer.echo(describe(r, sel))
    except _study_errors() as e:
        _fail(str(e))


@app.command()
def table(
    sweep_dir: Path = typer.Argument(..., help="sweep folder (or one run folder)"),
    out: Optional[Path] = typer.Option(None, help="folder for table.md / table.csv (default: the sweep folder)"),
    weights: Optional[str] = typer.Option(None, help="only these weights, comma-separated"),
    evaluate_missing: bool = typer.Option(True, "--evaluate/--no-evaluate", help="evaluate runs that lack evaluation.json"),
    episodes: int = typer.Option(5, help="episodes per run when evaluating"),
    steps: int = typer.Option(EPISODE_STEPS, help="steps per episode when evaluating"),
    boot: int = typer.Option(10000, help="bootstrap resamples for the reduction's 95% interval"),
):
    """Table V: one row per weight, mean ± std over seeds, crutch-cost reduction vs the baseline (over all and
    over the crutch-gait policies), and the gait table, one row per policy."""
    from exocrutch.study import make_table

    _at_least(episodes=(episodes, 1), steps=(steps, 1), boot=(boot, 1))
    try:
        md, _, paths = make_table(sweep_dir, out, evaluate_missing, episodes, steps, boot,
                                  weights=_numbers(weights, float, "weights"))
    except _study_errors() as e:
        _fail(str(e))
    typer.echo(md)
    typer.echo("wrote " + ", ".join(map(str, paths)))


@app.command()
def plot(
    sweep_dir: Path = typer.Argument(..., help="sweep folder (or one run folder)"),
    out: Optional[Path] = typer.Option(None, help="folder for the PNGs (default: the sweep folder)"),
    window: int = typer.Option(100, help="moving-average window (§III: 100; min(window, iterations) is used)"),
    weights: Optional[str] = typer.Option(None, help="only these weights, comma-separated"),
):
    """Fig. 4 (smoothed return vs iterations, mean ± std over seeds, per weight) and crutch load vs iterations."""
    from exocrutch.study import make_plots

    _at_least(window=(window, 1))
    try:
        paths = make_plots(sweep_dir, out, window, _numbers(weights, float, "weights"))
    except _study_errors() as e:
        _fail(str(e))
    typer.echo("wrote " + ", ".join(map(str, paths)))


@app.command()
def render(
    run: Path = typer.Argument(..., help="run folder (or a sweep folder with --weight/--seed)"),
    weight: Optional[float] = typer.Option(None, help="with a sweep folder: the run of this weight"),
    seed: Optional[int] = typer.Option(None, help="with a sweep folder: the run of this seed (default: first)"),
    out: Optional[Path] = typer.Option(None, help="output folder (default: the run folder)"),
    episode_seed: int = typer.Option(10000, help="reset seed of the rendered evaluation episode"),
    seconds: float = typer.Option(20.0, help="length of the episode to render (s; 2000 steps = 20 s)"),
    frames: int = typer.Option(8, help="frames in the gait strip"),
    strip_seconds: float = typer.Option(2.0, help="time the strip spans (s)"),
    strip_start: float = typer.Option(0.0, help="time of the strip's first frame (s)"),
    camera: str = typer.Option("side", help="camera: side | front"),
    width: int = typer.Option(480), height: int = typer.Option(480),
    fps: int = typer.Option(25, help="video frames per simulated second"),
    video: bool = typer.Option(True, "--video/--no-video", help="also write episode.mp4"),
):
    """Fig. 5: gait-sequence strip (gait_strip.png), an MP4 (episode.mp4), the footfall diagram (footfall.png) and
    the gait-cycle angles (gait_cycle.png) of an evaluation episode."""
    from exocrutch.study import render_run

    _check_view(camera, width, height, fps, seconds)
    _at_least(frames=(frames, 1), strip_seconds=(strip_seconds, 0), strip_start=(strip_start, 0))
    try:
        res = render_run(_pick_run(run, weight, seed), out, episode_seed, seconds, frames, strip_seconds,
                         strip_start, camera, width, height, fps, video)
    except _study_errors() as e:
        _fail(str(e))
    typer.echo(f"{res['frames']} frames of {res['steps']} steps; wrote {res['strip']}"
               + (f", {res['video']}" if "video" in res else ""))


def _check_view(camera: str, width: int, height: int, fps: int, seconds: float) -> None:
    if camera not in ("side", "front"):
        _fail(f"--camera {camera!r}: allowed side, front")
    _at_least(width=(width, 1), height=(height, 1), fps=(fps, 1))
    _positive(seconds=seconds)


def _pick_run(run: Path, weight: Optional[float], seed: Optional[int]) -> Path:
    """``run`` itself, or from a sweep folder the run of ``weight`` (default: the largest, as Fig. 5) and
    ``seed`` (default: the first)."""
    from exocrutch.study import sweep_runs

    if not ((run / "sweep.json").is_file() or weight is not None or seed is not None):
        return run
    cands = sweep_runs(run, [weight] if weight is not None else None)
    if weight is None:
        weight = max(r["weight"] for r in cands)
        cands = [r for r in cands if r["weight"] == weight]
    if seed is not None:
        cands = [r for r in cands if r["seed"] == seed]
        if not cands:
            _fail(f"{run}: no run with weight {weight:g} and seed {seed}")
    return Path(sorted(cands, key=lambda r: r["seed"])[0]["dir"])


@app.command()
def play(
    run: Path = typer.Argument(..., help="run folder (or a sweep folder: --weight/--seed, default the largest weight)"),
    video: Optional[Path] = typer.Option(None, help="write an MP4 here instead of opening the viewer (headless)"),
    weight: Optional[float] = typer.Option(None, help="with a sweep folder: the run of this weight"),
    seed: Optional[int] = typer.Option(None, help="with a sweep folder: the run of this seed (default: first)"),
    seconds: float = typer.Option(20.0, help="simulated time to play (s)"),
    episode_seed: int = typer.Option(10000, help="reset seed of the (first) episode"),
    camera: str = typer.Option("side", help="video camera: side | front"),
    width: int = typer.Option(640), height: int = typer.Option(480),
    fps: int = typer.Option(25, help="video frames per simulated second"),
    schedule: Optional[str] = typer.Option(None, help="commanded speed T:SPEED,... (s:m/s, 0 = stop) for a run "
                                           "trained with one (gait_command), e.g. 0:0.25,8:0; the episode "
                                           "begins standing"),
):
    """Watch a trained policy walk, its crutch and foot loads shown: live in MuJoCo's viewer (needs a display),
    or headless into an MP4 with --video."""
    from exocrutch.study.play import parse_schedule, play_live, play_video

    _check_view(camera, width, height, fps, seconds)
    _suffix(video, "video", (".mp4",))
    try:
        if schedule is not None:
            parse_schedule(schedule)  # its form before anything runs; the run's range in play_*
        run = _pick_run(run, weight, seed)
        if video is None:
            res = play_live(run, seconds, episode_seed, schedule)
            typer.echo(f"played {res['steps']} steps in {res['episodes']} episode(s)")
        else:
            res = play_video(run, video, seconds, episode_seed, camera, width, height, fps, schedule)
            typer.echo(f"{res['frames']} frames of {res['steps']} steps" + (" (fell)" if res["fell"] else "")
                       + f"; wrote {res['video']}")
    except _study_errors() as e:
        _fail(str(e))


@app.command()
def report(
    sweep_dir: Path = typer.Argument(..., help="sweep folder (or one run folder)"),
    out: Optional[Path] = typer.Option(None, help="HTML file (default: SWEEP/report.html)"),
    evaluate_missing: bool = typer.Option(True, "--evaluate/--no-evaluate", help="evaluate runs that lack evaluation.json"),
    render_strip: bool = typer.Option(True, "--render/--no-render", help="render a gait strip if none exists"),
    episodes: int = typer.Option(5, help="episodes per run when evaluating"),
    steps: int = typer.Option(EPISODE_STEPS, help="steps per episode when evaluating"),
):
    """One self-contained HTML page: Table V, the gait analysis and its pictures, Fig. 4, crutch load, configs."""
    from exocrutch.study import make_report

    _at_least(episodes=(episodes, 1), steps=(steps, 1))
    _suffix(out, "out", (".html",))
    try:
        path = make_report(sweep_dir, out, evaluate_missing, render_strip, episodes, steps)
    except _study_errors() as e:
        _fail(str(e))
    typer.echo(f"wrote {path}")


def _given_value(param, args: list[str]) -> str:
    """``--seed 'abc'``: the option and the value given for it on the command line, if there is one."""
    for opt in getattr(param, "opts", None) or []:
        if not opt.startswith("-"):
            continue
        for i, a in enumerate(args):
            if a == opt and i + 1 < len(args):
                return f"{opt} {args[i + 1]!r}"
            if a.startswith(opt + "="):
                return f"{opt} {a.split('=', 1)[1]!r}"
    return ""


@app.command()
def stress(
    target: Path = typer.Argument(..., help="a run folder (config.yaml, policy.pt) or a sweep folder (sweep.json)"),
    families: Optional[str] = typer.Option(None, help="comma-separated perturbation families (default: all; "
                                           "exocrutch.study.stress.FAMILIES)"),
    magnitudes: Optional[str] = typer.Option(None, help="magnitudes instead of a family's own, e.g. "
                                             "'kick=0.1,0.2;slope=-2,2'"),
    episodes: int = typer.Option(5, help="episodes per condition (reset seeds SEED, SEED+1, ...)"),
    seed: int = typer.Option(30000, help="the first reset seed (evaluation uses 10000, validation 20000)"),
    jobs: int = typer.Option(2, help="processes (1: in this one)"),
    weights: Optional[str] = typer.Option(None, help="a sweep's weights to stress, comma-separated (default all)"),
    quick: bool = typer.Option(False, "--quick", help="two magnitudes per family, four kick directions"),
    out: Optional[Path] = typer.Option(None, help="folder for stress.csv/.md and the pictures (default: the sweep)"),
    pictures: bool = typer.Option(True, help="draw the survival, kick-polar and fall-strip pictures"),
    from_files: bool = typer.Option(False, "--from-files", help="no simulation: the tables and pictures again "
                                    "from the runs' stress.json"),
    overwrite: bool = typer.Option(False, "--overwrite", help="replace committed (git-tracked) stress files instead "
                                   "of writing stress.local.* beside them"),
):
    """What each policy survives: kicks, pushes, another person's mass, friction, slopes, latency, sensor noise,
    motor strength (docs/robustness.md); writes RUN/stress.json and, for a sweep, stress.csv/.md and pictures."""
    from exocrutch.study.stress import StressError, check_families, parse_magnitudes, stress as run_stress

    _at_least(episodes=(episodes, 1), jobs=(jobs, 1))
    try:
        names = [f.strip() for f in families.split(",") if f.strip()] if families else None
        check_families(names or [])
        mags = parse_magnitudes(magnitudes) if magnitudes else None
        res = run_stress(target, names, episodes, seed, jobs, quick, mags, _numbers(weights, float, "weights"),
                         out, pictures=pictures, simulate=not from_files, overwrite=overwrite)
    except (StressError, *_study_errors()) as e:
        _fail(str(e))
    for run, r in res["runs"].items():
        typer.echo(f"{Path(run).name}: {r['line']}")
    typer.echo(f"wall time {res['wall_seconds']:.0f} s" + (f"; tables and pictures in {res['out_dir']}"
                                                          if res["out_dir"] else ""))


@app.command()
def recovery(
    targets: list[Path] = typer.Argument(..., help="run folders (config.yaml, policy.pt) or folders of runs "
                                         "(runs/*/ or */); each one a set, one panel of the picture"),
    speed: float = typer.Option(0.3, help="the kick's speed (m/s)"),
    directions: str = typer.Option("left,right,forward,back", help="comma-separated kick directions (the stress "
                                   "suite's: forward, forward-left, left, ... right, forward-right)"),
    episodes: int = typer.Option(8, help="episodes per policy and direction (reset seeds SEED, SEED+1, ...)"),
    at: float = typer.Option(3.0, help="the kick's time (s after the reset)"),
    seed: int = typer.Option(30000, help="the first reset seed (the stress suite's)"),
    jobs: int = typer.Option(2, help="processes (1: in this one)"),
    out: Optional[Path] = typer.Option(None, help="folder for recovery.md and recovery.png (default: the one "
                                       "target; needed with several)"),
    overwrite: bool = typer.Option(False, "--overwrite", help="replace committed (git-tracked) recovery files "
                                   "instead of writing recovery.local.* beside them"),
):
    """The crutch load while a policy recovers from a kick, beside the same episodes unkicked
    (docs/robustness.md); writes RUN/recovery.json, recovery.md and recovery.png."""
    from exocrutch.study.recovery import RecoveryError, Timing, recovery as run_recovery, summary_lines

    _at_least(episodes=(episodes, 1), jobs=(jobs, 1))
    try:
        dirs = [d.strip() for d in directions.split(",") if d.strip()]
        res = run_recovery(targets, speed, dirs, episodes, Timing(at=at), seed, jobs, out, overwrite)
    except (RecoveryError, *_study_errors()) as e:
        _fail(str(e))
    for line in summary_lines(res["sets"], Timing(at=at)):
        typer.echo(line)
    typer.echo(f"wall time {res['wall_seconds']:.0f} s; wrote " + ", ".join(str(f) for f in res["files"]))


@app.command()
def users(
    runs: Optional[list[Path]] = typer.Argument(None, help="run folder(s) whose policy to evaluate on the users "
                                                          "(none: list the population)"),
    population: str = typer.Option("clinic", help="the named population (exocrutch.population.POPULATIONS)"),
    n: int = typer.Option(20, help="users in the population"),
    seed: int = typer.Option(0, help="the population's seed: the same seed, the same users"),
    held_out: int = typer.Option(5, help="users kept out of training, spread over the statures"),
    split: str = typer.Option("held_out", help="which users to evaluate: all, train or held_out"),
    episodes: int = typer.Option(5, help="evaluation episodes per user (reset seeds 10000, 10001, ...)"),
    steps: int = typer.Option(EPISODE_STEPS, help="steps per episode"),
    subject: bool = typer.Option(True, help="also evaluate each run on its own subject, for reference"),
    observed: str = typer.Option("user", help="whose model the observation's CoM inertia and velocity use: user "
                                              "(a controller configured for the user) or subject (the run's own)"),
    out: Optional[Path] = typer.Option(None, help="folder for users.csv, users.json, users.png (needed with runs)"),
    physics_timestep: Optional[float] = typer.Option(None, "--physics-timestep", help="simulate at this MuJoCo "
                                                     "step [s] (default: each run's own, 0.002 in most presets) "
                                                     "with each run's control rate"),
):
    """A population of virtual users (docs/users.md); with runs, each run's policy on each user: the gait verdict,
    speed, crutch load in % of the user's weight, falls, and a plot against height and mass."""
    from exocrutch.population import PopulationError, population as make_population
    from exocrutch.study.evaluate import check_run

    _at_least(episodes=(episodes, 1), steps=(steps, 1))
    try:
        pop = make_population(population, n, seed, held_out)
        chosen = pop.split(split)
    except PopulationError as e:
        _fail(str(e))
    parts = {u.name: "held_out" if u in pop.held_out else "train" for u in pop.users}
    if not runs:
        for u in chosen:
            typer.echo(f"{u.name}  {u.height:.3f} m  {u.mass:5.1f} kg  {u.sex}  BMI {u.bmi:4.1f}  {parts[u.name]}")
        return
    if out is None:
        _fail("--out is needed with runs: the folder for users.csv, users.json and users.png")
    from exocrutch.study.users import evaluate_users, summarise_users, summary_lines, write_users

    try:
        for r in runs:
            check_run(r)
        if observed not in ("user", "subject"):
            _fail(f"--observed {observed!r} is not one of user, subject")
        rows = evaluate_users(runs, chosen, parts, episodes, steps, with_subject=subject, observed=observed,
                              physics_timestep=physics_timestep)
    except _study_errors() as e:
        _fail(str(e))
    meta = {"population": population, "n": n, "seed": seed, "held_out": held_out, "split": split,
            "episodes": episodes, "steps": steps, "observed": observed, "physics_timestep": physics_timestep,
            "runs": [str(r) for r in runs]}
    for path in write_users(rows, out, meta):
        typer.echo(f"wrote {path}")
    for r in rows:
        typer.echo(f"{r['run']} {r['user']}: crutch gait {r['crutch_gait_episodes']}/{r['episodes']}, falls "
                   f"{r['falls']}, {r['mean_velocity']:.3f} m/s, crutch load {r['crutch_load_user_bw']:.1f} % of "
                   f"the user's weight")
    for line in summary_lines(summarise_users(rows)):
        typer.echo(line)


@app.command()
def fit(
    run: Path = typer.Argument(..., help="run folder whose policy to fit (best a gait_population run)"),
    user: Optional[str] = typer.Option(None, help="a user of the population by name (exocrutch users --split all)"),
    height: Optional[float] = typer.Option(None, help="or the user's stature [m] (with --mass)"),
    mass: Optional[float] = typer.Option(None, help="the user's body mass [kg]"),
    sex: str = typer.Option("m", help="the user's sex: m or f"),
    population: str = typer.Option("clinic", help="the named population --user is of"),
    out: Path = typer.Option(..., help="the fit's run folder (new): the training's files, fit.csv/json/png"),
    iterations: int = typer.Option(30, help="fine-tuning PPO iterations (2048 env steps each)"),
    check_every: int = typer.Option(5, help="check the verdict and crutch cost every N iterations"),
    episodes: int = typer.Option(5, help="evaluation episodes per check (reset seeds 10000, 10001, ...)"),
    learning_rate: Optional[float] = typer.Option(None, help="the fine-tuning's learning rate, annealed to 0 "
                                                  "(default: study.fit.FIT_LEARNING_RATE, 1e-4)"),
):
    """Fit a trained controller to one new user in minutes: fine-tune it on that user's model and report the env
    steps and training time until the gait verdict holds and until the crutch cost stops improving."""
    from exocrutch.anthropometry import UserError, check_user
    from exocrutch.population import PopulationError, User, population as make_population

    _at_least(iterations=(iterations, 1), check_every=(check_every, 1), episodes=(episodes, 1))
    if learning_rate is not None:
        _positive(learning_rate=learning_rate)
    if (user is None) == (height is None and mass is None):
        _fail("give either --user NAME or --height and --mass")
    try:
        if user is not None:
            found = [u for u in make_population(population).users if u.name == user]
            if not found:
                _fail(f"--user {user!r} is not a user of the population {population!r} (exocrutch users --split all)")
            person = found[0]
        else:
            check_user(height, mass, sex)
            person = User(f"{height:.3f}m-{mass:.1f}kg-{sex}", float(height), float(mass), sex)
    except (UserError, PopulationError) as e:
        _fail(str(e))
    from exocrutch.study.fit import fit_user

    try:
        result = fit_user(run, person, out, iterations, check_every, episodes, learning_rate)
    except _study_errors() as e:
        _fail(str(e))
    for r in result["checks"]:
        typer.echo(f"iteration {r['iteration']:4d} ({r['env_steps']} steps, {r['train_time_s']:.0f} s): crutch gait "
                   f"{r['crutch_gait_episodes']}/{r['episodes']}, falls {r['falls']}, crutch cost "
                   f"{r['crutch_cost']:.1f}, load {r['crutch_load_user_bw']:.1f} % of the user's weight")
    for key, what in (("first_verdict", "the verdict holds on every episode"),
                      ("cost_plateau", "the crutch cost stops improving")):
        r = result[key]
        typer.echo(f"{what}: " + ("not within these iterations" if r is None else
                                  f"iteration {r['iteration']}, {r['env_steps']} env steps, {r['train_time_s']:.0f} s"))
    typer.echo(f"wrote {out / 'fit.json'}, fit.csv, fit.png")


def main(argv: Optional[list[str]] = None) -> None:
    """The console script: the typer app, with click's usage errors (unknown option, bad type, missing
    argument) as one line and exit 2 instead of a usage box."""
    try:  # typer >= 0.20 carries its own copy of click
        from typer._click.exceptions import UsageError
        from typer.exceptions import Abort
    except ImportError:  # pragma: no cover - older typer on click
        from click.exceptions import Abort, UsageError

    args = sys.argv[1:] if argv is None else list(argv)
    if not args:
        app(args=[], prog_name="exocrutch")  # no command: typer prints the help
    try:
        code = typer.main.get_command(app).main(args=args, prog_name="exocrutch", standalone_mode=False)
    except UsageError as e:
        where = e.ctx.command_path if e.ctx is not None else "exocrutch"
        value = _given_value(getattr(e, "param", None), args)
        msg = " ".join(e.format_message().split())
        typer.secho(f"error: {where}: {value + ': ' if value else ''}{msg} (see {where} --help)", err=True,
                    fg=typer.colors.RED)
        raise SystemExit(2) from None
    except Abort:
        typer.secho("aborted", err=True)
        raise SystemExit(1) from None
    raise SystemExit(code if isinstance(code, int) else 0)


if __name__ == "__main__":  # pragma: no cover
    main()
