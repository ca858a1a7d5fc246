"""The model's optional frontal-plane joints and the swaying reference gait on them (docs/paper.md, frontal plane)."""

import mujoco
import numpy as np
import pytest

from exocrutch import model as M
from exocrutch.envs import EnvConfig, EnvConfigError, ExoCrutchEnv
from exocrutch.envs.core import compiled_model, reference_gait
from exocrutch.envs.reference import SUPPORTS, in_stance, lateral_sway, pose

SWAY = 0.05


@pytest.fixture(scope="module")
def frontal():
    cfg = EnvConfig.from_preset("gait", frontal_plane=True, lateral_sway=SWAY)
    return cfg, reference_gait(cfg), compiled_model(cfg)


def test_frontal_plane_adds_six_motors_and_keeps_the_paper_model():
    sagittal, frontal = M.build_model(), M.build_model(M.ModelConfig(frontal_plane=True))
    assert M.joint_names(sagittal) == tuple(M.JOINTS) and sagittal.nu == 10
    assert M.joint_names(frontal) == tuple(M.JOINTS) + tuple(M.FRONTAL_JOINTS) and frontal.nu == 16
    assert M.total_mass(frontal) == pytest.approx(M.total_mass(sagittal), abs=0.02)  # only specks added
    key = frontal.key("stand").id
    for name in M.FRONTAL_JOINTS:  # the standing pose is the sagittal one: every frontal joint at its zero
        j = frontal.joint(name)
        assert frontal.key_qpos[key][j.qposadr[0]] == 0.0
        lo, hi = frontal.jnt_range[j.id]
        assert lo < 0 < hi, name  # room to turn both ways from the standing pose
    for foot in ("foot_r", "foot_l"):  # the same standing pose: the feet where the sagittal model has them
        np.testing.assert_allclose(_stand_xpos(frontal, foot), _stand_xpos(sagittal, foot), atol=1e-4)


def _stand_xpos(model, body):
    d = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, d, model.key("stand").id)
    mujoco.mj_kinematics(model, d)
    return d.xpos[model.body(body).id].copy()


def test_swaying_reference_carries_the_pelvis_over_the_stance_foot_in_the_simulation():
    """Replaying the swaying reference (zero residual) from phase 0: while the left foot swings the pelvis is
    over the right foot, several cm from where it is while the right foot swings, and the left foot is unloaded."""
    env = ExoCrutchEnv(preset="gait", frontal_plane=True, lateral_sway=SWAY, reference_state_init=False)
    env.reset(seed=0)
    y, phase, left = [], [], []
    for _ in range(185):  # 0.96 of a cycle
        _, _, term, _, info = env.step(np.zeros(env.action_space.shape))
        assert not term
        y.append(info["y_position"]), phase.append(info["phase"]), left.append(info["foot_force_l"])
    y, phase, left = np.array(y), np.array(phase), np.array(left)
    left_swing, right_swing = (phase > 0.3) & (phase < 0.5), (phase > 0.8) & (phase < 0.95)
    assert y[left_swing].mean() - y[right_swing].mean() < -0.04  # −y: toward the right foot
    assert left[left_swing].max() < 0.03 * env.sim.body_weight


def test_lateral_sway_needs_the_frontal_joints():
    with pytest.raises(EnvConfigError, match="lateral_sway=0.05 needs frontal_plane=True"):
        EnvConfig.from_preset("gait", lateral_sway=0.05)


def _places(model, ref, phase):
    """World (x, y, z) of each support's reference point, and each foot's roll, in the reference at ``phase``."""
    d = mujoco.MjData(model)
    pose(model, d, ref, phase)
    mujoco.mj_comPos(model, d)
    out = {}
    for s in SUPPORTS:
        out[s] = (d.xpos[model.body(s).id] if s.startswith("foot") else d.geom_xpos[model.geom(s).id]).copy()
    roll = {s: np.arctan2(*d.xmat[model.body(s).id].reshape(3, 3)[2, 1:]) for s in ("foot_r", "foot_l")}
    return out, roll, d.subtree_com[0].copy()


def test_swaying_reference_moves_the_pelvis_over_the_stance_foot_on_flat_feet(frontal):
    cfg, ref, model = frontal
    assert ref.joints.shape[1] == 16
    midline = []
    for phase in np.linspace(0, 1, 16, endpoint=False):
        places, roll, com = _places(model, ref, phase)
        # relative to the pelvis (y = 0 in the solve) the supports shift by the sway; in the world they keep a
        # track: each support's y plus the pelvis' sideways place is the same at every phase
        y = {s: places[s][1] + lateral_sway(phase, SWAY) for s in SUPPORTS}
        midline.append([y[s] for s in SUPPORTS])
        stance = dict(zip(SUPPORTS, in_stance(np.array([phase]))[0]))
        for s in ("foot_r", "foot_l"):  # flat in roll, as in pitch (in swing the ankle's pitch limit binds)
            assert abs(roll[s]) < (2e-3 if stance[s] else 0.02), (phase, s)
    midline = np.array(midline)
    assert np.ptp(midline, axis=0).max() < 2e-3  # every support on its track to 2 mm
    # at the middle of the left foot's swing the centre of mass is 5 cm nearer the right foot than standing
    places, _, com = _places(model, ref, 0.375)
    assert in_stance(np.array([0.375]))[0].tolist() == [True, False, True, True]
    standing = 0.5 * (places["foot_r"][1] + places["foot_l"][1])
    assert (places["foot_r"][1] - com[1]) == pytest.approx(places["foot_r"][1] - standing + SWAY, abs=0.01)


def test_frontal_env_observes_and_drives_sixteen_joints_and_starts_on_the_sway():
    env = ExoCrutchEnv(preset="gait", frontal_plane=True, lateral_sway=SWAY)
    layout = dict((n, s) for n, s, _ in env.observation_layout)
    assert layout["joint_angles"] == 16 and layout["joint_velocities"] == 16 and layout["actuator_forces"] == 16
    assert env.action_space.shape == (16,) and env.observation_space.shape == (239 + 18,)
    obs, info = env.reset(seed=1)
    assert info["imitation_error"] < 1e-4
    feet_y = [env.data.xpos[env.model.body(f).id][1] for f in ("foot_r", "foot_l")]
    assert np.mean(feet_y) == pytest.approx(0.0, abs=6e-3)  # RSI: the feet's midline on y = 0 (noise: 1 cm)
    assert info["y_position"] == pytest.approx(float(lateral_sway(info["phase"], SWAY)), abs=1e-9)
    _, reward, term, _, info = env.step(np.zeros(16))
    assert not term and np.isfinite(reward)


def test_gait_frontal_preset_is_gait_on_the_frontal_model_with_its_ppo_preset():
    from exocrutch.ppo.cli import build_config

    cfg, gait = EnvConfig.from_preset("gait_frontal"), EnvConfig.from_preset("gait")
    assert cfg.frontal_plane and cfg.lateral_sway == 0.03 and cfg.step_length == 0.28 and cfg.foot_shift == 0.0
    assert cfg.scales["foot_support"] == 6.0 and cfg.crutch_contact_threshold == 0.0016
    assert cfg.scales["foot_slip"] == 45.0 and cfg.frontal_axes == "level"
    assert (cfg.pd_ankle_inversion_stiffness, cfg.pd_ankle_inversion_damping) == (300.0, 15.0)
    assert cfg.reference == gait.reference and cfg.pd_leg_stiffness == gait.pd_leg_stiffness
    ppo = build_config("gait_frontal")
    assert ppo.env_kwargs["preset"] == "gait_frontal" and ppo.total_iterations == 500
    env = ExoCrutchEnv(preset="gait_frontal")
    assert env.action_space.shape == (16,) and env.sim.ref.period == pytest.approx(2 * 0.28 / 0.25)


def _stance_foot_yaw(cfg) -> float:
    """The largest change of a foot's yaw [deg] over its stance in ``cfg``'s reference (pelvis not turning)."""
    ref, model = reference_gait(cfg), compiled_model(cfg)
    d = mujoco.MjData(model)
    yaw = []
    for p in ref.phase:
        pose(model, d, ref, float(p))
        yaw.append([np.degrees(np.arctan2(*d.xmat[model.body(f).id].reshape(3, 3)[[1, 0], 0]))
                    for f in ("foot_r", "foot_l")])
    yaw, stance = np.array(yaw), in_stance(ref.phase)
    return max(np.ptp(yaw[stance[:, SUPPORTS.index(f)], k]) for k, f in enumerate(("foot_r", "foot_l")))


def test_level_frontal_axes_keep_a_planted_foot_from_turning():
    """With the subject's axes, the swaying reference turns each planted foot about the vertical (which the floor
    must resist); with frontal_axes="level" (ankle pitch before inversion, hip ab/adduction axis level) it cannot."""
    urdf = EnvConfig.from_preset("gait_frontal", frontal_axes="urdf")
    level = EnvConfig.from_preset("gait_frontal", frontal_axes="level")
    assert _stance_foot_yaw(urdf) > 0.3
    assert _stance_foot_yaw(level) < 0.01
    model = compiled_model(level)
    for s in "rl":  # the foot (its springs, its mass) turns about the inversion; the pitch sits on the shank side
        foot = model.body(f"foot_{s}").id
        assert model.joint(f"ankle_inversion_{s}").bodyid[0] == foot and model.body_mass[foot] > 1.0
        assert model.body_parentid[foot] == model.joint(f"ankle_{s}").bodyid[0]
        assert model.body(f"foot_{s}_heel_med").parentid[0] == foot
        hip_axis = mujoco.MjData(model)
        pose(model, hip_axis, reference_gait(level), 0.4)
        assert abs(hip_axis.xaxis[model.joint(f"hip_abduction_{s}").id][2]) < 0.1  # level within 6 deg


def test_frontal_axes_bad_values_are_refused():
    with pytest.raises(EnvConfigError, match="frontal_axes='tilted' is not one of"):
        EnvConfig.from_preset("gait_frontal", frontal_axes="tilted")
    with pytest.raises(EnvConfigError, match="frontal_axes='level' needs frontal_plane=True"):
        EnvConfig.from_preset("gait", frontal_axes="level")
    with pytest.raises(M.ModelError, match="frontal_axes='level' needs frontal_plane=True"):
        M.ModelConfig(frontal_axes="level")


def test_ankle_inversion_servo_gains_are_their_own_and_default_to_the_legs():
    def gains(env, name):
        a = env.sim.model.actuator(name).id
        return env.sim.model.actuator_gainprm[a, 0], -env.sim.model.actuator_biasprm[a, 2]

    legs = ExoCrutchEnv(preset="gait", frontal_plane=True)
    soft = ExoCrutchEnv(preset="gait", frontal_plane=True, pd_ankle_inversion_stiffness=300.0,
                        pd_ankle_inversion_damping=15.0)
    for s in "rl":
        assert gains(legs, f"ankle_inversion_{s}") == gains(legs, f"ankle_{s}") == (1000.0, 50.0)
        assert gains(soft, f"ankle_inversion_{s}") == (300.0, 15.0)
        assert gains(soft, f"ankle_{s}") == gains(soft, f"hip_abduction_{s}") == (1000.0, 50.0)
    with pytest.raises(EnvConfigError, match="pd_ankle_inversion_stiffness=-1.0 is not allowed"):
        EnvConfig.from_preset("gait", frontal_plane=True, pd_ankle_inversion_stiffness=-1.0)
