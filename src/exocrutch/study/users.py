"""A trained policy on other bodies: each run's policy in each user's environment (issue 29, docs/users.md).

For every run and every user (and the run's own subject, for reference) the run's environment is made again
with the user's ``user_height/user_mass/user_sex`` (the observation has the same size for every body), the policy
is rolled out deterministically over the evaluation seeds (``study.evaluate``'s rollout) and each episode gets the
gait analysis and verdict (``study.gaitanalysis``). One row per (run, user): the verdict (a crutch gait in every
episode), the episodes that pass, falls, speed, and the crutch load in % of the *user's* body weight (and, as the
rest of the study reports it, of the whole system's weight: user + exoskeleton + crutches).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Sequence

import numpy as np

from exocrutch import EPISODE_STEPS
from exocrutch.population import User

from .evaluate import (EvaluationError, _jsonable, check_run, episode_metrics, eval_seeds, make_eval_env,
                       physics_options, rollout)
from .gaitanalysis import GaitCriteria, analyse

GRAVITY = 9.81  # m/s², MuJoCo's default, the model's
#: columns of users.csv, in order
COLUMNS = ("run", "trained_w", "user", "split", "observed", "height", "mass", "sex", "bmi", "episodes", "crutch_gait",
           "crutch_gait_episodes", "falls", "seconds", "mean_velocity", "crutch_load_user_bw", "crutch_load_system_bw",
           "crutch_cost", "foot_slip_cm_per_step", "failed")


#: ``observed``: whose model the observation's CoM inertia and velocity are computed with. "user": the user's
#: (a controller configured for this body); "subject": the run's own subject's (a controller that was configured
#: for the subject it was trained on, simulated on the user: ``Sim.set_copy_model(..., observed=)``)
OBSERVED = ("user", "subject")
#: issue 29's floor: the share of the held-out users on which a run's gait verdict holds in every episode
VERDICT_SHARE_FLOOR = 0.95


def evaluate_user(policy, run_dir: Path, user: User | None, seeds: Sequence[int], max_steps: int,
                  criteria: GaitCriteria, observed: str = "user", physics: dict | None = None) -> dict:
    """One row: ``policy`` (of ``run_dir``) in the run's environment on ``user`` (None: the run's own subject);
    ``physics``: env options of the simulation (``evaluate.physics_options``)."""
    if observed not in OBSERVED:
        raise EvaluationError(f"observed={observed!r} is not one of {', '.join(OBSERVED)}")
    # one body: the user (or the run's subject), also for a run trained on a population (gait_population)
    physics = physics or {}
    env = make_eval_env(run_dir, max_steps, population=None, **physics, **({} if user is None else user.env_kwargs()))
    if observed == "subject" and user is not None:
        subject = make_eval_env(run_dir, max_steps, population=None, **physics)
        sim = env.unwrapped.sim
        sim.set_copy_model(0, sim.model, observed=subject.unwrapped.sim.model)
        subject.close()
    try:
        episodes = []
        for s in seeds:
            tr, _ = rollout(policy, env, s, max_steps)
            gait = analyse(tr, criteria)
            episodes.append({**episode_metrics(tr), "crutch_gait": gait.crutch_gait, "failed": gait.failed,
                             "crutch_force_mean_n": float(np.mean(tr.crutch_force_r + tr.crutch_force_l)),
                             "foot_slip_cm_per_step": gait.metrics["foot_slip_cm_per_step"]})
        human = user.mass if user is not None else _subject_mass(env)
        trained_w = float(env.unwrapped.config.w_crutch_reaction_force)
    finally:
        env.close()
    mean = lambda k: float(np.nanmean([e[k] for e in episodes]))  # noqa: E731
    failed = sorted({k for e in episodes for k in e["failed"]})
    return {"trained_w": trained_w, "observed": observed, "user": "subject" if user is None else user.name,
            "height": None if user is None else user.height, "mass": human,
            "sex": None if user is None else user.sex, "bmi": None if user is None else round(user.bmi, 2),
            "episodes": len(episodes), "crutch_gait": all(e["crutch_gait"] for e in episodes),
            "crutch_gait_episodes": sum(bool(e["crutch_gait"]) for e in episodes),
            "falls": int(sum(e["fell"] for e in episodes)), "seconds": mean("duration"),
            "mean_velocity": mean("mean_velocity"),
            "crutch_load_user_bw": 100.0 * mean("crutch_force_mean_n") / (human * GRAVITY),
            "crutch_load_system_bw": mean("crutch_force_mean_bw"), "crutch_cost": mean("crutch_cost"),
            "foot_slip_cm_per_step": mean("foot_slip_cm_per_step"), "failed": " ".join(failed)}


def _subject_mass(env) -> float:
    """kg: the run's own subject, the model's mass less the exoskeleton's, crutches' and contact spheres'."""
    from exocrutch.model import SPRINGS, CrutchConfig, ExoConfig, SpringConfig, total_mass

    extra = ExoConfig().total_mass + 2 * CrutchConfig().mass + len(SPRINGS) * SpringConfig().sphere_mass
    return total_mass(env.unwrapped.sim.model) - extra


def evaluate_users(runs: Sequence[Path], users: Sequence[User], split: dict[str, str], episodes: int = 5,
                   max_steps: int = EPISODE_STEPS, with_subject: bool = True, progress: bool = True,
                   observed: str = "user", physics_timestep: float | None = None) -> list[dict]:
    """Rows of :func:`evaluate_user` for every run × (its subject, then ``users``); ``split`` names each user's
    part of the population; ``physics_timestep`` [s] simulates at that MuJoCo step (None: the runs')."""
    from exocrutch.ppo import load_policy

    criteria, seeds = GaitCriteria(), eval_seeds(episodes)
    physics = {Path(r): physics_options(Path(r), physics_timestep) for r in runs}  # bad input before the bar
    jobs = [(Path(r), u) for r in runs for u in ([None] if with_subject else []) + list(users)]
    if progress:
        from tqdm.auto import tqdm
        jobs = tqdm(jobs, desc="users", unit="user")
    rows, policies = [], {}
    for run, user in jobs:
        if run not in policies:
            check_run(run)
            try:
                policies[run] = load_policy(run / "policy.pt")
            except Exception as e:  # noqa: BLE001 - CheckpointError and friends: one line
                raise EvaluationError(f"{run}: {e}") from None
        row = evaluate_user(policies[run], run, user, seeds, max_steps, criteria, observed, physics[run])
        rows.append({"run": run.name, "split": "subject" if user is None else split[user.name], **row})
    return rows


def summarise_users(rows: list[dict]) -> dict:
    """Over the users (not the runs' own subjects): per run, the users on which the verdict holds in every episode
    and whether that meets :data:`VERDICT_SHARE_FLOOR`; per trained weight beside the baseline's (w = 0), the
    reduction of the crutch cost with a 95 % bootstrap interval over the users (each user's cost the mean over
    the runs of that weight; ``table.paired_bootstrap_reduction``), over all users and over those on which every
    run of both weights walks."""
    from .table import paired_bootstrap_reduction

    users = [r for r in rows if r["split"] != "subject"]
    per_run = []
    for run in dict.fromkeys(r["run"] for r in users):
        mine = [r for r in users if r["run"] == run]
        passing = sum(bool(r["crutch_gait"]) for r in mine)
        share = passing / len(mine)
        per_run.append({"run": run, "trained_w": mine[0]["trained_w"], "users": len(mine),
                        "verdict_users": passing, "verdict_share": share,
                        "falls": sum(r["falls"] for r in mine), "episodes": sum(r["episodes"] for r in mine),
                        "meets_floor": share >= VERDICT_SHARE_FLOOR})

    def by_user(w):  # user -> (mean crutch cost over the runs of weight w, every one of them walks)
        mine = [r for r in users if r["trained_w"] == w]
        return {u: (float(np.mean([r["crutch_cost"] for r in mine if r["user"] == u])),
                    all(r["crutch_gait"] for r in mine if r["user"] == u)) for u in dict.fromkeys(r["user"] for r in mine)}

    weights = sorted({r["trained_w"] for r in users})
    reductions = []
    if 0.0 in weights:
        base = by_user(0.0)
        for w in (w for w in weights if w != 0.0):
            treat = by_user(w)
            both = [u for u in base if u in treat]
            walking = [u for u in both if base[u][1] and treat[u][1]]
            row = {"trained_w": w, "users": len(both), "walking_users": len(walking)}
            for key, chosen in (("all", both), ("walking", walking)):
                point, lo, hi = paired_bootstrap_reduction([base[u][0] for u in chosen], [treat[u][0] for u in chosen])
                row.update({f"reduction_{key}": point, f"reduction_{key}_ci": [lo, hi]})
            reductions.append(row)
    return {"verdict_share_floor": VERDICT_SHARE_FLOOR, "runs": per_run, "reductions": reductions}


def summary_lines(summary: dict) -> list[str]:
    """The summary of :func:`summarise_users` in plain words, one line per run and per reduction."""
    lines = [f"{r['run']}: crutch gait on {r['verdict_users']}/{r['users']} users ({100 * r['verdict_share']:.0f} %, "
             f"floor {100 * summary['verdict_share_floor']:.0f} %: {'met' if r['meets_floor'] else 'not met'}), "
             f"{r['falls']} of {r['episodes']} episodes fell" for r in summary["runs"]]
    pc = lambda x: "n/a" if x is None or not np.isfinite(x) else f"{x:.1f}"  # noqa: E731 - NaN (None in JSON)
    for r in summary["reductions"]:
        (lo, hi), (wlo, whi) = r["reduction_all_ci"], r["reduction_walking_ci"]
        lines.append(f"w = {r['trained_w']:g}: crutch cost {pc(r['reduction_all'])} % below the baseline's over "
                     f"{r['users']} users (95 % CI {pc(lo)} to {pc(hi)}); {pc(r['reduction_walking'])} % "
                     f"(CI {pc(wlo)} to {pc(whi)}) over the {r['walking_users']} on which both walk")
    return lines


def write_users(rows: list[dict], out_dir: Path, meta: dict) -> list[Path]:
    """``users.csv`` (one row per run and user), ``users.json`` (the rows and how they were made) and
    ``users.png`` (:func:`plot_users`) in ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    with (out_dir / "users.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{r[k]:.4g}" if isinstance(r.get(k), float) else r.get(k)) for k in COLUMNS})
    summary = summarise_users(rows)
    (out_dir / "users.json").write_text(json.dumps(_jsonable({**meta, "summary": summary, "rows": rows}), indent=2))
    plot_users(rows, out_dir / "users.png")
    return [out_dir / n for n in ("users.csv", "users.json", "users.png")]


def plot_users(rows: list[dict], path: Path) -> Path:
    """Crutch load (% of the user's weight) against height and against mass, one colour per run; a filled
    marker: the gait verdict holds in every episode, hollow: it fails (the label: episodes that pass, falls); a
    dashed line: the run on its own subject."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = list(dict.fromkeys(r["run"] for r in rows))
    users = [r for r in rows if r["height"] is not None]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, key, label in ((axes[0], "height", "height [m]"), (axes[1], "mass", "body mass [kg]")):
        for k, run in enumerate(runs):
            colour = f"C{k}"
            mine = [r for r in users if r["run"] == run]
            for r in mine:
                ax.scatter(r[key], r["crutch_load_user_bw"], s=60, edgecolors=colour,
                           facecolors=colour if r["crutch_gait"] else "none", marker="o" if r["sex"] == "m" else "s",
                           label=None)
                fell = f", {r['falls']} fell" if r["falls"] else ""
                ax.annotate(f"{r['crutch_gait_episodes']}/{r['episodes']}{fell}", (r[key], r["crutch_load_user_bw"]),
                            textcoords="offset points", xytext=(5, 4), fontsize=7, color=colour)
            ax.scatter([], [], color=colour, label=run)
            for r in rows:  # the run on its own subject, for reference
                if r["run"] == run and r["height"] is None:
                    ax.axhline(r["crutch_load_user_bw"], color=colour, ls="--", lw=0.8)
                    fell = f", {r['falls']} fell" if r["falls"] else ""
                    ax.annotate(f"subject {r['crutch_gait_episodes']}/{r['episodes']}{fell}",
                                (1.0, r["crutch_load_user_bw"]), xycoords=("axes fraction", "data"), ha="right",
                                va="bottom", fontsize=7, color=colour)
        ax.set_xlabel(label)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("mean crutch load [% of the user's weight]")
    axes[0].legend(title="filled: crutch gait in every episode\nsquare: f, circle: m\ndashed: on the run's subject",
                   fontsize=8, title_fontsize=7)
    fig.suptitle("The runs' policies on the population's users (label: episodes with a crutch gait, falls)",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
