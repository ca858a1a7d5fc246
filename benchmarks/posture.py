"""The stance leg's posture and what it costs (issue 31): stance knee flexion (mean, minimum), ankle range, knee
torque peaks and rms, peak knee power, hip torque peaks, of trained policies and of their reference gait.

    python benchmarks/posture.py [RUN ...] [--seconds 20] [--seed 10000] [--json OUT.json]

Each RUN (default: results/gait_frontal/runs/w40000-s0 and w0-s0) is played for one episode of ``--seconds``
(``study.evaluate.rollout``, deterministic, the nominal world); stance is the gait analysis' loaded phase of each
foot (``gaitanalysis.analyse``). Angles in the clinical convention (knee flexion, ankle dorsiflexion positive).
Normal gait for comparison: knee flexion about 15-20 deg at mid-stance, ankle about -15...+10 deg (Perry &
Burnfield, Gait Analysis, 2nd ed., 2010). The reference gait's stance knee is printed beside (its mid-stance and
mean over stance), from the run's own configuration. Not a test.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RUNS = (ROOT / "results/gait_frontal/runs/w40000-s0", ROOT / "results/gait_frontal/runs/w0-s0")


def reference_knee(cfg) -> dict[str, float]:
    """The reference gait's right knee in its stance: mean, minimum and at mid-stance [deg]."""
    from exocrutch.envs.core import reference_gait
    from exocrutch.envs.reference import SWING_SHARE, SWING_START, in_stance
    from exocrutch.model import JOINTS

    ref = reference_gait(cfg)
    if ref is None:
        return {}
    knee = np.degrees(ref.joints[:, list(JOINTS).index("knee_r")])
    stance = in_stance(ref.phase)[:, 0]
    mid = (SWING_START["foot_r"] + SWING_SHARE + 0.5 * (1 - SWING_SHARE)) % 1.0
    return {"ref_stance_knee_mean": float(knee[stance].mean()), "ref_stance_knee_min": float(knee[stance].min()),
            "ref_midstance_knee": float(np.degrees(ref.joints_at(np.array([mid]))[0, list(JOINTS).index("knee_r")]))}


def posture(run: Path, seconds: float, seed: int) -> dict[str, float]:
    """One episode of ``run``'s policy: the figures of the module docstring."""
    from exocrutch.ppo import load_policy
    from exocrutch.study.evaluate import make_eval_env, rollout
    from exocrutch.study.gaitanalysis import CLINICAL_SIGN, analyse
    from exocrutch.study.startstop import is_commanded, segment, walking_part
    from exocrutch.model import JOINTS

    policy = load_policy(run / "policy.pt")
    probe = make_eval_env(run, 10)
    steps = int(round(seconds / probe.unwrapped.dt))
    probe.close()
    env = make_eval_env(run, steps)
    try:
        tr, _ = rollout(policy, env, seed, steps)
        sim = env.unwrapped.sim
        motors = [sim.model.actuator(int(a)).name for a in sim.actuated]
        cfg = env.unwrapped.config
    finally:
        env.close()
    out: dict[str, float] = {"steps": float(tr.steps), "fell": float(tr.terminated)}
    if is_commanded(tr):  # a commanded run: its walking part, as the gait analysis takes it
        tr = segment(tr, *(walking_part(tr) or (0, tr.steps)))
    ga = analyse(tr)
    knees, ankles = [], []
    for side in ("r", "l"):
        stance = ga.phases[f"foot_{side}"]
        knees.append(CLINICAL_SIGN["knee"] * np.degrees(tr.joint_angle[stance, list(JOINTS).index(f"knee_{side}")]))
        ankles.append(CLINICAL_SIGN["ankle"] * np.degrees(tr.joint_angle[:, list(JOINTS).index(f"ankle_{side}")]))
    knees, ankles = np.concatenate(knees), np.concatenate(ankles)
    out.update(stance_knee_mean=float(knees.mean()), stance_knee_min=float(knees.min()),
               ankle_min=float(ankles.min()), ankle_max=float(ankles.max()))
    for joint in ("knee", "hip"):
        cols = [motors.index(f"{joint}_{s}") for s in ("r", "l")]
        tau, omega = tr.torque[:, cols], tr.joint_velocity[:, cols]
        out[f"{joint}_torque_peak"] = float(np.abs(tau).max())
        out[f"{joint}_torque_rms"] = float(np.sqrt(np.mean(tau ** 2)))
        out[f"{joint}_power_peak"] = float(np.abs(tau * omega).max())
    out.update(reference_knee(cfg))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="*", type=Path, default=list(RUNS))
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--seed", type=int, default=10_000)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    rows = {}
    for run in args.runs:
        rows[str(run)] = f = posture(run, args.seconds, args.seed)
        print(f"{run.name}: {int(f['steps'])} steps{' (fell)' if f['fell'] else ''}; stance knee flexion mean "
              f"{f['stance_knee_mean']:.1f} deg, min {f['stance_knee_min']:.1f} deg (normal gait ~15-20 at "
              f"mid-stance); ankle dorsiflexion {f['ankle_min']:.1f}...{f['ankle_max']:.1f} deg")
        print(f"  knee torque peak {f['knee_torque_peak']:.1f} N·m (motor limit 100), rms {f['knee_torque_rms']:.1f} "
              f"N·m, peak knee power {f['knee_power_peak']:.0f} W; hip torque peak {f['hip_torque_peak']:.1f} N·m, "
              f"rms {f['hip_torque_rms']:.1f} N·m")
        if "ref_stance_knee_mean" in f:
            print(f"  reference gait: stance knee mean {f['ref_stance_knee_mean']:.1f} deg, min "
                  f"{f['ref_stance_knee_min']:.1f} deg, mid-stance {f['ref_midstance_knee']:.1f} deg")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
