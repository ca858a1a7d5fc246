"""Fitting a trained controller to one new user (issue 29, docs/users.md, "Fitting a new user").

A clinician types in a user's stature, mass and sex; :func:`fit_user` fine-tunes a trained run's policy (best a
``gait_population`` one, trained on many bodies) on that user's model alone -- its own reference gait, its weight
in the crutch term -- and measures how long that takes. The run's own training config is the base; only the user,
the start (``init_policy``: the run's weights and observation statistics), the length, the learning rate and the
checkpoint spacing change. Every ``check_every`` iterations (and before the first) the policy is checked on the
user as the evaluation does it: the gait verdict and the crutch cost over ``episodes`` deterministic 20 s
episodes (reset seeds 10000, 10001, ...).

Files in the fit's run folder, besides the training's own: ``fit.csv`` (one row per check), ``fit.json`` (the rows,
the user, when the verdict first held on every episode, when the crutch cost stopped improving) and ``fit.png``.
"""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from exocrutch import EPISODE_STEPS
from exocrutch.population import User

from .evaluate import EvaluationError, _jsonable, check_run, eval_seeds
from .gaitanalysis import GaitCriteria
from .users import evaluate_user

#: the crutch cost has stopped improving at the first verdict-passing check within this share of the best one
#: of all later passing checks (a choice: docs/paper.md)
PLATEAU_TOLERANCE = 0.05
#: the fine-tuning's learning rate unless one is given: a third of the presets' 3e-4, as the robustness pilots'
#: fine-tunings (docs/robustness.md): 3e-4 moved a walking policy by a KL of 0.7 in its first update
FIT_LEARNING_RATE = 1e-4
CHECK_COLUMNS = ("iteration", "env_steps", "train_time_s", "crutch_gait_episodes", "episodes", "falls",
                 "mean_velocity", "crutch_load_user_bw", "crutch_cost", "failed")


def fit_overrides(run_dir: Path, user: User, iterations: int, check_every: int, learning_rate: float,
                  progress: bool = False) -> list[str]:
    """``key=value`` overrides of the run's config.yaml that make the fitting run."""
    return ["env_kwargs.population=null", f"env_kwargs.user_height={user.height}",
            f"env_kwargs.user_mass={user.mass}", f"env_kwargs.user_sex={user.sex}",
            f"init_policy={run_dir / 'policy.pt'}", f"total_iterations={iterations}",
            f"checkpoint_every={check_every}", f"keep_checkpoints={iterations // check_every + 2}",
            f"learning_rate={learning_rate}", "select_after_training=false", f"progress_bar={str(progress).lower()}"]


def check_policy(policy, out_dir: Path, user: User, seeds: Sequence[int], iteration: int, env_steps: int,
                 train_time_s: float) -> dict:
    """One row of fit.csv: ``policy`` on the user (study.users.evaluate_user, the fit run's environment)."""
    row = evaluate_user(policy, out_dir, user, seeds, EPISODE_STEPS, GaitCriteria())
    return {"iteration": iteration, "env_steps": env_steps, "train_time_s": train_time_s,
            **{k: row[k] for k in CHECK_COLUMNS[3:]}}


def first_passing(rows: list[dict]) -> dict | None:
    """The first check whose episodes all pass the gait verdict."""
    return next((r for r in rows if r["crutch_gait_episodes"] == r["episodes"]), None)


def plateau(rows: list[dict], tolerance: float = PLATEAU_TOLERANCE) -> dict | None:
    """The first verdict-passing check whose crutch cost is within ``tolerance`` of the best of it and every
    later passing check: where the cost stopped improving (None: no check passes)."""
    passing = [r for r in rows if r["crutch_gait_episodes"] == r["episodes"]]
    for i, r in enumerate(passing):
        if r["crutch_cost"] <= (1 + tolerance) * min(p["crutch_cost"] for p in passing[i:]):
            return r
    return None


def fit_user(run_dir: Path, user: User, out_dir: Path, iterations: int = 30, check_every: int = 5,
             episodes: int = 5, learning_rate: float | None = None, progress: bool = True) -> dict:
    """Fine-tune ``run_dir``'s policy on ``user`` into ``out_dir`` and check it every ``check_every`` iterations
    (and before the first); writes fit.csv, fit.json, fit.png and returns fit.json's content."""
    from exocrutch.ppo import checkpoint_policy, load_policy
    from exocrutch.ppo.cli import build_config
    from exocrutch.ppo.trainer import train

    from .evaluate import make_eval_env
    from .selection import training_times

    run_dir, out_dir = Path(run_dir), Path(out_dir)
    learning_rate = FIT_LEARNING_RATE if learning_rate is None else learning_rate
    check_run(run_dir)
    if out_dir.exists() and any(out_dir.iterdir()):
        raise EvaluationError(f"--out {out_dir} already exists and is not empty; choose a new folder")
    cfg = build_config(str(run_dir / "config.yaml"),
                       overrides=fit_overrides(run_dir, user, iterations, check_every, learning_rate, progress))
    seeds = eval_seeds(episodes)
    t0 = time.perf_counter()
    train(cfg, out_dir)
    wall = time.perf_counter() - t0
    times = training_times(out_dir)
    env = make_eval_env(out_dir, 1)
    bounds = (env.action_space.low, env.action_space.high)
    env.close()
    paths = [None, *sorted((out_dir / "checkpoints").glob("ckpt_*.pt"))]  # None: the run's policy, unchanged
    if progress:
        from tqdm.auto import tqdm
        paths = tqdm(paths, desc=f"check {user.name}", unit="check", leave=False)
    rows = []
    for path in paths:
        if path is None:
            rows.append(check_policy(load_policy(run_dir / "policy.pt"), out_dir, user, seeds, 0, 0, 0.0))
            continue
        policy = checkpoint_policy(path, *bounds)
        it = int(policy.meta["iteration"])
        rows.append(check_policy(policy, out_dir, user, seeds, it, int(policy.meta["env_steps"]),
                                 times.get(it, float("nan"))))
    result = summarise(rows, run_dir, user, episodes, learning_rate, wall)
    write_fit(rows, result, out_dir)
    return result


def summarise(rows: list[dict], run_dir: Path, user: User, episodes: int, learning_rate: float,
              wall_s: float) -> dict:
    """fit.json: the user, the settings, the checks and the two times the issue asks for."""
    pick = lambda r: None if r is None else {k: r[k] for k in ("iteration", "env_steps", "train_time_s")}  # noqa: E731
    return {"run": str(run_dir), "user": {"name": user.name, "height": user.height, "mass": user.mass,
                                          "sex": user.sex},
            "episodes": episodes, "learning_rate": learning_rate, "training_wall_s": wall_s,
            "plateau_tolerance": PLATEAU_TOLERANCE, "first_verdict": pick(first_passing(rows)),
            "cost_plateau": pick(plateau(rows)), "checks": rows}


def write_fit(rows: list[dict], result: dict, out_dir: Path) -> list[Path]:
    with (out_dir / "fit.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CHECK_COLUMNS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{r[k]:.4g}" if isinstance(r[k], float) else r[k]) for k in CHECK_COLUMNS})
    (out_dir / "fit.json").write_text(json.dumps(_jsonable(result), indent=2))
    plot_fit(result, out_dir / "fit.png")
    return [out_dir / n for n in ("fit.csv", "fit.json", "fit.png")]


def plot_fit(result: dict, path: Path) -> Path:
    """Episodes passing the verdict and the crutch cost against the fine-tuning's training minutes."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = result["checks"]
    minutes = np.array([r["train_time_s"] for r in rows]) / 60
    walks = np.array([r["crutch_gait_episodes"] == r["episodes"] for r in rows])
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.6))
    for ax, key, colour in ((a, "crutch_gait_episodes", "C0"), (b, "crutch_cost", "C1")):
        y = np.array([r[key] for r in rows], float)
        ax.plot(minutes, y, "-", color=colour, lw=1)
        ax.scatter(minutes[walks], y[walks], color=colour, zorder=3)
        ax.scatter(minutes[~walks], y[~walks], facecolors="none", edgecolors=colour, zorder=3)
        for m, v, r in zip(minutes, y, rows):
            if r["falls"]:
                ax.annotate(f"{r['falls']} fell", (m, v), textcoords="offset points", xytext=(3, 4), fontsize=7)
        ax.set_xlabel("fine-tuning training time [min]")
        ax.grid(alpha=0.3)
    a.set_ylim(-0.3, result["episodes"] + 0.5)
    a.set_ylabel(f"episodes with a crutch gait (of {result['episodes']})")
    b.set_ylabel("crutch cost (Table V)")
    u = result["user"]
    fig.suptitle(f"fitting {Path(result['run']).name} to {u['name']} ({u['height']:.3f} m, {u['mass']:.1f} kg, "
                 f"{u['sex']}); filled: the verdict holds on every episode", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
