"""Why a `gait_command` run does or does not stand quietly after a stop (issue 31, docs/command.md, "Why they stop
with the feet apart"): one start-walk-stop episode (walk at 0.25 m/s, stop at 10 s; reset seed 10000) and

* the CoM's travel beyond the asked speed ramp, ∫(v_CoM − v_asked) dt from the stop command to the end of the
  termination (the reference's STOP mode) and 2 s later;
* per second after the stop: the feet's forward distance (quiet standing asks ≤ ``quiet_feet_apart``), the CoM
  speed over ``quiet_hold_s`` and each support's mean load [% BW] and loaded share (the gait analysis' phases).

    .venv/bin/python experiments/stop_overshoot.py RUN [RUN ...] [--closing-step]

``--closing-step`` runs the episode with the reference's closing step (``command_closing_step``) whether or not the
run was trained with it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from exocrutch.envs.command import STAND, STOP
from exocrutch.ppo import load_policy
from exocrutch.study.evaluate import EVAL_SEED_BASE, command_options, make_eval_env, rollout
from exocrutch.study.gaitanalysis import SUPPORTS, GaitCriteria, foot_x, support_loads, support_phases
from exocrutch.study.startstop import StartStopCriteria

SCHEDULE = ((0.0, 0.25), (10.0, 0.0))


def report(run: Path, closing_step: bool = False) -> None:
    extra = {"command_closing_step": True} if closing_step else {}
    env = make_eval_env(run, **command_options(run, schedule=SCHEDULE), **extra)
    tr, _ = rollout(load_policy(run / "policy.pt"), env, seed=EVAL_SEED_BASE)
    env.close()
    mode, asked = np.asarray(tr.extra["command_mode"]), np.asarray(tr.extra["desired_velocity"])
    k0 = int(np.flatnonzero(mode == STOP)[0])
    k1 = int(np.flatnonzero((mode == STAND) & (np.arange(tr.steps) > k0))[0])
    travel = np.cumsum(tr.x_velocity - asked) * tr.dt
    later = min(k1 + int(round(2.0 / tr.dt)), tr.steps - 1)
    print(f"{run.name}: stop {k0 * tr.dt:.2f}-{k1 * tr.dt:.2f} s; CoM travel beyond the asked: "
          f"{100 * (travel[k1] - travel[k0]):.1f} cm at the end of the stop, {100 * (travel[later] - travel[k0]):.1f} cm 2 s later")
    s, hold = StartStopCriteria(), max(1, int(round(StartStopCriteria().quiet_hold_s / tr.dt)))
    still = np.convolve(tr.x_velocity, np.ones(hold) / hold, mode="full")[hold - 1:tr.steps + hold - 1]
    apart = np.abs(foot_x(tr, "foot_r") - foot_x(tr, "foot_l"))
    phases, loads = support_phases(tr, GaitCriteria(), settle=False), support_loads(tr)
    second = int(round(1.0 / tr.dt))
    for a in range(k0, tr.steps - second + 1, second):
        w = slice(a, a + second)
        print(f"  {a * tr.dt:5.1f} s: feet {100 * apart[w].mean():5.1f} cm apart (quiet: <= {100 * s.quiet_feet_apart:g}), "
              f"|v| {np.abs(still[w]).mean():.3f} m/s; " + ", ".join(
                  f"{k} {100 * loads[k][w].mean() / tr.body_weight:4.1f} % BW loaded {phases[k][w].mean():.2f}"
                  for k in SUPPORTS))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", type=Path, nargs="+")
    ap.add_argument("--closing-step", action="store_true", help="the reference's closing step on (command_closing_step)")
    args = ap.parse_args()
    for run in args.runs:
        report(run, args.closing_step)


if __name__ == "__main__":
    main()
