"""What a finer physics step costs in training: PPO steps/s of the ``gait_frontal`` preset at MuJoCo steps of 2 ms
(the model's), 1 ms and 0.5 ms (``EnvConfig.physics_timestep``, ``frame_skip`` keeping the 100 Hz control), the
same trainer, shape and seed otherwise.

    python benchmarks/timestep_cost.py [--iterations 6] [--repeats 3] [--steps 0.002,0.001,0.0005] [--json OUT.json]

Each repeat trains ``--iterations`` iterations at each step in turn (alternating, so a drift in the machine's other
load hits all alike) and takes the steady-state env steps/s of progress.csv's ``sps`` (the first iteration left
out: warm-up). Prints the median per step and its cost against 2 ms. Wall-clock timings: on a shared machine note
``uptime`` (printed). Not a test. Why a finer step: docs/command.md, "Why the feet slide: the time step".
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
from pathlib import Path

from randomisation_cost import ppo_steps_per_second  # benchmarks/ is on the path when run as a script

CONTROL_STEP = 0.01  # s: 100 Hz, every preset's


def steps_per_second(timestep: float, iterations: int, root: Path) -> float:
    return ppo_steps_per_second({"preset": "gait_frontal", "num_threads": 1, "physics_timestep": timestep,
                                 "frame_skip": round(CONTROL_STEP / timestep)}, iterations, root)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, default=6)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--steps", default="0.002,0.001,0.0005", help="MuJoCo steps [s], comma-separated")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    steps = [float(s) for s in args.steps.split(",")]
    print("uptime:", os.popen("uptime").read().strip())
    found: dict[float, list[float]] = {s: [] for s in steps}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeats):
            for s in steps:
                found[s].append(steps_per_second(s, args.iterations, Path(tmp)))
                print(f"repeat {r}: {1000 * s:g} ms: {found[s][-1]:.0f} steps/s", flush=True)
    median = {s: statistics.median(v) for s, v in found.items()}
    base = median[steps[0]]
    for s, v in median.items():
        print(f"{1000 * s:5g} ms {v:7.0f} steps/s (median of {args.repeats}), {100 * (1 - v / base):5.1f} % below "
              f"{1000 * steps[0]:g} ms")
    print("uptime:", os.popen("uptime").read().strip())
    if args.json:
        args.json.write_text(json.dumps({"steps_per_s": {str(k): v for k, v in found.items()},
                                         "median": {str(k): v for k, v in median.items()}}, indent=1))


if __name__ == "__main__":
    main()
