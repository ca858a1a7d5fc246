"""One self-contained HTML page for a sweep: Table V, the gait analysis (per-policy verdicts, footfall diagram,
gait-cycle angles, annotated gait strip), Fig. 4, the crutch figure, the configs."""

from __future__ import annotations

import base64
import html
import json
import math
import os
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from exocrutch import EPISODE_STEPS, EVALUATION_CRUTCH_WEIGHT

from .evaluate import TABLE_V, read_evaluation
from .sweep import load_manifest, sweep_runs
from .table import (CRUTCH_COLUMNS, EXTRA, GAIT_COLUMNS, TABLE_V_FMT, collect, failed_text, gait_rows, gait_verdict_cell,
                    label, make_table, mean_std_text, notes, reduction_cell, verdict_text)

CSS = """body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:1em 0;font-size:0.9em}th,td{border:1px solid #bbb;padding:4px 8px;
text-align:right}th{background:#eee}td:first-child,th:first-child{text-align:left}img{max-width:100%}
pre{background:#f6f6f6;padding:0.8em;overflow-x:auto;font-size:0.8em}.note{color:#555;font-size:0.9em}
table{display:block;max-width:100%;overflow-x:auto}"""  # a wide table scrolls in its own box, the page keeps its width


def img_tag(path: Path, alt: str) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{data}">'


def rows_to_html(rows: list[dict[str, Any]]) -> str:
    head = (["Experiment", "Seeds (n)", "Iterations"] + [h for _, h in TABLE_V]
            + ["Crutch cost reduction (%) [95% CI]", "Crutch gait (policies)",
               "Reduction among crutch-gait policies (%)"])
    out = ["<table><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in head) + "</tr>"]
    for r in rows:
        cells = [r["experiment"], str(r["seeds"]), r["iterations"]] + [
            mean_std_text(r[f"{k}_mean"], r[f"{k}_std"], TABLE_V_FMT[k]) for k, _ in TABLE_V] + [
            reduction_cell(r), gait_verdict_cell(r), reduction_cell(r, "_gait")]
        out.append("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in cells) + "</tr>")
    out.append("</table>")
    out += [f"<p class='note'>{html.escape(n)}</p>" for n in notes(rows)]
    paper = [r for r in rows if math.isfinite(r.get("paper_crutch_cost", float("nan")))]
    if paper:
        out.append("<p class='note'>The paper's Table V:</p><table><tr>" + "".join(
            f"<th>{html.escape(h)}</th>" for h in ["Experiment"] + [h for _, h in TABLE_V]) + "</tr>")
        for r in paper:
            out.append("<tr>" + f"<td>{html.escape(r['experiment'])}</td>" + "".join(
                f"<td>{TABLE_V_FMT[k].format(r[f'paper_{k}'])}</td>" for k, _ in TABLE_V) + "</tr>")
        out.append("</table>")
    out.append("<p class='note'>Beyond the paper:</p><table><tr>" + "".join(
        f"<th>{html.escape(h)}</th>" for h in ["Experiment"] + [h for _, h, _ in EXTRA]) + "</tr>")
    for r in rows:
        out.append("<tr>" + f"<td>{html.escape(r['experiment'])}</td>" + "".join(
            f"<td>{mean_std_text(r[f'{k}_mean'], r[f'{k}_std'], f)}</td>" for k, _, f in EXTRA) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


def gait_to_html(gait: list[dict[str, Any]], criteria: dict | None) -> str:
    """The per-policy gait tables (feet with pattern and verdict; crutches) and the thresholds they were judged by."""
    feet = ["Run"] + [h for h, _ in GAIT_COLUMNS] + ["Pattern", "Crutch gait", "Failed criteria (episodes)"]
    out = ["<p class='note'>Feet (mean over each policy's evaluation episodes):</p>",
           _html_table(feet, [[r["run"]] + [cell(r["metrics"]) for _, cell in GAIT_COLUMNS]
                              + [r["pattern"], verdict_text(r), failed_text(r)] for r in gait]),
           "<p class='note'>Crutches, right / left:</p>",
           _html_table(["Run"] + [h for h, _ in CRUTCH_COLUMNS],
                       [[r["run"]] + [cell(r["metrics"]) for _, cell in CRUTCH_COLUMNS] for r in gait])]
    if criteria:
        out.append("<p class='note'>Crutch gait = in every evaluation episode: no fall; |mean CoM speed − "
                   f"desired| ≤ {criteria['speed_tolerance']:g} m/s; step length ≥ {criteria['min_step_length']:g} m; "
                   f"cadence ≤ {criteria['max_cadence']:g} steps/min; swing clearance ≥ "
                   f"{criteria['min_swing_clearance_cm']:g} cm; foot slip ≤ {criteria['max_foot_slip_cm_per_step']:g} "
                   f"cm per step; each crutch lands ahead of the pelvis in ≥ {100 * criteria['crutch_landing_share']:g} % "
                   f"of strides and its tip never rises above {criteria['max_crutch_lift']:g} m; a named pattern "
                   "(four-point, two-point, swing-to, swing-through), not <i>none</i>. Events: a support is loaded "
                   f"above {100 * criteria['touchdown_bw']:g} % body weight until below "
                   f"{100 * criteria['liftoff_bw']:g} %, phases shorter than {1000 * criteria['min_phase_s']:g} ms "
                   "merged. Reasons and sources: docs/gait_analysis.md.</p>")
    return "\n".join(out)


def _html_table(head: list[str], rows: list[list[str]]) -> str:
    out = ["<table><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in head) + "</tr>"]
    out += ["<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in cells) + "</tr>" for cells in rows]
    return "\n".join(out + ["</table>"])


def pick_gait_run(sweep_dir: Path) -> Path | None:
    """The run shown in the gait pictures: like Fig. 5, the largest weight, among the crutch-gait policies if
    there are any; among its seeds the lowest evaluated crutch cost (else the first seed)."""
    runs = [r for r in sweep_runs(sweep_dir) if (Path(r["dir"]) / "policy.pt").is_file()]
    walking = [r for r in runs if ((read_evaluation(r["dir"]) or {}).get("gait") or {}).get("crutch_gait")]
    runs = walking or runs
    if not runs:
        return None
    w = max(r["weight"] for r in runs)
    cand = [r for r in runs if r["weight"] == w]

    def cost(r):
        ev = read_evaluation(r["dir"])
        c = (ev or {}).get("metrics", {}).get("crutch_cost")
        return (c is None, c if c is not None else 0.0, r["seed"])

    return Path(sorted(cand, key=cost)[0]["dir"])


def gait_pictures(sweep_dir: Path, gait_run: Path, render: bool, render_seconds: float, max_steps: int,
                  progress: bool) -> dict[str, Path]:
    """The gait run's pictures, in the sweep folder: the gait strip (``exocrutch render RUN --out SWEEP``; rendered
    when missing and ``render``; its title names the run it shows), and the footfall diagram and gait-cycle
    angles, made again from a rollout of the run's evaluation episode."""
    from .gait import analyse_run, render_run

    strip = sweep_dir / "gait_strip.png"
    if not strip.is_file() and render:
        render_run(gait_run, sweep_dir, seconds=render_seconds, video=False, progress=progress)
    made = analyse_run(gait_run, sweep_dir, steps=max_steps)
    return made | ({"strip": strip} if strip.is_file() else {})


def gait_section(sweep_dir: Path, gait_run: Path | None, pictures: dict[str, Path], out: Path) -> list[str]:
    """The report's gait analysis: how many policies walk with a crutch gait, the per-policy table, the
    thresholds, the footfall diagram, the gait-cycle angles and the annotated gait strip."""
    gait = gait_rows(collect(sweep_dir, evaluate_missing=False, progress=False))
    known = [g for g in gait if g["crutch_gait"] is not None]
    walking = [g["run"] for g in known if g["crutch_gait"]]
    criteria = next((ev["gait"]["criteria"] for r in sweep_runs(sweep_dir)
                     if (ev := read_evaluation(r["dir"])) and ev.get("gait")), None)
    parts = ["<h2>Gait analysis: a crutch gait, or not?</h2>",
             f"<p><b>{len(walking)} of {len(known)} analysed policies walk with a crutch gait"
             + (f": {html.escape(', '.join(walking))}" if walking else "") + ".</b> Crutch-force figures of a "
             "policy that does not walk with a crutch gait do not describe crutch loads in walking.</p>",
             gait_to_html(gait, criteria)]
    if gait_run is None:
        return parts
    name = html.escape(gait_run.name)
    parts += [f"<h3>Footfall (support) diagram ({name})</h3>", img_tag(pictures["footfall"], "footfall diagram"),
              f"<h3>Joint angles over the gait cycle ({name})</h3>", img_tag(pictures["gait_cycle"], "gait cycle")]
    if "strip" in pictures:
        parts += ["<h3>Fig. 5: gait sequence</h3>", img_tag(pictures["strip"], "gait strip")]
    return parts + video_links(sweep_dir, out)


def grid_text(man: dict) -> str:
    """"0, 40000 × 0, 1, 2" from the manifest's grid, or from its runs when it names none (a collected folder)."""
    runs = man.get("runs", [])
    weights = man.get("weights") or sorted({float(r["weight"]) for r in runs})
    seeds = man.get("seeds") or sorted({int(r["seed"]) for r in runs})
    return f"{', '.join(f'{w:g}' for w in weights)} × {', '.join(str(s) for s in seeds)}"


def video_links(sweep_dir: Path, out: Path) -> list[str]:
    """Links to the sweep folder's videos (``exocrutch render``'s episode.mp4, ``exocrutch play``'s), relative to
    the report."""
    videos = sorted(sweep_dir.glob("*.mp4"))
    if not videos:
        return []
    links = ", ".join(f"<a href='{html.escape(os.path.relpath(v, out.parent))}'>{html.escape(v.name)}</a>"
                      for v in videos)
    return [f"<p>Video of the policy walking: {links}.</p>"]


def make_report(sweep_dir: str | Path, out: str | Path | None = None, evaluate_missing: bool = True,
                render: bool = True, episodes: int = 5, max_steps: int = EPISODE_STEPS, progress: bool = True,
                render_seconds: float = 4.0) -> Path:
    """Write ``report.html`` (default in the sweep folder); table/figures/gait pictures are (re)made on the way
    (the gait strip only when missing)."""
    from .plots import make_plots

    sweep_dir = Path(sweep_dir)
    man = load_manifest(sweep_dir)
    md, rows, _ = make_table(sweep_dir, evaluate_missing=evaluate_missing, episodes=episodes,
                             max_steps=max_steps, progress=progress)
    fig = {p.stem: p for p in make_plots(sweep_dir)}
    gait_run = pick_gait_run(sweep_dir)
    pictures = gait_pictures(sweep_dir, gait_run, render, render_seconds, max_steps, progress) if gait_run else {}
    configs = {}
    for r in sweep_runs(sweep_dir):
        p = Path(r["dir"]) / "config.yaml"
        if p.is_file() and label(r["weight"]) not in configs:
            configs[label(r["weight"])] = p.read_text()
    out = Path(out) if out is not None else sweep_dir / "report.html"
    env_cfg = None
    if gait_run is not None:
        env_cfg = (read_evaluation(gait_run) or {}).get("env_config")

    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>exocrutch sweep {html.escape(sweep_dir.name)}"
             f"</title><style>{CSS}</style></head><body>",
             f"<h1>Crutch-force study: {html.escape(str(sweep_dir))}</h1>",
             f"<p class='note'>Generated {datetime.now(timezone.utc):%Y-%m-%d %H:%M UTC}. Reimplementation of Utku "
             "et al., <i>A Reinforcement Learning Based Controller to Minimize Forces on the Crutches of a "
             f"Lower-Limb Exoskeleton</i>. Weights × seeds: {html.escape(grid_text(man))}.</p>",
             "<h2>Table V: comparison of the agents</h2>",
             "<p class='note'>Deterministic policy (mean action), frozen observation normalisation; mean ± std over "
             f"seeds. Crutch cost: per step {EVALUATION_CRUTCH_WEIGHT:g} (d_r² + d_l²), the same weight for every "
             "agent (§III). Reduction: 100 (1 − cost / baseline cost), 95 % percentile bootstrap over seeds; over "
             "all policies, and over the crutch-gait policies of both groups only (see the gait analysis).</p>",
             rows_to_html(rows), *gait_section(sweep_dir, gait_run, pictures, out),
             "<h2>Fig. 4: cumulative reward during training</h2>", img_tag(fig["fig4_returns"], "Fig. 4"),
             "<h2>Crutch load during training</h2>", img_tag(fig["crutch_training"], "crutch load during training"),
             "<h2>The return, term by term</h2>", "<p class='note'>Each weighted reward term's episode sum per "
             "step during training, and their total (black); a total below zero pays the agent to end its "
             "episodes.</p>", img_tag(fig["reward_terms"], "reward terms during training")]
    if "weight_tradeoff" in fig:
        parts += ["<h2>What the crutch weight costs</h2>", "<p class='note'>Each Table V metric and the share of "
                  "seeds that walk with a crutch gait, against the training weight (one dot per seed).</p>",
                  img_tag(fig["weight_tradeoff"], "weight trade-off")]
    from .stress_report import report_section

    parts += report_section(sweep_dir)  # the stress suite's files, when `exocrutch stress` has made them
    parts.append("<h2>Runs</h2><table><tr><th>Run</th><th>Weight</th><th>Seed</th><th>Status</th><th>Error</th></tr>")
    for r in man.get("runs", []):
        parts.append(f"<tr><td>{html.escape(r['name'])}</td><td>{r['weight']:g}</td><td>{r['seed']}</td>"
                     f"<td>{html.escape(str(r.get('status')))}</td><td>{html.escape(str(r.get('error') or ''))}</td></tr>")
    parts.append("</table><h2>Configurations</h2>")
    parts.append(f"<details><summary>sweep grid</summary><pre>{html.escape(json.dumps(man.get('grid'), indent=2))}</pre></details>")
    for k, text in configs.items():
        parts.append(f"<details><summary>PPO config: {html.escape(k)}</summary><pre>{html.escape(text)}</pre></details>")
    if env_cfg:
        parts.append(f"<details><summary>environment config ({html.escape(gait_run.name)})</summary>"
                     f"<pre>{html.escape(json.dumps(env_cfg, indent=2))}</pre></details>")
    parts.append(f"<details><summary>Table V (Markdown)</summary><pre>{html.escape(md)}</pre></details>")
    parts.append("</body></html>")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(parts), encoding="utf-8")
    return out
