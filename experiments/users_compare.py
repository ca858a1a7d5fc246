"""Several `exocrutch users` result sets side by side: per held-out user, the crutch-gait episodes and falls of each
run of each set, then per set and run the users passed and the falls, and agent 1's crutch-cost reduction against
the baselines of the same `users.json` (its `summary`, as `exocrutch users` prints it).

    .venv/bin/python experiments/users_compare.py LABEL=DIR[,DIR...] [LABEL=DIR...] [--out FILE]

Each DIR holds a `users.json` of `exocrutch users RUN... --out DIR` (one seed's pair, or several seeds' runs); a
cell lists a set's runs of one weight in the order of its DIRs, then by run name.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from exocrutch.study.users import summarise_users


def cell(row: dict) -> str:
    """``5/5`` when every episode passes the verdict, else ``k/5`` with the falls."""
    k, n, falls = row["crutch_gait_episodes"], row["episodes"], row["falls"]
    return f"**{k}/{n}**" if k == n else f"{k}/{n}" + (f", {falls} fell" if falls else "")


def runs_of(docs: list[dict], agent: bool) -> list[str]:
    """The run names of one weight (baseline or agent 1) in the order of the DIRs, then by name."""
    return [r["run"] for d in docs for r in sorted(d["summary"]["runs"], key=lambda r: r["run"])
            if (r["trained_w"] > 0) == agent]


def reduction(red: dict) -> str:
    lo, hi = red["reduction_all_ci"]
    return f"{red['reduction_all']:.1f} % ({lo:.1f} to {hi:.1f})"


def compare(sets: dict[str, list[dict]]) -> str:
    every = [d for ds in sets.values() for d in ds]
    users = sorted({(r["mass"], r["user"]) for d in every for r in d["rows"]})
    head = ["user", "mass kg"] + [f"{label}: {kind}" for label in sets for kind in ("baseline", "agent 1")]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for mass, user in users:
        cells = [user, f"{mass:.1f}"]
        for ds in sets.values():
            rows = {r["run"]: r for d in ds for r in d["rows"] if r["user"] == user}
            cells += [" / ".join(cell(rows[name]) for name in runs_of(ds, agent)) for agent in (False, True)]
        lines.append("| " + " | ".join(cells) + " |")
    episodes = {r["episodes"] for d in every for r in d["summary"]["runs"]}
    falls = f"falls of {episodes.pop()}" if len(episodes) == 1 else "falls"
    lines += ["", f"| set | baseline runs: users passed, {falls} | agent 1 runs: users passed, falls | "
              "agent 1's crutch cost below the baseline's over the users (95 % CI), per `users.json`, then all |",
              "|---|---|---|---|"]
    for label, ds in sets.items():
        summary = {r["run"]: r for d in ds for r in d["summary"]["runs"]}
        cols = [" / ".join(f"{summary[n]['verdict_users']}/{summary[n]['users']}, {summary[n]['falls']}"
                           for n in runs_of(ds, agent)) for agent in (False, True)]
        reds = "; ".join(reduction(red) for d in ds for red in d["summary"]["reductions"])
        if len(ds) > 1:  # the seeds together, as one users.json of all the runs gives it
            reds += "; all: " + reduction(summarise_users([r for d in ds for r in d["rows"]])["reductions"][0])
        lines.append(f"| {label} | {cols[0]} | {cols[1]} | {reds} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sets", nargs="+", help="LABEL=DIR[,DIR...]")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    sets = {}
    for spec in args.sets:
        label, _, dirs = spec.partition("=")
        sets[label] = [json.loads((Path(p) / "users.json").read_text()) for p in dirs.split(",")]
    text = compare(sets)
    if args.out:
        args.out.write_text(text)
    print(text, end="")


if __name__ == "__main__":
    main()
