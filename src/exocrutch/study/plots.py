"""Fig. 4 (cumulative reward against iterations, per weight) and a crutch-force-during-training figure."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from exocrutch import EVALUATION_CRUTCH_WEIGHT
from exocrutch.envs.config import TERMS

from .sweep import SweepError, sweep_runs
from .table import label

PAPER_WINDOW = 100  # §III: moving average of window 100
SUCCESS_RETURN = 2000.0  # §III: "a cumulative reward above 2000 results in a controller capable of ..."
RETURN_COLUMN = "ep_return_mean"
CRUTCH_TERM = "reward_crutch_reaction_force"
#: force-like progress columns, used (first found) instead of the reward term when the trainer logs one, and
#: their axis labels
FORCE_COLUMNS = {"crutch_load_bw": "crutch load, episode mean (% body weight)",
                 "crutch_force_mean": "crutch force, episode mean (N)", "crutch_force": "crutch force (N)"}
ITERATION_LABEL = "PPO iteration"
RETURN_LABEL = "episode return (sum of rewards, unitless)"


def moving_average(y, window: int = PAPER_WINDOW) -> np.ndarray:
    """Trailing moving average with window ``min(window, len(y))``; the first points average what there is
    so far; NaNs (iterations without a finished episode) are skipped."""
    y = np.asarray(y, np.float64)
    n = len(y)
    if n == 0:
        return y
    w = max(1, min(int(window), n))
    ok = np.isfinite(y)
    cs = np.concatenate([[0.0], np.cumsum(np.where(ok, y, 0.0))])
    cn = np.concatenate([[0], np.cumsum(ok)])
    hi = np.arange(1, n + 1)
    lo = np.maximum(0, hi - w)
    cnt = cn[hi] - cn[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(cnt > 0, (cs[hi] - cs[lo]) / np.maximum(cnt, 1), np.nan)


def read_progress(run_dir: Path) -> dict[str, np.ndarray]:
    p = Path(run_dir) / "progress.csv"
    if not p.is_file():
        return {}
    with p.open(newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return {}
    out = {}
    for k in rows[0]:
        try:
            out[k] = np.array([float(r[k]) if r[k] not in ("", None) else np.nan for r in rows])
        except ValueError:
            continue
    return out


def seed_band(curves: list[tuple[np.ndarray, np.ndarray]], window: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(iterations, mean, std) over seeds of the smoothed curves, on the iterations all seeds reached."""
    n = min(len(x) for x, _ in curves)
    x = curves[0][0][:n]
    ys = np.stack([moving_average(y[:n], window) for _, y in curves])
    with np.errstate(invalid="ignore"), _quiet():
        return x, np.nanmean(ys, 0), np.nanstd(ys, 0)


class _quiet:
    def __enter__(self):
        import warnings
        self._w = warnings.catch_warnings()
        self._w.__enter__()
        warnings.simplefilter("ignore", RuntimeWarning)

    def __exit__(self, *a):
        self._w.__exit__(*a)


def _grouped(sweep_dir, weights: list[float] | None = None) -> dict[float, list[tuple[int, dict]]]:
    g: dict[float, list] = {}
    for r in sweep_runs(sweep_dir, weights):
        prog = read_progress(r["dir"])
        if prog and "iteration" in prog:
            g.setdefault(float(r["weight"]), []).append((r["seed"], prog))
    if not g:
        raise SweepError(f"{sweep_dir}: no run has a progress.csv yet")
    # the baseline first, then the weights up (the paper's Fig. 4 runs 4e4 ... 1e4 and ends with the baseline; a
    # reader compares each agent with the baseline, so it leads)
    return dict(sorted(g.items()))


def pyplot():
    """matplotlib's pyplot on the headless Agg backend."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _grid(n: int):
    plt = pyplot()
    cols = 2 if n > 1 else 1
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(6.0 * cols, 3.6 * rows), squeeze=False, sharex=True)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    return plt, fig, list(axes.flat[:n])


def plot_returns(sweep_dir: str | Path, out: str | Path, window: int = PAPER_WINDOW,
                 weights: list[float] | None = None) -> Path:
    """Fig. 4: smoothed episode return against iterations, mean over seeds ± std, one panel per weight."""
    groups = _grouped(sweep_dir, weights)
    plt, fig, axes = _grid(len(groups))
    for ax, (w, runs) in zip(axes, groups.items()):
        curves = [(p["iteration"], p.get(RETURN_COLUMN, np.full(len(p["iteration"]), np.nan))) for _, p in runs]
        x, m, s = seed_band(curves, window)
        ax.plot(x, m, color="C0", lw=1.5, label=f"mean of {len(runs)} seed(s)")
        ax.fill_between(x, m - s, m + s, color="C0", alpha=0.25, lw=0, label="± std")
        ax.axhline(SUCCESS_RETURN, color="0.4", ls="--", lw=0.8, label=f"{SUCCESS_RETURN:g} (§III)")
        _zoom_past_start(ax, [m], SUCCESS_RETURN)
        win = max(1, min(window, len(x)))
        ax.set_title(f"{label(w)}  (moving average, window {win})", fontsize=10)
        ax.set_ylabel(RETURN_LABEL)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="lower right")
    for ax in axes[-2:]:
        ax.set_xlabel(ITERATION_LABEL)
    fig.suptitle("Average cumulative return during training (cf. Fig. 4)")
    fig.tight_layout()
    return save_figure(plt, fig, out)


def _zoom_past_start(ax, curves: list[np.ndarray], *keep: float) -> None:
    """Let the y axis span the curves after their first 5 % of iterations (and ``keep``) when the random policy's
    first values lie far outside that, so that the plateau and the §III line stay readable; says so on the plot."""
    ys = [np.asarray(y, np.float64) for y in curves]
    late = np.concatenate([y[len(y) // 20:] for y in ys])
    late = late[np.isfinite(late)]
    if late.size == 0:
        return
    lo, hi = min(late.min(), *keep), max(late.max(), *keep)
    pad = 0.15 * (hi - lo or 1.0)
    first = np.concatenate(ys)
    if np.nanmin(first) < lo - 2 * pad or np.nanmax(first) > hi + 2 * pad:
        ax.set_ylim(lo - pad, hi + pad)
        ax.annotate("first iterations: below the axis", (0.01, 0.02), xycoords="axes fraction", fontsize=7,
                    color="0.4")


def crutch_series(prog: dict[str, np.ndarray], weight: float) -> tuple[np.ndarray | None, str]:
    """Per-iteration crutch load series of one run and its y label. A force column if the trainer logs one;
    else the episode sum of ``reward_crutch_reaction_force`` turned into the §III cost per step at the test
    weight ``W = EVALUATION_CRUTCH_WEIGHT`` (``−r · W / w / episode length``), undefined for the baseline (w = 0:
    the term is 0)."""
    for c, axis_label in FORCE_COLUMNS.items():
        if c in prog:
            return prog[c], axis_label
    if CRUTCH_TERM not in prog or weight == 0:
        return None, ""
    length = prog.get("ep_length_mean")
    with np.errstate(invalid="ignore", divide="ignore"):
        y = -prog[CRUTCH_TERM] * (EVALUATION_CRUTCH_WEIGHT / weight)
        if length is not None:
            y = y / length
    return y, f"crutch cost per step at {label(EVALUATION_CRUTCH_WEIGHT)}, (d_r² + d_l²) with d in m"


def plot_crutch(sweep_dir: str | Path, out: str | Path, window: int = PAPER_WINDOW,
                weights: list[float] | None = None) -> Path:
    """Crutch load during training: smoothed per-iteration series, one line (mean ± std over seeds) per
    weight."""
    plt = pyplot()
    groups = _grouped(sweep_dir, weights)
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    ylabel, missing = "", []
    for i, (w, runs) in enumerate(groups.items()):
        curves = []
        for _, p in runs:
            y, lab = crutch_series(p, w)
            if y is not None:
                curves.append((p["iteration"], y))
                ylabel = lab
        if not curves:
            missing.append(label(w))
            continue
        x, m, s = seed_band(curves, window)
        ax.plot(x, m, color=f"C{i}", lw=1.5, label=label(w))
        ax.fill_between(x, m - s, m + s, color=f"C{i}", alpha=0.2, lw=0)
    ax.set_xlabel(ITERATION_LABEL)
    ax.set_ylabel(ylabel or "crutch load")
    title = "Crutch reaction during training"
    if missing:
        title += f"\n(not logged during training: {', '.join(missing)}; see Table V)"
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    if ax.lines:
        ax.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(plt, fig, out)


def term_colour(column: str):
    """A ``reward_<term>`` column's colour: its term's place in eq. 18's order in matplotlib's tab20, so the
    same in every panel."""
    import matplotlib

    return matplotlib.colormaps["tab20"](TERMS.index(column[len("reward_"):]) % 20)


def term_columns(prog: dict[str, np.ndarray]) -> list[str]:
    """The ``reward_<term>`` columns of a progress log that are not zero throughout (a weight-0 term is)."""
    cols = [f"reward_{k}" for k in TERMS if f"reward_{k}" in prog]
    return [c for c in cols if np.nanmax(np.abs(prog[c]), initial=0.0) > 0]


def plot_reward_terms(sweep_dir: str | Path, out: str | Path, window: int = PAPER_WINDOW,
                      weights: list[float] | None = None) -> Path:
    """What the return is made of: each weighted term's episode sum per step (eq. 18's terms, smoothed, mean
    over seeds) and their total against iterations, one panel per weight, the episode length on a second axis.
    A total below zero means the agent gains by ending its episodes; a term near zero gives no gradient."""
    groups = _grouped(sweep_dir, weights)
    plt, fig, axes = _grid(len(groups))
    for ax, (w, runs) in zip(axes, groups.items()):
        cols = list(dict.fromkeys(c for _, p in runs for c in term_columns(p)))  # eq. 18's order
        n = min(len(p["iteration"]) for _, p in runs)
        length = [p["ep_length_mean"][:n] for _, p in runs]
        x = runs[0][1]["iteration"][:n]
        _, L, _ = seed_band([(x, y) for y in length], window)
        shown = []
        for c in cols + ["total"]:  # smoothed episode sum over smoothed length: robust to outliers
            _, m, _ = seed_band([(x, (p[RETURN_COLUMN] if c == "total" else p[c])[:n]) for _, p in runs], window)
            ax.plot(x, m / L, lw=2.2 if c == "total" else 1.2, color="k" if c == "total" else term_colour(c),
                    label=c.replace("reward_", ""))
            shown.append(m / L)
        _zoom_past_start(ax, shown, 0.0)
        ax.axhline(0.0, color="0.5", lw=0.6)
        ax.set_ylabel("episode sum / episode length")
        ax.set_title(f"{label(w)}: reward per step, by term", fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=3, loc="lower left")
        twin = ax.twinx()
        twin.plot(x, L, color="0.4", ls="--", lw=1.0)
        twin.set_ylabel("episode length (steps, dashed)", color="0.4")
    for ax in axes[-2:]:
        ax.set_xlabel(ITERATION_LABEL)
    fig.suptitle("The return, term by term (eq. 18), during training")
    fig.tight_layout()
    return save_figure(plt, fig, out)


def save_figure(plt, fig, out) -> Path:
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


#: (evaluation metric, axis label) of the weight trade-off figure, then the verdict rate
TRADEOFF_METRICS = (("crutch_cost", f"crutch cost (Table V, {label(EVALUATION_CRUTCH_WEIGHT)})"),
                    ("velocity_mape", "velocity MAPE (%)"), ("orientation_mape", "orientation MAPE (%)"))


def evaluations_by_weight(sweep_dir, weights: list[float] | None = None) -> dict[float, list[dict]]:
    """weight -> the evaluation.json of each of its evaluated runs (runs without one are left out)."""
    from .evaluate import read_evaluation

    g: dict[float, list] = {}
    for r in sweep_runs(sweep_dir, weights):
        ev = read_evaluation(r["dir"])
        if ev is not None:
            g.setdefault(float(r["weight"]), []).append(ev)
    return dict(sorted(g.items()))


def plot_tradeoff(sweep_dir: str | Path, out: str | Path, weights: list[float] | None = None) -> Path:
    """The paper's observation that a large crutch weight costs walking quality: each Table V metric and the
    share of seeds whose policy passes the gait verdict, against the training weight (one dot per seed, the
    line through the means)."""
    groups = evaluations_by_weight(sweep_dir, weights)
    if not groups:
        raise SweepError(f"{sweep_dir}: no run has an evaluation.json yet (run exocrutch evaluate)")
    plt = pyplot()
    fig, axes = plt.subplots(1, len(TRADEOFF_METRICS) + 1, figsize=(4.2 * (len(TRADEOFF_METRICS) + 1), 3.6))
    ws = np.array(list(groups))
    for ax, (key, name) in zip(axes, TRADEOFF_METRICS):
        per_seed = [[e["metrics"][key] for e in evs] for evs in groups.values()]
        for w, vals in zip(ws, per_seed):
            ax.plot(np.full(len(vals), w), vals, "o", color="C0", alpha=0.5, ms=4)
        ax.plot(ws, [np.mean(v) for v in per_seed], "-", color="C0", lw=1.5, label="mean over seeds")
        ax.set_ylabel(name)
        ax.legend(fontsize=8)
    rate = [100.0 * np.mean([bool(e["gait"]["crutch_gait"]) for e in evs]) for evs in groups.values()]
    n = [len(evs) for evs in groups.values()]
    span = float(ws[-1] - ws[0]) if len(ws) > 1 else 1.0
    axes[-1].bar(ws, rate, width=0.6 * min(float(np.min(np.diff(ws))) if len(ws) > 1 else 1.0, span / 4), color="C2")
    for w, r, k in zip(ws, rate, n):
        axes[-1].annotate(f"n={k}", (w, r), ha="center", va="bottom", fontsize=8)
    axes[-1].set_ylim(0, 110)
    axes[-1].set_ylabel("seeds with a crutch gait (%)")
    for ax in axes:
        ax.set_xlabel("training weight w_crutch_reaction_force")
        ax.grid(alpha=0.3)
    fig.suptitle("What the crutch weight costs (one dot per seed)")
    fig.tight_layout()
    return save_figure(plt, fig, out)


def make_plots(sweep_dir: str | Path, out_dir: str | Path | None = None, window: int = PAPER_WINDOW,
               weights: list[float] | None = None) -> list[Path]:
    """Write ``fig4_returns.png``, ``crutch_training.png`` and ``reward_terms.png`` (default in the sweep folder),
    and ``weight_tradeoff.png`` once runs of two or more weights are evaluated."""
    out = Path(out_dir) if out_dir is not None else Path(sweep_dir)
    paths = [plot_returns(sweep_dir, out / "fig4_returns.png", window, weights),
             plot_crutch(sweep_dir, out / "crutch_training.png", window, weights),
             plot_reward_terms(sweep_dir, out / "reward_terms.png", window, weights)]
    if len(evaluations_by_weight(sweep_dir, weights)) >= 2:
        paths.append(plot_tradeoff(sweep_dir, out / "weight_tradeoff.png", weights))
    return paths
