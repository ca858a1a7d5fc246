"""Table V from a sweep: one row per weight, mean ± std over seeds, crutch-cost reduction vs the baseline
with a 95 % bootstrap interval -- over all policies and over the crutch-gait policies only -- and a gait table
with one row per policy (its gait figures, pattern and crutch-gait verdict)."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from exocrutch import EPISODE_STEPS

from .evaluate import TABLE_V, evaluate_run, read_evaluation
from .sweep import SweepError, sweep_runs

#: extra columns (beyond the paper) of the extended table: (key, heading, format)
EXTRA = (("crutch_force_mean_bw", "Mean crutch load (% BW)", "{:.1f}"),
         ("crutch_force_peak_bw", "Peak crutch load (% BW)", "{:.1f}"),
         ("crutch_force_mean", "Mean crutch force (N)", "{:.1f}"),
         ("foot_force_mean_bw", "Mean foot load (% BW)", "{:.1f}"),
         ("distance", "Distance (m)", "{:.2f}"),
         ("fall_rate", "Fall rate", "{:.2f}"),
         ("crutch_contact_rate", "Crutch contact (share of steps)", "{:.2f}"),
         ("mean_velocity", "Mean CoM speed (m/s)", "{:.3f}"),
         ("cadence", "Cadence (steps/min)", "{:.1f}"),
         ("step_length", "Step length (m)", "{:.3f}"),
         ("swing_clearance_cm", "Swing clearance (cm)", "{:.2f}"),
         ("foot_slip_cm_per_step", "Foot slip (cm/step)", "{:.1f}"),
         ("crutch_gait_rate", "Crutch-gait episodes (share)", "{:.2f}"),
         ("cost_of_transport", "Mech. CoT", "{:.2f}"))
def _pair(key: str, f: str):
    """A 'right / left' cell of the crutch metric ``crutch_<side>_<key>``."""
    return lambda m: " / ".join(_fmt(m.get(f"crutch_{side}_{key}"), f) for side in "rl")


#: the per-policy gait tables: (heading, cell of a run's evaluation metrics ``m``), feet and crutches
GAIT_COLUMNS = (
    ("Step length (m)", lambda m: _fmt(m.get("step_length"), "{:.3f}")),
    ("Stride (m)", lambda m: _fmt(m.get("stride_length"), "{:.3f}")),
    ("Cadence (steps/min)", lambda m: _fmt(m.get("cadence"), "{:.1f}")),
    ("Stance / double support (share)", lambda m: f"{_fmt(m.get('stance_share'), '{:.2f}')} / "
                                                 f"{_fmt(m.get('double_support_share'), '{:.2f}')}"),
    ("Swing clearance (cm)", lambda m: _fmt(m.get("swing_clearance_cm"), "{:.2f}")),
    ("Foot slip (cm/step)", lambda m: _fmt(m.get("foot_slip_cm_per_step"), "{:.1f}")),
    ("Slip share of foot travel", lambda m: _fmt(m.get("foot_slip_share"), "{:.2f}")),
)
CRUTCH_COLUMNS = (
    ("Touchdowns per stride", _pair("touchdowns_per_stride", "{:.2f}")),
    ("Strides with a landing ahead of the pelvis (share)", _pair("landing_share", "{:.2f}")),
    ("Tip ahead of the pelvis at touchdown (m)", _pair("ahead_of_pelvis", "{:.2f}")),
    ("Tip ahead of the feet at touchdown (m)", _pair("ahead_of_feet", "{:.2f}")),
    ("Highest tip (m)", _pair("max_lift", "{:.2f}")),
    ("Loaded (share of time)", _pair("loaded_share", "{:.2f}")),
    ("Peak load per placement (% BW)", _pair("placement_peak_load_bw", "{:.1f}")),
    ("Mean load per placement (% BW)", _pair("placement_mean_load_bw", "{:.1f}")),
)
TABLE_V_FMT = {"crutch_cost": "{:.3f}", "velocity_mape": "{:.2f}", "orientation_mape": "{:.2f}",
               "lateral_displacement": "{:.3f}"}
#: Table V of the paper, for side-by-side comparison: weight -> (cost, vel %, orient %, lateral m)
PAPER_TABLE_V = {0.0: (0.769, 17.10, 16.71, 0.03), 4e4: (0.501, 11.11, 34.96, 0.07),
                 3e4: (0.588, 17.26, 12.19, 0.17), 2e4: (0.619, 16.78, 22.51, 0.07),
                 1e4: (0.665, 15.58, 23.82, 0.05)}


def reduction(base: Sequence[float], treat: Sequence[float]) -> float:
    """Reduction of the mean crutch cost against the baseline, in percent: ``100 (1 − mean(treat)/mean(base))``."""
    b, t = np.mean(np.asarray(base, np.float64)), np.mean(np.asarray(treat, np.float64))
    return float(100.0 * (1.0 - t / b)) if b != 0 else float("nan")


def bootstrap_reduction(base: Sequence[float], treat: Sequence[float], n_boot: int = 10_000, seed: int = 0,
                        level: float = 0.95) -> tuple[float, float, float]:
    """(point estimate, lower, upper) of :func:`reduction` with a percentile bootstrap: the seeds of each
    group are resampled with replacement independently (numpy ``default_rng(seed)``). With a single seed in
    either group there is nothing to resample: the interval is (NaN, NaN)."""
    base = np.asarray(base, np.float64)
    treat = np.asarray(treat, np.float64)
    base, treat = base[np.isfinite(base)], treat[np.isfinite(treat)]
    if base.size == 0 or treat.size == 0:
        return float("nan"), float("nan"), float("nan")
    point = reduction(base, treat)
    if base.size < 2 or treat.size < 2:
        return point, float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    mb = base[rng.integers(0, base.size, (n_boot, base.size))].mean(1)
    mt = treat[rng.integers(0, treat.size, (n_boot, treat.size))].mean(1)
    return _percentile_interval(point, mt, mb, level)


def _percentile_interval(point: float, treat_means: np.ndarray, base_means: np.ndarray,
                         level: float) -> tuple[float, float, float]:
    """(point, lower, upper): the percentile interval of :func:`reduction` over the resamples' group means."""
    with np.errstate(divide="ignore", invalid="ignore"):
        r = 100.0 * (1.0 - treat_means / base_means)
    r = r[np.isfinite(r)]
    if r.size == 0:
        return point, float("nan"), float("nan")
    a = (1.0 - level) / 2.0
    lo, hi = np.quantile(r, [a, 1.0 - a])
    return point, float(lo), float(hi)


def paired_bootstrap_reduction(base: Sequence[float], treat: Sequence[float], n_boot: int = 10_000, seed: int = 0,
                               level: float = 0.95) -> tuple[float, float, float]:
    """(point estimate, lower, upper) of :func:`reduction` where ``base[i]`` and ``treat[i]`` belong together (one
    user's crutch cost under the baseline and under the agent): the pairs are resampled with replacement, so the
    interval spans the spread over users, not the spread between two independent groups. Pairs with a NaN are
    dropped; fewer than two pairs: the interval is (NaN, NaN)."""
    pairs = np.column_stack([np.asarray(base, np.float64), np.asarray(treat, np.float64)])
    pairs = pairs[np.isfinite(pairs).all(1)]
    if len(pairs) == 0:
        return float("nan"), float("nan"), float("nan")
    point = reduction(pairs[:, 0], pairs[:, 1])
    if len(pairs) < 2:
        return point, float("nan"), float("nan")
    idx = np.random.default_rng(seed).integers(0, len(pairs), (n_boot, len(pairs)))
    return _percentile_interval(point, pairs[idx, 1].mean(1), pairs[idx, 0].mean(1), level)


def collect(sweep_dir: str | Path, evaluate_missing: bool = True, episodes: int = 5, max_steps: int = EPISODE_STEPS,
            progress: bool = True, weights: list[float] | None = None) -> dict[float, list[dict[str, Any]]]:
    """weight -> list of {"seed", "metrics", "run", "gait"} of the finished runs (evaluating those without
    ``evaluation.json`` when ``evaluate_missing``); ``gait`` is the policy's gait verdict (None in an
    evaluation made before the gait analysis)."""
    runs = [r for r in sweep_runs(sweep_dir, weights) if (Path(r["dir"]) / "policy.pt").is_file()]
    if not runs:
        raise SweepError(f"{sweep_dir}: no finished run (no policy.pt) to tabulate")
    todo = [r for r in runs if read_evaluation(r["dir"]) is None]
    if todo and evaluate_missing:
        it = todo
        if progress:
            from tqdm.auto import tqdm
            it = tqdm(todo, desc="evaluate", unit="run")
        for r in it:
            evaluate_run(r["dir"], episodes=episodes, max_steps=max_steps, progress=False)
    out: dict[float, list] = {}
    for r in runs:
        ev = read_evaluation(r["dir"])
        if ev is None:
            continue
        m = {k: (float("nan") if v is None else float(v)) for k, v in ev["metrics"].items()}
        out.setdefault(float(r["weight"]), []).append({"seed": r["seed"], "metrics": m, "run": r["name"],
                                                       "iteration": ev.get("policy_iteration"),
                                                       "gait": ev.get("gait")})
    return dict(sorted(out.items()))


def _ms(vals: list[float]) -> tuple[float, float]:
    """Mean and sample std of the finite values; the std of a single value is NaN (undefined), not 0."""
    v = np.asarray(vals, np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return float("nan"), float("nan")
    return float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else float("nan")


def iterations_text(entries: list[dict]) -> str:
    """The PPO iterations the policies of a row were trained for: "900", or "600–900" if they differ."""
    its = sorted({int(e["iteration"]) for e in entries if e.get("iteration") is not None})
    if not its:
        return "?"
    return str(its[0]) if len(its) == 1 else f"{its[0]}–{its[-1]}"


def label(weight: float) -> str:
    if weight == 0:
        return "No crutch loss"
    return "w = " + f"{weight:.3g}".replace("e+0", "e").replace("e+", "e")


def build_rows(groups: dict[float, list[dict]], n_boot: int = 10_000, seed: int = 0) -> list[dict[str, Any]]:
    """One row per weight: n seeds, mean/std of every metric, crutch-cost reduction vs the baseline (w=0)
    with its bootstrap interval, over all policies and over the crutch-gait policies of both (NaN when there is
    no baseline, or no crutch-gait policy on either side)."""
    base = groups.get(0.0)
    rows = []
    keys = [k for k, _ in TABLE_V] + [k for k, _, _ in EXTRA]
    for w, entries in groups.items():
        row: dict[str, Any] = {"weight": w, "experiment": label(w), "seeds": len(entries),
                               "seed_list": " ".join(str(e["seed"]) for e in entries),
                               "iterations": iterations_text(entries)}
        for k in keys:
            row[f"{k}_mean"], row[f"{k}_std"] = _ms([e["metrics"].get(k, float("nan")) for e in entries])
        verdicts = [e["gait"]["crutch_gait"] for e in entries if e.get("gait")]
        row["crutch_gait_policies"], row["gait_evaluated_policies"] = sum(verdicts), len(verdicts)
        for suffix, only_gait in (("", False), ("_gait", True)):
            if base is not None and w != 0.0:
                p, lo, hi = bootstrap_reduction(_costs(base, only_gait), _costs(entries, only_gait), n_boot, seed)
            else:
                p = lo = hi = float("nan")
            row[f"cost_reduction{suffix}_pct"], row[f"cost_reduction{suffix}_lo"] = p, lo
            row[f"cost_reduction{suffix}_hi"] = hi
        paper = PAPER_TABLE_V.get(w)
        for (k, _), v in zip(TABLE_V, paper or (float("nan"),) * 4):
            row[f"paper_{k}"] = v
        rows.append(row)
    return rows


def _costs(entries: list[dict], only_gait: bool) -> list[float]:
    """The crutch costs of ``entries``; with ``only_gait`` those of the crutch-gait policies."""
    return [e["metrics"]["crutch_cost"] for e in entries
            if not only_gait or (e.get("gait") or {}).get("crutch_gait")]


def gait_verdict_cell(row: dict[str, Any]) -> str:
    """'k/n' crutch-gait policies of a Table V row ('–' when none was evaluated with the gait analysis)."""
    n = row["gait_evaluated_policies"]
    return f"{row['crutch_gait_policies']}/{n}" if n else "–"


def reduction_cell(row: dict[str, Any], suffix: str = "") -> str:
    """'p [lo, hi]' of the crutch-cost reduction (``suffix`` '_gait': among crutch-gait policies)."""
    if row["weight"] == 0:
        return "–"
    p = row[f"cost_reduction{suffix}_pct"]
    if not math.isfinite(p):
        return "– (no crutch-gait policy on both sides)" if suffix else "–"
    if not math.isfinite(row[f"cost_reduction{suffix}_lo"]):
        return f"{p:.1f} (no interval: n = 1)"
    return f"{p:.1f} [{_fmt(row[f'cost_reduction{suffix}_lo'], '{:.1f}')}, {_fmt(row[f'cost_reduction{suffix}_hi'], '{:.1f}')}]"


def gait_rows(groups: dict[float, list[dict]]) -> list[dict[str, Any]]:
    """One row per evaluated policy: its gait figures (mean over episodes), pattern and verdict."""
    rows = []
    for w, entries in groups.items():
        for e in sorted(entries, key=lambda e: e["seed"]):
            g = e.get("gait") or {}
            rows.append({"run": e["run"], "weight": w, "seed": e["seed"], "metrics": e["metrics"],
                         "pattern": g.get("pattern", "–"), "crutch_gait": g.get("crutch_gait"),
                         "crutch_gait_episodes": g.get("crutch_gait_episodes"), "episodes": g.get("episodes"),
                         "failed": g.get("failed", {})})
    return rows


def failed_text(row: dict[str, Any]) -> str:
    """The failed criteria of a policy, each with the number of its episodes that failed it."""
    return ", ".join(f"{k} ({n}/{row['episodes']})" for k, n in row["failed"].items()) or "–"


def verdict_text(row: dict[str, Any]) -> str:
    if row["crutch_gait"] is None:
        return "not analysed"
    return f"{'yes' if row['crutch_gait'] else 'no'} ({row['crutch_gait_episodes']}/{row['episodes']} episodes)"


def gait_markdown(rows: list[dict[str, Any]]) -> str:
    """Two per-policy tables: the feet with the pattern and verdict, and the crutches (right / left)."""
    feet = ["Run"] + [h for h, _ in GAIT_COLUMNS] + ["Pattern", "Crutch gait", "Failed criteria (episodes)"]
    crutch = ["Run"] + [f"Crutch R / L: {h[0].lower()}{h[1:]}" for h, _ in CRUTCH_COLUMNS]
    lines = ["| " + " | ".join(feet) + " |", "|" + "---|" * len(feet)]
    for r in rows:
        cells = [r["run"]] + [cell(r["metrics"]) for _, cell in GAIT_COLUMNS] + [r["pattern"], verdict_text(r),
                                                                              failed_text(r)]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "| " + " | ".join(crutch) + " |", "|" + "---|" * len(crutch)]
    for r in rows:
        lines.append("| " + " | ".join([r["run"]] + [cell(r["metrics"]) for _, cell in CRUTCH_COLUMNS]) + " |")
    return "\n".join(lines) + "\n"


def write_gait_csv(rows: list[dict[str, Any]], path: Path) -> Path:
    """One row per policy: its verdict, pattern, failed criteria (name:episodes) and every metric's mean."""
    head = ["run", "weight", "seed", "pattern", "crutch_gait", "crutch_gait_episodes", "episodes", "failed"]
    keys = sorted({k for r in rows for k in r["metrics"]} - set(head))
    with Path(path).open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(head + keys)
        for r in rows:
            w.writerow([r["run"], r["weight"], r["seed"], r["pattern"], r["crutch_gait"], r["crutch_gait_episodes"],
                        r["episodes"], " ".join(f"{k}:{n}" for k, n in r["failed"].items())]
                       + [r["metrics"].get(k, "") for k in keys])
    return Path(path)


def _fmt(x: float | None, f: str) -> str:
    return "–" if x is None or not math.isfinite(x) else f.format(x)


def mean_std_text(m: float, s: float, f: str) -> str:
    """"1.234 ± 0.056"; just the mean where the std is undefined (one seed); "–" without a value."""
    if m is None or not math.isfinite(m):
        return "–"
    return f.format(m) if s is None or not math.isfinite(s) else f"{f.format(m)} ± {f.format(s)}"


def _pm(row: dict, k: str, f: str) -> str:
    return mean_std_text(row[f"{k}_mean"], row[f"{k}_std"], f)


def notes(rows: list[dict[str, Any]]) -> list[str]:
    """What the reader needs to read the numbers: n, and the training length."""
    out = ["n = seeds per row (mean ± sample std over them); Iterations = PPO iterations the policies trained."]
    if any(r["seeds"] == 1 for r in rows):
        out.append("With n = 1 a row is one policy: no std and no interval.")
    return out


def to_markdown(rows: list[dict[str, Any]], extended: bool = True, gait: list[dict[str, Any]] | None = None) -> str:
    head = (["Experiment", "Seeds (n)", "Iterations"] + [h for _, h in TABLE_V]
            + ["Crutch cost reduction vs baseline (%) [95% CI]", "Crutch gait (policies)",
               "Reduction among crutch-gait policies (%) [95% CI]"])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = ([r["experiment"], str(r["seeds"]), r["iterations"]] + [_pm(r, k, TABLE_V_FMT[k]) for k, _ in TABLE_V]
                 + [reduction_cell(r), gait_verdict_cell(r), reduction_cell(r, "_gait")])
        lines.append("| " + " | ".join(cells) + " |")
    text = "\n".join(lines + [""] + notes(rows))
    paper = ["", "Paper (Table V): " + "; ".join(
        f"{label(r['weight'])}: " + ", ".join(_fmt(r[f"paper_{k}"], TABLE_V_FMT[k]) for k, _ in TABLE_V)
        for r in rows if math.isfinite(r["paper_crutch_cost"]))]
    text += "\n".join(paper)
    if extended:
        head = ["Experiment"] + [h for _, h, _ in EXTRA]
        ext = ["", "", "Beyond the paper (mean ± std over seeds):", "",
               "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for r in rows:
            ext.append("| " + " | ".join([r["experiment"]] + [_pm(r, k, f) for k, _, f in EXTRA]) + " |")
        text += "\n".join(ext)
    if gait:
        text += ("\n\nGait analysis per policy (mean over its evaluation episodes; crutch gait: every episode passes "
                 "every criterion):\n\n" + gait_markdown(gait).rstrip("\n"))
    return text + "\n"


def write_csv(rows: list[dict[str, Any]], path: Path) -> Path:
    with Path(path).open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
        w.writeheader()
        w.writerows(rows)
    return Path(path)


def make_table(sweep_dir: str | Path, out_dir: str | Path | None = None, evaluate_missing: bool = True,
               episodes: int = 5, max_steps: int = EPISODE_STEPS, n_boot: int = 10_000, seed: int = 0,
               progress: bool = True, weights: list[float] | None = None) -> tuple[str, list[dict], list[Path]]:
    """Write ``table.md``, ``table.csv`` (one row per weight) and ``gait.csv`` (one row per policy) in ``out_dir``
    (default the sweep folder); returns (markdown, rows, paths)."""
    groups = collect(sweep_dir, evaluate_missing, episodes, max_steps, progress, weights)
    if not groups:
        raise SweepError(f"{sweep_dir}: no evaluated run; run `exocrutch evaluate` or drop --no-evaluate")
    rows = build_rows(groups, n_boot, seed)
    gait = gait_rows(groups)
    md = to_markdown(rows, gait=gait)
    out = Path(out_dir) if out_dir is not None else Path(sweep_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "table.md").write_text(md)
    return md, rows, [out / "table.md", write_csv(rows, out / "table.csv"), write_gait_csv(gait, out / "gait.csv")]
