"""Training throughput: exocrutch PPO vs Stable-Baselines3 PPO vs the raw physics bound, in one run.

    python benchmarks/train_throughput.py [--iterations 6] [--shapes 16x128,64x32] [--threads 1,2]
                                          [--update-threads 1,2] [--copies 8,16,32,64,128] [--impls fused]
                                          [--no-sb3] [--env ExoCrutch-v0] [--json OUT.json] [--plot OUT.png]
                                          [--before BEFORE.json]

Everything at the paper preset's batch shape: 2048 env steps per iteration (N envs x T steps), minibatch 64,
10 epochs, actor and critic 1 x 200 tanh, obs/reward normalisation, 1 torch thread and 1 OpenBLAS thread for
the learner.  Prints env steps/s of

  * raw physics bound : single-threaded ``mj_step``/s of ``ExoCrutchEnv().sim.model`` (standing keyframe, 10 %
                        torques, reset on fall) x threads / frame_skip,
  * bare batched env  : ``ExoCrutchVectorEnv(N, num_threads)`` stepping random actions (no learner), for every
                        ``--copies`` N at every thread count (the copies scaling),
  * exocrutch PPO     : for each shape x simulator threads x ``update_threads``, the steady-state iterations
                        (first one excluded: compile/cache load) split into simulation / policy forward (rollout
                        actions) / update (K epochs of minibatch steps) / other (GAE, bookkeeping, logging),
  * SB3 PPO           : ``gymnasium.make("ExoCrutch-v0")`` in a DummyVecEnv (1 env x 2048), VecNormalize, same
                        MLP (pi=[200], vf=[200], tanh), n_steps 2048, batch 64, 10 epochs; rollout / update split,

then the two bars per configuration: ours / SB3 and ours / physics bound.  ``--json`` writes every figure,
``--plot`` the scaling plot (steps/s against threads and against copies; ``--before``: a JSON this script wrote
for other code, e.g. an older checkout on PYTHONPATH, drawn beside).  With code whose PPOConfig has no
``update_threads`` (before issue 14) only update thread count 1 runs.
``--env`` other than ExoCrutch-v0 uses gymnasium's sync vector env and that env's own MuJoCo model.
Timings are wall-clock: on a shared machine note the other load (``uptime`` is printed).  Not a test.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import torch

import exocrutch  # noqa: F401  (registers ExoCrutch-v0)

EXO = "ExoCrutch-v0"


# ------------------------------------------------------------------------------------------------ physics
def raw_physics(env_id: str, seconds: float) -> tuple[float, int]:
    """(raw mj_step/s single-threaded, frame_skip)."""
    if env_id == EXO:
        from exocrutch.envs import ExoCrutchEnv

        env = ExoCrutchEnv()
        m, fs = env.sim.model, env.config.frame_skip
        d = mujoco.MjData(m)
        key = m.key("stand").id

        def reset():
            mujoco.mj_resetDataKeyframe(m, d, key)

        def fell():
            return d.qpos[2] < 0.5
        d_ctrl = 0.1 * m.actuator_ctrlrange[:, 1]
    else:
        env = gym.make(env_id).unwrapped
        m, fs = env.model, env.frame_skip
        d = mujoco.MjData(m)
        qpos0 = m.qpos0.copy()

        def reset():
            mujoco.mj_resetData(m, d)
            d.qpos[:] = qpos0

        def fell():
            return not np.isfinite(d.qacc).all()
        d_ctrl = 0.1 * m.actuator_ctrlrange[:, 1]
    reset()
    d.ctrl[:] = d_ctrl
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for _ in range(100):
            mujoco.mj_step(m, d)
            if fell():
                reset()
                d.ctrl[:] = d_ctrl
        n += 100
    return n / (time.perf_counter() - t0), fs


def bare_env_rate(env_id: str, num_envs: int, threads: int, steps: int) -> float:
    if env_id == EXO:
        from exocrutch.envs import ExoCrutchVectorEnv

        envs = ExoCrutchVectorEnv(num_envs=num_envs, num_threads=threads, preset="paper")
    else:
        envs = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="sync",
                            vector_kwargs={"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP})
    envs.reset(seed=0)
    envs.action_space.seed(0)
    acts = [envs.action_space.sample() for _ in range(min(steps, 200))]
    envs.step(acts[0])
    t = time.perf_counter()
    for i in range(steps):
        envs.step(acts[i % len(acts)])
    rate = steps * num_envs / (time.perf_counter() - t)
    envs.close()
    return rate


# ------------------------------------------------------------------------------------------------ learners
def ours(env_id: str, iterations: int, num_envs: int, num_steps: int, threads: int, impl: str,
         update_threads: int = 1, async_update: bool = False) -> dict:
    from exocrutch.ppo import PPOConfig, preset_path, train

    over = dict(num_envs=num_envs, num_steps=num_steps, total_iterations=iterations, minibatch_size=64,
                update_epochs=10, hidden_sizes=[200], checkpoint_every=0, progress_bar=False, tensorboard=False,
                update_impl=impl, torch_threads=1)
    if update_threads != 1:
        over["update_threads"] = update_threads
    if async_update:
        over["async_update"] = True
    if env_id == EXO:
        cfg = PPOConfig.from_yaml(preset_path("paper"), env_kwargs={"num_threads": threads}, **over)
    else:
        cfg = PPOConfig(env_id=env_id, **over)
    with tempfile.TemporaryDirectory() as d:
        train(cfg, Path(d) / "run")
        with open(Path(d) / "run" / "progress.csv") as f:
            rows = list(csv.DictReader(f))[1:]  # first iteration excluded (numba cache load / warm-up)
    if async_update:
        rows = rows[:-1]  # the last iteration runs synchronously (a run ends with its update done)
    it_time = [cfg.batch_size / float(r["sps"]) for r in rows]
    mean = lambda k: statistics.mean(float(r[k]) for r in rows)  # noqa: E731
    t_it = statistics.mean(it_time)
    n_mb = -(-cfg.batch_size // 64) * 10
    # async: the update overlaps the next rollout, so the parts do not add up to the iteration ("other" is nan)
    other = float("nan") if async_update else t_it - mean("sim_s") - mean("policy_s") - mean("update_s")
    return {"sps": cfg.batch_size / t_it, "iter_s": t_it, "sim_s": mean("sim_s"), "policy_s": mean("policy_s"),
            "update_s": mean("update_s"), "other_s": other,
            "ms_per_mb": mean("update_s") / n_mb * 1e3, "spread": (min(it_time), max(it_time))}


def has_field(name: str) -> bool:
    """Whether the code under test has this PPOConfig field (the script also times older code)."""
    from exocrutch.ppo import PPOConfig

    return name in PPOConfig.field_names()


def sb3(env_id: str, iterations: int, num_steps: int) -> dict:
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from exocrutch.ppo.trainer import limit_threads

    class Timer(BaseCallback):
        def __init__(self):
            super().__init__()
            self.marks: list[tuple[str, float]] = []

        def _on_rollout_start(self):
            self.marks.append(("start", time.perf_counter()))

        def _on_rollout_end(self):
            self.marks.append(("end", time.perf_counter()))

        def _on_step(self):
            return True

    env = VecNormalize(make_vec_env(env_id, n_envs=1, seed=0, vec_env_cls=DummyVecEnv), gamma=0.99)
    model = PPO("MlpPolicy", env, n_steps=num_steps, batch_size=64, n_epochs=10, gamma=0.99, gae_lambda=0.95,
                clip_range=0.2, ent_coef=1e-3, learning_rate=3e-4, max_grad_norm=0.5, device="cpu", seed=0,
                policy_kwargs=dict(net_arch=dict(pi=[200], vf=[200]), activation_fn=torch.nn.Tanh), verbose=0)
    timer = Timer()
    with limit_threads(1, 1):  # same thread settings as our trainer
        model.learn(total_timesteps=iterations * num_steps, callback=timer)
    t_end = time.perf_counter()
    starts = [t for k, t in timer.marks if k == "start"] + [t_end]
    ends = [t for k, t in timer.marks if k == "end"]
    roll = [ends[i] - starts[i] for i in range(1, len(ends))]  # iteration 0 excluded
    upd = [starts[i + 1] - ends[i] for i in range(1, len(ends))]
    t_it = statistics.mean(r + u for r, u in zip(roll, upd))
    return {"sps": num_steps / t_it, "iter_s": t_it, "rollout_s": statistics.mean(roll),
            "update_s": statistics.mean(upd), "ms_per_mb": statistics.mean(upd) / (num_steps // 64 * 10) * 1e3}


# ------------------------------------------------------------------------------------------------ main
def parse_args():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--env", default=EXO)
    ap.add_argument("--iterations", type=int, default=6, help="iterations per learner run (first is warm-up)")
    ap.add_argument("--shapes", default="16x128,64x32", help="NxT rollout shapes (N*T = batch per iteration)")
    ap.add_argument("--threads", default="1,2", help="simulator threads to try (batched env only)")
    ap.add_argument("--update-threads", default="1,2", help="update_threads values to try (fused update)")
    ap.add_argument("--async-update", default="0", help="async_update values to try (0, 1; 1 needs the field)")
    ap.add_argument("--copies", default="8,16,32,64,128", help="bare-env copies scaling (empty: none)")
    ap.add_argument("--impls", default="fused", help="update_impl values to time (fused, autograd)")
    ap.add_argument("--physics-seconds", type=float, default=3.0)
    ap.add_argument("--no-sb3", action="store_true")
    ap.add_argument("--json", type=Path, help="write every figure here")
    ap.add_argument("--plot", type=Path, help="write the scaling plot (PNG) here")
    ap.add_argument("--before", type=Path, help="a --json of other code to draw beside (plot only)")
    ap.add_argument("--label", default="this code", help="name of this code in the plot")
    return ap.parse_args()


def ints(text: str) -> list[int]:
    return [int(v) for v in text.split(",") if v.strip()]


def bare_scaling(env_id: str, copies: list[int], threads: list[int], raw: float, fs: int) -> list[dict]:
    out = []
    for th in threads:
        for n in copies:
            if th > n:
                continue
            rate = bare_env_rate(env_id, n, th, max(4096 // n, 32))
            bound = raw * th / fs
            out.append({"copies": n, "threads": th, "sps": rate, "of_bound": rate / bound})
            print(f"  bare env {n:4d} copies, {th} thread(s): {rate:8,.0f} steps/s = {rate / bound:.2f} of bound"
                  f"   load {os.getloadavg()[0]:.2f}", flush=True)
    return out


def learner_runs(args, shapes, threads, raw: float, fs: int) -> list[dict]:
    update_threads = ints(args.update_threads) if has_field("update_threads") else [1]
    asyncs = [bool(a) for a in ints(args.async_update)] if has_field("async_update") else [False]
    out = []
    for N, T in shapes:
        for th in threads:
            if th > N:
                continue
            bound = raw * th / fs
            bare = bare_env_rate(args.env, N, th, max(2048 // N, 64))
            print(f"\n[{N} envs x {T} steps, {th} sim thread(s)]  physics bound {bound:,.0f} steps/s; bare batched "
                  f"env {bare:,.0f} steps/s ({bare / bound:.2f} of bound)   load {os.getloadavg()[0]:.2f}")
            for impl in args.impls.split(","):
                for ut, asy in [(u, a) for u in (update_threads if impl == "fused" else [1]) for a in asyncs]:
                    r = ours(args.env, args.iterations, N, T, th, impl, ut, asy)
                    out.append({"N": N, "T": T, "threads": th, "update_threads": ut, "async_update": asy,
                                "impl": impl, "bound": bound, "bare_sps": bare, **r})
                    print(f"  exocrutch PPO ({impl}, update {ut} thread(s){', async' if asy else ''}): "
                          f"{r['sps']:7,.0f} steps/s  iteration "
                          f"{r['iter_s']:.3f}s [{r['spread'][0]:.3f}-{r['spread'][1]:.3f}] = sim {r['sim_s']:.3f} + "
                          f"policy fwd {r['policy_s']:.3f} + update {r['update_s']:.3f} ({r['ms_per_mb']:.2f} ms/"
                          f"minibatch) + other {r['other_s']:.3f}   -> {r['sps'] / bound:.2f} of physics bound   "
                          f"load {os.getloadavg()[0]:.2f}", flush=True)
    return out


def main() -> None:
    args = parse_args()
    torch.set_num_threads(1)
    shapes = [tuple(int(v) for v in s.lower().split("x")) for s in args.shapes.split(",")]
    threads = ints(args.threads) if args.env == EXO else [1]
    print(f"env={args.env}  minibatch=64 epochs=10 net=1x200 tanh (actor, critic)  learner: 1 torch/BLAS thread")
    print(f"machine: {os.cpu_count()} CPUs, load average before start {os.getloadavg()[0]:.2f} "
          f"(other processes share these cores; see 'load' per line)")

    raw, fs = raw_physics(args.env, args.physics_seconds)
    print(f"raw mj_step/s (1 thread): {raw:,.0f}  -> physics bound {raw / fs:,.0f} env steps/s per thread "
          f"(frame_skip {fs})")
    print("\nbare batched env against copies:")
    scaling = bare_scaling(args.env, ints(args.copies), threads, raw, fs)
    results = learner_runs(args, shapes, threads, raw, fs)
    s = None
    if not args.no_sb3:
        s = sb3(args.env, min(args.iterations, 4), 2048)
        print(f"\nSB3 PPO (1 env x 2048, DummyVecEnv): {s['sps']:7,.0f} steps/s  iteration {s['iter_s']:.3f}s = "
              f"rollout {s['rollout_s']:.3f} + update {s['update_s']:.3f} ({s['ms_per_mb']:.2f} ms/minibatch)   "
              f"load {os.getloadavg()[0]:.2f}")
    print("\nsummary")
    for r in results:
        vs = f"{r['sps'] / s['sps']:5.2f}x SB3" if s else ""
        asy = " async" if r.get("async_update") else ""
        print(f"  {r['N']:3d}x{r['T']:<5d} {r['threads']} sim thread(s), update {r['update_threads']}{asy} {r['impl']:8s}: "
              f"{r['sps']:7,.0f} steps/s  {vs}  {r['sps'] / r['bound']:.2f} of bound ({r['bound']:,.0f})")
    record = {"label": args.label, "cpus": os.cpu_count(), "raw_mj_step": raw, "frame_skip": fs,
              "bound_per_thread": raw / fs, "bare": scaling, "training": results, "sb3": s}
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(record, indent=1))
    if args.plot:
        before = json.loads(args.before.read_text()) if args.before else None
        plot_scaling(record, before, args.plot)
        print(f"plot: {args.plot}")


def plot_scaling(after: dict, before: dict | None, path: Path) -> None:
    """Left: steps/s against simulator threads (bound, best bare env, each training shape); right: bare env
    steps/s against copies, one line per thread count."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 4.8))
    threads = sorted({b["threads"] for b in after["bare"]} | {r["threads"] for r in after["training"]})
    ax.plot(threads, [after["bound_per_thread"] * t for t in threads], "k--", label="physics bound")
    for rec, style in ((after, "-"), (before, ":")):
        if rec is None:
            continue
        by_cfg: dict[tuple, list] = {}
        for r in rec["training"]:
            key = (r["N"], r["T"], r["update_threads"], bool(r.get("async_update")))
            by_cfg.setdefault(key, []).append((r["threads"], r["sps"]))
        for i, ((N, T, ut, asy), pts) in enumerate(sorted(by_cfg.items())):
            pts.sort()
            ax.plot([p[0] for p in pts], [p[1] for p in pts], style, marker="^" if asy else "o",
                    color=plt.cm.tab20(i % 20),
                    label=f"{rec['label']}: training {N}x{T}, update {ut} thr{', async' if asy else ''}")
        best = {t: max(b["sps"] for b in rec["bare"] if b["threads"] == t) for t in threads
                if any(b["threads"] == t for b in rec["bare"])}
        ax.plot(list(best), list(best.values()), style, marker="s", color="grey",
                label=f"{rec['label']}: bare env (best N)")
        if rec.get("sb3"):
            ax.axhline(rec["sb3"]["sps"], color="red", lw=0.8, ls=style, label=f"SB3 PPO ({rec['label']})")
    ax.set(xlabel="simulator threads", ylabel="env steps/s", xticks=threads, title="one run against threads")
    ax.legend(fontsize=6, loc="upper left")
    for t in threads:
        pts = sorted((b["copies"], b["sps"]) for b in after["bare"] if b["threads"] == t)
        bx.plot([p[0] for p in pts], [p[1] for p in pts], marker="o", label=f"{after['label']}: {t} thread(s)")
        color = bx.lines[-1].get_color()
        bx.axhline(after["bound_per_thread"] * t, ls="--", lw=0.8, color=color)
        if before is not None:
            pts = sorted((b["copies"], b["sps"]) for b in before["bare"] if b["threads"] == t)
            bx.plot([p[0] for p in pts], [p[1] for p in pts], ":", marker=".", color=color,
                    label=f"{before['label']}: {t} thread(s)")
    copies = sorted({b["copies"] for b in after["bare"]})
    bx.set_xscale("log", base=2)
    bx.minorticks_off()
    bx.set_xticks(copies, labels=[str(c) for c in copies])
    bx.set(xlabel="copies (num_envs)", ylabel="env steps/s", title="bare batched env against copies (dashed: bound)")
    bx.legend(fontsize=7)
    fig.suptitle(f"exocrutch PPO throughput, 2048 steps/iteration, {after['cpus']}-CPU machine")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    main()
