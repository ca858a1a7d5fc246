"""What training in a varied world costs (issue 30): PPO steps/s of the ``gait_frontal`` preset in the nominal world
and in ``gait_robust``'s (every randomisation and kicks on), the same trainer, shape and seed otherwise.

    python benchmarks/randomisation_cost.py [--iterations 6] [--repeats 3] [--json OUT.json]

Each repeat trains ``--iterations`` iterations of each world in turn (alternating, so a drift in the machine's
other load hits both alike) and takes the steady-state env steps/s of progress.csv's ``sps`` (the first iteration
left out: warm-up). Prints the median per world and the randomised world's cost in per cent. Wall-clock timings:
on a shared machine note ``uptime`` (printed). Not a test.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import statistics
import tempfile
from pathlib import Path

from exocrutch.ppo import PPOConfig, preset_path, train

WORLDS = {"nominal (gait_frontal)": "gait_frontal", "varied (gait_robust)": "gait_robust"}


def steps_per_second(env_preset: str, iterations: int, root: Path) -> float:
    return ppo_steps_per_second({"preset": env_preset, "num_threads": 1}, iterations, root)


def ppo_steps_per_second(env_kwargs: dict, iterations: int, root: Path) -> float:
    """The median env steps/s of ``iterations`` gait_frontal PPO iterations on ``env_kwargs``, the first left out."""
    cfg = PPOConfig.from_yaml(preset_path("gait_frontal"), total_iterations=iterations, checkpoint_every=0,
                              tensorboard=False, progress_bar=False, env_kwargs=env_kwargs)
    run = Path(tempfile.mkdtemp(dir=root))
    train(cfg, run / "run")
    with open(run / "run" / "progress.csv") as f:
        sps = [float(r["sps"]) for r in csv.DictReader(f)][1:]
    return statistics.median(sps)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, default=6)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    print("uptime:", os.popen("uptime").read().strip())
    found: dict[str, list[float]] = {name: [] for name in WORLDS}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeats):
            for name, preset in WORLDS.items():
                found[name].append(steps_per_second(preset, args.iterations, Path(tmp)))
                print(f"repeat {r}: {name}: {found[name][-1]:.0f} steps/s", flush=True)
    median = {name: statistics.median(v) for name, v in found.items()}
    nominal, varied = median.values()
    for name, v in median.items():
        print(f"{name:24s} {v:7.0f} steps/s (median of {args.repeats})")
    print(f"cost of randomisation: {100 * (1 - varied / nominal):.1f} % of the nominal throughput")
    print("uptime:", os.popen("uptime").read().strip())
    if args.json:
        args.json.write_text(json.dumps({"steps_per_s": found, "median": median,
                                         "cost_percent": 100 * (1 - varied / nominal)}, indent=1))


if __name__ == "__main__":
    main()
