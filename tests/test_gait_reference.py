"""The reference four-point crutch gait and the ``gait`` preset built on it (docs/paper.md, "A real crutch gait")."""

import mujoco
import numpy as np
import pytest

from exocrutch import model as M
from exocrutch.envs import EnvConfig, EnvConfigError, ExoCrutchEnv, ExoCrutchVectorEnv
from exocrutch.envs.core import compiled_model, reference_gait
from exocrutch.envs.reference import SUPPORTS, in_stance, pose
from exocrutch.envs import rewards as R
from exocrutch.envs.rewards import TERMS


@pytest.fixture(scope="module")
def gait():
    cfg = EnvConfig.from_preset("gait")
    return cfg, reference_gait(cfg), compiled_model(cfg)


def _support_points(model, ref, phase):
    """World (x, z) of the feet (sole) and crutch tips (sphere bottom) in the reference pose at ``phase``."""
    d = mujoco.MjData(model)
    pose(model, d, ref, phase)
    out = {}
    for s in SUPPORTS:
        if s.startswith("foot"):
            names = [n for n in M.FOOT_SPRINGS if n.startswith(s)]
            z = min(d.geom_xpos[model.geom(n).id][2] - model.geom_size[model.geom(n).id][0] for n in names)
            out[s] = (d.xpos[model.body(s).id][0], z, d.xpos[model.body(s).id][2])
        else:
            g = model.geom(s).id
            out[s] = (d.geom_xpos[g][0], d.geom_xpos[g][2] - model.geom_size[g][0])
    return out


def test_reference_puts_stance_supports_on_the_floor_and_lifts_the_swinging_one(gait):
    cfg, ref, model = gait
    assert ref.period == pytest.approx(2 * cfg.step_length / cfg.desired_velocity)
    for phase in np.linspace(0, 1, 24, endpoint=False):
        pts = _support_points(model, ref, phase)
        stance = in_stance(np.array([phase]))[0]
        assert stance.sum() == 3  # four-point gait: one support moves at a time
        for s, on in zip(SUPPORTS, stance):
            if on:
                assert abs(pts[s][1]) < 3e-3, (phase, s)
    # mid-swing of the left foot (swing 0.25–0.5) and of the right crutch (0–0.25): lifted to the plan; the
    # ankle reaches its dorsiflexion limit in swing, so the toes hang lower than the ankle's lift
    ankle_lift = _support_points(model, ref, 0.375)["foot_l"][2] - _support_points(model, ref, 0.625)["foot_l"][2]
    assert ankle_lift == pytest.approx(cfg.foot_lift, abs=2e-3)
    assert _support_points(model, ref, 0.375)["foot_l"][1] > 0.05  # the sole clears the verdict's 2 cm well
    assert _support_points(model, ref, 0.125)["crutch_r"][1] == pytest.approx(cfg.crutch_lift, abs=5e-3)


def test_crutch_rise_lifts_the_planted_tips_only():
    """``crutch_rise`` leaves a planted crutch tip that far above the floor; the stance feet stay on it."""
    cfg = EnvConfig.from_preset("gait", crutch_rise=0.003)
    ref, model = reference_gait(cfg), compiled_model(cfg)
    for phase in (0.35, 0.6, 0.85):  # the right crutch is planted at all three, the left at 0.35 and 0.85
        pts = _support_points(model, ref, phase)
        assert pts["crutch_r"][1] == pytest.approx(0.003, abs=5e-4), phase
        stance_foot = "foot_l" if phase == 0.85 else "foot_r"
        assert abs(pts[stance_foot][1]) < 5e-4, phase
    assert _support_points(model, ref, 0.35)["crutch_l"][1] == pytest.approx(0.003, abs=5e-4)


def test_reference_steps_forward_by_one_stride_per_cycle(gait):
    cfg, ref, model = gait
    # a foot's place relative to the pelvis at touchdown and at lift-off differ by 0.75 of a stride (the pelvis
    # moves on while the foot stands), and the cycle closes on itself
    touchdown = _support_points(model, ref, 0.5)["foot_l"][0]
    liftoff = _support_points(model, ref, 0.25)["foot_l"][0]
    assert touchdown - liftoff == pytest.approx(0.75 * 2 * cfg.step_length, abs=5e-3)
    np.testing.assert_allclose(ref.at(np.array([0.0]))[0], ref.at(np.array([1.0 - 1e-9]))[0], atol=1e-6)
    assert np.abs(ref.joint_velocities).max() < 7.0  # rad/s: a smooth plan (human knee in swing: ≈6)


def test_gait_env_observes_the_clock_and_starts_on_the_reference():
    env = ExoCrutchEnv(preset="gait")
    layout = dict((n, s) for n, s, _ in env.observation_layout)
    assert layout["gait_clock"] == 2 and env.observation_space.shape == (239,)
    phases = []
    for seed in range(4):
        obs, info = env.reset(seed=seed)
        phases.append(info["phase"])
        assert np.hypot(obs[-2], obs[-1]) == pytest.approx(1.0)
        assert np.arctan2(obs[-2], obs[-1]) % (2 * np.pi) == pytest.approx(2 * np.pi * info["phase"], abs=1e-9)
        assert info["imitation_error"] < 1e-4  # reference-state initialisation (noise only)
        assert info["end_effector_error"] < 1e-3  # m²: the feet and tips where the reference has them
    assert len(set(np.round(phases, 6))) == 4  # RSI: random phases
    _, reward, _, _, info = env.step(np.zeros(env.action_space.shape))
    assert info["phase"] == pytest.approx((phases[-1] + env.sim.dt / env.sim.ref.period) % 1.0)
    assert reward == pytest.approx(sum(info[f"reward_{t}"] for t in TERMS))
    assert 0 < info["reward_imitation"] <= 5.0 and 0 <= info["reward_support"] <= 8.0
    assert 0 < info["reward_end_effector"] <= 5.0


def test_gait_clock_off_hides_the_phase_but_keeps_the_reference():
    env = ExoCrutchEnv(preset="gait", gait_clock=False)
    layout = dict((n, s) for n, s, _ in env.observation_layout)
    assert "gait_clock" not in layout and env.observation_space.shape == (237,)
    obs, info = env.reset(seed=3)
    assert obs.shape == (237,) and info["imitation_error"] < 1e-4  # still reset on the reference (RSI)
    with_clock, _ = ExoCrutchEnv(preset="gait").reset(seed=3)
    np.testing.assert_array_equal(obs, with_clock[:-2])  # the same state, without its last two entries


def test_zero_residual_tracks_the_reference_and_steps():
    env = ExoCrutchEnv(preset="gait", reference_state_init=False)
    env.reset(seed=0)
    errors, lifted = [], []
    for _ in range(60):
        _, _, term, _, info = env.step(np.zeros(env.action_space.shape))
        errors.append(info["imitation_error"])
        lifted.append(info["foot_force_l"] < 0.03 * env.sim.body_weight)
        assert not term
    assert np.sqrt(np.mean(errors)) < 0.1  # rad RMS: the PD follows the plan
    assert any(lifted[30:])  # the left foot's swing (phase 0.25–0.5) unloads it


def test_support_match_counts_supports_loaded_as_scheduled():
    env = ExoCrutchEnv(preset="gait", reference_state_init=False)
    env.reset(seed=0)
    sim = env.sim
    sim.phase[:] = 0.1  # right crutch in swing, the other three in stance
    qp = sim.qpos()
    springs = sim.idx.spring_qpos
    qp[0, springs] = 0.0
    qp[0, springs[:8]] = 0.005  # both feet loaded (4 spheres × 250 N)
    qp[0, springs[9]] = 0.004  # left crutch loaded (100 N); right crutch unloaded
    assert sim.quantities()["support_match"][0] == 1.0
    qp[0, springs[8]] = 0.004  # the swinging crutch loaded: one of four supports off schedule
    assert sim.quantities()["support_match"][0] == 0.75
    assert sim.quantities()["foot_support_match"][0] == 1.0  # a crutch off schedule: the feet still on it
    qp[0, springs[:4]] = 0.0  # the right foot (stance) unloaded as well: one of the two feet off
    q = sim.quantities()
    assert q["support_match"][0] == 0.5 and q["foot_support_match"][0] == 0.5
    qp[0, springs[:4]] = 0.005
    qp[0, springs[8]] = 0.0
    qp[0, springs[9]] = 0.0008  # the planted crutch only touching (20 N, under 5 % of body weight): not planted
    load = 0.0008 * sim.idx.spring_stiffness[9]
    assert 0.01 * sim.body_weight < load < 0.05 * sim.body_weight  # loaded by the old rule, not planted by this
    assert sim.quantities()["support_match"][0] == 0.75


def test_gait_preset_vector_env_matches_single_env():
    single = ExoCrutchEnv(preset="gait")
    vec = ExoCrutchVectorEnv(num_envs=2, preset="gait")
    o1, _ = single.reset(seed=5)
    ov, _ = vec.reset(seed=[5, 6])
    np.testing.assert_array_equal(o1, ov[0])
    rng = np.random.default_rng(0)
    for _ in range(20):
        a = rng.uniform(-1, 1, (2, 10))
        o1, r1, *_ = single.step(a[0])
        ov, rv, *_ = vec.step(a)
        np.testing.assert_array_equal(o1, ov[0])
        assert r1 == rv[0]


def test_reference_needs_pd_actions():
    with pytest.raises(EnvConfigError, match="needs action_mode='pd'"):
        EnvConfig.from_preset("paper", reference="four_point")
    with pytest.raises(EnvConfigError, match="reference='walk'"):
        EnvConfig.from_preset("gait", reference="walk")


def test_end_effector_error_sees_a_foot_out_of_place():
    env = ExoCrutchEnv(preset="gait", reference_state_init=False)
    env.reset(seed=0)
    sim = env.sim
    base = sim.quantities()["end_effector_error"][0]
    sim.support_places[0, 1, 1] += 0.1  # the left foot 10 cm higher than the reference has it
    assert sim.quantities()["end_effector_error"][0] == pytest.approx(base + 0.1**2 / 4, abs=2e-3)


def test_wider_crutch_tips_in_the_gait_preset():
    narrow = M.build_model()
    wide = compiled_model(EnvConfig.from_preset("gait"))
    y = lambda m: mujoco.MjData(m)  # noqa: E731
    d_n, d_w = y(narrow), y(wide)
    for m, d in ((narrow, d_n), (wide, d_w)):
        mujoco.mj_resetDataKeyframe(m, d, m.key("stand").id)
        mujoco.mj_kinematics(m, d)
    tip = lambda m, d: abs(d.geom_xpos[m.geom("crutch_r").id][1])  # noqa: E731
    assert tip(wide, d_w) - tip(narrow, d_n) == pytest.approx(0.10, abs=5e-3)


def test_foot_slip_speed_counts_only_pressed_spheres():
    env = ExoCrutchEnv(preset="gait", reference_state_init=False)
    env.reset(seed=0)
    sim = env.sim
    qp = sim.qpos()
    springs = sim.idx.spring_qpos
    qp[0, springs] = 0.0
    qp[0, springs[0]] = 0.004  # right heel (medial) sphere pressed with 200 N, the other seven unloaded
    sim.foot_sphere_xy_before[0] = sim.foot_sphere_xy[0]
    sim.foot_sphere_xy[0, 0, 0] += 0.002  # the pressed sphere slid 2 mm in one 10 ms step: 0.2 m/s
    sim.foot_sphere_xy[0, 5, 1] += 0.005  # an unloaded one moved too: not slip
    q = sim.quantities()
    assert q["foot_slip_speed"][0] == pytest.approx(0.2)
    assert R.reward_terms(q, np.zeros((1, 10)), env.config)["foot_slip"][0] == pytest.approx(-env.config.scales["foot_slip"] * 0.2)


def test_swing_clearance_asks_the_swinging_foot_for_its_height_only():
    from exocrutch.envs.reference import swing_lift

    env = ExoCrutchEnv(preset="gait", reference_state_init=False)
    env.reset(seed=0)
    sim = env.sim
    lift = swing_lift(np.array([0.0, 0.375, 0.45, 0.875]))
    np.testing.assert_allclose(lift[:, :2], [[0, 0], [0, 1], [0, np.sin(np.pi * 0.8) ** 2], [1, 0]], atol=1e-12)
    sim.phase[:] = 0.375  # the left foot at mid-swing, the right in stance
    sim.sole_height[:] = [[-0.002, 0.015]]  # the stance foot pressed into its springs; the swinging one 1.5 cm up
    q = sim.quantities()
    assert q["swing_clearance_shortfall"][0] == pytest.approx(0.04 - 0.015)
    terms = R.reward_terms(q, np.zeros((1, 10)), env.config)
    assert env.config.scales["swing_clearance"] > 0
    assert terms["swing_clearance"][0] == pytest.approx(-env.config.scales["swing_clearance"] * 0.025)
    sim.sole_height[:] = [[-0.002, 0.07]]  # high enough: no penalty
    assert sim.quantities()["swing_clearance_shortfall"][0] == 0.0
    sim.phase[:] = 0.1  # both feet in stance (a crutch swings): nothing asked of the feet
    sim.sole_height[:] = [[-0.003, -0.003]]
    assert sim.quantities()["swing_clearance_shortfall"][0] == 0.0
