"""The stress suite: what a trained controller survives when the world differs from the one it learned in.

Every (policy, condition, episode) runs in the batched simulator, many copies at once, each copy in its own world
(:mod:`exocrutch.envs.perturb` defines and applies every perturbation). A *family* (:data:`FAMILIES`) is a kind of
perturbation with its units and magnitudes; a *condition* is one magnitude of it (and, for the kick, one of eight
directions); each condition runs ``episodes`` episodes from the reset seeds ``STRESS_SEED_BASE + e``, the same
for every condition (common random numbers: a condition differs from the nominal only by its perturbation).

Per policy and condition: episodes upright, time to fall, speed, mean and peak crutch load (% of the copy's own
body weight), the gait verdict (:func:`exocrutch.study.gaitanalysis.analyse` on each episode) and the feet's slip
per step (over the upright episodes). Per policy: each
family's margin (the largest magnitude survived in ≥ ``SURVIVED`` of episodes, all smaller ones too; a range for
the two-sided families) and the share upright over the everyday range (:data:`EVERYDAY`). Files:
``RUN/stress.json``; for a sweep ``stress.csv``, ``stress.md`` and the pictures (:mod:`exocrutch.study.stress_plots`).
docs/robustness.md describes each family and the choices.
"""

from __future__ import annotations

import csv
import json
import math
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from exocrutch.envs.perturb import Kick, Perturbation, Push

#: episode e of every condition is reset with seed STRESS_SEED_BASE + e (evaluation: 10 000, validation: 20 000)
STRESS_SEED_BASE = 30_000
#: a magnitude is survived when at least this share of its episodes stays upright (the issue's 95 %)
SURVIVED = 0.95
#: the eight kick directions [deg from +x, the walking direction, counter-clockwise: 90 = to the left]
DIRECTIONS = {"forward": 0, "forward-left": 45, "left": 90, "back-left": 135, "back": 180, "back-right": 225,
              "right": 270, "forward-right": 315}
PUSH_SECONDS = 0.1  # a force pulse lasts this long (impulse = force × duration)
NOMINAL_SECONDS = 8.0  # the nominal condition's episodes [s]


class StressError(ValueError):
    """A bad stress-suite request (one-line message naming the value and what is allowed)."""


@dataclass(frozen=True)
class Family:
    """A kind of perturbation. ``kind`` "upper": margin = the largest magnitude survived (nominal 0);
    "range": the survived range around ``nominal``. ``everyday``: the magnitudes of everyday life (inclusive), or
    None when the family is not part of the everyday share."""

    name: str
    units: str
    magnitudes: tuple[float, ...]
    kind: str
    nominal: float
    everyday: tuple[float, float] | None
    seconds: float
    what: str
    lo: float  # the magnitudes allowed (a CLI check)
    hi: float


FAMILIES = {f.name: f for f in (
    Family("kick", "m/s", (0.15, 0.3, 0.45, 0.6), "upper", 0.0, (0.0, 0.3), 6.0,
           "the whole body's horizontal velocity changed once, at a random time 2-3 s in (a random gait phase), "
           "in each of 8 directions", 0.0, 3.0),
    Family("kick_repeated", "m/s", (0.15, 0.3), "upper", 0.0, (0.0, 0.3), 8.0,
           "the same kick in a random direction, first at 1.5-2.5 s, then every 3-5 s", 0.0, 3.0),
    Family("push", "N·s", (15.0, 30.0), "upper", 0.0, None, 6.0,
           f"a horizontal force pulse of {PUSH_SECONDS * 1000:.0f} ms on the pelvis, random direction, at 2-3 s "
           "(the magnitude is its impulse)", 0.0, 500.0),
    Family("person_mass", "×", (0.7, 0.8, 0.85, 0.9, 1.1, 1.15, 1.2, 1.3), "range", 1.0, (0.8, 1.2), 8.0,
           "the human segments' mass and inertia scaled, the exoskeleton and crutches unchanged", 0.3, 3.0),
    Family("body_mass", "×", (0.85, 1.15), "range", 1.0, None, 8.0,
           "every body's mass and inertia scaled (exoskeleton and crutches included)", 0.3, 3.0),
    Family("friction", "μ", (0.3, 0.4, 0.5, 0.75, 1.25), "range", 1.0, (0.5, math.inf), 8.0,
           "the sliding friction of the floor, the foot spheres and the crutch tips", 0.01, 5.0),
    Family("slope", "deg", (-6.0, -4.0, -3.0, -2.0, 2.0, 3.0, 4.0, 6.0), "range", 0.0, (-4.0, 4.0), 8.0,
           "the floor sloping along the walking direction, positive uphill (gravity tilted)", -30.0, 30.0),
    Family("latency", "ms", (10.0, 20.0, 30.0), "upper", 0.0, (0.0, 20.0), 8.0,
           "the policy's action reaching the motors late, in whole control steps", 0.0, 500.0),
    Family("noise", "× level", (1.0, 2.0), "upper", 0.0, (0.0, 1.0), 8.0,
           "uniform noise on the joint angles and velocities and the trunk IMU (level 1: legged_gym's scales)",
           0.0, 10.0),
    Family("motor_strength", "×", (0.8, 0.9, 1.2), "range", 1.0, None, 8.0,
           "the torque every motor delivers scaled", 0.1, 3.0),
)}
#: the smaller set of ``--quick``: two magnitudes each, the kick in four directions
QUICK = {"kick": (0.15, 0.45), "kick_repeated": (0.3,), "push": (30.0,), "person_mass": (0.85, 1.15),
         "body_mass": (0.85,), "friction": (0.4,), "slope": (-3.0, 3.0), "latency": (20.0,), "noise": (1.0,),
         "motor_strength": (0.8,)}
QUICK_DIRECTIONS = ("forward", "left", "back", "right")


@dataclass(frozen=True)
class Condition:
    family: str
    magnitude: float
    direction: str | None = None

    @property
    def key(self) -> str:
        d = f"/{self.direction}" if self.direction else ""
        return f"{self.family}{d}@{self.magnitude:g}"


NOMINAL = Condition("nominal", 0.0)


# =============================================================================================
# conditions → perturbations
# =============================================================================================
def _unit(angle_deg: float) -> tuple[float, float]:
    a = math.radians(angle_deg)
    return math.cos(a), math.sin(a)


def perturbation(c: Condition, rng: np.random.Generator, dt: float) -> Perturbation:
    """Condition ``c``'s world for one episode; the episode's kick times and push directions drawn from ``rng``."""
    f, m, step = c.family, c.magnitude, lambda s: int(round(s / dt))  # noqa: E731
    if f == "nominal":
        return Perturbation()
    if f == "kick":
        ux, uy = _unit(DIRECTIONS[c.direction])
        return Perturbation(kicks=(Kick(step(rng.uniform(2.0, 3.0)), m * ux, m * uy),))
    if f == "kick_repeated":
        t, kicks = rng.uniform(1.5, 2.5), []
        while t < FAMILIES[f].seconds:
            ux, uy = _unit(rng.uniform(0.0, 360.0))
            kicks.append(Kick(step(t), m * ux, m * uy))
            t += rng.uniform(3.0, 5.0)
        return Perturbation(kicks=tuple(kicks))
    if f == "push":
        n = step(PUSH_SECONDS)
        ux, uy = _unit(45.0 * rng.integers(8))
        force = m / (n * dt)
        return Perturbation(pushes=(Push(step(rng.uniform(2.0, 3.0)), n, force * ux, force * uy),))
    field = {"person_mass": "person_mass", "body_mass": "body_mass", "friction": "friction",
             "slope": "slope_deg", "motor_strength": "motor_strength", "noise": "noise_level"}
    if f in field:
        return Perturbation(**{field[f]: m})
    if f == "latency":
        return Perturbation(latency_steps=int(round(m / 1000.0 / dt)))
    raise StressError(f"unknown family {f!r}")


def conditions(families: Sequence[str] | None = None, quick: bool = False,
               magnitudes: dict[str, Sequence[float]] | None = None) -> list[Condition]:
    """The nominal condition, then every magnitude (and kick direction) of ``families`` (all by default)."""
    names = list(families or FAMILIES)
    check_families(names, magnitudes)
    out = [NOMINAL]
    for name in names:
        fam = FAMILIES[name]
        mags = (magnitudes or {}).get(name) or (QUICK[name] if quick else fam.magnitudes)
        dirs = (QUICK_DIRECTIONS if quick else tuple(DIRECTIONS)) if name == "kick" else (None,)
        out += [Condition(name, float(m), d) for d in dirs for m in mags]
    return out


def check_families(names: Sequence[str], magnitudes: dict[str, Sequence[float]] | None = None) -> None:
    """StressError (one line) for an unknown family or a magnitude outside its family's allowed range."""
    bad = [n for n in names if n not in FAMILIES]
    if bad:
        raise StressError(f"unknown famil{'y' if len(bad) == 1 else 'ies'} {', '.join(bad)}; allowed: "
                          f"{', '.join(FAMILIES)}")
    for name, mags in (magnitudes or {}).items():
        if name not in FAMILIES:
            raise StressError(f"unknown family {name!r} in magnitudes; allowed: {', '.join(FAMILIES)}")
        fam = FAMILIES[name]
        for m in mags:
            if not (isinstance(m, (int, float)) and math.isfinite(m) and fam.lo <= m <= fam.hi) or \
                    (fam.kind == "range" and name != "slope" and m <= 0):
                raise StressError(f"{name} magnitude {m!r} is not allowed: it must be a number in "
                                  f"[{fam.lo:g}, {fam.hi:g}] {fam.units}" + (" and > 0" if fam.kind == "range"
                                                                             and name != "slope" else ""))


def parse_magnitudes(text: str) -> dict[str, list[float]]:
    """``"kick=0.1,0.2;slope=-2,2"`` → {family: magnitudes}; StressError for anything else."""
    out: dict[str, list[float]] = {}
    for part in filter(None, (p.strip() for p in text.split(";"))):
        name, sep, values = part.partition("=")
        try:
            if not sep:
                raise ValueError
            out[name.strip()] = [float(v) for v in values.split(",")]
        except ValueError:
            raise StressError(f"--magnitudes {part!r} is not FAMILY=m1,m2,... (e.g. kick=0.1,0.2;slope=-2,2)") \
                from None
    check_families(list(out), out)
    return out


# =============================================================================================
# one batch of episodes of one policy
# =============================================================================================
@dataclass(frozen=True)
class Episode:
    condition: Condition
    index: int  # episode e: reset seed STRESS_SEED_BASE + seed_offset + e


def _recorder(sim, steps: int) -> dict[str, np.ndarray]:
    from exocrutch.model import SPRINGS

    n, k = sim.n, len(SPRINGS)
    rec = {key: np.zeros((steps, n)) for key in RECORDED}
    rec["torque"] = np.zeros((steps, n, sim.n_act))
    rec["joint_velocity"] = np.zeros((steps, n, sim.n_act))
    rec["contact_position"] = np.zeros((steps, n, k, 3))
    rec["contact_load"] = np.zeros((steps, n, k))
    rec["joint_angle"] = np.zeros((steps, n, len(sim.idx.joint_qpos)))
    return rec


RECORDED = ("x_velocity", "x_position", "y_position", "trunk_pitch", "crutch_displacement_r",
            "crutch_displacement_l", "crutch_force_r", "crutch_force_l", "foot_force_r", "foot_force_l")


def run_batch(policy, cfg, worlds: Sequence[Perturbation], seeds: Sequence[int], steps: int,
              world_rngs: Sequence[np.random.Generator | None] | None = None, keep_state: bool = False):
    """Run ``len(worlds)`` episodes of ``policy`` (``act`` on the batch, deterministic) in one Sim of ``cfg``,
    copy i reset with seed ``seeds[i]`` (the single env's generator) and run in ``worlds[i]`` for at most ``steps``
    control steps or until it falls. Returns (sim, record arrays (steps, N, ...), ends (N,) steps recorded,
    fell (N,) bool, x0 (N,) the root's forward position at reset); with ``keep_state`` the records hold the
    simulator's ``state`` too (to render)."""
    from gymnasium.utils import seeding

    from exocrutch.envs.core import Sim
    from exocrutch.envs.perturb import Perturber
    from exocrutch.study.evaluate import ContactKinematics

    n = len(worlds)
    sim = Sim(cfg, num_envs=n)
    perturber = Perturber(sim)
    for i in range(n):
        sim.reset_state(i, seeding.np_random(int(seeds[i]))[0])
        perturber.reset(i, worlds[i], (world_rngs or [None] * n)[i])
    x0 = sim.qpos()[:, 0].copy()
    qvel = np.array([sim.model.joint(sim.model.actuator(int(a)).name).dofadr[0] for a in sim.actuated])
    kin = ContactKinematics(sim.model)  # kinematics only: the same for every copy's (mass, friction) edits
    rec = _recorder(sim, steps)
    if keep_state:
        rec["state"] = np.zeros((steps, n, sim.nstate))
    ends, fell = np.full(n, steps), np.zeros(n, dtype=bool)
    alive = np.ones(n, dtype=bool)
    for t in range(steps):
        action = perturber.action(policy.act(perturber.observe(sim.observation()), deterministic=True))
        perturber.before_step()
        unstable = sim.step(action)
        perturber.after_step()
        _, q, healthy = sim.step_outcome(action)
        for key in RECORDED:
            rec[key][t] = q[key]
        rec["torque"][t] = sim.torque
        rec["joint_velocity"][t] = sim.qvel()[:, qvel]
        if keep_state:
            rec["state"][t] = sim.state
        for i in np.flatnonzero(alive):
            rec["contact_position"][t, i], rec["contact_load"][t, i], rec["joint_angle"][t, i] = \
                kin.read(sim.state[i])
        down = alive & (unstable | (cfg.terminate_when_unhealthy & ~healthy))
        ends[down], fell[down] = t + 1, True
        alive &= ~down
        if not alive.any():
            break
    return sim, rec, ends, fell, x0


def trajectory(sim, rec: dict, i: int, end: int, fell: bool, seed: int, x0: float):
    """Copy ``i``'s :class:`~exocrutch.study.evaluate.Trajectory` (its first ``end`` steps), with its own body
    weight, as :func:`exocrutch.study.evaluate.rollout` records one."""
    from exocrutch.study.evaluate import Trajectory

    cfg = sim.cfg
    arrays = {k: rec[k][:end, i] for k in RECORDED + ("torque", "joint_velocity", "contact_position",
                                                     "contact_load", "joint_angle")}
    return Trajectory(dt=float(sim.dt), body_weight=float(sim.body_weights[i]), **arrays, x0=x0, terminated=fell,
                      seed=seed, desired_velocity=float(cfg.desired_velocity),
                      orientation_target=float(cfg.orientation_target))


def episode_record(tr, condition: Condition, index: int) -> dict[str, Any]:
    """What the suite keeps of one episode."""
    from exocrutch.study.evaluate import episode_metrics
    from exocrutch.study.gaitanalysis import analyse

    m = episode_metrics(tr)
    ga = analyse(tr)
    return {"condition": condition.key, "family": condition.family, "direction": condition.direction,
            "magnitude": condition.magnitude, "episode": index, "seed": tr.seed, "upright": not tr.terminated,
            "time_to_fall": tr.duration if tr.terminated else None, "speed": m["mean_velocity"],
            "crutch_mean_bw": m["crutch_force_mean_bw"], "crutch_peak_bw": m["crutch_force_peak_bw"],
            "crutch_gait": bool(ga.crutch_gait), "pattern": ga.pattern, "gait_failed": " ".join(ga.failed),
            "foot_slip_cm_per_step": ga.metrics.get("foot_slip_cm_per_step")}


def run_episodes(run_dir: str, episodes: Sequence[Episode], seed: int = STRESS_SEED_BASE) -> list[dict]:
    """One task of the suite: ``episodes`` of the policy in ``run_dir``, batched in one Sim (all of one length:
    their families' ``seconds``); returns their :func:`episode_record` s."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):  # a 200-unit layer on a batch: BLAS threads only contend
        return _run_episodes(run_dir, episodes, seed)


def _run_episodes(run_dir: str, episodes: Sequence[Episode], seed: int) -> list[dict]:
    from exocrutch.envs.core import compiled_model
    from exocrutch.envs.exo_env import task_config
    from exocrutch.ppo import load_policy
    from exocrutch.study.evaluate import load_run_config

    env_kwargs = dict(load_run_config(Path(run_dir)).get("env_kwargs") or {})
    cfg = task_config(**env_kwargs)
    policy = load_policy(Path(run_dir) / "policy.pt")
    dt = compiled_model(cfg).opt.timestep * cfg.frame_skip
    lengths = {seconds_of(e.condition) for e in episodes}
    if len(lengths) != 1:
        raise StressError(f"one batch, one episode length: got {sorted(lengths)} s")
    seeds = [seed + e.index for e in episodes]
    rngs = [np.random.default_rng([s, 1]) for s in seeds]  # the world's draws: apart from the reset's stream
    worlds = [perturbation(e.condition, r, dt) for e, r in zip(episodes, rngs)]
    sim, rec, ends, fell, x0 = run_batch(policy, cfg, worlds, seeds, int(round(lengths.pop() / dt)), rngs)
    return [episode_record(trajectory(sim, rec, i, int(ends[i]), bool(fell[i]), seeds[i], float(x0[i])),
                           e.condition, e.index) for i, e in enumerate(episodes)]


def seconds_of(c: Condition) -> float:
    return FAMILIES[c.family].seconds if c.family in FAMILIES else NOMINAL_SECONDS


# =============================================================================================
# per condition, per policy
# =============================================================================================
def _mean(values) -> float | None:
    v = [x for x in values if x is not None and math.isfinite(x)]
    return float(np.mean(v)) if v else None


def summarise_condition(records: Sequence[dict]) -> dict[str, Any]:
    """One condition's episodes of one policy: counts, shares, means (time to fall over the falls, the feet's slip
    over the upright episodes: a fall's last steps are not walking)."""
    r0 = records[0]
    upright = sum(r["upright"] for r in records)
    return {"condition": r0["condition"], "family": r0["family"], "direction": r0["direction"],
            "magnitude": r0["magnitude"], "episodes": len(records), "upright": upright,
            "upright_share": upright / len(records),
            "time_to_fall": _mean(r["time_to_fall"] for r in records),
            "speed": _mean(r["speed"] for r in records),
            "crutch_mean_bw": _mean(r["crutch_mean_bw"] for r in records),
            "crutch_peak_bw": max((r["crutch_peak_bw"] for r in records if r["crutch_peak_bw"] is not None),
                                  default=None),
            "crutch_gait_share": sum(r["crutch_gait"] for r in records) / len(records),
            "foot_slip_cm_per_step": _mean(r.get("foot_slip_cm_per_step") for r in records if r["upright"])}


def margin(shares: dict[float, float], family: Family) -> float | tuple[float, float]:
    """The largest magnitude survived (share ≥ SURVIVED) with every smaller one survived too ("upper"; 0 when the
    smallest tested fails), or the survived range about the nominal value ("range")."""
    ok = {m: s >= SURVIVED for m, s in shares.items()}
    if family.kind == "upper":
        best = 0.0
        for m in sorted(ok):
            if not ok[m]:
                break
            best = m
        return best
    lo = hi = family.nominal
    for m in sorted((m for m in ok if m < family.nominal), reverse=True):
        if not ok[m]:
            break
        lo = m
    for m in sorted(m for m in ok if m > family.nominal):
        if not ok[m]:
            break
        hi = m
    return lo, hi


def _everyday(c: dict) -> bool:
    fam = FAMILIES.get(c["family"])
    return bool(fam and fam.everyday and fam.everyday[0] <= c["magnitude"] <= fam.everyday[1])


def summarise_policy(records: Sequence[dict]) -> dict[str, Any]:
    """Every condition's summary, each family's margin (the kick's per direction, and its smallest), the share
    upright and the verdict share over the everyday range (:data:`FAMILIES`' ``everyday``)."""
    by: dict[str, list] = {}
    for r in records:
        by.setdefault(r["condition"], []).append(r)
    conds = [summarise_condition(v) for v in by.values()]
    margins: dict[str, Any] = {}
    for name, fam in FAMILIES.items():
        mine = [c for c in conds if c["family"] == name]
        if not mine:
            continue
        if name == "kick":
            dirs = {c["direction"] for c in mine}
            per = {d: margin({c["magnitude"]: c["upright_share"] for c in mine if c["direction"] == d}, fam)
                   for d in DIRECTIONS if d in dirs}
            margins["kick_by_direction"] = per
            margins["kick"] = min(per.values())
            side = [per[d] for d in ("left", "right") if d in per]
            margins["kick_sideways"] = min(side) if side else None
        else:
            margins[name] = margin({c["magnitude"]: c["upright_share"] for c in mine}, fam)
    day = [r for r in records if _everyday(r)]
    smallest = {f: min(c["magnitude"] for c in conds if c["family"] == f) for f in FAMILIES
                if any(c["family"] == f for c in conds)}
    return {"conditions": conds, "margins": margins, "smallest": smallest, "everyday_episodes": len(day),
            "everyday_upright": _share(r["upright"] for r in day),
            "everyday_crutch_gait": _share(r["crutch_gait"] for r in day),
            "everyday_gait_failed": failed_criteria(r for r in day if r["upright"])}


def failed_criteria(records: Iterable[dict]) -> dict[str, int]:
    """How many of these episodes failed each gait criterion (:data:`~exocrutch.study.gaitanalysis.CRITERIA`),
    most frequent first; episodes of a file written before the suite kept the criteria count for none."""
    counts = Counter(k for r in records for k in (r.get("gait_failed") or "").split())
    return dict(counts.most_common())


def format_margin(name: str, value, smallest: float | None = None) -> str:
    """A margin in words: "0.3 m/s", "< 0.15 m/s" (the smallest tested failed), "0.85 … 1.2 ×", "1 × only"."""
    fam = FAMILIES[name if name in FAMILIES else "kick"]
    if value is None:
        return "n/a"
    if isinstance(value, (tuple, list)):
        if value[0] == value[1] == fam.nominal:
            return f"{fam.nominal:g} {fam.units} only"
        return f"{value[0]:g} … {value[1]:g} {fam.units}"
    if value == 0 and smallest is not None:
        return f"< {smallest:g} {fam.units}"
    return f"{value:g} {fam.units}"


def policy_line(summary: dict) -> str:
    """The one line a reader compares: each family's margin, the everyday share upright and its verdict share."""
    m = summary["margins"]
    order = ["kick", "kick_sideways"] + [f for f in FAMILIES if f != "kick"]
    low = summary.get("smallest", {})
    parts = [f"{k.replace('_', ' ')} {format_margin(k, m[k], low.get(k.split('_sideways')[0]))}"
             for k in order if k in m]
    day = summary["everyday_upright"]
    if day is not None:
        parts.append(f"everyday upright {100 * day:.0f} % (crutch gait {100 * summary['everyday_crutch_gait']:.0f} %"
                     f", {summary['everyday_episodes']} episodes)")
    return "; ".join(parts)


def _share(flags: Iterable[bool]) -> float | None:
    f = list(flags)
    return sum(f) / len(f) if f else None


# =============================================================================================
# the suite
# =============================================================================================
def tasks(run_dirs: Sequence[Path], conds: Sequence[Condition], episodes: int, batch: int = 64):
    """(run, episodes) tasks: per run, its episodes grouped by length and cut into batches of at most ``batch``."""
    out = []
    for run in run_dirs:
        groups: dict[float, list[Episode]] = {}
        for c in conds:
            groups.setdefault(seconds_of(c), []).extend(Episode(c, e) for e in range(episodes))
        for eps in groups.values():
            n = math.ceil(len(eps) / batch)
            size = math.ceil(len(eps) / n)
            out += [(str(run), eps[k:k + size]) for k in range(0, len(eps), size)]
    return out


def stress_runs(run_dirs: Sequence[Path], conds: Sequence[Condition], episodes: int = 5,
                seed: int = STRESS_SEED_BASE, jobs: int = 2, progress: bool = True) -> dict[str, list[dict]]:
    """Every episode of every run and condition, ``jobs`` processes at once (1: in this process); returns the
    episode records per run."""
    from tqdm.auto import tqdm

    work = tasks(run_dirs, conds, episodes)
    out: dict[str, list[dict]] = {str(r): [] for r in run_dirs}
    bar = tqdm(total=sum(len(e) for _, e in work), desc="stress", unit="ep", disable=not progress)
    if jobs <= 1:
        for run, eps in work:
            out[run] += run_episodes(run, eps, seed)
            bar.update(len(eps))
    else:
        import multiprocessing as mp

        with ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn")) as pool:
            futures = {pool.submit(run_episodes, run, eps, seed): (run, len(eps)) for run, eps in work}
            from concurrent.futures import as_completed

            for f in as_completed(futures):
                run, n = futures[f]
                out[run] += f.result()
                bar.update(n)
    bar.close()
    order = {c.key: k for k, c in enumerate(conds)}
    for run in out:  # the pool's order is the finishing order: sort for the same files every time
        out[run].sort(key=lambda r: (order[r["condition"]], r["episode"]))
    return out


#: what the suite writes beside a committed (git-tracked) file instead of replacing it: stress.local.json, ...
LOCAL = ".local"


def local_suffix(path: Path, overwrite: bool) -> str:
    """"" to write ``path`` itself; :data:`LOCAL` when it is a committed result and not ``overwrite``."""
    from exocrutch.study.evaluate import tracked_by_git

    return "" if overwrite or not tracked_by_git(path) else LOCAL


def write_run(run_dir: Path, records: list[dict], meta: dict, suffix: str = "") -> dict[str, Any]:
    """``RUN/stress.json`` (``stress<suffix>.json``): the settings, the policy's summary and every episode."""
    from exocrutch.envs.exo_env import task_config
    from exocrutch.study.evaluate import load_run_config

    cfg = task_config(**dict(load_run_config(run_dir).get("env_kwargs") or {}))
    summary = summarise_policy(records)
    result = {**meta, "run": run_dir.name, "preset": cfg.preset, "weight": cfg.w_crutch_reaction_force,
              **summary, "line": policy_line(summary), "episodes_detail": records}
    save_result(run_dir / f"stress{suffix}.json", result)
    return result


#: decimals kept in stress.json (small files for results/): 0.1 mm/s, 0.01 % BW
DECIMALS = 4


def save_result(path: Path, result: dict) -> None:
    """``stress.json``: the summary as is, the episodes as one table (columns, rows), floats rounded."""
    from exocrutch.study.evaluate import _jsonable

    def rounded(x):
        if isinstance(x, float):
            return round(x, DECIMALS)
        if isinstance(x, dict):
            return {k: rounded(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [rounded(v) for v in x]
        return x

    episodes = result["episodes_detail"]
    columns = list(dict.fromkeys(c for e in episodes for c in e))  # kept older episodes may lack a newer column
    table = {"columns": columns, "rows": [[e.get(c) for c in columns] for e in episodes]}
    body = rounded(_jsonable({**result, "episodes_detail": table}))
    path.write_text(json.dumps(body, separators=(",", ":"), ensure_ascii=False))


def load_result(path: Path) -> dict:
    """A ``stress.json`` with its episodes as records again (either layout)."""
    res = json.loads(Path(path).read_text())
    table = res.get("episodes_detail")
    if isinstance(table, dict):
        res["episodes_detail"] = [dict(zip(table["columns"], row)) for row in table["rows"]]
    return res


def kept_families(run_dir: Path, records: list[dict], meta: dict) -> tuple[list[dict], dict]:
    """``records`` of a rerun of some families, plus the episodes of the other families in the run's
    ``stress.json`` when it used the same reset seeds, episodes and quick setting; the meta follows (the families
    of both, the wall time of both)."""
    path = run_dir / "stress.json"
    old = load_result(path) if path.is_file() else None
    if old is None or any(old.get(k) != meta[k] for k in ("seed_base", "episodes", "quick")):
        return records, meta
    rerun = {r["family"] for r in records} | {"nominal"}
    kept = [r for r in old["episodes_detail"] if r["family"] not in rerun]
    families = list(dict.fromkeys(list(old.get("families") or []) + meta["families"]))
    return kept + records, {**meta, "families": families, "seconds": {**old.get("seconds", {}), **meta["seconds"]},
                            "wall_seconds": float(old.get("wall_seconds") or 0.0) + meta["wall_seconds"]}


def stress(target: str | Path, families: Sequence[str] | None = None, episodes: int = 5,
           seed: int = STRESS_SEED_BASE, jobs: int = 2, quick: bool = False,
           magnitudes: dict[str, Sequence[float]] | None = None, weights: Sequence[float] | None = None,
           out_dir: str | Path | None = None, progress: bool = True, pictures: bool = True,
           simulate: bool = True, overwrite: bool = False) -> dict[str, Any]:
    """The suite on a run folder or a sweep folder (its runs of ``weights``, all by default): writes each run's
    ``stress.json`` and, for a sweep (or ``out_dir``), ``stress.csv``, ``stress.md`` and the pictures; with
    ``simulate`` false only the last three, from the runs' ``stress.json``. Beside a committed file (results/) it
    writes ``stress.local.*`` instead, unless ``overwrite``."""
    from exocrutch.study.sweep import sweep_runs

    if episodes < 1:
        raise StressError(f"--episodes {episodes} is not allowed: it must be >= 1")
    if jobs < 1:
        raise StressError(f"--jobs {jobs} is not allowed: it must be >= 1")
    conds = conditions(families, quick, magnitudes)
    target = Path(target)
    single = (target / "config.yaml").is_file()
    runs = [target] if single else [Path(r["dir"]) for r in sweep_runs(target, list(weights or []) or None)]
    runs = [r for r in runs if (r / "policy.pt").is_file()]
    if not runs:
        raise StressError(f"{target}: no run with a policy.pt")
    folder = Path(out_dir) if out_dir is not None else (None if single else target)
    sweep_suffix = local_suffix((folder or target) / "stress.md", overwrite)
    if not simulate:
        from .stress_report import load_results, write_sweep

        results = load_results(runs)
        if not results:
            raise StressError(f"{target}: no run has a stress.json yet (run the suite first)")
        write_sweep(folder or target, runs, results, pictures=pictures, suffix=sweep_suffix)
        wall = float(next(iter(results.values())).get("wall_seconds") or 0.0)  # of the run that made them
        return {"wall_seconds": wall, "runs": results, "out_dir": folder or target}
    t0 = time.perf_counter()
    records = stress_runs(runs, conds, episodes, seed, jobs, progress)
    wall = time.perf_counter() - t0
    meta = {"seed_base": seed, "episodes": episodes, "families": list(families or FAMILIES), "quick": quick,
            "survived_share": SURVIVED, "wall_seconds": wall, "jobs": jobs, "policies": len(runs),
            "seconds": {c.family: seconds_of(c) for c in conds}}
    if families:  # some families again: each run keeps its other families' episodes of the same seeds
        merged = [kept_families(r, records[str(r)], meta) for r in runs]  # each against the same new meta
        records = {str(r): recs for r, (recs, _) in zip(runs, merged)}
        meta = merged[0][1]
    results = {str(r): write_run(r, records[str(r)], meta, local_suffix(r / "stress.json", overwrite)) for r in runs}
    if folder is not None:
        from .stress_report import write_sweep

        write_sweep(folder, runs, results, meta, pictures=pictures, suffix=sweep_suffix)
    return {"wall_seconds": wall, "runs": results, "out_dir": folder}
