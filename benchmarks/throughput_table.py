"""The before/after throughput table (Markdown) from two ``train_throughput.py --json`` files.

    python benchmarks/throughput_table.py BEFORE.json[,BEFORE2.json...] AFTER.json[,AFTER2.json...]

Several files per side (repeated runs) are averaged: steps/s and the physics bound, configuration by
configuration.

Per simulator thread count: the bare batched env (16 copies, the paper preset's, and the best copy count
measured) and whole training (the paper preset's 16 x 128 shape, and the fastest configuration measured), in
env steps/s, as a fraction of the physics bound (one for both sides: the mean of their measurements), and (training) as a multiple of SB3 PPO (AFTER's SB3 figure,
else BEFORE's).  Then every training configuration of both files.  Not a test.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def rows(before: dict, after: dict) -> list[str]:
    sb3 = (after.get("sb3") or before.get("sb3") or {}).get("sps")
    threads = sorted({r["threads"] for r in after["training"]})
    out = ["| threads | what | before | after | before × bound | after × bound | before × SB3 | after × SB3 |",
           "|---|---|---:|---:|---:|---:|---:|---:|"]

    def fmt(v, x=False):
        return "–" if v is None else (f"{v:.2f}" if x else f"{v:,.0f}")

    pooled = (before["bound_per_thread"] + after["bound_per_thread"]) / 2  # one bound for both: it varies run to run
    for th in threads:
        bound = {rec["label"]: pooled * th for rec in (before, after)}
        for what, pick in (("bare env, 16 copies", lambda rec: _bare(rec, th, 16)),
                           ("bare env, best copies", lambda rec: _bare(rec, th, None)),
                           ("training, 16×128, update 1 thread", lambda rec: _train(rec, th, (16, 128, 1))),
                           ("training, fastest configuration", lambda rec: _train(rec, th, None))):
            b, a = pick(before), pick(after)
            bs, as_ = (b or {}).get("sps"), (a or {}).get("sps")
            label = what + (f" ({_name(b)} → {_name(a)})" if "fastest" in what or "best" in what else "")
            is_training = what.startswith("training")
            xb = fmt(bs and bs / bound[before["label"]], True)
            xa = fmt(as_ and as_ / bound[after["label"]], True)
            sb = fmt(bs and sb3 and bs / sb3, True) if is_training else "–"
            sa = fmt(as_ and sb3 and as_ / sb3, True) if is_training else "–"
            out.append(f"| {th} | {label} | {fmt(bs)} | {fmt(as_)} | {xb} | {xa} | {sb} | {sa} |")
    if sb3:
        out.append(f"\nSB3 PPO (1 env × 2048, DummyVecEnv): {sb3:,.0f} steps/s. Physics bound (× bound above): "
                   f"{pooled:,.0f} steps/s per thread, the mean of the before runs' {before['bound_per_thread']:,.0f} "
                   f"and the after runs' {after['bound_per_thread']:,.0f}.")
    return out


def _name(r: dict | None) -> str:
    if r is None:
        return "–"
    if "copies" in r:
        return f"{r['copies']} copies"
    return f"{r['N']}×{r['T']}, update {r['update_threads']}" + (", async" if r.get("async_update") else "")


def _bare(rec: dict, threads: int, copies: int | None) -> dict | None:
    c = [b for b in rec["bare"] if b["threads"] == threads and (copies is None or b["copies"] == copies)]
    return max(c, key=lambda b: b["sps"]) if c else None


def _train(rec: dict, threads: int, cfg: tuple | None) -> dict | None:
    c = [r for r in rec["training"] if r["threads"] == threads and r["impl"] == "fused"
         and (cfg is None or ((r["N"], r["T"], r["update_threads"]) == cfg and not r.get("async_update")))]
    return max(c, key=lambda r: r["sps"]) if c else None


def all_configs(rec: dict, sb3: float | None) -> list[str]:
    out = [f"\n{rec['label']}:\n", "| shape | sim threads | update threads | async | steps/s | × bound | × SB3 | "
           "iteration s = sim + policy fwd + update + other |", "|---|---:|---:|---|---:|---:|---:|---|"]
    for r in rec["training"]:
        vs = f"{r['sps'] / sb3:.2f}" if sb3 else "–"
        asy = "yes" if r.get("async_update") else "no"
        out.append(f"| {r['N']}×{r['T']} | {r['threads']} | {r['update_threads']} | {asy} | {r['sps']:,.0f} | "
                   f"{r['sps'] / r['bound']:.2f} | {vs} | {r['iter_s']:.3f} = {r['sim_s']:.3f} + "
                   f"{r['policy_s']:.3f} + {r['update_s']:.3f} + {r['other_s']:.3f} |")
    return out


def merge(records: list[dict]) -> dict:
    """The mean of repeated runs: every number of matching bare-env / training entries, the bound, SB3."""
    def mean(xs):
        return sum(xs) / len(xs)

    out = dict(records[0])
    for key, ident in (("bare", ("copies", "threads")), ("training", ("N", "T", "threads", "update_threads", "impl",
                                                                       "async_update"))):
        groups: dict[tuple, list[dict]] = {}
        for rec in records:
            for e in rec[key]:
                groups.setdefault(tuple(e.get(k, False) for k in ident), []).append(e)  # older files: no async
        out[key] = [{**g[0], **{k: mean([e[k] for e in g]) for k, v in g[0].items()
                                if isinstance(v, (int, float)) and k not in ident}, "runs": len(g)}
                    for g in groups.values()]
    for k in ("raw_mj_step", "bound_per_thread"):
        out[k] = mean([r[k] for r in records])
    sb3 = [r["sb3"]["sps"] for r in records if r.get("sb3")]
    out["sb3"] = {"sps": mean(sb3)} if sb3 else None
    return out


def main() -> None:
    before, after = (merge([json.loads(Path(p).read_text()) for p in arg.split(",")]) for arg in sys.argv[1:3])
    sb3 = (after.get("sb3") or before.get("sb3") or {}).get("sps")
    print("\n".join(rows(before, after) + all_configs(before, sb3) + all_configs(after, sb3)))


if __name__ == "__main__":
    main()
