"""The crutch load during a recovery (issue 30): does a policy lean on its crutches to catch a kick?

Each policy runs ``episodes`` episodes from the stress suite's reset seeds (``STRESS_SEED_BASE + e``, the same
episodes as its ``stress.json``) in the batched simulator (:func:`exocrutch.study.stress.run_batch`), once per
kick direction with the stress suite's kick (:func:`exocrutch.study.stress.perturbation`: the whole body's
horizontal velocity changed once) at a fixed time ``at`` instead of a random one, and once without a kick. Per
control step it records the load on both crutches (``crutch_force_r + crutch_force_l``) in % of the copy's own
body weight, until the episode ends or the copy falls (no load is counted after a fall). The kicked and the
unkicked episodes share their reset seeds (common random numbers), so up to the kick they are the same episode
and the difference after it is the load of the recovery.

Per policy and direction: the share upright to the end (``at`` + ``record`` s), the mean load in the ``before``
s before the kick, the mean and the peak in the ``after`` s after it (each episode's own, then the mean over
episodes), the same windows of the unkicked episodes and their difference ("extra"). Files: ``RUN/recovery.json``
(the summary and every episode's loads from ``before`` s before the kick to the end, 0.01 % BW); for a group
``recovery.md`` (per set, crutch weight and direction, the seeds pooled) and ``recovery.png`` (the load against
time from the kick). Beside a committed file it writes ``recovery.local.*`` unless ``overwrite``
(:func:`exocrutch.study.stress.local_suffix`). docs/robustness.md, "Crutch load during a recovery".
"""

from __future__ import annotations

import json
import math
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from exocrutch.envs.perturb import Perturbation
from exocrutch.study.stress import DIRECTIONS, FAMILIES, STRESS_SEED_BASE, Condition, local_suffix, perturbation, \
    run_batch

#: the defaults: the issue's everyday kick (the stress suite's everyday range ends at 0.3 m/s), the four main directions
DEFAULT_SPEED = 0.3
DEFAULT_DIRECTIONS = ("left", "right", "forward", "back")
DEFAULT_EPISODES = 8
#: the label of the episodes without a kick (in place of a direction)
UNKICKED = "unkicked"


class RecoveryError(ValueError):
    """A bad recovery request (one-line message naming the value and what is allowed)."""


@dataclass(frozen=True)
class Timing:
    """When the kick comes and the windows around it [s]. ``at``: the kick, from the reset (3 s: past the first
    step's start-up, the stress suite's kicks come at 2-3 s); ``before``: the window before it (half a gait
    cycle of ~2 s); ``after``: the window of the recovery (a gait cycle); ``record``: how long after the kick the
    episode runs (the stress suite's 6 s kick episodes at ``at`` = 3)."""

    at: float = 3.0
    before: float = 1.0
    after: float = 2.0
    record: float = 3.0

    def steps(self, dt: float) -> dict[str, int]:
        s = {k: int(round(getattr(self, k) / dt)) for k in ("at", "before", "after", "record")}
        return {**s, "total": s["at"] + s["record"]}


def check_request(speed: float, directions: Sequence[str], episodes: int, jobs: int, timing: Timing) -> None:
    """RecoveryError (one line) for a speed outside the kick family's range, an unknown direction, fewer than one
    episode or job, or a kick too early for its window before."""
    fam = FAMILIES["kick"]
    if not (isinstance(speed, (int, float)) and math.isfinite(speed) and fam.lo <= speed <= fam.hi):
        raise RecoveryError(f"--speed {speed!r} is not allowed: it must be a number in [{fam.lo:g}, {fam.hi:g}] m/s")
    bad = [d for d in directions if d not in DIRECTIONS]
    if bad or not directions:
        raise RecoveryError(f"--directions {','.join(bad) or '(none)'}: unknown direction; allowed: "
                            f"{', '.join(DIRECTIONS)}")
    for name, value in (("episodes", episodes), ("jobs", jobs)):
        if value < 1:
            raise RecoveryError(f"--{name} {value} is not allowed: it must be >= 1")
    if not (math.isfinite(timing.at) and timing.before <= timing.at <= 60.0):
        raise RecoveryError(f"--at {timing.at!r} is not allowed: it must be in [{timing.before:g}, 60] s (the "
                            f"window before the kick is {timing.before:g} s)")


def kick_world(direction: str, speed: float, step: int, dt: float) -> Perturbation:
    """The stress suite's kick of ``speed`` m/s in ``direction``, at control step ``step`` instead of its random
    time."""
    world = perturbation(Condition("kick", float(speed), direction), np.random.default_rng(0), dt)
    return replace(world, kicks=(replace(world.kicks[0], step=int(step)),))


# =============================================================================================
# one direction of one policy
# =============================================================================================
def simulate(run_dir: str, direction: str | None, speed: float, timing: Timing, episodes: int,
             seed: int = STRESS_SEED_BASE) -> dict[str, Any]:
    """``episodes`` episodes of the policy in ``run_dir`` (reset seeds ``seed + e``), kicked in ``direction``
    (None: not kicked), in one batch. Returns direction, dt, the crutch load (episodes, steps from ``before`` s
    before the kick to the end) [% of each copy's body weight, NaN after a fall] and fell."""
    from threadpoolctl import threadpool_limits

    from exocrutch.envs.core import compiled_model
    from exocrutch.envs.exo_env import task_config
    from exocrutch.ppo import load_policy
    from exocrutch.study.evaluate import load_run_config

    cfg = task_config(**dict(load_run_config(Path(run_dir)).get("env_kwargs") or {}))
    policy = load_policy(Path(run_dir) / "policy.pt")
    dt = float(compiled_model(cfg).opt.timestep * cfg.frame_skip)
    n = timing.steps(dt)
    world = Perturbation() if direction is None else kick_world(direction, speed, n["at"], dt)
    with threadpool_limits(limits=1, user_api="blas"):  # a small layer on a batch: BLAS threads only contend
        sim, rec, ends, fell, _ = run_batch(policy, cfg, [world] * episodes, [seed + e for e in range(episodes)],
                                            n["total"])
    load = 100.0 * (rec["crutch_force_r"] + rec["crutch_force_l"]) / sim.body_weights  # (steps, episodes)
    load[np.arange(n["total"])[:, None] >= ends[None, :]] = np.nan
    return {"direction": direction or UNKICKED, "dt": dt, "load": load[n["at"] - n["before"]:].T, "fell": fell}


def _episode_windows(load: np.ndarray, n: dict[str, int]) -> dict[str, np.ndarray]:
    """Per episode: the mean load in the window before the kick, the mean and the peak in the window after;
    ``load`` starts ``before`` steps before the kick. Record t is the state after control step t and the kick
    comes before step ``at``: column ``before`` is the first state after it."""
    import warnings

    b = n["before"]
    before, after = load[:, :b], load[:, b:b + n["after"]]
    with warnings.catch_warnings():  # an episode that fell before a window has no load in it: NaN
        warnings.simplefilter("ignore", RuntimeWarning)
        return {"before_mean": np.nanmean(before, axis=1), "after_mean": np.nanmean(after, axis=1),
                "after_peak": np.nanmax(after, axis=1)}


def _mean(values: np.ndarray) -> float | None:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else None


def summarise(parts: Sequence[dict], timing: Timing) -> dict[str, dict]:
    """Per direction, "all" (the directions pooled) and :data:`UNKICKED`: episodes, upright, upright_share and the
    windows' means over episodes. The kicked ones also ``extra_*`` (kicked − unkicked means) and
    ``extra_*_upright``: the mean over the episode pairs where both stayed upright of the kicked episode's value
    minus its unkicked twin's (the same reset seed), the recovery's load without the falls' truncated windows."""
    n = timing.steps(parts[0]["dt"])
    by = {p["direction"]: p for p in parts}
    base = by.pop(UNKICKED)
    if by:
        by["all"] = {"load": np.concatenate([p["load"] for p in by.values()]),
                     "fell": np.concatenate([p["fell"] for p in by.values()])}
    wu = _episode_windows(base["load"], n)
    out = {UNKICKED: _counts(base["fell"], wu)}
    for d, p in by.items():
        w = _episode_windows(p["load"], n)
        twins = len(p["fell"]) // len(base["fell"])  # "all": the unkicked episodes once per direction
        both = ~p["fell"] & ~np.tile(base["fell"], twins)
        out[d] = _counts(p["fell"], w)
        for k in ("after_mean", "after_peak"):
            a, b = out[d][k], out[UNKICKED][k]
            out[d][f"extra_{k}"] = None if a is None or b is None else a - b
            out[d][f"extra_{k}_upright"] = _mean((w[k] - np.tile(wu[k], twins))[both])
    return out


def _counts(fell: np.ndarray, windows: dict[str, np.ndarray]) -> dict[str, Any]:
    up = int((~fell).sum())
    return {"episodes": len(fell), "upright": up, "upright_share": up / len(fell),
            **{k: _mean(v) for k, v in windows.items()}}


# =============================================================================================
# the policies
# =============================================================================================
def policy_runs(target: str | Path) -> list[Path]:
    """A run folder (config.yaml) itself, or the run folders with a policy.pt in ``target/runs/*/`` (a sweep) and
    ``target/*/`` (a queue's folder, e.g. runs/gait_robust)."""
    t = Path(target)
    if not t.is_dir():
        raise RecoveryError(f"{t}: folder not found (a run folder, or a folder of runs)")
    if (t / "config.yaml").is_file():
        found = [t]
    else:
        found = sorted({p.parent for pattern in ("runs/*/config.yaml", "*/config.yaml") for p in t.glob(pattern)})
    runs = [r for r in found if (r / "policy.pt").is_file()]
    if not runs:
        raise RecoveryError(f"{t}: no run with a policy.pt (a run folder, or a folder with runs/*/ or */ runs)")
    return runs


def simulate_all(runs: Sequence[Path], directions: Sequence[str], speed: float, timing: Timing, episodes: int,
                 seed: int, jobs: int, progress: bool = True) -> dict[str, list[dict]]:
    """Every run's unkicked episodes and kicked ones per direction, one task each, ``jobs`` processes at once (1:
    in this process, as the stress suite); returns the parts per run, unkicked first, then ``directions``."""
    from tqdm.auto import tqdm

    work = [(str(r), d) for r in runs for d in (None, *directions)]
    parts: dict[tuple[str, str | None], dict] = {}
    bar = tqdm(total=len(work) * episodes, desc="recovery", unit="ep", disable=not progress)
    if jobs <= 1:
        for run, d in work:
            parts[run, d] = simulate(run, d, speed, timing, episodes, seed)
            bar.update(episodes)
    else:
        import multiprocessing as mp

        with ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn")) as pool:
            futures = {pool.submit(simulate, run, d, speed, timing, episodes, seed): (run, d) for run, d in work}
            for f in as_completed(futures):
                parts[futures[f]] = f.result()
                bar.update(episodes)
    bar.close()
    return {str(r): [parts[str(r), d] for d in (None, *directions)] for r in runs}


def run_result(run_dir: Path, parts: Sequence[dict], meta: dict, timing: Timing) -> dict[str, Any]:
    """What ``recovery.json`` holds for one run: the settings, its weight, the summary and every episode's loads
    from ``before`` s before the kick (rounded to 0.01 % BW; null after a fall)."""
    from exocrutch.envs.exo_env import task_config
    from exocrutch.study.evaluate import load_run_config

    cfg = task_config(**dict(load_run_config(run_dir).get("env_kwargs") or {}))
    dt = parts[0]["dt"]
    return {**meta, "run": run_dir.name, "preset": cfg.preset, "weight": float(cfg.w_crutch_reaction_force),
            "dt": dt, "summary": summarise(parts, timing),
            "series": {"t0": -timing.before, "dt": dt,
                       "load": {p["direction"]: np.round(p["load"], 2) for p in parts},
                       "fell": {p["direction"]: p["fell"] for p in parts}}}


def save_json(path: Path, result: dict) -> None:
    from exocrutch.study.evaluate import _jsonable

    def plain(x):
        if isinstance(x, np.ndarray):
            return plain(x.tolist())
        if isinstance(x, dict):
            return {k: plain(v) for k, v in x.items()}
        if isinstance(x, list):
            return [plain(v) for v in x]
        return round(x, 4) if isinstance(x, float) else x

    path.write_text(json.dumps(_jsonable(plain(result)), separators=(",", ":")))


def load_json(path: Path) -> dict:
    """A ``recovery.json`` with its loads as arrays again (NaN after a fall)."""
    res = json.loads(Path(path).read_text())
    s = res["series"]
    s["load"] = {d: np.array(v, dtype=float) for d, v in s["load"].items()}  # null → NaN
    s["fell"] = {d: np.array(v, dtype=bool) for d, v in s["fell"].items()}
    return res


# =============================================================================================
# a group: the sets' table and picture
# =============================================================================================
def by_weight(results: Sequence[dict]) -> dict[float, list[dict]]:
    g: dict[float, list[dict]] = {}
    for res in results:
        g.setdefault(float(res["weight"]), []).append(res)
    return dict(sorted(g.items()))


def pooled(results: Sequence[dict], timing: Timing) -> dict[str, dict]:
    """:func:`summarise` over the episodes of several runs (one crutch weight of one set) together."""
    series = [r["series"] for r in results]
    parts = [{"direction": d, "dt": results[0]["dt"], "load": np.concatenate([s["load"][d] for s in series]),
              "fell": np.concatenate([s["fell"][d] for s in series])} for d in series[0]["load"]]
    return summarise(parts, timing)


def _n(count: int, noun: str) -> str:
    return f"{count} {noun}{'' if count == 1 else 's'}"


def _f(x: float | None, sign: bool = False) -> str:
    return "n/a" if x is None else (f"{x:+.1f}" if sign else f"{x:.1f}")


def markdown(sets: dict[str, list[dict]], meta: dict, timing: Timing) -> str:
    """Per set, crutch weight and kick direction (the seeds pooled): episodes upright, kicked and not, and the
    windows' crutch loads."""
    from .stress_report import _label

    lines = [f"# Crutch load during a recovery: a {meta['speed']:g} m/s kick at {timing.at:g} s", "",
             f"The load on both crutches in % of body weight: each episode's mean (or peak) over a window, then the "
             f"mean over episodes; {meta['episodes']} episodes per policy and direction (reset seeds "
             f"{meta['seed_base']}…), the same episodes without the kick beside them. Before: the "
             f"{timing.before:g} s before the kick (the same with and without it); after: the {timing.after:g} s "
             f"after it, up to a fall; extra: kicked − not kicked, in brackets over the pairs that both stayed "
             f"upright (each kicked episode minus its unkicked twin); upright: to {timing.record:g} s after the kick.",
             "", "| set | policy | kick | upright, kicked (not kicked) | before | after: kicked / not kicked | extra "
             "(upright pairs) | peak after: kicked / not kicked | extra peak (upright pairs) |", "|---" * 9 + "|"]
    for name, results in sets.items():
        for w, group in by_weight(results).items():
            s = pooled(group, timing)
            u = s[UNKICKED]
            for d in [k for k in s if k not in (UNKICKED, "all")] + ["all"]:
                k = s[d]
                lines.append(f"| {name} | {_label(w)}, {_n(len(group), 'seed')} | {d} | {k['upright']}/{k['episodes']} "
                             f"({u['upright']}/{u['episodes']}) | {_f(k['before_mean'])} | {_f(k['after_mean'])} / "
                             f"{_f(u['after_mean'])} | {_f(k['extra_after_mean'], True)} "
                             f"({_f(k['extra_after_mean_upright'], True)}) | {_f(k['after_peak'])} / "
                             f"{_f(u['after_peak'])} | {_f(k['extra_after_peak'], True)} "
                             f"({_f(k['extra_after_peak_upright'], True)}) |")
    return "\n".join(lines) + "\n"


def summary_lines(sets: dict[str, list[dict]], timing: Timing) -> list[str]:
    """One line per set and crutch weight: every kicked direction pooled beside the unkicked episodes."""
    from .stress_report import _label

    lines = []
    for name, results in sets.items():
        for w, group in by_weight(results).items():
            s = pooled(group, timing)
            k, u = s["all"], s[UNKICKED]
            lines.append(f"{name}, {_label(w)}: upright {k['upright']}/{k['episodes']} kicked ({u['upright']}/"
                         f"{u['episodes']} not); crutch load % BW {timing.before:g} s before {_f(k['before_mean'])}"
                         f", {timing.after:g} s after {_f(k['after_mean'])} (not kicked {_f(u['after_mean'])}; "
                         f"extra {_f(k['extra_after_mean'], True)}, over the upright pairs "
                         f"{_f(k['extra_after_mean_upright'], True)}), peak {_f(k['after_peak'])} (not kicked "
                         f"{_f(u['after_peak'])}; upright pairs {_f(k['extra_after_peak_upright'], True)})")
    return lines


def _curve(load: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean and interquartile range over episodes per time step, NaN where every episode has fallen."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(load, axis=0), np.nanpercentile(load, 25, axis=0), np.nanpercentile(load, 75, axis=0)


def plot(sets: dict[str, list[dict]], meta: dict, out: Path) -> Path:
    """One panel per set: crutch load against time from the kick, per crutch weight the kicked episodes' mean
    (solid; band: their interquartile range) and the unkicked episodes' mean (dashed)."""
    from .plots import pyplot, save_figure
    from .stress_report import _label, _small_png

    plt = pyplot()
    fig, axes = plt.subplots(1, len(sets), figsize=(5.6 * len(sets), 4.8), sharey=True, squeeze=False)
    weights = sorted({float(r["weight"]) for results in sets.values() for r in results})
    for ax, (name, results) in zip(axes[0], sets.items()):
        for w, group in by_weight(results).items():
            k = weights.index(w)  # a weight's colour is the same in every panel
            pairs = [(r["series"], d) for r in group for d in r["series"]["load"] if d != UNKICKED]
            kicked = np.concatenate([s["load"][d] for s, d in pairs])
            fell = np.concatenate([s["fell"][d] for s, d in pairs])
            quiet = np.concatenate([r["series"]["load"][UNKICKED] for r in group])
            s = group[0]["series"]
            t = s["t0"] + (np.arange(kicked.shape[1]) + 1) * s["dt"]
            mean, q1, q3 = _curve(kicked)
            ax.fill_between(t, q1, q3, color=f"C{k}", alpha=0.15, linewidth=0)
            ax.plot(t, mean, color=f"C{k}", lw=1.6, label=f"{_label(w)}, kicked ({_n(len(kicked), 'episode')})")
            ax.plot(t, _curve(quiet)[0], color=f"C{k}", lw=1.2, ls="--", label=f"{_label(w)}, not kicked")
            last = [t[np.flatnonzero(np.isfinite(row))[-1]] for row in kicked[fell] if np.isfinite(row).any()]
            ax.plot(last, np.full(len(last), 1.5 + k), "v", color=f"C{k}", ms=5, ls="none",
                    label=f"{_label(w)}: falls after the kick ({len(last)})" if last else None)
        ax.axvline(0.0, color="0.3", lw=0.8)
        ax.text(0.02, 0.98, "kick", transform=ax.get_xaxis_transform(), va="top", fontsize=8, color="0.3")
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("time from the kick (s)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2, frameon=False)
    axes[0][0].set_ylabel("load on both crutches (% of body weight)")
    axes[0][0].set_ylim(bottom=0)
    fig.suptitle(f"Crutch load around a {meta['speed']:g} m/s kick ({', '.join(meta['directions'])})\n"
                 "mean over the episodes still upright; band: interquartile range of the kicked ones", fontsize=9)
    fig.tight_layout()
    return _small_png(save_figure(plt, fig, out))


def _set_names(targets: Sequence[Path]) -> list[str]:
    names = [Path(t).resolve().name for t in targets]
    return [n if names.count(n) == 1 else str(t) for n, t in zip(names, targets)]


def recovery(targets: Sequence[str | Path], speed: float = DEFAULT_SPEED,
             directions: Sequence[str] = DEFAULT_DIRECTIONS, episodes: int = DEFAULT_EPISODES,
             timing: Timing = Timing(), seed: int = STRESS_SEED_BASE, jobs: int = 2,
             out_dir: str | Path | None = None, overwrite: bool = False, progress: bool = True) -> dict[str, Any]:
    """The recovery loads of every policy of ``targets`` (run folders or folders of runs; one set each): writes
    each run's ``recovery.json`` and, in ``out_dir`` (default: the one target), ``recovery.md`` and
    ``recovery.png``. Checks everything before it simulates."""
    check_request(speed, directions, episodes, jobs, timing)
    targets = [Path(t) for t in targets]
    if not targets:
        raise RecoveryError("no target: give a run folder or a folder of runs")
    found = {name: policy_runs(t) for name, t in zip(_set_names(targets), targets)}
    if out_dir is None and len(targets) > 1:
        raise RecoveryError("--out is needed with several targets: the folder for recovery.md and recovery.png")
    out = Path(out_dir) if out_dir is not None else targets[0]
    if out.exists() and not out.is_dir():
        raise RecoveryError(f"--out {out} is a file; give a folder")
    runs = list(dict.fromkeys(r for rs in found.values() for r in rs))
    t0 = time.perf_counter()
    parts = simulate_all(runs, directions, speed, timing, episodes, seed, jobs, progress)
    meta = {"speed": float(speed), "directions": list(directions), "episodes": episodes, "seed_base": seed,
            "at": timing.at, "before": timing.before, "after": timing.after, "record": timing.record,
            "wall_seconds": time.perf_counter() - t0, "jobs": jobs}
    results, files = {}, []
    for r in runs:
        results[r] = run_result(r, parts[str(r)], meta, timing)
        files.append(r / f"recovery{local_suffix(r / 'recovery.json', overwrite)}.json")
        save_json(files[-1], results[r])
    sets = {name: [results[r] for r in rs] for name, rs in found.items()}
    out.mkdir(parents=True, exist_ok=True)
    suffix = local_suffix(out / "recovery.md", overwrite)
    (out / f"recovery{suffix}.md").write_text(markdown(sets, meta, timing))
    files += [out / f"recovery{suffix}.md", plot(sets, meta, out / f"recovery{suffix}.png")]
    return {"sets": sets, "files": files, "wall_seconds": meta["wall_seconds"], "meta": meta}
