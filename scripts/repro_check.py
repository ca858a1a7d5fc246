"""Bit-identity check of the trainer: the same seed and config must give the same progress.csv (timing columns
aside) and the same policy tensors, before and after a change of the trainer's code.

    python scripts/repro_check.py write REF.json    # fingerprints of the short runs below, with the git commit
    python scripts/repro_check.py check REF.json    # run them again; exit 1 and name each case that differs

Only the public API is used (``train``, ``load_policy``, ``build_config``), so the script runs against any
version of the package: to make a reference at an older commit, put that commit's ``src`` first on the path::

    git worktree add --detach /tmp/old <commit>
    PYTHONPATH=/tmp/old/src python scripts/repro_check.py write ref.json
    git worktree remove /tmp/old
    PYTHONPATH=src python scripts/repro_check.py check ref.json

``scripts/repro_reference.json`` was made so at 60c58b9 (main before ``async_update``, whose synchronous default
matched it 8 of 8); the one of 1752c7f no longer matched main (the gait preset's weights and the update kernel's
rounding changed since); earlier ones, at 654a49c, f1dfea8 and 1752c7f, were matched 8 of 8 by the PPO redesign
and the names clean-up of issue 13.

The ExoCrutch cases depend on the physics (``model.py``, ``envs/``), so a reference is only valid for code with the
same physics; regenerate it at the commit before the trainer change (its commit is stored in the file).  The
Gymnasium cases (Pendulum, InvertedPendulum) depend only on the trainer.  A run is deterministic on one machine;
another CPU may give other bits, so write and check on the same machine.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

QUIET = ["progress_bar=false", "tensorboard=false"]
EXO_SMALL = ["num_envs=4", "num_steps=64", "minibatch_size=64", "update_epochs=2", "checkpoint_every=2",
             "env_kwargs.max_episode_steps=50"] + QUIET

#: name -> (preset, w_crutch, seed, overrides); ExoCrutch in the batched simulator, the single env through
#: gymnasium.make_vec, and Gymnasium's own envs for the update paths
CASES: dict[str, tuple[str, float | None, int, list[str]]] = {
    "exo-tuned-compiled": ("tuned", 4e4, 1, EXO_SMALL + ["total_iterations=3"]),
    "exo-tuned-autograd": ("tuned", 4e4, 1, EXO_SMALL + ["total_iterations=2", "update_impl=autograd"]),
    "exo-paper-single-env-sync": ("paper", 2e4, 2, ["vec_env_fn=null", "num_envs=2", "num_steps=48",
                                                    "minibatch_size=32", "update_epochs=1", "total_iterations=2",
                                                    "checkpoint_every=0", "env_kwargs.max_episode_steps=30"]
                                  + QUIET),
    "pendulum-compiled": ("paper", None, 3, ["env_id=Pendulum-v1", "vec_env_fn=null", "env_kwargs={}",
                                             "num_envs=2", "num_steps=128", "minibatch_size=32", "update_epochs=2",
                                             "total_iterations=4", "checkpoint_every=2", "clip_vloss=true"]
                          + QUIET),
    "pendulum-autograd-2-layers": ("paper", None, 4, ["env_id=Pendulum-v1", "vec_env_fn=null", "env_kwargs={}",
                                                      "num_envs=2", "num_steps=64", "minibatch_size=32",
                                                      "update_epochs=2", "total_iterations=3", "checkpoint_every=0",
                                                      "hidden_sizes=[16,8]", "update_impl=autograd",
                                                      "anneal_lr=true"] + QUIET),
    # terminations, and Gymnasium's default next-step autoreset (see NEXT_STEP)
    "invpendulum-next-step": ("paper", None, 6, ["env_id=InvertedPendulum-v5", "vec_env_fn=null", "env_kwargs={}",
                                                 "num_envs=2", "num_steps=64", "minibatch_size=32",
                                                 "update_epochs=2", "total_iterations=3", "checkpoint_every=0"]
                              + QUIET),
}
#: cases run in a next-step-autoreset vector env (the trainer's default builds same-step ones)
NEXT_STEP = {"invpendulum-next-step"}
#: (case, iterations of the first part): train that far, resume to the case's total; must equal the case
RESUMED = {"exo-tuned-compiled": 2, "pendulum-compiled": 2}


def _timing_columns() -> set[str]:
    from exocrutch.ppo import TIMING_COLUMNS

    return set(TIMING_COLUMNS)


def _config(preset, w_crutch, seed, overrides):
    from exocrutch.ppo.cli import build_config

    return build_config(preset, w_crutch, seed, overrides)


def _next_step_envs(cfg):
    import gymnasium as gym

    return gym.make_vec(cfg.env_id, num_envs=cfg.num_envs, vectorization_mode="sync",
                        vector_kwargs={"autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP})


def fingerprint(run: Path) -> dict:
    """progress.csv without timing columns (every row, as text) and sha256 of every policy tensor."""
    from exocrutch.ppo import load_policy

    timing = _timing_columns()
    with (run / "progress.csv").open(newline="") as f:
        reader = csv.DictReader(f)
        columns = [c for c in reader.fieldnames or [] if c not in timing]
        rows = [[r[c] for c in columns] for r in reader]
    policy = load_policy(run / "policy.pt")
    norm = policy.normalizer.state_dict()
    tensors = {"params": policy.params.numpy(), "obs_mean": np.asarray(norm["mean"]),
               "obs_var": np.asarray(norm["var"]), "obs_count": np.asarray(norm["count"], np.float64),
               "action_low": policy.action_low, "action_high": policy.action_high}
    digest = {k: hashlib.sha256(np.ascontiguousarray(v).tobytes()).hexdigest()[:16] for k, v in tensors.items()}
    return {"columns": columns, "rows": rows, "tensors": digest,
            "iteration": policy.meta.get("iteration"), "env_steps": policy.meta.get("env_steps")}


def run_cases(work: Path) -> dict[str, dict]:
    from exocrutch.ppo import train

    out = {}
    for name, (preset, w, seed, ov) in CASES.items():
        cfg = _config(preset, w, seed, ov)
        train(cfg, work / name, env_fn=_next_step_envs if name in NEXT_STEP else None)
        out[name] = fingerprint(work / name)
        print(f"{name}: {len(out[name]['rows'])} iterations, params {out[name]['tensors']['params']}", flush=True)
    for name, first in RESUMED.items():
        preset, w, seed, ov = CASES[name]
        run = work / f"{name}-resumed"
        train(_config(preset, w, seed, ov + [f"total_iterations={first}"]), run)
        train(_config(preset, w, seed, ov), run, resume=True)
        out[f"{name}-resumed"] = fingerprint(run)
        print(f"{name}-resumed: params {out[f'{name}-resumed']['tensors']['params']}", flush=True)
    return out


def _commit() -> str:
    import exocrutch

    src = Path(exocrutch.__file__).resolve().parent
    r = subprocess.run(["git", "rev-parse", "HEAD"], cwd=src, capture_output=True, text=True)
    dirty = subprocess.run(["git", "status", "--porcelain", "--", "."], cwd=src, capture_output=True, text=True)
    return r.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "") if r.returncode == 0 else "unknown"


def compare(ref: dict, new: dict) -> list[str]:
    """One line per case that differs (a missing case counts)."""
    bad = []
    for name, want in ref.items():
        got = new.get(name)
        if got is None:
            bad.append(f"{name}: not run")
            continue
        if got["columns"] != want["columns"]:
            bad.append(f"{name}: progress.csv columns differ: {want['columns']} -> {got['columns']}")
        elif got["rows"] != want["rows"]:
            i = next(i for i, (a, b) in enumerate(zip(want["rows"], got["rows"])) if a != b) \
                if len(got["rows"]) == len(want["rows"]) else None
            where = f"first at iteration {i + 1}" if i is not None else "row count"
            bad.append(f"{name}: progress.csv differs ({where})")
        diff = [k for k in want["tensors"] if got["tensors"].get(k) != want["tensors"][k]]
        if diff:
            bad.append(f"{name}: policy tensors differ: {', '.join(diff)}")
    for name, (resumed) in new.items():
        if name.endswith("-resumed") and name[:-8] in new and resumed["tensors"] != new[name[:-8]]["tensors"]:
            bad.append(f"{name}: resumed run differs from the uninterrupted one")
    return bad


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mode", choices=["write", "check"])
    ap.add_argument("reference", type=Path)
    ap.add_argument("--keep", type=Path, default=None, help="keep the run folders here")
    args = ap.parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")
    if args.mode == "check" and not args.reference.is_file():
        print(f"error: reference {args.reference} not found", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        work = args.keep or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        new = run_cases(work)
    if args.mode == "write":
        doc = {"commit": _commit(), "python": sys.version.split()[0], "cases": new}
        args.reference.write_text(json.dumps(doc, indent=1) + "\n")
        print(f"wrote {args.reference} (commit {doc['commit']})")
        return 0
    ref = json.loads(args.reference.read_text())
    bad = compare(ref["cases"], new)
    for line in bad:
        print(f"DIFFERS {line}")
    print(f"{len(ref['cases']) - len({b.split(':')[0] for b in bad})} of {len(ref['cases'])} cases bit-identical "
          f"to the reference of commit {ref['commit']} (now {_commit()})")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
