"""Table V from a sweep: one row per weight, mean ± std over seeds, crutch-cost reduction vs the baseline
with a 95 % bootstrap interval."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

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
         ("cost_of_transport", "Mech. CoT", "{:.2f}"))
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
    with np.errstate(divide="ignore", invalid="ignore"):
        r = 100.0 * (1.0 - mt / mb)
    r = r[np.isfinite(r)]
    if r.size == 0:
        return point, float("nan"), float("nan")
    a = (1.0 - level) / 2.0
    lo, hi = np.quantile(r, [a, 1.0 - a])
    return point, float(lo), float(hi)


def collect(sweep_dir: str | Path, evaluate_missing: bool = True, episodes: int = 5, max_steps: int = 2000,
            progress: bool = True, weights: list[float] | None = None) -> dict[float, list[dict[str, Any]]]:
    """weight -> list of {"seed", "metrics"} of the finished runs (evaluating those without
    ``evaluation.json`` when ``evaluate_missing``)."""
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
                                                       "iteration": ev.get("policy_iteration")})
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
    with its bootstrap interval (NaN when there is no baseline)."""
    base = groups.get(0.0)
    base_costs = [e["metrics"]["crutch_cost"] for e in base] if base else None
    rows = []
    keys = [k for k, _ in TABLE_V] + [k for k, _, _ in EXTRA]
    for w, entries in groups.items():
        row: dict[str, Any] = {"weight": w, "experiment": label(w), "seeds": len(entries),
                               "seed_list": " ".join(str(e["seed"]) for e in entries),
                               "iterations": iterations_text(entries)}
        for k in keys:
            row[f"{k}_mean"], row[f"{k}_std"] = _ms([e["metrics"].get(k, float("nan")) for e in entries])
        if base_costs is not None and w != 0.0:
            p, lo, hi = bootstrap_reduction(base_costs, [e["metrics"]["crutch_cost"] for e in entries], n_boot,
                                            seed)
        else:
            p = lo = hi = float("nan")
        row["cost_reduction_pct"], row["cost_reduction_lo"], row["cost_reduction_hi"] = p, lo, hi
        paper = PAPER_TABLE_V.get(w)
        for (k, _), v in zip(TABLE_V, paper or (float("nan"),) * 4):
            row[f"paper_{k}"] = v
        rows.append(row)
    return rows


def _fmt(x: float, f: str) -> str:
    return "–" if x is None or not math.isfinite(x) else f.format(x)


def mean_std_text(m: float, s: float, f: str) -> str:
    """"1.234 ± 0.056"; just the mean where the std is undefined (one seed); "–" without a value."""
    if m is None or not math.isfinite(m):
        return "–"
    return f.format(m) if s is None or not math.isfinite(s) else f"{f.format(m)} ± {f.format(s)}"


def _pm(row: dict, k: str, f: str) -> str:
    return mean_std_text(row[f"{k}_mean"], row[f"{k}_std"], f)


def reduction_text(row: dict) -> str:
    """"63.7 [48.6, 73.0]", or the point estimate alone where one seed per group leaves no interval."""
    if row["weight"] == 0 or not math.isfinite(row["cost_reduction_pct"]):
        return "–"
    point = _fmt(row["cost_reduction_pct"], "{:.1f}")
    if not math.isfinite(row["cost_reduction_lo"]):
        return f"{point} (no interval: n = 1)"
    return f"{point} [{_fmt(row['cost_reduction_lo'], '{:.1f}')}, {_fmt(row['cost_reduction_hi'], '{:.1f}')}]"


def notes(rows: list[dict[str, Any]]) -> list[str]:
    """What the reader needs to read the numbers: n, and the training length."""
    out = ["n = seeds per row (mean ± sample std over them); Iterations = PPO iterations the policies trained."]
    if any(r["seeds"] == 1 for r in rows):
        out.append("With n = 1 a row is one policy: no std and no interval.")
    return out


def to_markdown(rows: list[dict[str, Any]], extended: bool = True) -> str:
    head = (["Experiment", "Seeds (n)", "Iterations"] + [h for _, h in TABLE_V]
            + ["Crutch cost reduction vs baseline (%) [95% CI]"])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = ([r["experiment"], str(r["seeds"]), r["iterations"]]
                 + [_pm(r, k, TABLE_V_FMT[k]) for k, _ in TABLE_V] + [reduction_text(r)])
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
    return text + "\n"


def write_csv(rows: list[dict[str, Any]], path: Path) -> Path:
    with Path(path).open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
        w.writeheader()
        w.writerows(rows)
    return Path(path)


def make_table(sweep_dir: str | Path, out_dir: str | Path | None = None, evaluate_missing: bool = True,
               episodes: int = 5, max_steps: int = 2000, n_boot: int = 10_000, seed: int = 0,
               progress: bool = True, weights: list[float] | None = None) -> tuple[str, list[dict], list[Path]]:
    """Write ``table.md`` and ``table.csv`` (in ``out_dir``, default the sweep folder); returns
    (markdown, rows, paths)."""
    groups = collect(sweep_dir, evaluate_missing, episodes, max_steps, progress, weights)
    if not groups:
        raise SweepError(f"{sweep_dir}: no evaluated run; run `exocrutch evaluate` or drop --no-evaluate")
    rows = build_rows(groups, n_boot, seed)
    md = to_markdown(rows)
    out = Path(out_dir) if out_dir is not None else Path(sweep_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "table.md").write_text(md)
    return md, rows, [out / "table.md", write_csv(rows, out / "table.csv")]
