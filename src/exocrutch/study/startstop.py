"""The gait analysis of an episode with a commanded speed (docs/command.md): strides only while walking, gait
initiation and termination reported apart.

A commanded episode's ``Trajectory.extra`` holds, per step, the command [m/s], the reference's mode
(``envs.command.MODE_NAMES``: stand, start, walk, stop) and the speed asked (``desired_velocity``). Then:

* **walking** (:func:`walking_part`): the longest run of steps in the "walk" mode is analysed as any episode
  (``gaitanalysis.analyse``: steps, cadence, pattern, verdict), its speed criterion against the mean speed asked;
* **initiation** (after a walk command given while standing): the time to the first lift-off of any support and of a
  foot, which support moved first, and the strides (two foot landings each) until a step's mean CoM speed is within
  ``speed_tolerance`` of the command;
* **termination** (after a stop command): the time and strides until quiet standing -- feet side by side (forward
  distance ``quiet_feet_apart`` at most), all four supports loaded, CoM speed below ``quiet_speed`` -- held for
  ``quiet_hold_s``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from exocrutch.envs.command import MODE_NAMES, STAND, WALK

from .gaitanalysis import (FEET, SUPPORT_LABEL, SUPPORTS, GaitCriteria, foot_x, runs, support_phases,
                           transitions)


@dataclass(frozen=True)
class StartStopCriteria:
    """Quiet standing as issue 31 defines it: feet side by side, both crutches planted, CoM speed < 0.02 m/s."""

    quiet_speed: float = 0.02  # m/s: the CoM's forward speed, mean over ``quiet_hold_s``
    quiet_feet_apart: float = 0.05  # m: the feet's forward distance at most (side by side)
    quiet_hold_s: float = 0.5  # s the standing must last


def is_commanded(tr) -> bool:
    """The trajectory was recorded with a commanded speed (its modes in ``extra``)."""
    return "command_mode" in getattr(tr, "extra", {})


def walking_part(tr) -> tuple[int, int] | None:
    """(first, end) steps of the longest run of the "walk" mode, or None when the reference never walked."""
    starts, lengths, values = runs(np.asarray(tr.extra["command_mode"]) == WALK)
    if not values.any():
        return None
    k = np.argmax(np.where(values, lengths, -1))
    return int(starts[k]), int(starts[k] + lengths[k])


def segment(tr, a: int, b: int):
    """Steps ``a … b−1`` of ``tr`` as a trajectory of their own, its target the mean speed asked over them (the
    command's keys left out of ``extra``, so the segment is analysed as a plain episode)."""
    arrays = {k: getattr(tr, k)[a:b] for k in tr.ARRAYS + tr.GAIT_ARRAYS if getattr(tr, k) is not None}
    extra = {k: np.asarray(v)[a:b] for k, v in tr.extra.items() if k not in ("command", "command_mode")}
    asked = float(np.mean(tr.extra["desired_velocity"][a:b]))
    extra.pop("desired_velocity", None)
    x0 = float(tr.x_position[a - 1]) if a > 0 else tr.x0
    return dataclasses.replace(tr, **arrays, extra=extra, x0=x0, desired_velocity=asked,
                               terminated=bool(tr.terminated and b >= tr.steps))


def initiation(tr, phases: dict, c: GaitCriteria) -> dict:
    """Initiation after the first walk command given while standing (NaN without one)."""
    command, mode = np.asarray(tr.extra["command"]), np.asarray(tr.extra["command_mode"])
    before = np.r_[STAND, mode[:-1]]  # the mode each step began in (an episode may begin standing)
    given = np.flatnonzero((command > 0) & (before == STAND))
    out = {"first_step_s": np.nan, "first_support_lift_s": np.nan, "first_mover": "", "strides_to_full_speed": np.nan}
    if not given.size:
        return out
    k0 = int(given[0])
    lifts = {s: transitions(phases[s])[1] for s in SUPPORTS}
    after = {s: v[v > k0] for s, v in lifts.items() if (v > k0).any()}
    if after:
        first = min(after, key=lambda s: after[s][0])
        out["first_support_lift_s"] = (after[first][0] - k0) * tr.dt
        out["first_mover"] = SUPPORT_LABEL[first]
    feet = [after[f][0] for f in FEET if f in after]
    if feet:
        out["first_step_s"] = (min(feet) - k0) * tr.dt
    landings = np.sort(np.concatenate([transitions(phases[f])[0] for f in FEET]))
    landings = np.r_[k0, landings[landings > k0]]
    for n, (a, b) in enumerate(zip(landings[:-1], landings[1:]), start=1):
        if abs(np.mean(tr.x_velocity[a:b]) - command[b - 1]) <= c.speed_tolerance:
            out["strides_to_full_speed"] = n / 2
            break
    return out


def termination(tr, phases: dict, s: StartStopCriteria) -> dict:
    """Termination after the first stop command (NaN without one): time and strides to quiet standing."""
    command = np.asarray(tr.extra["command"])
    stops = np.flatnonzero((command == 0) & (np.r_[command[0], command[:-1]] > 0))
    out = {"time_to_quiet_s": np.nan, "strides_to_quiet": np.nan, "quiet_standing": np.nan}
    if not stops.size:
        return out
    k0 = int(stops[0])
    hold = max(1, int(round(s.quiet_hold_s / tr.dt)))
    still = np.convolve(tr.x_velocity, np.ones(hold) / hold, mode="full")[hold - 1:len(tr.x_velocity) + hold - 1]
    side_by_side = np.abs(foot_x(tr, "foot_r") - foot_x(tr, "foot_l")) <= s.quiet_feet_apart
    quiet = side_by_side & np.all([phases[k] for k in SUPPORTS], axis=0) & (np.abs(still) < s.quiet_speed)
    held = np.convolve(quiet.astype(float), np.ones(hold), mode="full")[hold - 1:len(quiet) + hold - 1] >= hold
    onset = np.flatnonzero(held & (np.arange(len(quiet)) >= k0) & (np.arange(len(quiet)) + hold <= len(quiet)))
    out["quiet_standing"] = float(onset.size > 0)
    if onset.size:
        k1 = int(onset[0])
        landings = np.concatenate([transitions(phases[f])[0] for f in FEET])
        out["time_to_quiet_s"] = (k1 - k0) * tr.dt
        out["strides_to_quiet"] = float(np.sum((landings > k0) & (landings <= k1))) / 2
    return out


def command_metrics(tr, c: GaitCriteria, s: StartStopCriteria | None = None) -> dict:
    """Initiation and termination figures of a commanded episode, and the share of its steps in each mode."""
    phases = support_phases(tr, c, settle=False)
    mode = np.asarray(tr.extra["command_mode"])
    out = {f"{name}_share": float(np.mean(mode == k)) for k, name in enumerate(MODE_NAMES)}
    out.update(initiation(tr, phases, c))
    out.update(termination(tr, phases, s or StartStopCriteria()))
    return out
