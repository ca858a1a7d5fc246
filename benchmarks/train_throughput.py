"""Training throughput: exocrutch PPO vs Stable-Baselines3 PPO vs the raw physics bound, in one run.

    python benchmarks/train_throughput.py [--iterations 4] [--shapes 16x128,1x2048] [--threads 1,2]
                                          [--impls fused] [--no-sb3] [--env ExoCrutch-v0]

Everything at the paper preset's batch shape: 2048 env steps per iteration (N envs x T steps), minibatch 64,
10 epochs, actor and critic 1 x 200 tanh, obs/reward normalisation, 1 torch thread and 1 OpenBLAS thread for
the learner.  Prints env steps/s of

  * raw physics bound : single-threaded ``mj_step``/s of ``ExoCrutchEnv().sim.model`` (standing keyframe, 10 %
                        torques, reset on fall) x threads / frame_skip,
  * bare batched env  : ``ExoCrutchVectorEnv(N, num_threads)`` stepping random actions (no learner),
  * exocrutch PPO     : for each shape x simulator threads, the steady-state iterations (first one excluded:
                        compile/cache load) split into simulation / policy forward (rollout actions) / update
                        (K epochs of minibatch steps) / other (GAE, bookkeeping, logging),
  * SB3 PPO           : ``gymnasium.make("ExoCrutch-v0")`` in a DummyVecEnv (1 env x 2048), VecNormalize, same
                        MLP (pi=[200], vf=[200], tanh), n_steps 2048, batch 64, 10 epochs; rollout / update split,

then the two bars per configuration: ours / SB3 (goal >= 3) and ours / physics bound (goal >= 0.5).
``--env`` other than ExoCrutch-v0 uses gymnasium's sync vector env and that env's own MuJoCo model.
Timings are wall-clock: on a shared machine note the other load (``uptime`` is printed).  Not a test.
"""

from __future__ import annotations

import argparse
import csv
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
def ours(env_id: str, iterations: int, num_envs: int, num_steps: int, threads: int, impl: str) -> dict:
    from exocrutch.ppo import PPOConfig, preset_path, train

    over = dict(num_envs=num_envs, num_steps=num_steps, total_iterations=iterations, minibatch_size=64,
                update_epochs=10, hidden_sizes=[200], checkpoint_every=0, progress_bar=False, tensorboard=False,
                update_impl=impl, torch_threads=1)
    if env_id == EXO:
        cfg = PPOConfig.from_yaml(preset_path("paper"), env_kwargs={"num_threads": threads}, **over)
    else:
        cfg = PPOConfig(env_id=env_id, **over)
    with tempfile.TemporaryDirectory() as d:
        train(cfg, Path(d) / "run")
        with open(Path(d) / "run" / "progress.csv") as f:
            rows = list(csv.DictReader(f))[1:]  # first iteration excluded (numba cache load / warm-up)
    it_time = [cfg.batch_size / float(r["sps"]) for r in rows]
    mean = lambda k: statistics.mean(float(r[k]) for r in rows)  # noqa: E731
    t_it = statistics.mean(it_time)
    n_mb = -(-cfg.batch_size // 64) * 10
    return {"sps": cfg.batch_size / t_it, "iter_s": t_it, "sim_s": mean("sim_s"), "policy_s": mean("policy_s"),
            "update_s": mean("update_s"), "other_s": t_it - mean("sim_s") - mean("policy_s") - mean("update_s"),
            "ms_per_mb": mean("update_s") / n_mb * 1e3, "spread": (min(it_time), max(it_time))}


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
def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--env", default=EXO)
    ap.add_argument("--iterations", type=int, default=4, help="iterations per learner run (first is warm-up)")
    ap.add_argument("--shapes", default="16x128,1x2048", help="NxT rollout shapes (N*T = batch per iteration)")
    ap.add_argument("--threads", default="1,2", help="simulator threads to try (batched env only)")
    ap.add_argument("--impls", default="fused", help="update_impl values to time (fused, autograd)")
    ap.add_argument("--physics-seconds", type=float, default=3.0)
    ap.add_argument("--no-sb3", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(1)
    shapes = [tuple(int(v) for v in s.lower().split("x")) for s in args.shapes.split(",")]
    threads = [int(t) for t in args.threads.split(",")] if args.env == EXO else [1]
    impls = args.impls.split(",")
    print(f"env={args.env}  minibatch=64 epochs=10 net=1x200 tanh (actor, critic)  learner: 1 torch/BLAS thread")
    print(f"machine: {os.cpu_count()} CPUs, load average before start {os.getloadavg()[0]:.2f} "
          f"(other processes share these cores; see 'load' per line)")

    raw, fs = raw_physics(args.env, args.physics_seconds)
    print(f"raw mj_step/s (1 thread): {raw:,.0f}  -> physics bound {raw / fs:,.0f} env steps/s per thread "
          f"(frame_skip {fs})")

    results = []
    for N, T in shapes:
        for th in threads:
            if th > N:
                continue
            bound = raw * th / fs
            bare = bare_env_rate(args.env, N, th, max(2048 // N, 64))
            print(f"\n[{N} envs x {T} steps, {th} sim thread(s)]  physics bound {bound:,.0f} steps/s; bare batched "
                  f"env {bare:,.0f} steps/s ({bare / bound:.2f} of bound)   load {os.getloadavg()[0]:.2f}")
            for impl in impls:
                r = ours(args.env, args.iterations, N, T, th, impl)
                results.append((N, T, th, impl, r, bound))
                print(f"  exocrutch PPO ({impl}): {r['sps']:7,.0f} steps/s  iteration {r['iter_s']:.3f}s "
                      f"[{r['spread'][0]:.3f}-{r['spread'][1]:.3f}] = sim {r['sim_s']:.3f} + policy fwd "
                      f"{r['policy_s']:.3f} + update {r['update_s']:.3f} ({r['ms_per_mb']:.2f} ms/minibatch) + "
                      f"other {r['other_s']:.3f}   -> {r['sps'] / bound:.2f} of physics bound   "
                      f"load {os.getloadavg()[0]:.2f}", flush=True)

    if not args.no_sb3:
        s = sb3(args.env, args.iterations, 2048)
        print(f"\nSB3 PPO (1 env x 2048, DummyVecEnv): {s['sps']:7,.0f} steps/s  iteration {s['iter_s']:.3f}s = "
              f"rollout {s['rollout_s']:.3f} + update {s['update_s']:.3f} ({s['ms_per_mb']:.2f} ms/minibatch)   "
              f"load {os.getloadavg()[0]:.2f}")
    print("\nsummary (goal: >= 3x SB3 and >= 0.5 of the physics bound)")
    for N, T, th, impl, r, bound in results:
        vs = f"{r['sps'] / s['sps']:5.2f}x SB3" if not args.no_sb3 else ""
        print(f"  {N:3d}x{T:<5d} {th} thread(s) {impl:11s}: {r['sps']:7,.0f} steps/s  {vs}  "
              f"{r['sps'] / bound:.2f} of bound ({bound:,.0f})")


if __name__ == "__main__":
    main()
