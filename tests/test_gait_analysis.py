"""The gait analysis on trajectories with known answers (a four-point gait, a skate, a crutch held in the air,
chatter), on a recorded rollout, and on the committed study's policies."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from exocrutch import model as M
from exocrutch.study import evaluate as E
from exocrutch.study import gaitanalysis as G

DT = 0.01
BW = 800.0
STUDY = Path(__file__).resolve().parent / "data" / "tuned_study"  # the tuned study's nine policies (results/study until f39e318)

# a four-point gait: stride period 2 s; each support swings 0.4 s before it touches down, in the order right
# crutch, left foot, left crutch, right foot (0.5 s apart), so three supports always carry the body
PERIOD, SWING = 2.0, 0.4
TOUCHDOWN_AT = {"crutch_r": 1.0, "foot_l": 1.5, "crutch_l": 2.0, "foot_r": 2.5}  # first touchdowns [s]
HIP_AMPLITUDE = 0.3  # rad of hip flexion, a sine over the right foot's cycle


def swing_progress(t: np.ndarray, first_touchdown: float) -> tuple[np.ndarray, np.ndarray]:
    """(completed swings + the current swing's fraction, in-swing mask) of a support at times ``t``."""
    k = np.floor((t - first_touchdown) / PERIOD)  # touchdowns so far − 1
    since = t - (first_touchdown + k * PERIOD)  # time since the last touchdown, in [0, PERIOD)
    in_swing = since >= PERIOD - SWING
    frac = np.where(in_swing, (since - (PERIOD - SWING)) / SWING, 0.0)
    return np.maximum(k + 1 + frac, 0.0), in_swing & (t >= first_touchdown - SWING)


def trapezoid(frac: np.ndarray, height: float) -> np.ndarray:
    """Swing height profile: up over the first 20 %, ``height`` in between, down over the last 20 %."""
    return height * np.clip(np.minimum(frac, 1.0 - frac) / 0.2, 0.0, 1.0)


def synthetic_gait(step=0.25, clearance=0.04, crutch_lift=0.10, slip_speed=0.0, steps=2000,
                   crutch_in_air: str | None = None, skate: bool = False) -> E.Trajectory:
    """A trajectory of the four-point gait above (or a variant) with known answers: step length ``step``, stride
    2·step, speed 2·step/PERIOD, cadence 60 steps/min, swing clearance ``clearance``, crutch tips lifted
    ``crutch_lift``. ``slip_speed`` [m/s]: the feet slide forward while loaded. ``crutch_in_air``: that crutch is
    held 0.4 m up and never lands. ``skate``: the feet never lift and slide along with the pelvis."""
    t = np.arange(1, steps + 1) * DT
    speed = 2 * step / PERIOD
    pelvis = speed * t
    pos = np.zeros((steps, len(M.SPRINGS), 3))
    load = np.zeros((steps, len(M.SPRINGS)))
    # feet: the left one starts a step behind; crutches: each tip lands 0.35 m ahead of the pelvis
    start = {"foot_r": 0.0, "foot_l": -step, **{c: 0.35 - 2 * step + speed * TOUCHDOWN_AT[c] for c in G.CRUTCHES}}
    for s in G.SUPPORTS:
        pts = list(G.SUPPORT_POINTS[s])
        progress, in_swing = swing_progress(t, TOUCHDOWN_AT[s])
        frac = progress - np.floor(progress)
        x = start[s] + 2 * step * progress
        z = trapezoid(np.where(in_swing, frac, 0.0), clearance if s in G.FEET else crutch_lift)
        if s in G.FEET:
            x = x + slip_speed * t
            if skate:
                x, z, in_swing = pelvis.copy(), np.zeros(steps), np.zeros(steps, bool)
            pos[:, pts, 0] = x[:, None] + np.array([-0.1, -0.1, 0.1, 0.1])  # heels and balls
            pos[:, pts, 1] = (-0.1 if s == "foot_r" else 0.1) + np.array([-0.04, 0.04, -0.04, 0.04])
            load[:, pts] = np.where(in_swing, 0.0, 0.1 * BW)[:, None]  # 40 % of BW per foot
        else:
            if s == crutch_in_air:
                z, in_swing = np.full(steps, 0.4), np.ones(steps, bool)
            pos[:, pts[0], 0] = x
            pos[:, pts[0], 1] = -0.3 if s == "crutch_r" else 0.3
            load[:, pts[0]] = np.where(in_swing, 0.0, 0.1 * BW)
        pos[:, pts, 2] = z[:, None]
    angle = np.zeros((steps, len(M.JOINTS)))
    right_cycle = (t - TOUCHDOWN_AT["foot_r"]) / PERIOD
    angle[:, list(M.JOINTS).index("hip_r")] = -HIP_AMPLITUDE * np.sin(2 * np.pi * right_cycle)  # URDF: extension +
    z1 = np.zeros(steps)
    feet_r, feet_l = load[:, :4].sum(1), load[:, 4:8].sum(1)
    return E.Trajectory(dt=DT, body_weight=BW, x_velocity=z1 + speed, x_position=pelvis, y_position=z1,
                        trunk_pitch=z1 + 0.35, crutch_displacement_r=z1, crutch_displacement_l=z1,
                        crutch_force_r=load[:, 8], crutch_force_l=load[:, 9], foot_force_r=feet_r,
                        foot_force_l=feet_l, torque=z1[:, None], joint_velocity=z1[:, None],
                        desired_velocity=speed, contact_position=pos, contact_load=load, joint_angle=angle)


def test_four_point_gait_known_answers():
    tr = synthetic_gait(step=0.25, clearance=0.04)
    ga = G.analyse(tr)
    m = ga.metrics
    # in 20 s: the right foot lands from 2.5 s on; the left crutch's landing at the last step is too short to count
    assert [len(ga.touchdowns[s]) for s in G.SUPPORTS] == [9, 10, 10, 9]
    assert m["step_length"] == pytest.approx(0.25)
    assert m["stride_length"] == pytest.approx(0.50)
    assert m["cadence"] == pytest.approx(60.0 * 19 / 20)  # 19 foot landings in 20 s
    assert m["swing_clearance_cm"] == pytest.approx(4.0)
    assert m["foot_slip_cm_per_step"] == pytest.approx(0.0) and m["foot_slip_share"] == pytest.approx(0.0)
    assert m["stance_share"] == pytest.approx(0.8, abs=0.02)  # 0.4 s of swing per 2 s
    assert m["double_support_share"] == pytest.approx(0.6, abs=0.03)  # the two feet never swing together
    assert m["crutch_r_touchdowns_per_stride"] == pytest.approx(1.0)
    assert m["crutch_l_landing_share"] == pytest.approx(1.0)
    assert m["crutch_r_ahead_of_pelvis"] == pytest.approx(0.35, abs=0.01)
    assert m["crutch_r_max_lift"] == pytest.approx(0.10)
    assert m["crutch_l_placement_peak_load_bw"] == pytest.approx(10.0)
    assert ga.pattern == "four-point"
    assert ga.crutch_gait and ga.failed == []
    # the hip curve over the normalised cycle is the sine it was made of (flexion positive, in degrees)
    cyc = G.cycle_angles(tr, ga, "r")
    assert cyc["cycles"] == 8
    mean, std = cyc["hip"]
    expected = np.degrees(HIP_AMPLITUDE * np.sin(2 * np.pi * cyc["cycle"] / 100.0))
    np.testing.assert_allclose(mean, expected, atol=0.2)
    assert std.max() < 0.1
    assert cyc["toe_off"] == pytest.approx(80.0, abs=1.0)


def test_short_slow_gait_fails_the_step_and_speed_criteria():
    ga = G.analyse(synthetic_gait(step=0.10, clearance=0.01))
    assert ga.pattern == "four-point"
    assert ga.metrics["step_length"] == pytest.approx(0.10)
    assert {"step_length", "swing_clearance"} <= set(ga.failed) and not ga.crutch_gait
    # the speed criterion is against the run's own desired velocity
    tr = synthetic_gait()
    tr.desired_velocity = 0.40
    assert G.analyse(tr).failed == ["speed"]


def test_sliding_feet_fail_on_slip():
    ga = G.analyse(synthetic_gait(slip_speed=0.05))
    # the feet slide at 0.05 m/s while loaded: 16.4 s (right) + 16.0 s (left) of stance in 20 s -> 1.62 m over
    # 19 steps; their whole travel is that, the 19 swings of 0.5 m and the 7.6 s of swing at 0.05 m/s
    assert ga.metrics["foot_slip_cm_per_step"] == pytest.approx(100 * 0.05 * 32.4 / 19, rel=0.01)
    assert ga.metrics["foot_slip_share"] == pytest.approx(1.62 / (1.62 + 19 * 0.5 + 0.05 * 7.6), rel=0.01)
    assert ga.metrics["step_length"] == pytest.approx(0.25, abs=0.01)  # the steps themselves are as long
    assert "foot_slip" in ga.failed and not ga.crutch_gait


def test_skate_is_no_gait():
    ga = G.analyse(synthetic_gait(skate=True))
    m = ga.metrics
    assert m["foot_steps"] == 0 and np.isnan(m["step_length"]) and m["cadence"] == 0.0
    assert m["stance_share"] == 1.0 and np.isnan(m["foot_slip_cm_per_step"])
    assert m["foot_slip_share"] == pytest.approx(1.0)  # all the feet's travel is under load
    assert ga.pattern == "none" and not ga.crutch_gait
    assert {"step_length", "foot_slip", "pattern"} <= set(ga.failed)


def test_crutch_in_the_air_is_pattern_none():
    ga = G.analyse(synthetic_gait(crutch_in_air="crutch_l"))
    assert len(ga.touchdowns["crutch_l"]) == 0
    assert ga.pattern == "none"
    assert ga.metrics["crutch_l_max_lift"] == pytest.approx(0.4)
    assert {"crutch_l_lands_ahead", "crutch_l_lift", "pattern"} <= set(ga.failed)
    assert "crutch_r_lands_ahead" not in ga.failed


def test_chatter_is_one_event():
    rng = np.random.default_rng(0)
    on, off = 40.0, 16.0
    load = np.r_[np.zeros(50), np.linspace(0, 80, 40), np.full(100, 80.0), np.linspace(80, 0, 40), np.zeros(50)]
    load = load + rng.uniform(-12, 12, load.size)  # noise larger than the gap from a threshold
    load[150:152] = 0.0  # a 20 ms bounce during stance
    plain = np.flatnonzero(np.diff((load >= on).astype(int)) == 1)
    assert len(plain) > 2  # a plain threshold sees several touchdowns
    phase = G.contact_phase(load, on, off, min_steps=5)
    td, lo = G.transitions(phase)
    assert len(td) == 1 and len(lo) == 1 and 60 < td[0] < 90 and 190 < lo[0] < 240
    # a loaded start is no touchdown; a short flight between two contacts is merged away
    assert G.transitions(G.contact_phase([50] * 10 + [0] * 3 + [50] * 10, on, off, 5))[0].size == 0
    # the drop onto the springs after a reset: a foot unloaded for its first 8 steps touches down at step 8,
    # unless those steps are the settling time (then it was in stance from the start)
    drop = [0] * 8 + [50] * 30 + [0] * 20 + [50] * 20
    assert G.transitions(G.contact_phase(drop, on, off, 5))[0].tolist() == [8, 58]
    assert G.transitions(G.contact_phase(drop, on, off, 5, settle_steps=20))[0].tolist() == [58]
    assert G.transitions(G.contact_phase(drop, on, off, 5, settle_steps=20))[1].tolist() == [38]
    assert G.drop_short_runs([1, 1, 1, 0, 1, 1, 1, 1], 2).tolist() == [True] * 8
    assert G.hysteresis([0, 45, 30, 20, 10, 30, 45], on, off).tolist() == [False, True, True, True, False,
                                                                             False, True]


def test_unloading_a_planted_crutch_is_no_step():
    """A planted crutch that unloads for 0.2 s while the other lands, its tip on the floor, and loads again: with
    load alone deciding, a second touchdown per stride that breaks the four-point order; with the lift criterion
    (``min_lift_cm``, ``min_travel_cm``), one touchdown per stride and the four-point gait. Lifted 2 cm or moved
    15 cm instead, the dip is a step."""
    tr = synthetic_gait()
    rc = G.SUPPORT_POINTS["crutch_r"][0]
    t = np.arange(1, tr.steps + 1) * DT
    dip = (((t - TOUCHDOWN_AT["crutch_l"]) % PERIOD) < 0.2) & (t > 1.0)  # as the left crutch lands
    assert not np.any(dip & (tr.contact_position[:, rc, 2] > 0))  # the right tip is on the floor then
    tr.contact_load[dip, rc] = 0.0
    load_only = G.analyse(tr, G.GaitCriteria(min_lift_cm=0.0))
    assert load_only.metrics["crutch_r_touchdowns_per_stride"] == pytest.approx(2.0)
    assert load_only.pattern == "none" and not load_only.crutch_gait
    ga = G.analyse(tr)
    assert ga.metrics["crutch_r_touchdowns_per_stride"] == pytest.approx(1.0)
    assert ga.pattern == "four-point" and ga.crutch_gait
    slid = tr.contact_position.copy()
    slid[dip, rc, 0] += 0.15  # skimming 15 cm forward instead: a step, however low
    assert G.analyse(dataclasses.replace(tr, contact_position=slid)).metrics[
        "crutch_r_touchdowns_per_stride"] == pytest.approx(2.0)
    tr.contact_position[dip, rc, 2] = 0.02  # lifted 2 cm during the dip: a real (if odd) step
    assert G.analyse(tr).metrics["crutch_r_touchdowns_per_stride"] == pytest.approx(2.0)


def test_swing_gaits_are_named_by_foot_placement():
    """Both crutches land together, then both feet: swing-to behind the tips, swing-through ahead of them."""
    steps = 1200
    t = np.arange(1, steps + 1) * DT
    for through in (False, True):
        pos = np.zeros((steps, len(M.SPRINGS), 3))
        load = np.zeros((steps, len(M.SPRINGS)))
        for s in G.SUPPORTS:
            first = 1.0 if s in G.CRUTCHES else 1.5  # crutches land at 1, 2, 3, ... s; feet 0.5 s later
            phase = (t - first) % 1.0
            swinging = (phase >= 0.7) & (t > first - 0.3)
            landed = np.floor((t - first) / 1.0) + 1  # landings so far
            base = 0.4 * np.maximum(landed, 0)
            x = base + (0.6 if s in G.CRUTCHES else (0.8 if through else 0.4))
            for p in G.SUPPORT_POINTS[s]:
                pos[:, p, 0] = x
                pos[:, p, 2] = np.where(swinging, 0.05, 0.0)
                load[:, p] = np.where(swinging, 0.0, 0.1 * BW)
        z1 = np.zeros(steps)
        tr = E.Trajectory(dt=DT, body_weight=BW, x_velocity=z1 + 0.4, x_position=0.4 * t, y_position=z1,
                          trunk_pitch=z1, crutch_displacement_r=z1, crutch_displacement_l=z1, crutch_force_r=z1,
                          crutch_force_l=z1, foot_force_r=z1, foot_force_l=z1, torque=z1[:, None],
                          joint_velocity=z1[:, None], contact_position=pos, contact_load=load,
                          joint_angle=np.zeros((steps, len(M.JOINTS))))
        ga = G.analyse(tr)
        assert ga.pattern == ("swing-through" if through else "swing-to")
        assert ga.metrics["step_length"] == pytest.approx(0.4)  # both feet at once: from landing to landing


def test_the_envs_reference_four_point_gait_is_a_crutch_gait():
    """The environment's own reference four-point gait (``envs.reference``, solved on the model), played
    kinematically with each support loaded while the reference has it on the ground: the analysis reads it through
    the model's real geometry as a four-point crutch gait with the reference's step length and cadence."""
    import mujoco

    from exocrutch.envs.config import EnvConfig
    from exocrutch.envs.core import STATE_SPEC, Sim
    from exocrutch.envs.reference import SUPPORTS as REFERENCE_ORDER
    from exocrutch.envs.reference import in_stance

    cfg = EnvConfig.from_preset("gait")
    sim = Sim(cfg)
    ref, model = sim.ref, sim.model
    steps = 2000
    t = np.arange(1, steps + 1) * sim.dt
    joints, _ = ref.at(t / ref.period)
    kinematics, data, state = E.ContactKinematics(model), mujoco.MjData(model), np.zeros(sim.nstate)
    pos, angle = np.zeros((steps, len(M.SPRINGS), 3)), np.zeros((steps, len(M.JOINTS)))
    for k in range(steps):
        data.qpos[:3] = [ref.velocity * t[k], 0.0, ref.root_height]
        data.qpos[3:7] = ref.root_quat
        data.qpos[sim.idx.joint_qpos] = joints[k]
        mujoco.mj_getState(model, data, state, STATE_SPEC)
        pos[k], _, angle[k] = kinematics.read(state)
    load = np.zeros((steps, len(M.SPRINGS)))
    for j, s in enumerate(REFERENCE_ORDER):
        pts = list(G.SUPPORT_POINTS[s])
        load[:, pts] = np.where(in_stance(t / ref.period)[:, j], 0.25 * sim.body_weight / len(pts), 0.0)[:, None]
    z1 = np.zeros(steps)
    tr = E.Trajectory(dt=sim.dt, body_weight=sim.body_weight, x_velocity=z1 + ref.velocity,
                      x_position=ref.velocity * t, y_position=z1, trunk_pitch=z1, crutch_displacement_r=z1,
                      crutch_displacement_l=z1, crutch_force_r=load[:, 8], crutch_force_l=load[:, 9],
                      foot_force_r=load[:, :4].sum(1), foot_force_l=load[:, 4:8].sum(1), torque=z1[:, None],
                      joint_velocity=z1[:, None], desired_velocity=cfg.desired_velocity, contact_position=pos,
                      contact_load=load, joint_angle=angle)
    ga = G.analyse(tr)
    assert ga.pattern == "four-point"
    assert ga.metrics["step_length"] == pytest.approx(cfg.step_length, abs=0.01)
    assert ga.metrics["stride_length"] == pytest.approx(2 * cfg.step_length, abs=0.01)
    assert ga.metrics["cadence"] == pytest.approx(60 * 2 / ref.period, abs=3.0)  # two steps per cycle
    assert ga.metrics["swing_clearance_cm"] > 2.0 and ga.metrics["foot_slip_cm_per_step"] < 0.5
    assert ga.metrics["crutch_r_max_lift"] == pytest.approx(cfg.crutch_lift, abs=0.01)
    assert ga.metrics["crutch_l_ahead_of_pelvis"] > 0
    assert ga.crutch_gait, ga.failed


def test_criteria_overrides_and_bad_values():
    c = G.GaitCriteria.from_overrides(["min_step_length=0.15", "mid_swing=0.3,0.7", "min_cycles=3"])
    assert c.min_step_length == 0.15 and c.mid_swing == (0.3, 0.7) and c.min_cycles == 3
    assert G.GaitCriteria().to_dict()["max_cadence"] == 90.0
    for bad, msg in [(["no_such=1"], "unknown gait criterion"), (["max_cadence=fast"], "not a number"),
                     (["max_cadence"], "unknown gait criterion"), (["pattern_share=2"], "share in [0, 1]"),
                     (["liftoff_bw=0.2"], "must be below touchdown_bw"), (["mid_swing=0.7,0.3"], "0 <= a < b"),
                     (["min_step_length=-1"], "must be a number >= 0")]:
        with pytest.raises(G.GaitCriteriaError, match=msg.replace("[", r"\[").replace("]", r"\]")):
            G.GaitCriteria.from_overrides(bad)
    with pytest.raises(ValueError, match="no contact_load"):
        G.analyse(E.Trajectory(**_plain_fields(10)))


def _plain_fields(n):
    z = np.zeros(n)
    return dict(dt=DT, body_weight=BW, x_velocity=z, x_position=z, y_position=z, trunk_pitch=z,
                crutch_displacement_r=z, crutch_displacement_l=z, crutch_force_r=z, crutch_force_l=z,
                foot_force_r=z, foot_force_l=z, torque=z[:, None], joint_velocity=z[:, None])


def test_rollout_records_contact_kinematics(tmp_path):
    """The recorded sphere loads add up to the env's foot and crutch forces, loaded spheres are on the floor,
    and the trajectory survives a save/load round trip."""
    from exocrutch.envs import ExoCrutchEnv

    class Zero:
        def act(self, obs, deterministic=True):
            return np.zeros(10, np.float32)

    env = ExoCrutchEnv(preset="tuned")
    tr, _ = E.rollout(Zero(), env, seed=1, max_steps=40)
    assert tr.contact_position.shape == (40, 10, 3) and tr.contact_load.shape == (40, 10)
    np.testing.assert_allclose(tr.contact_load[:, :4].sum(1), tr.foot_force_r, rtol=1e-9)
    np.testing.assert_allclose(tr.contact_load[:, 8], tr.crutch_force_r, rtol=1e-9)
    pressed = tr.contact_load > 50.0
    assert pressed.any() and np.all(np.abs(tr.contact_position[..., 2][pressed]) < 0.03)
    assert np.all(tr.contact_position[:, 8, 0] > tr.x_position)  # standing: the right tip ahead of the pelvis
    np.testing.assert_array_equal(tr.joint_angle[-1], env.sim.qpos()[0, env.sim.idx.joint_qpos])
    tr.save_npz(tmp_path / "t.npz")
    back = E.Trajectory.load_npz(tmp_path / "t.npz")
    np.testing.assert_array_equal(back.contact_position, tr.contact_position)
    assert back.desired_velocity == tr.desired_velocity and back.steps == 40
    assert G.analyse(back).metrics == pytest.approx(G.analyse(tr).metrics, nan_ok=True)


# =============================================================================================
# the committed study: nine policies, all skating
# =============================================================================================
STUDY_RUNS = sorted(p for p in (STUDY / "runs").glob("w*-s*") if (p / "policy.pt").is_file())


def test_committed_study_has_nine_policies():
    assert len(STUDY_RUNS) == 9


@pytest.mark.parametrize("run", STUDY_RUNS, ids=lambda p: p.name)
def test_committed_policies_are_not_a_crutch_gait(run):
    """Rolled out again (one evaluation episode), each committed policy fails the crutch-gait verdict, and its
    committed evaluation.json says so."""
    from exocrutch.ppo import load_policy

    env = E.make_eval_env(run)
    try:
        tr, _ = E.rollout(load_policy(run / "policy.pt"), env, E.EVAL_SEED_BASE)
    finally:
        env.close()
    ga = G.analyse(tr)
    assert not ga.crutch_gait
    assert {"swing_clearance", "foot_slip", "pattern"} & set(ga.failed)
    ev = json.loads((run / "evaluation.json").read_text())
    assert ev["gait"]["crutch_gait"] is False and ev["gait"]["episodes"] == 5
    assert all(e["crutch_gait"] is False for e in ev["episodes"])
