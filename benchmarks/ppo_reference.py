"""Sanity check of our PPO against published PPO scores on Hopper (not a test; takes long).

    python benchmarks/ppo_reference.py [--steps 1000000] [--seeds 0,1,2] [--net paper|cleanrl] [--out DIR]

Trains ``exocrutch.ppo`` on gymnasium's ``Hopper-v5`` (MuJoCo) for ``--steps`` env steps per seed (1 env x 2048
steps per iteration, minibatch 64, 10 epochs, obs/reward normalisation) and prints, per seed and as mean ± std
over seeds,

  * the *training* return: mean undiscounted return of the episodes that ended in the last 10 iterations
    (stochastic policy; what CleanRL's curves show), and
  * the *evaluation* return: 10 episodes of the final deterministic policy (mean action; what the RL-Zoo
    benchmark reports),

next to the published numbers at 1M steps.

``--net paper`` (default) is the trainer exactly as it trains ExoCrutch (paper preset: 1 x 200 tanh actor and
critic, tanh on the input, softplus state-dependent std, c2 = 1e-3 decaying 0.99, constant lr 3e-4) -- the
compiled update path.  ``--net cleanrl`` switches to CleanRL's ppo_continuous_action hyper-parameters
(2 x 64 tanh, no input tanh, c2 = 0, linearly annealed lr, clipped value loss); our std head stays
state-dependent (CleanRL's is a state-independent log-std), so it is close to, not identical with, CleanRL.

Published references (from memory of the sources, with their caveats -- treat as +-20 %):

  * RL Baselines3 Zoo ``benchmark.md`` (DLR-RM/rl-baselines3-zoo): ``ppo Hopper-v3 2410.435 ± 10.026`` at 1M
    steps.  ONE training run; the ± is over its 150k-step deterministic evaluation episodes, not over seeds.
    Its Hopper PPO hyper-parameters are tuned (n_steps 512, batch 32, gamma 0.999, lr ~9.8e-5, 2 x 256 ReLU,
    log_std_init -2, ...), not the defaults used here, and Hopper-v3 is older than v5 (same task and reward).
  * CleanRL ``ppo_continuous_action.py`` (docs.cleanrl.dev, Open RL Benchmark), default hyper-parameters,
    1M steps, mean ± std over 3 seeds of the training episodic return: about 2300 ± 500 on Hopper-v2/v4
    (I remember a figure in the 2100-2400 range; seed-to-seed spread is large, single seeds range from
    ~1000 to ~3000).  Individual CleanRL Hugging Face model cards for Hopper-v4 (10-episode evaluation of one
    seed) vary from a few to ~2500, which shows how much one seed can differ.

So a seed "agrees" if its return is in the ~1500-3000 band at 1M steps; the mean over 3 seeds should be near
~2000-2500.  Hopper is a noisy benchmark: do not read differences of a few hundred as a bug.
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

from exocrutch.ppo import PPOConfig, load_policy, train

PUBLISHED = {
    "RL-Zoo PPO Hopper-v3 @1M (1 run, deterministic eval)": (2410.4, 10.0),
    "CleanRL ppo_continuous_action Hopper @1M (3 seeds, training return; approx.)": (2300.0, 500.0),
}


def config(net: str, steps: int, seed: int) -> PPOConfig:
    it = max(1, round(steps / 2048))
    base = dict(env_id="Hopper-v5", num_envs=1, num_steps=2048, minibatch_size=64, update_epochs=10,
                total_iterations=it, seed=seed, checkpoint_every=50, tensorboard=False, progress_bar=False)
    if net == "cleanrl":
        base.update(hidden_sizes=[64, 64], input_activation="none", ent_coef=0.0, ent_coef_decay=1.0,
                    anneal_lr=True, clip_vloss=True, update_impl="autograd")  # the compiled update: 1 layer
    return PPOConfig(**base)  # paper preset algorithm otherwise (dataclass defaults)


def evaluate(policy_path: Path, episodes: int = 10, seed: int = 10_000) -> float:
    policy = load_policy(policy_path)
    env = gym.make("Hopper-v5")
    rets = []
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        done, ret = False, 0.0
        while not done:
            obs, r, term, trunc, _ = env.step(policy.act(obs, deterministic=True))
            ret += float(r)
            done = term or trunc
        rets.append(ret)
    env.close()
    return float(np.mean(rets))


def training_return(run: Path, last: int = 10) -> tuple[float, int]:
    with (run / "progress.csv").open() as f:
        rows = list(csv.DictReader(f))
    vals = [float(r["ep_return_mean"]) for r in rows[-last:] if r["ep_return_mean"] not in ("nan", "")]
    return (float(np.mean(vals)) if vals else float("nan")), int(rows[-1]["env_steps"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=1_000_000, help="env steps per seed")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--net", choices=("paper", "cleanrl"), default="paper")
    ap.add_argument("--out", default="runs/ppo_reference", help="run folders go to OUT/<net>-s<seed>")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    out = Path(args.out)
    results = []
    for seed in seeds:
        cfg = config(args.net, args.steps, seed)
        run = out / f"{args.net}-{args.steps}-s{seed}"
        t0 = time.perf_counter()
        train(cfg, run, resume=(run / "config.yaml").exists() and any((run / "checkpoints").glob("*.pt")))
        wall = time.perf_counter() - t0
        tr, env_steps = training_return(run)
        ev = evaluate(run / "policy.pt")
        results.append({"seed": seed, "env_steps": env_steps, "train_return": tr, "eval_return": ev, "wall_s": wall})
        print(f"seed {seed}: {env_steps} steps in {wall:.0f}s ({env_steps / wall:.0f} steps/s)  training return "
              f"(last 10 it) {tr:8.1f}   deterministic eval (10 ep) {ev:8.1f}", flush=True)
    if not results:
        return

    def ms(k):
        v = [r[k] for r in results]
        return statistics.mean(v), (statistics.stdev(v) if len(v) > 1 else float("nan"))

    print(f"\nour PPO ({args.net} net), Hopper-v5, {args.steps} steps, {len(results)} seed(s):")
    print(f"  training return   {ms('train_return')[0]:8.1f} ± {ms('train_return')[1]:.1f}")
    print(f"  deterministic eval {ms('eval_return')[0]:7.1f} ± {ms('eval_return')[1]:.1f}")
    print("published (see the docstring for sources and caveats):")
    for k, (m, s) in PUBLISHED.items():
        print(f"  {k}: {m:.0f} ± {s:.0f}")
    out.mkdir(parents=True, exist_ok=True)
    (out / f"summary-{args.net}-{args.steps}.json").write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
