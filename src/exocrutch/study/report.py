"""One self-contained HTML page for a sweep: Table V, Fig. 4, the crutch figure, a gait strip, the configs."""

from __future__ import annotations

import base64
import html
import json
import math
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from .evaluate import TABLE_V, read_evaluation
from .sweep import load_manifest, sweep_runs
from .table import EXTRA, TABLE_V_FMT, label, make_table, mean_std_text, notes, reduction_text

CSS = """body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:1em 0;font-size:0.9em}th,td{border:1px solid #bbb;padding:4px 8px;
text-align:right}th{background:#eee}td:first-child,th:first-child{text-align:left}img{max-width:100%}
pre{background:#f6f6f6;padding:0.8em;overflow-x:auto;font-size:0.8em}.note{color:#555;font-size:0.9em}"""


def img_tag(path: Path, alt: str) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{data}">'


def rows_to_html(rows: list[dict[str, Any]]) -> str:
    head = (["Experiment", "Seeds (n)", "Iterations"] + [h for _, h in TABLE_V]
            + ["Crutch cost reduction (%) [95% CI]"])
    out = ["<table><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in head) + "</tr>"]
    for r in rows:
        cells = [r["experiment"], str(r["seeds"]), r["iterations"]] + [
            mean_std_text(r[f"{k}_mean"], r[f"{k}_std"], TABLE_V_FMT[k]) for k, _ in TABLE_V] + [reduction_text(r)]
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


def pick_gait_run(sweep_dir: Path) -> Path | None:
    """The run shown in the gait strip: like Fig. 5, the largest weight; among its seeds the lowest
    evaluated crutch cost (else the first seed)."""
    runs = [r for r in sweep_runs(sweep_dir) if (Path(r["dir"]) / "policy.pt").is_file()]
    if not runs:
        return None
    w = max(r["weight"] for r in runs)
    cand = [r for r in runs if r["weight"] == w]

    def cost(r):
        ev = read_evaluation(r["dir"])
        c = (ev or {}).get("metrics", {}).get("crutch_cost")
        return (c is None, c if c is not None else 0.0, r["seed"])

    return Path(sorted(cand, key=cost)[0]["dir"])


def make_report(sweep_dir: str | Path, out: str | Path | None = None, evaluate_missing: bool = True,
                render: bool = True, episodes: int = 5, max_steps: int = 2000, progress: bool = True,
                render_seconds: float = 4.0) -> Path:
    """Write ``report.html`` (default in the sweep folder); table/figures/strip are (re)made on the way."""
    from .plots import make_plots

    sweep_dir = Path(sweep_dir)
    man = load_manifest(sweep_dir)
    md, rows, _ = make_table(sweep_dir, evaluate_missing=evaluate_missing, episodes=episodes,
                             max_steps=max_steps, progress=progress)
    figs = make_plots(sweep_dir)
    gait_run = pick_gait_run(sweep_dir)
    strip = None
    if gait_run is not None:
        strip = gait_run / "gait_strip.png"
        if not strip.is_file() and render:
            from .gait import render_run
            render_run(gait_run, seconds=render_seconds, video=False, progress=progress)
        if not strip.is_file():
            strip = None
    configs = {}
    for r in sweep_runs(sweep_dir):
        p = Path(r["dir"]) / "config.yaml"
        if p.is_file() and label(r["weight"]) not in configs:
            configs[label(r["weight"])] = p.read_text()
    env_cfg = None
    if gait_run is not None:
        env_cfg = (read_evaluation(gait_run) or {}).get("env_config")

    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>exocrutch sweep {html.escape(sweep_dir.name)}"
             f"</title><style>{CSS}</style></head><body>",
             f"<h1>Crutch-force study: {html.escape(str(sweep_dir))}</h1>",
             f"<p class='note'>Generated {datetime.now(timezone.utc):%Y-%m-%d %H:%M UTC}. Reimplementation of Utku "
             "et al., <i>A Reinforcement Learning Based Controller to Minimize Forces on the Crutches of a "
             "Lower-Limb Exoskeleton</i>. Weights × seeds: "
             f"{html.escape(', '.join(f'{w:g}' for w in man.get('weights', [])))} × "
             f"{html.escape(', '.join(str(s) for s in man.get('seeds', [])))}.</p>",
             "<h2>Table V: comparison of the agents</h2>",
             "<p class='note'>Deterministic policy (mean action), frozen observation normalisation; mean ± std over "
             "seeds. Crutch cost: per step 4·10⁴ (d_r² + d_l²), the same weight for every agent (§III). "
             "Reduction: 100 (1 − cost / baseline cost), 95 % percentile bootstrap over seeds.</p>",
             rows_to_html(rows),
             "<h2>Fig. 4: cumulative reward during training</h2>", img_tag(figs[0], "Fig. 4"),
             "<h2>Crutch load during training</h2>", img_tag(figs[1], "crutch load during training")]
    if strip is not None:
        parts += [f"<h2>Fig. 5: gait sequence ({html.escape(gait_run.name)})</h2>", img_tag(strip, "gait strip")]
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
    out = Path(out) if out is not None else sweep_dir / "report.html"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(parts), encoding="utf-8")
    return out
