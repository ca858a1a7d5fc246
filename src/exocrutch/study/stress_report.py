"""The stress suite's sweep files: ``stress.csv`` (one row per policy and condition), ``stress.md`` (Table V's
companion: one line per policy, then each condition per crutch weight) and the pictures: survival against
magnitude per family (a band per crutch weight), the kick margin by direction (polar) and a strip of a fall.
Everything is made from the runs' ``stress.json`` (:mod:`exocrutch.study.stress`)."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .stress import DIRECTIONS, FAMILIES, Condition, format_margin, load_result, run_batch

CSV_COLUMNS = ("run", "weight", "condition", "family", "direction", "magnitude", "units", "episodes", "upright",
               "upright_share", "time_to_fall", "speed", "crutch_mean_bw", "crutch_peak_bw", "crutch_gait_share",
               "foot_slip_cm_per_step")
#: the conditions of the issue's independent check (10 s episodes, its own rollout code), per preset: (condition,
#: in words, the check's episodes upright)
CHECK = {"gait_frontal": (("nominal@0", "nominal", "20/20"), ("kick/forward@0.3", "kick +0.3 m/s forward", "19/20"),
         ("kick/back@0.3", "kick 0.3 m/s backward", "19/20"), ("kick/left@0.3", "kick 0.3 m/s sideways", "15/20"),
         ("kick/right@0.3", "kick 0.3 m/s sideways (right)", "15/20"),
         ("kick/left@0.45", "kick 0.45 m/s sideways (check: 0.4 m/s)", "6/20"),
         ("body_mass@0.85", "every body's mass × 0.85", "1/20"), ("body_mass@1.15", "every body's mass × 1.15", "12/20"),
         ("person_mass@0.85", "the person's mass × 0.85", "(1/20 for every body)"),
         ("slope@3", "uphill 3°", "5/20"), ("slope@-3", "downhill 3°", "20/20"),
         ("friction@0.5", "friction 0.5", "18/20"), ("latency@10", "latency 10 ms", "20/20")),
         "gait": (("body_mass@0.85", "every body's mass × 0.85", "6/20"),
                  ("body_mass@1.15", "every body's mass × 1.15", "16/20"))}


def load_results(runs: Sequence[Path]) -> dict[str, dict]:
    """Each run's suite results: its ``stress.local.json`` (a local run beside a committed file) if there is one,
    else its ``stress.json``."""
    out = {}
    for r in runs:
        for name in ("stress.local.json", "stress.json"):
            if (Path(r) / name).is_file():
                out[str(r)] = load_result(Path(r) / name)
                break
    return out


def _by_weight(results: dict[str, dict]) -> dict[float, list[dict]]:
    g: dict[float, list[dict]] = {}
    for res in results.values():
        g.setdefault(float(res["weight"]), []).append(res)
    return dict(sorted(g.items()))


def _label(w: float) -> str:
    return "baseline (w = 0)" if w == 0 else f"w = {w:g}"


def csv_rows(results: dict[str, dict]) -> list[dict[str, Any]]:
    rows = []
    for res in results.values():
        for c in res["conditions"]:
            units = FAMILIES[c["family"]].units if c["family"] in FAMILIES else ""
            rows.append({"run": res["run"], "weight": res["weight"], **{k: c[k] for k in CSV_COLUMNS if k in c},
                         "units": units})
    return rows


def _counts(results: list[dict], key: str) -> tuple[int, int]:
    up = n = 0
    for res in results:
        for c in res["conditions"]:
            if c["condition"] == key:
                up, n = up + c["upright"], n + c["episodes"]
    return up, n


def markdown(results: dict[str, dict], meta: dict) -> str:
    """Table V's companion: per policy its margins and everyday shares; per crutch weight each condition's
    episodes upright; and the issue's independent check beside ours."""
    groups = _by_weight(results)
    fams = [f for f in FAMILIES if any(f in r["margins"] for r in results.values())]
    head = ["run", "weight", "nominal upright"] + (["kick (all directions)", "sideways kick"] if "kick" in fams else []) + \
        [f.replace("_", " ") for f in fams if f != "kick"] + ["everyday upright", "everyday crutch gait"]
    lines = [f"# Stress suite: what each policy survives", "",
             f"{meta['episodes']} episodes per condition (reset seeds {meta['seed_base']}–"
             f"{meta['seed_base'] + meta['episodes'] - 1}, the same for every condition); a margin is the largest "
             f"magnitude survived in ≥ {100 * meta['survived_share']:.0f} % of episodes, every smaller one too "
             "(a range for the two-sided families). Everyday range: kicks ≤ 0.3 m/s in any direction, person mass "
             "0.8–1.2, friction ≥ 0.5, slopes −4…+4°, latency ≤ 20 ms, sensor noise level ≤ 1. The same reset states "
             "start every condition, so a policy that falls in a nominal episode mostly falls in that episode under "
             "the perturbations too, and its margins sink with it. Families, units and "
             f"choices: docs/robustness.md. Wall time {meta['wall_seconds'] / 60:.1f} min with {meta['jobs']} "
             "processes.", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for w, group in groups.items():
        for res in sorted(group, key=lambda r: r["run"]):
            m = res["margins"]
            up, n = _counts([res], "nominal@0")
            cells = [res["run"], f"{w:g}", f"{up}/{n}"]
            low = res.get("smallest", {})
            if "kick" in fams:
                cells += [format_margin("kick", m["kick"], low.get("kick")),
                          format_margin("kick", m.get("kick_sideways"), low.get("kick"))]
            cells += [format_margin(f, m[f], low.get(f)) for f in fams if f != "kick"]
            day, gait = res["everyday_upright"], res["everyday_crutch_gait"]
            cells += [f"{100 * day:.0f} %" if day is not None else "n/a",
                      f"{100 * gait:.0f} %" if gait is not None else "n/a"]
            lines.append("| " + " | ".join(cells) + " |")
    lines += failures_section(results)
    lines += ["", "## Episodes upright per condition (all seeds of each crutch weight)", "",
              "| condition | " + " | ".join(_label(w) for w in groups) + " |", "|---|" + "---|" * len(groups)]
    keys = list(dict.fromkeys(c["condition"] for res in results.values() for c in res["conditions"]))
    for key in keys:
        cells = []
        for group in groups.values():
            up, n = _counts(group, key)
            cells.append(f"{up}/{n}" if n else "")
        lines.append(f"| {key} | " + " | ".join(cells) + " |")
    preset = next(iter(results.values())).get("preset")
    if preset not in CHECK:
        return "\n".join(lines) + "\n"
    lines += ["", f"## Beside the issue's independent check (issue 28: the ten {preset} policies, 10 s episodes)", "",
              "| condition | this suite (all policies) | the check |", "|---|---|---|"]
    for key, text, theirs in CHECK[preset]:
        up, n = _counts(list(results.values()), key)
        if n:
            lines.append(f"| {text} | {up}/{n} | {theirs} |")
    return "\n".join(lines) + "\n"


def failures_section(results: dict[str, dict]) -> list[str]:
    """Per policy, the gait criteria its upright everyday-range episodes failed (criterion names:
    docs/gait_analysis.md); empty when no result kept them (files written before the suite did)."""
    rows = [(r["run"], r["everyday_gait_failed"]) for r in sorted(results.values(), key=lambda r: r["run"])
            if "everyday_gait_failed" in r]
    if not rows:
        return []
    lines = ["", "## Why the gait verdict fails in the everyday range", "",
             "Criteria failed in the upright everyday-range episodes (an episode can fail several):", "",
             "| run | criteria failed (episodes) |", "|---|---|"]
    for run, failed in rows:
        lines.append(f"| {run} | " + (", ".join(f"{k} {n}" for k, n in failed.items()) or "none") + " |")
    return lines


def write_sweep(folder: Path, runs: Sequence[Path], results: dict[str, dict] | None = None, meta: dict | None = None,
                pictures: bool = True, suffix: str = "") -> dict[str, Path]:
    """``stress.csv``, ``stress.md`` and (``pictures``) the three figures into ``folder``, each name with
    ``suffix`` before its extension (``.local`` beside committed files)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    results = results or load_results(runs)
    meta = meta or next(iter(results.values()))
    rows = csv_rows(results)
    with (folder / f"stress{suffix}.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CSV_COLUMNS)
        w.writeheader()
        w.writerows(rows)
    (folder / f"stress{suffix}.md").write_text(markdown(results, meta))
    made = {"csv": folder / f"stress{suffix}.csv", "md": folder / f"stress{suffix}.md"}
    if pictures:
        made["survival"] = _small_png(plot_survival(results, folder / f"stress_survival{suffix}.png"))
        if any("kick_by_direction" in r["margins"] for r in results.values()):
            made["kick_polar"] = _small_png(plot_kick_polar(results, folder / f"stress_kick_polar{suffix}.png"))
        fall = plot_fall(results, folder / f"stress_fall{suffix}.png")
        if fall is not None:
            made["fall"] = fall
    return made


# =============================================================================================
# pictures
# =============================================================================================
def _family_curve(res: dict, family: str) -> tuple[list[float], list[float]]:
    """Magnitude → share upright (the kick: over its directions), the nominal condition at the family's nominal."""
    shares: dict[float, list[float]] = {}
    for c in res["conditions"]:
        if c["family"] == family:
            shares.setdefault(c["magnitude"], []).append(c["upright_share"])
        if c["family"] == "nominal":
            shares.setdefault(FAMILIES[family].nominal, []).append(c["upright_share"])
    xs = sorted(shares)
    return xs, [float(np.mean(shares[x])) for x in xs]


def _kick_directions(results: dict[str, dict]) -> list[str]:
    """The directions the kick family was run in, in ``DIRECTIONS`` order: all 8, or 4 with ``--quick``."""
    ran = {c["direction"] for r in results.values() for c in r["conditions"] if c["family"] == "kick"}
    return [d for d in DIRECTIONS if d in ran]


def plot_survival(results: dict[str, dict], out: Path) -> Path:
    """One panel per family: share of episodes upright against magnitude; per crutch weight the mean over seeds
    (line) and the seeds' range (band)."""
    from .plots import pyplot, save_figure

    fams = [f for f in FAMILIES if any(c["family"] == f for r in results.values() for c in r["conditions"])]
    plt = pyplot()
    cols = min(3, len(fams))
    rows = -(-len(fams) // cols)
    fig, grid = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.0 * rows), squeeze=False)
    axes = list(grid.flat[:len(fams)])
    for ax in grid.flat[len(fams):]:
        ax.set_visible(False)
    for ax, fam in zip(axes, fams):
        for k, (w, group) in enumerate(_by_weight(results).items()):
            curves = [_family_curve(res, fam) for res in group]
            xs = curves[0][0]
            ys = np.array([c[1] for c in curves if c[0] == xs])
            seeds = f"{len(ys)} seed" + ("s" if len(ys) > 1 else "")
            ax.plot(xs, ys.mean(axis=0), "o-", color=f"C{k}", label=f"{_label(w)} ({seeds})")
            ax.fill_between(xs, ys.min(axis=0), ys.max(axis=0), color=f"C{k}", alpha=0.2)
        f = FAMILIES[fam]
        if f.everyday:
            lo, hi = f.everyday
            ax.axvspan(max(lo, min(xs)), min(hi, max(xs)), color="0.9", zorder=0)
        ax.set_title(f"{fam.replace('_', ' ')}" + (f" (mean over {len(_kick_directions(results))} directions)"
                                                   if fam == "kick" else ""))
        ax.set_xlabel(f.units)
        ax.set_ylabel("share of episodes upright")
        ax.set_ylim(-0.05, 1.05)
        ax.tick_params(labelbottom=True)
    axes[0].legend(fontsize=8, loc="lower left")
    fig.suptitle("Survival against perturbation size (grey: the everyday range)", fontsize=11)
    fig.tight_layout()
    return save_figure(plt, fig, out)


def plot_kick_polar(results: dict[str, dict], out: Path) -> Path:
    """The kick margin by direction: per crutch weight each seed (thin) and the median (thick)."""
    from .plots import pyplot, save_figure

    plt = pyplot()
    fig = plt.figure(figsize=(5.5, 5.5))
    ax = fig.add_subplot(projection="polar")
    names = _kick_directions(results) or list(DIRECTIONS)  # --quick: four of the eight
    angles = np.radians([DIRECTIONS[d] for d in names] + [DIRECTIONS[names[0]]])
    for k, (w, group) in enumerate(_by_weight(results).items()):
        radii = []
        for res in group:
            per = res["margins"].get("kick_by_direction") or {}
            if all(d in per for d in names):
                r = [per[d] for d in names]
                radii.append(r)
                ax.plot(angles, r + r[:1], color=f"C{k}", lw=0.7, alpha=0.4)
        if radii:
            med = np.median(radii, axis=0).tolist()
            ax.plot(angles, med + med[:1], "o-", color=f"C{k}", lw=2.2, label=f"{_label(w)}, median of {len(radii)}")
    ax.set_theta_zero_location("E")
    ax.set_xticks(np.radians([DIRECTIONS[d] for d in names]))
    ax.set_xticklabels([d.replace("forward-", "fwd-") for d in names])
    ax.set_ylim(0, max(FAMILIES["kick"].magnitudes))
    ax.set_title("Kick margin by direction [m/s]\n(largest kick survived in ≥ 95 % of episodes)", fontsize=10)
    ax.legend(fontsize=8, loc="lower center", bbox_to_anchor=(0.5, -0.2))
    fig.tight_layout()
    return save_figure(plt, fig, out)


def pick_fall(results: dict[str, dict]) -> tuple[str, dict] | None:
    """The fall to show, as (run folder, episode record): of the policies with the largest crutch weight that fell
    at all, the everyday condition where most episodes fell (else any condition), its first fallen episode."""
    best = None
    for key, res in sorted(results.items()):
        for c in res["conditions"]:
            if c["upright"] == c["episodes"]:
                continue
            fam = FAMILIES.get(c["family"])
            everyday = bool(fam and fam.everyday and fam.everyday[0] <= c["magnitude"] <= fam.everyday[1])
            rank = (float(res["weight"]), everyday, -c["upright_share"])
            if best is None or rank > best[0]:
                ep = next(e for e in res["episodes_detail"] if e["condition"] == c["condition"] and not e["upright"])
                best = (rank, key, ep)
    return None if best is None else (best[1], best[2])


def plot_fall(results: dict[str, dict], out: Path, frames: int = 6, seconds: float = 2.0) -> Path | None:
    """A strip of one fall (:func:`pick_fall`): the episode run again, ``frames`` frames over its last
    ``seconds``, each with the supports loaded."""
    import mujoco

    from exocrutch.envs.exo_env import task_config
    from exocrutch.ppo import load_policy
    from exocrutch.render import offscreen
    from exocrutch.study.evaluate import load_run_config
    from exocrutch.study.gait import loaded_supports, plot_strip
    from exocrutch.study.gaitanalysis import analyse

    from .stress import perturbation, trajectory

    picked = pick_fall(results)
    if picked is None:
        return None
    run_dir, ep = Path(picked[0]), picked[1]
    run = run_dir.name
    cfg = task_config(**dict(load_run_config(run_dir).get("env_kwargs") or {}))
    policy = load_policy(run_dir / "policy.pt")
    c = Condition(ep["family"], ep["magnitude"], ep["direction"])
    seed = int(ep["seed"])
    rng = np.random.default_rng([seed, 1])
    from exocrutch.envs.core import compiled_model

    dt = compiled_model(cfg).opt.timestep * cfg.frame_skip
    world = perturbation(c, rng, dt)
    sim, rec, ends, fell, x0 = run_batch(policy, cfg, [world], [seed], int(round(10.0 / dt)), [rng], keep_state=True)
    end = int(ends[0])
    tr = trajectory(sim, rec, 0, end, bool(fell[0]), seed, float(x0[0]))
    ga = analyse(tr)
    first = max(0, end - int(round(seconds / dt)))
    rows = np.linspace(first, end - 1, frames).round().astype(int).tolist()
    model = sim.model_of(0)
    data = mujoco.MjData(model)
    view = offscreen(model, data, 300, 300)
    images = []
    try:
        for r in rows:
            mujoco.mj_setState(model, data, rec["state"][r, 0], mujoco.mjtState.mjSTATE_FULLPHYSICS)
            mujoco.mj_forward(model, data)
            images.append(view.rgb("side"))
    finally:
        view.free()
    title = (f"{run}: a fall under {c.key} (episode seed {seed}, fell at {tr.duration:.2f} s; "
             f"{'gravity tilted: the floor is drawn level' if c.family == 'slope' else 'side view'})")
    plot_strip(images, [(r + 1) * dt for r in rows], [loaded_supports(ga, r) for r in rows], out, title)
    return _small_png(out)


def _small_png(path: Path) -> Path:
    """A rendered picture in 256 colours (a third of the bytes, for results/)."""
    from PIL import Image

    with Image.open(path) as im:
        im.convert("RGB").quantize(256).save(path, optimize=True)
    return path


# =============================================================================================
# the report's section
# =============================================================================================
def report_section(sweep_dir: Path) -> list[str]:
    """The HTML report's robustness section, when the sweep folder has ``stress.md`` (else nothing)."""
    import html

    from .report import img_tag

    md = Path(sweep_dir) / "stress.md"
    if not md.is_file():
        return []
    parts = ["<h2>Robustness: what the policies survive</h2>",
             "<p class='note'>The stress suite (<code>exocrutch stress</code>, docs/robustness.md): each policy in "
             "worlds it was not trained in. Margins: the largest perturbation survived in ≥ 95 % of episodes.</p>"]
    for name, alt in (("stress_survival.png", "survival against magnitude"),
                      ("stress_kick_polar.png", "kick margin by direction"), ("stress_fall.png", "a fall")):
        if (Path(sweep_dir) / name).is_file():
            parts.append(img_tag(Path(sweep_dir) / name, alt))
    parts.append(f"<details open><summary>stress.md</summary><pre>{html.escape(md.read_text())}</pre></details>")
    return parts
