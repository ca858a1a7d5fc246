"""ExoCrutch-v0: interface, reward terms, determinism, batched simulator (paper §II-C, §II-E)."""

import gymnasium as gym
import numpy as np
import pytest

import exocrutch  # noqa: F401  (registers ExoCrutch-v0)
from exocrutch.envs import EnvConfig, EnvConfigError, ExoCrutchEnv, ExoCrutchVectorEnv
from exocrutch.envs import rewards as R
from exocrutch.envs.rewards import TERMS


@pytest.fixture(scope="module")
def env():
    e = ExoCrutchEnv()
    yield e
    e.close()


def test_gymnasium_make_and_time_limit():
    e = gym.make("ExoCrutch-v0", w_crutch_reaction_force=1e4)
    assert e.spec.max_episode_steps == 2000
    assert e.unwrapped.config.w_crutch_reaction_force == 1e4
    obs, _ = e.reset(seed=0)
    assert obs.shape == e.observation_space.shape == (237,)
    assert e.action_space.shape == (10,)
    e6 = gym.make("ExoCrutch-v0", arm_control="pd")
    assert e6.action_space.shape == (6,) and e6.observation_space.shape == (233,)


def test_observation_layout_covers_the_vector(env):
    sizes = [s for _, s, _ in env.unwrapped.observation_layout]
    assert sum(sizes) == env.observation_space.shape[0]
    obs, _ = env.reset(seed=3)
    # the first slice is the root quaternion, the joint angles follow the root height
    assert np.linalg.norm(obs[:4]) == pytest.approx(1.0)
    assert obs[4] == pytest.approx(env.sim.qpos()[0, 2])


def test_gymnasium_and_sb3_env_checkers():
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    check_env(ExoCrutchEnv(), skip_render_check=True)
    sb3_check_env(ExoCrutchEnv(), warn=True)


def test_reward_is_sum_of_terms_every_step(env):
    env.reset(seed=1)
    rng = np.random.default_rng(1)
    seen = set()
    for _ in range(300):
        _, reward, term, _, info = env.step(rng.uniform(-1, 1, env.action_space.shape))
        parts = [info[f"reward_{t}"] for t in TERMS]
        assert reward == pytest.approx(sum(parts), abs=1e-9)
        seen.update(t for t, v in zip(TERMS, parts) if v != 0)
        for k in ("x_velocity", "y_position", "trunk_pitch", "foot_pitch_r", "crutch_displacement_l",
                  "crutch_force_r", "foot_force_l", "crutch_load_bw"):
            assert np.isfinite(info[k])
        if term:
            env.reset()
    assert {"dont_fall", "action", "orientation", "crutch_reaction_force"} <= seen


def _q(**kw):
    base = dict(x_velocity=np.array([0.25]), y_position=np.array([0.0]), z_position=np.array([0.93]),
                trunk_pitch=np.array([0.35]), foot_flat_r=np.array([0.0]), foot_flat_l=np.array([0.0]),
                crutch_displacement_r=np.array([0.004]), crutch_displacement_l=np.array([0.0]),
                hip_flexion_r=np.array([0.3]), hip_flexion_l=np.array([0.3]),
                imitation_error=np.array([0.0]), end_effector_error=np.array([0.0]), support_match=np.array([0.0]),
                foot_support_match=np.array([0.0]), foot_slip_speed=np.array([0.0]), swing_clearance_shortfall=np.array([0.0]))
    base.update({k: np.array([v], float) for k, v in kw.items()})
    return base


def test_reward_terms_against_hand_computed_values():
    cfg = EnvConfig()
    zero = np.zeros((1, 10))
    t = R.reward_terms(_q(), zero, cfg)
    assert t["walk"][0] == pytest.approx(1.0)  # speed exactly 0.25 m/s
    assert t["orientation"][0] == 0.0 and t["hip_angle"][0] == 0.0 and t["ensure_crutch_contact"][0] == 0.0
    assert t["crutch_reaction_force"][0] == pytest.approx(-4e4 * 0.004**2)
    assert t["dont_fall"][0] == 5.0
    # r_walk with c_walk = 5e5: 1 cm/s off already gives exp(-50)
    assert R.reward_terms(_q(x_velocity=0.26), zero, cfg)["walk"][0] == pytest.approx(np.exp(-50.0))
    # both crutches unloaded: -2; one loaded past 3 mm: 0
    t = R.reward_terms(_q(crutch_displacement_r=0.001, crutch_displacement_l=0.002), zero, cfg)
    assert t["ensure_crutch_contact"][0] == -2.0
    # root at 0.6 m: no r_dont_fall; at 3.1 m neither
    assert R.reward_terms(_q(z_position=0.6), zero, cfg)["dont_fall"][0] == 0.0
    assert R.reward_terms(_q(z_position=3.1), zero, cfg)["dont_fall"][0] == 0.0
    # both hips extended: -2; one flexed: 0
    assert R.reward_terms(_q(hip_flexion_r=-0.1, hip_flexion_l=-0.2), zero, cfg)["hip_angle"][0] == -2.0
    assert R.reward_terms(_q(hip_flexion_r=-0.1, hip_flexion_l=0.2), zero, cfg)["hip_angle"][0] == 0.0
    # orientation: -8 (a_z - 0.35)^2; flat contact: -10 (ff_r + ff_l)^2
    assert R.reward_terms(_q(trunk_pitch=0.1), zero, cfg)["orientation"][0] == pytest.approx(-8 * 0.25**2)
    t = R.reward_terms(_q(foot_flat_r=0.2**2, foot_flat_l=0.1**2), zero, cfg)
    assert t["flat_contact"][0] == pytest.approx(-10 * (0.04 + 0.01) ** 2)
    # lateral drift and action cost
    assert R.reward_terms(_q(y_position=-0.3), zero, cfg)["walk_straight"][0] == pytest.approx(-0.3)
    assert R.reward_terms(_q(), np.full((1, 10), 0.5), cfg)["action"][0] == pytest.approx(-0.1 * 10 * 0.25)
    # the gait terms weigh 0 in the paper's preset; in "gait": 5 exp(-e/σ²) and 8 × the support match
    assert R.reward_terms(_q(imitation_error=0.04, support_match=0.75), zero, cfg)["imitation"][0] == 0.0
    gait = EnvConfig.from_preset("gait")
    t = R.reward_terms(_q(imitation_error=0.04, end_effector_error=0.001, support_match=0.75), zero, gait)
    assert t["imitation"][0] == pytest.approx(5 * np.exp(-0.04 / 0.2**2))
    assert t["end_effector"][0] == pytest.approx(5 * np.exp(-0.001 / 0.05**2))
    assert t["support"][0] == pytest.approx(8 * 0.75)
    feet = EnvConfig.from_preset("gait", w_foot_support=6)  # the feet's share, on top of the four's
    assert R.reward_terms(_q(foot_support_match=0.5), zero, feet)["foot_support"][0] == pytest.approx(6 * 0.5)
    # eq. 15 as printed (linear) is one config value away; the baseline is w = 0
    lin = EnvConfig(crutch_force_exponent=1)
    assert R.reward_terms(_q(), zero, lin)["crutch_reaction_force"][0] == pytest.approx(-4e4 * 0.004)
    assert R.reward_terms(_q(), zero, EnvConfig.from_preset("paper", w_crutch_reaction_force=0))["crutch_reaction_force"][0] == 0


def test_quantities_from_a_constructed_state(env):
    env.reset(seed=0)
    sim = env.unwrapped.sim
    qp = sim.qpos()
    i = sim.idx
    qp[0, 2] = 0.6
    qp[0, i.spring_qpos[-2:]] = [0.001, 0.002]
    sim._compute_derived(np.array([0]))
    q = sim.quantities()
    assert q["crutch_force_r"][0] == pytest.approx(0.001 * i.spring_stiffness[-2])
    terms, _, healthy = sim.step_outcome(np.zeros((1, sim.n_act)))
    assert terms["dont_fall"][0] == 0 and not healthy[0]
    assert terms["ensure_crutch_contact"][0] == -2.0
    # standing keyframe: trunk leans 0.35 rad, feet flat, hips flexed
    env.reset(seed=0)
    q = sim.quantities()
    assert q["trunk_pitch"][0] == pytest.approx(0.35, abs=0.02)
    assert abs(q["foot_pitch_r"][0]) < 0.03 and q["hip_flexion_r"][0] > 0


def test_unhealthy_root_ends_the_episode():
    e = ExoCrutchEnv()
    e.reset(seed=0)
    for n in range(400):  # no torque: the body folds and the root drops out of the band
        _, _, term, _, info = e.step(np.zeros(10))
        if term:
            break
    assert term and info["z_position"] <= 0.65 and info["reward_dont_fall"] == 0.0


def test_same_seed_same_episode():
    def run(seed):
        e = ExoCrutchEnv()
        obs, _ = e.reset(seed=seed)
        rng = np.random.default_rng(7)
        out = [obs]
        for _ in range(50):
            o, r, *_ = e.step(rng.uniform(-1, 1, 10))
            out.append(np.r_[o, r])
        return np.concatenate(out)

    a, b, c = run(5), run(5), run(6)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


@pytest.mark.parametrize("threads", [1, 2])
def test_batched_equals_single_step_for_step(threads):
    n, horizon = 3, 40
    venv = ExoCrutchVectorEnv(num_envs=n, num_threads=threads, max_episode_steps=horizon)
    envs = [ExoCrutchEnv() for _ in range(n)]
    ov, _ = venv.reset(seed=10)
    single = [e.reset(seed=10 + k)[0] for k, e in enumerate(envs)]
    assert np.array_equal(ov, np.stack(single))
    rng = np.random.default_rng(0)
    steps, dones = [0] * n, 0
    for _ in range(100):
        a = rng.uniform(-0.4, 0.4, (n, 10))
        ov, rv, tv, trv, iv = venv.step(a)
        for k, e in enumerate(envs):
            o, r, te, tr, info = e.step(a[k])
            steps[k] += 1
            tr = tr or steps[k] >= horizon
            assert (te, tr) == (tv[k], trv[k])
            assert r == rv[k] and info["reward_walk"] == iv["reward_walk"][k]
            if te or tr:
                dones += 1
                assert np.array_equal(o, iv["final_obs"][k]) and iv["_final_obs"][k]
                o, _ = e.reset()
                steps[k] = 0
            assert np.array_equal(o, ov[k])
    assert dones >= n  # autoreset was exercised


def test_next_step_autoreset_mode():
    venv = ExoCrutchVectorEnv(num_envs=2, max_episode_steps=3, autoreset_mode="next_step")
    venv.reset(seed=0)
    a = np.zeros((2, 10))
    for _ in range(3):
        _, _, _, trunc, _ = venv.step(a)
    assert trunc.all()
    obs, rew, term, trunc, _ = venv.step(a)  # the reset step
    assert (rew == 0).all() and not term.any() and not trunc.any()
    fresh, _ = ExoCrutchVectorEnv(num_envs=2).reset(seed=0)
    assert obs.shape == fresh.shape


def test_any_action_stays_finite():
    e = ExoCrutchEnv()
    e.reset(seed=0)
    rng = np.random.default_rng(0)
    for t in range(300):
        a = rng.choice([-1.0, 1.0], size=10)  # bang-bang at the torque limits
        obs, r, term, _, info = e.step(a)
        assert np.isfinite(obs).all() and np.isfinite(r)
        if term:
            e.reset()


def test_bad_config_and_action_fail_clearly():
    with pytest.raises(EnvConfigError, match="w_orientation=-1"):
        ExoCrutchEnv(w_orientation=-1)
    with pytest.raises(EnvConfigError, match="inverted"):
        ExoCrutchEnv(healthy_z_range=(3.0, 0.65))
    with pytest.raises(EnvConfigError, match="unknown preset 'fast'.*paper"):
        ExoCrutchEnv(preset="fast")
    with pytest.raises(EnvConfigError, match="unknown environment option"):
        ExoCrutchEnv(c_wlak=1.0)
    e = ExoCrutchEnv()
    e.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(6,\); expected \(10,\)"):
        e.step(np.zeros(6))


def test_presets_differ_only_where_documented():
    paper, tuned = EnvConfig.from_preset("paper"), EnvConfig.from_preset("tuned")
    assert paper.c_walk == 5e5 and paper.desired_velocity == 0.25 and paper.healthy_z_range == (0.65, 3.0)
    assert paper.orientation_target == 0.35 and paper.crutch_contact_threshold == 0.003
    diff = {k for k, v in paper.to_dict().items() if tuned.to_dict()[k] != v and k != "preset"}
    from exocrutch.envs.config import PRESETS

    assert diff == set(PRESETS["tuned"])
    # Table IV weight and the baseline are one value apart
    assert EnvConfig.from_preset("tuned", w_crutch_reaction_force=0).w_crutch_reaction_force == 0


def test_sb3_ppo_trains_on_the_env():
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", ExoCrutchEnv(preset="tuned"), n_steps=512, batch_size=64, n_epochs=2, seed=0,
                device="cpu", verbose=0)
    model.learn(total_timesteps=1024)
    obs, _ = model.get_env().envs[0].reset(seed=0) if hasattr(model.get_env(), "envs") else (None, None)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (10,) and np.isfinite(action).all()


def test_render_rgb_array():
    e = ExoCrutchEnv(render_mode="rgb_array", width=160, height=120)
    e.reset(seed=0)
    frame = e.render()
    assert frame.shape == (120, 160, 3) and frame.std() > 5
    e.close()


def test_pd_action_mode_holds_the_standing_pose_within_torque_limits():
    e = ExoCrutchEnv(preset="tuned")
    assert e.config.action_mode == "pd"
    e.reset(seed=0)
    for _ in range(200):  # zero action = hold the standing pose: 2 s upright, crutches loaded
        obs, _, term, _, info = e.step(np.zeros(10))
        assert not term
    assert abs(info["trunk_pitch"] - 0.35) < 0.05 and info["crutch_load_bw"] > 5
    torque = obs[-10:]
    assert (np.abs(torque) <= e.sim.limits + 1e-9).all()
    # a large target saturates the motor at its torque limit, no more
    e.step(np.r_[1.0, np.zeros(9)])
    assert e.sim.torque[0, 0] == pytest.approx(e.sim.limits[0])


def test_pitch_band_counts_as_a_fall():
    e = ExoCrutchEnv(healthy_pitch_range=(-0.3, 1.2))
    e.reset(seed=0)
    for _ in range(400):
        _, _, term, _, info = e.step(np.zeros(10))
        if term:
            break
    assert term and (info["trunk_pitch"] >= 1.2 or info["trunk_pitch"] <= -0.3 or info["z_position"] <= 0.65)
    with pytest.raises(EnvConfigError, match="healthy_pitch_range"):
        ExoCrutchEnv(healthy_pitch_range=(1.0, 0.0))
    with pytest.raises(EnvConfigError, match="action_mode"):
        ExoCrutchEnv(action_mode="velocity")


# =============================================================================================
# the Gymnasium-MuJoCo surface: model, data, dt, frame_skip, init_qpos/qvel, set_state, sensors, rendering
# =============================================================================================
def test_mujoco_surface_mirrors_the_simulator():
    import mujoco

    e = gym.make("ExoCrutch-v0").unwrapped
    assert isinstance(e.model, mujoco.MjModel) and isinstance(e.data, mujoco.MjData)
    assert e.model is e.sim.model  # the simulated model itself, not a copy
    assert e.frame_skip == 5 and e.dt == pytest.approx(e.model.opt.timestep * 5) == pytest.approx(0.01)
    assert e.init_qpos.shape == (e.model.nq,) and (e.init_qvel == 0).all()
    e.reset(seed=0)
    assert np.abs(e.data.qpos - e.init_qpos).max() <= e.config.reset_noise_scale  # the keyframe, perturbed
    rng = np.random.default_rng(0)
    for _ in range(20):
        _, _, _, _, info = e.step(rng.uniform(-1, 1, 10))
    # data is the simulator's state after the step, forward-computed: positions, sensors, the step's controls
    assert np.array_equal(e.data.qpos, e.sim.qpos()[0]) and np.array_equal(e.data.qvel, e.sim.qvel()[0])
    assert np.array_equal(e.state_vector(), np.r_[e.data.qpos, e.data.qvel])
    k = e.sim.idx.spring_stiffness[-2]
    assert e.data.sensor("crutch_r_force").data[0] == pytest.approx(k * e.data.joint("crutch_r").qpos[0])
    assert max(e.data.sensor("crutch_r_force").data[0], 0) == pytest.approx(info["crutch_force_r"])
    assert np.array_equal(e.data.ctrl[:6], info["actuator_torque"][:6])  # torque mode: ctrl = the torques


def test_set_state_then_step_equals_the_batched_simulator():
    """Write a state of the batched simulator into a single env through set_state: the next step is the same."""
    import mujoco

    venv = ExoCrutchVectorEnv(num_envs=3)
    venv.reset(seed=4)
    rng = np.random.default_rng(1)
    for _ in range(30):  # somewhere mid-motion
        venv.step(rng.uniform(-0.5, 0.5, (3, 10)))
    k = 2
    qpos, qvel = venv.sim.qpos()[k].copy(), venv.sim.qvel()[k].copy()
    e = ExoCrutchEnv()
    e.reset(seed=99)  # a different state, overwritten below
    e.set_state(qpos, qvel)
    assert np.array_equal(e.data.qpos, qpos) and np.array_equal(e.data.qvel, qvel)
    before = mujoco.MjData(e.model)
    mujoco.mj_setState(e.model, before, e.sim.state[0], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    a = rng.uniform(-0.5, 0.5, (3, 10))
    ov, rv, _, _, iv = venv.step(a)
    o, r, _, _, info = e.step(a[k])
    assert np.array_equal(o, ov[k]) and r == rv[k]
    assert info["x_velocity"] == iv["x_velocity"][k] and info["crutch_force_l"] == iv["crutch_force_l"][k]
    # and it is plain MuJoCo: frame_skip mj_steps of the model with the step's controls land on the same state
    before.ctrl[:] = e.data.ctrl
    mujoco.mj_step(e.model, before, nstep=e.frame_skip)
    assert np.array_equal(before.qpos, e.data.qpos)
    with pytest.raises(ValueError, match=r"qpos has shape \(3,\).*expected \(27,\) and \(26,\)"):
        e.set_state(np.zeros(3), qvel)


def test_named_sensors_read_the_loads():
    from exocrutch import model as M

    e = ExoCrutchEnv(preset="tuned")
    e.reset(seed=0)
    for _ in range(200):  # zero action holds the standing pose: feet and crutches loaded
        e.step(np.zeros(10))
    d, s = e.data, lambda n: d.sensor(n).data
    assert set(M.SENSORS) <= {e.model.sensor(i).name for i in range(e.model.nsensor)}
    forces = M.spring_forces(e.model, d)
    for i, spring in enumerate(M.SPRINGS):
        assert s(f"{spring}_force")[0] == pytest.approx(forces[i])
    assert s("foot_r_force")[0] == pytest.approx(forces[:4].sum()) and s("foot_l_force")[0] == pytest.approx(
        forces[4:8].sum())
    weight = M.total_mass(e.model) * 9.81
    loads = s("foot_r_force")[0] + s("foot_l_force")[0] + s("crutch_r_force")[0] + s("crutch_l_force")[0]
    assert loads == pytest.approx(weight, rel=0.15) and s("crutch_r_force")[0] > 20  # standing: they carry the weight
    assert s("trunk_orientation") == pytest.approx(d.qpos[3:7])
    assert s("com_velocity").shape == (3,) and np.abs(s("com_velocity")).max() < 0.1  # standing still


def test_info_has_motor_torques_and_joint_velocities_in_actuator_order():
    e = ExoCrutchEnv(preset="tuned", arm_control="pd")
    _, info0 = e.reset(seed=0)
    assert info0["actuator_torque"].shape == info0["joint_velocity"].shape == (6,)
    _, _, _, _, info = e.step(np.r_[1.0, np.zeros(5)])
    assert info["actuator_torque"][0] == pytest.approx(e.sim.limits[0])  # saturated hip_r servo
    hip_knee_r = [e.data.joint(n).qvel[0] for n in ("hip_r", "knee_r")]
    assert info["joint_velocity"][:2] == pytest.approx(hip_knee_r)


def test_render_depth_array_in_metres():
    e = ExoCrutchEnv(render_mode="depth_array", width=160, height=120)
    e.reset(seed=0)
    depth = e.render()
    e.close()
    assert depth.shape == (120, 160) and depth.dtype == np.float32
    # the bottom row sees the floor: a horizontal camera at height h looking down by the angle θ of that row
    # sees it at depth h / tan θ
    cam = e.model.camera("side").id
    h = e.data.cam_xpos[cam][2]
    theta = np.arctan(np.tan(np.radians(e.model.cam_fovy[cam]) / 2) * (1 - 1 / 120))
    assert np.median(depth[-1]) == pytest.approx(h / np.tan(theta), rel=0.02)
    body = depth[:60][depth[:60] < 10]  # above the horizon: the body, 3.2 m beside the camera; the sky is far
    assert body.size > 100 and 2.8 < np.median(body) < 3.6 and depth[0, 0] > 20


def test_render_human_opens_mujocos_viewer(monkeypatch):
    """Headless, the viewer itself cannot open: check the wiring with a stand-in for launch_passive."""
    import contextlib

    import mujoco
    import mujoco.viewer

    calls = {"launch": [], "sync": 0}

    class FakeHandle:
        cam = mujoco.MjvCamera()

        def is_running(self):
            return True

        def lock(self):
            return contextlib.nullcontext()

        def sync(self):
            calls["sync"] += 1

        def close(self):
            calls["closed"] = True

    def launch_passive(model, data, **kw):
        calls["launch"].append((model, data))
        return FakeHandle()

    monkeypatch.setenv("DISPLAY", ":99")
    monkeypatch.setattr(mujoco.viewer, "launch_passive", launch_passive)
    monkeypatch.setattr("glfw.init", lambda: True)
    e = gym.make("ExoCrutch-v0", render_mode="human")
    e.reset(seed=0)
    for _ in range(3):
        e.step(e.action_space.sample())
    e.close()
    base = e.unwrapped
    assert calls["launch"] == [(base.model, base.data)]  # once, on the env's own model and data
    assert calls["sync"] == 4 and calls["closed"]  # reset + 3 steps
    assert FakeHandle.cam.trackbodyid == base.model.body("Pelvis").id  # follows the walker


def test_render_human_without_display_is_one_clear_line(monkeypatch):
    from exocrutch.render import RenderError

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    e = ExoCrutchEnv(render_mode="human")
    with pytest.raises(RenderError, match="needs a display.*rgb_array") as err:
        e.reset(seed=0)
    assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match="render_mode='rgbd'"):
        ExoCrutchEnv(render_mode="rgbd")
