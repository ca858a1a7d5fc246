"""Choosing a run's policy by its gait on validation episodes (early stopping with a held-out check).

PPO's last iterate is not its best: on the ``gait`` preset a policy that walks at one checkpoint can fail the
verdict fifty iterations later (the update keeps moving the mean action by more than its noise). As SB3's
``EvalCallback`` keeps its best model, :func:`select_policy` runs the gait analysis on every checkpoint a run
kept, on *validation* episodes (reset seeds from :data:`VALIDATION_SEED_BASE`, disjoint from the evaluation's
10000, ...), and writes the chosen checkpoint's policy as the run's ``policy.pt``. The evaluation that reports
results then runs on episodes the choice never saw. The same checks give the *time to gait*: the first
checkpoint whose validation episodes all pass (env steps and training wall time from ``progress.csv``).

Files written in the run folder: ``gait_checks.csv`` (one row per checkpoint) and ``selection.json``.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from exocrutch import EPISODE_STEPS
from exocrutch.study.gaitanalysis import GaitCriteria, analyse
from exocrutch.study.evaluate import EvaluationError, make_eval_env, rollout

VALIDATION_SEED_BASE = 20_000  # validation episode i is reset with seed VALIDATION_SEED_BASE + i
CHECKS_FILE = "gait_checks.csv"
SELECTION_FILE = "selection.json"
#: the rules (PPOConfig.selection_rule), as written into selection.json
RULES = {"latest": "the checkpoint passing the gait verdict on the most validation episodes; the latest among ties",
         "steadiest": "the checkpoint passing the gait verdict on the most validation episodes; among ties the one "
                      "whose neighbouring checkpoints pass the most (their mean), then the latest"}
CHECK_COLUMNS = ("iteration", "env_steps", "time_s", "passed", "episodes", "margin", "step_length",
                 "swing_clearance_cm", "foot_slip_cm_per_step", "cadence", "failed")


def margin(metrics: dict, c: GaitCriteria) -> float:
    """How far one episode is inside the verdict's numeric thresholds, as the smallest relative slack of step
    length, cadence, swing clearance and foot slip (0: on a threshold, < 0: outside); reported in
    gait_checks.csv, not used by :data:`RULES` (as a tie-break it chose worse policies on seed 1, docs/history.md, v7)."""
    slack = ((metrics["step_length"] - c.min_step_length) / c.min_step_length,
             (c.max_cadence - metrics["cadence"]) / c.max_cadence,
             (metrics["swing_clearance_cm"] - c.min_swing_clearance_cm) / c.min_swing_clearance_cm,
             (c.max_foot_slip_cm_per_step - metrics["foot_slip_cm_per_step"]) / c.max_foot_slip_cm_per_step)
    return float(np.nanmin(slack)) if np.isfinite(slack).any() else float("-inf")


def training_times(run_dir: Path) -> dict[int, float]:
    """iteration -> training wall time (s) from the run's progress.csv (empty when it has none)."""
    from .plots import read_progress

    prog = read_progress(run_dir)
    if "iteration" not in prog or "time_s" not in prog:
        return {}
    return {int(i): float(t) for i, t in zip(prog["iteration"], prog["time_s"])}


def check_checkpoint(path: Path, env, seeds: list[int], max_steps: int, criteria: GaitCriteria) -> dict:
    """The gait verdict of one checkpoint's deterministic policy on the validation episodes ``seeds``."""
    from exocrutch.ppo import checkpoint_policy

    space = env.action_space
    try:
        policy = checkpoint_policy(path, space.low, space.high)
    except Exception as e:  # noqa: BLE001 - CheckpointError and friends: one line
        raise EvaluationError(str(e)) from None
    results = [analyse(rollout(policy, env, s, max_steps)[0], criteria) for s in seeds]
    failed = sorted({k for r in results for k in r.failed})
    mean = lambda key: float(sum(r.metrics[key] for r in results) / len(results))  # noqa: E731
    return {"iteration": policy.meta["iteration"], "env_steps": policy.meta["env_steps"],
            "passed": sum(r.crutch_gait for r in results), "episodes": len(results),
            "step_length": mean("step_length"), "swing_clearance_cm": mean("swing_clearance_cm"),
            "foot_slip_cm_per_step": mean("foot_slip_cm_per_step"), "cadence": mean("cadence"),
            "margin": min(margin(r.metrics, criteria) for r in results), "failed": ";".join(failed),
            "policy": policy}


def run_setting(run_dir: str | Path, name: str):
    """A selection setting of the run (``validation_episodes``, ``selection_rule``) from its config.yaml;
    PPOConfig's default for runs made before the setting existed."""
    from exocrutch.ppo.config import PPOConfig
    from exocrutch.study.evaluate import load_run_config

    return load_run_config(Path(run_dir)).get(name, getattr(PPOConfig, name))


def choose(checks: list[dict], rule: str) -> dict:
    """The chosen check by :data:`RULES` ``[rule]``. "steadiest" trusts a pass more when the checkpoints on
    either side also pass: PPO's iterates wander, and an isolated pass is more likely a lucky draw of episodes."""
    passed = [c["passed"] for c in checks]

    def neighbours(i: int) -> float:
        near = [passed[j] for j in (i - 1, i + 1) if 0 <= j < len(passed)]
        return sum(near) / len(near) if near else 0.0

    tie = neighbours if rule == "steadiest" else (lambda i: 0.0)
    best = max(range(len(checks)), key=lambda i: (passed[i], tie(i), checks[i]["iteration"]))
    return checks[best]


def select_policy(run_dir: str | Path, episodes: int | None = None, seeds: Iterable[int] | None = None,
                  max_steps: int = EPISODE_STEPS, criteria: GaitCriteria | None = None,
                  progress: bool = True, rule: str | None = None) -> dict[str, Any]:
    """Check every kept checkpoint of ``run_dir`` (:func:`check_checkpoint`), write the chosen one's policy
    as ``policy.pt`` (:data:`RULES`), ``gait_checks.csv`` and ``selection.json``; returns the selection.
    ``episodes`` / ``rule`` None: the run's ``validation_episodes`` / ``selection_rule`` (:func:`run_setting`)."""
    from exocrutch.ppo.files import atomic_write

    run_dir = Path(run_dir)
    paths = sorted((run_dir / "checkpoints").glob("ckpt_*.pt"))
    if not paths:
        raise EvaluationError(f"{run_dir}: no checkpoints to choose from (checkpoints/ckpt_*.pt)")
    episodes = int(run_setting(run_dir, "validation_episodes")) if episodes is None else episodes
    rule = run_setting(run_dir, "selection_rule") if rule is None else rule
    if rule not in RULES:
        raise EvaluationError(f"selection rule {rule!r} is not one of: {', '.join(RULES)}")
    seed_list = [int(s) for s in seeds] if seeds else [VALIDATION_SEED_BASE + i for i in range(episodes)]
    criteria = criteria or GaitCriteria()
    times = training_times(run_dir)
    env = make_eval_env(run_dir, max_steps)
    try:
        if progress:
            from tqdm.auto import tqdm
            paths = tqdm(paths, desc=f"select {run_dir.name}", unit="ckpt", leave=False)
        checks = [check_checkpoint(p, env, seed_list, max_steps, criteria) for p in paths]
    finally:
        env.close()
    for c in checks:
        c["time_s"] = times.get(c["iteration"], float("nan"))
    chosen = choose(checks, rule)
    first = next((c for c in checks if c["passed"] == c["episodes"]), None)
    selection = {"rule": RULES[rule], "rule_name": rule, "validation_seeds": seed_list, "criteria": criteria.to_dict(),
                 "selected_iteration": chosen["iteration"], "selected_passed": chosen["passed"],
                 "first_passing": None if first is None else {k: first[k] for k in ("iteration", "env_steps",
                                                                                     "time_s")},
                 "checks": [{k: c[k] for k in CHECK_COLUMNS} for c in checks]}
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=CHECK_COLUMNS, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    writer.writerows(checks)
    atomic_write(run_dir / CHECKS_FILE, buf.getvalue())
    chosen["policy"].save(run_dir / "policy.pt")
    atomic_write(run_dir / SELECTION_FILE, json.dumps(selection, indent=2))
    return selection


def describe(run_dir: Path, selection: dict) -> str:
    """One line for the terminal."""
    checks, first = selection["checks"], selection["first_passing"]
    n = checks[0]["episodes"]
    passing = [c["iteration"] for c in checks if c["passed"] == n]
    when = (f"first at iteration {first['iteration']} ({first['env_steps'] / 1e6:.2f} M steps, "
            f"{first['time_s']:.0f} s)" if first else "none passes")
    return (f"{Path(run_dir).name}: {len(checks)} checkpoints ({checks[0]['iteration']}-{checks[-1]['iteration']}), "
            f"{len(passing)} pass {n}/{n} validation episodes, {when}; policy.pt <- iteration "
            f"{selection['selected_iteration']} ({selection['selected_passed']}/{n})")
