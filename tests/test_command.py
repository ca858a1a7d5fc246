"""A commanded speed, start from standing and stop (issue 31, docs/command.md): the command in the observation at
the right step, the reference at each speed, the standing start, bad speeds."""

import mujoco
import numpy as np
import pytest

from exocrutch.envs.command import START, STAND, STOP, WALK, step_length_at
from exocrutch.envs.config import EnvConfig, EnvConfigError
from exocrutch.envs.core import Sim
from exocrutch.envs.reference import in_stance

#: two solved speeds keep the file within seconds (each speed costs an IK solve of the cycle and the transients)
GRID = (0.15, 0.45)
SCHEDULE = ((0.0, 0.3), (1.5, 0.0))


@pytest.fixture(scope="module")
def sim():
    cfg = EnvConfig.from_preset("gait_frontal", command_reference_speeds=GRID, command_schedule=SCHEDULE)
    return Sim(cfg, num_envs=1)


def _reset(sim, seed=0):
    sim.reset_state(0, np.random.default_rng(seed))
    return sim.observation()[0]


def test_schedule_changes_the_observation_at_its_step(sim):
    obs = _reset(sim)
    assert obs[-2] == pytest.approx(0.3)  # the command; the asked speed starts at 0 (standing)
    assert obs[-1] == pytest.approx(0.0)
    change = int(round(SCHEDULE[1][0] / sim.dt))
    commands = []
    for _ in range(change + 2):
        sim.step(np.zeros((1, sim.n_act)))
        commands.append(sim.observation()[0, -2])
    assert commands[change - 2] == pytest.approx(0.3) and commands[change - 1] == 0.0  # after step `change`
    assert sim.observation()[0, -1] > 0  # the stop waits for the end of the cycle: the reference still walks


def test_reference_at_each_speed_keeps_stance_on_the_floor_at_the_asked_speed(sim):
    c = sim.commander
    for v, ref in zip(GRID, c.tables["walk"]):
        assert ref.period * v == pytest.approx(2 * step_length_at(sim.cfg, v))
        stance = in_stance(ref.phase)
        for k in range(4):  # planted: height constant; moving back under the pelvis at the walking speed
            z = ref.points[stance[:, k], k, 1]
            assert np.ptp(z) < 1e-3
            x = ref.points[:, k, 0]
            dxdt = np.gradient(x, ref.phase) / ref.period
            inner = stance[:, k] & np.roll(stance[:, k], 1) & np.roll(stance[:, k], -1)
            assert np.allclose(dxdt[inner], -v, atol=0.02 * v)
    for kind in ("start", "stop"):  # the transients too keep each stance support where it stands
        for ref in c.tables[kind]:
            stance = in_stance(ref.phase)
            for k in range(4):
                assert np.ptp(ref.points[stance[:, k], k, 1]) < 1e-3


def test_step_length_follows_speed_and_its_cap():
    cfg = EnvConfig.from_preset("gait_frontal")
    assert step_length_at(cfg, cfg.desired_velocity) == pytest.approx(cfg.step_length)
    assert step_length_at(cfg, 0.15) < cfg.step_length < step_length_at(cfg, 0.35) <= cfg.step_length_max
    assert step_length_at(cfg, 0.45) == cfg.step_length_max


def test_start_episode_begins_standing_loaded_still_and_walks_then_stops(sim):
    _reset(sim)
    q = sim.quantities()
    assert sim.commander.mode[0] == STAND
    assert np.all(sim.qvel()[0] == 0.0)
    for k in ("foot_force_r", "foot_force_l", "crutch_force_r", "crutch_force_l"):
        assert q[k][0] > sim.cfg.support_stance_bw * sim.body_weight, k
    modes = []
    steps = int(round(4 * sim.commander.period(0.3) / sim.dt))  # start, walk, stop: 3 cycles
    for _ in range(steps):
        sim.step(np.zeros((1, sim.n_act)))
        modes.append(int(sim.commander.mode[0]))
    seen = [m for i, m in enumerate(modes) if i == 0 or m != modes[i - 1]]
    assert seen[:4] == [START, WALK, STOP, STAND]


def test_walking_episodes_draw_their_speed_from_the_seed():
    cfg = EnvConfig.from_preset("gait_frontal", command_reference_speeds=GRID, command_speeds=(0.2, 0.4))
    a, b = Sim(cfg), Sim(cfg)
    speeds = []
    for seed in (1, 1, 2):
        for s in (a, b):
            s.reset_state(0, np.random.default_rng(seed))
        assert np.array_equal(a.state, b.state)
        speeds.append(a.observation()[0, -2])
    assert speeds[0] == speeds[1] != speeds[2] and all(0.2 <= v <= 0.4 for v in speeds)
    assert a.commander.mode[0] == WALK and a.quantities()["desired_velocity"][0] == speeds[-1]


@pytest.mark.parametrize("bad", [{"command_speeds": (-0.1, 0.3)}, {"command_speeds": (0.2, float("nan"))},
                                 {"command_speeds": (0.2, 0.9)}, {"command_schedule": ((0.0, -0.2),)},
                                 {"command_schedule": ((0.0, float("nan")),)}, {"command_schedule": ((0.0, 0.6),)},
                                 {"command_schedule": ((1.0, 0.2), (0.5, 0.0))}])
def test_bad_speeds_name_the_value(bad):
    with pytest.raises(EnvConfigError) as e:
        EnvConfig.from_preset("gait_frontal", **bad)
    assert "\n" not in str(e.value) and ("speed" in str(e.value) or "time" in str(e.value))


def test_off_by_default_in_every_preset():
    from exocrutch.envs.config import PRESETS

    for name in PRESETS:
        if name != "gait_command":
            assert not EnvConfig.from_preset(name).commanded, name


def test_stance_knee_sets_the_reference_knee_and_keeps_the_feet_planted():
    from exocrutch.envs.core import reference_gait
    from exocrutch.model import JOINTS

    cfg = EnvConfig.from_preset("gait_frontal", stance_knee=20.0)
    ref = reference_gait(cfg)
    stance = in_stance(ref.phase)
    knee = np.degrees(ref.joints[stance[:, 0], list(JOINTS).index("knee_r")])
    # gait_frontal's reference (pelvis_drop 5 cm, level): 35.4 deg mean in stance (docs/command.md)
    assert knee.min() == pytest.approx(20.0, abs=0.5) and knee.mean() < 30.0
    for k in range(4):
        assert np.ptp(ref.points[stance[:, k], k, 1]) < 1e-3
    assert 0 < ref.root_drop.max() < 0.06  # the pelvis bobs over the planted supports
    with pytest.raises(EnvConfigError):
        EnvConfig.from_preset("gait_frontal", stance_knee=75.0)


class _Zero:
    """The reference replayed: a zero residual."""

    def __init__(self, n):
        self.n = n

    def act(self, obs, deterministic=True):
        return np.zeros(self.n)


def test_analysis_reports_initiation_apart_from_the_walking_strides():
    import gymnasium as gym

    import exocrutch  # noqa: F401
    from exocrutch.study.evaluate import episode_metrics, rollout
    from exocrutch.study.gaitanalysis import analyse
    from exocrutch.study.startstop import walking_part

    env = gym.make("ExoCrutch-v0", preset="gait_frontal", command_reference_speeds=GRID, command_schedule=SCHEDULE,
                   max_episode_steps=400, disable_env_checker=True)
    tr, _ = rollout(_Zero(env.action_space.shape[0]), env, 0, 400)
    ga = analyse(tr)
    assert ga.metrics["first_mover"] == "right crutch"  # four-point initiation: the crutch opposite the first foot
    assert 0 < ga.metrics["first_support_lift_s"] < ga.metrics["first_step_s"] < 1.0
    part = walking_part(tr)
    assert part is not None and part[0] > 0  # the strides are counted from the end of the initiation on
    assert np.isfinite(episode_metrics(tr)["velocity_mape"])  # against the asked speed, standing steps left out


def test_quiet_standing_after_stop_needs_still_side_by_side_and_loaded():
    from types import SimpleNamespace

    from exocrutch.study.gaitanalysis import SUPPORTS
    from exocrutch.study.startstop import StartStopCriteria, termination

    T, dt = 300, 0.01
    command = np.r_[np.full(100, 0.3), np.zeros(T - 100)]
    v = np.r_[np.full(150, 0.3), np.zeros(T - 150)]
    tr = SimpleNamespace(dt=dt, x_velocity=v, contact_position=np.zeros((T, 10, 3)), extra={"command": command})
    loaded = np.r_[np.zeros(180, bool), np.ones(T - 180, bool)]
    out = termination(tr, {s: loaded for s in SUPPORTS}, StartStopCriteria())
    assert out["quiet_standing"] == 1.0 and out["time_to_quiet_s"] == pytest.approx(0.8)  # loaded from step 180
    tr.contact_position[:, 0:4, 0] = 0.2  # the right foot 20 cm ahead: not side by side
    assert termination(tr, {s: loaded for s in SUPPORTS}, StartStopCriteria())["quiet_standing"] == 0.0


@pytest.mark.parametrize("schedule, says", [("0:-0.1", "speed"), ("0:nan", "speed"), ("0:0.25,8:inf", "speed"),
                                            ("0:0.9", "0.9"), ("0:0.25,x", "T:SPEED"), ("5:0.2,2:0", "increasing")])
def test_play_refuses_bad_speeds_in_one_line(tmp_path, capsys, schedule, says):
    from exocrutch.cli import main

    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yaml").write_text("env_id: ExoCrutch-v0\nenv_kwargs: {preset: gait_command}\n")
    (run / "policy.pt").write_bytes(b"")  # never read: the schedule is refused first
    video = tmp_path / "v.mp4"
    with pytest.raises(SystemExit) as e:
        main(["play", str(run), "--video", str(video), "--schedule", schedule])
    err = capsys.readouterr().err
    assert e.value.code == 2 and err.startswith("error: ") and err.count("\n") == 1 and says in err
    assert not video.exists()


def test_play_schedule_needs_a_commanded_run(tmp_path, capsys):
    from exocrutch.cli import main

    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yaml").write_text("env_id: ExoCrutch-v0\nenv_kwargs: {preset: gait_frontal}\n")
    (run / "policy.pt").write_bytes(b"")
    with pytest.raises(SystemExit) as e:
        main(["play", str(run), "--video", str(tmp_path / "v.mp4"), "--schedule", "0:0.25"])
    assert e.value.code == 2 and "commanded speed" in capsys.readouterr().err


@pytest.mark.parametrize("args, says", [(["--speed", "-0.1"], "-0.1"), (["--speed", "nan"], "nan"),
                                        (["--speed", "0.9"], "0.9"), (["--schedule", "0:0.25,4:-1"], "speed"),
                                        (["--speed", "0.2", "--schedule", "0:0.2"], "one of them")])
def test_evaluate_refuses_bad_speeds_in_one_line(tmp_path, capsys, args, says):
    from exocrutch.cli import main

    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yaml").write_text("env_id: ExoCrutch-v0\nenv_kwargs: {preset: gait_command}\n")
    (run / "policy.pt").write_bytes(b"")
    with pytest.raises(SystemExit) as e:
        main(["evaluate", str(run), *args])
    err = capsys.readouterr().err
    assert e.value.code == 2 and err.startswith("error: ") and err.count("\n") == 1 and says in err
    assert sorted(p.name for p in run.iterdir()) == ["config.yaml", "policy.pt"]  # nothing written


def test_eq6_rewards_the_speed_asked_at_each_step(sim):
    _reset(sim)
    for _ in range(60):  # into the initiation: the asked speed ramps up from 0
        sim.step(np.zeros((1, sim.n_act)))
    terms, q, _ = sim.step_outcome(np.zeros((1, sim.n_act)))
    asked = sim.commander.desired_velocity()[0]
    assert 0 < asked < 0.3 and q["desired_velocity"][0] == asked
    cfg = sim.cfg
    assert terms["walk"][0] == pytest.approx(cfg.scales["walk"] * np.exp(-cfg.c_walk * (q["x_velocity"][0] - asked) ** 2))


def test_viewer_keys_change_the_command(sim):
    from exocrutch.study.play import KEY_FASTER, KEY_SLOWER, KEY_WALK_STOP, _apply_key, speed_after_key

    assert speed_after_key(KEY_FASTER, 0.3, 0.3, 0.15, 0.45) == pytest.approx(0.35)
    assert speed_after_key(KEY_FASTER, 0.45, 0.45, 0.15, 0.45) == 0.45
    assert speed_after_key(KEY_SLOWER, 0.15, 0.15, 0.15, 0.45) == 0.15
    assert speed_after_key(KEY_WALK_STOP, 0.3, 0.3, 0.15, 0.45) == 0.0
    assert speed_after_key(KEY_WALK_STOP, 0.0, 0.3, 0.15, 0.45) == 0.3
    _reset(sim)
    _apply_key(sim.commander, KEY_FASTER)
    sim.step(np.zeros((1, sim.n_act)))
    assert sim.observation()[0, -2] == pytest.approx(0.35)  # and it holds: the schedule's stop is dropped
    for _ in range(200):
        sim.step(np.zeros((1, sim.n_act)))
    assert sim.observation()[0, -2] == pytest.approx(0.35)


def test_velocity_error_of_a_start_walk_stop_counts_only_the_steady_walking():
    """The asked speed passes through 0 in a start and a stop: a 1e-9 m/s target must not weigh in the MAPE."""
    from exocrutch.envs.command import START, STAND, STOP, WALK
    from exocrutch.study.evaluate import velocity_mape

    target = np.array([0.0, 1e-9, 0.1, 0.25, 0.25, 0.25, 0.1, 0.0])
    mode = np.array([STAND, START, START, WALK, WALK, WALK, STOP, STAND])
    v = np.array([0.0, 0.05, 0.2, 0.25, 0.30, 0.20, 0.05, 0.0])
    assert velocity_mape(v, target, mode) == pytest.approx(100 * (0 + 0.05 + 0.05) / 0.25 / 3)
    assert velocity_mape(v, target) > 1e6  # every positive target counted: the start's 1e-9 m/s dominates


def _com_speed(model, ref) -> np.ndarray:
    """The whole model's forward CoM speed [m/s] over the reference's cycle, its pelvis advancing evenly plus the
    reference's surge (``even_com``)."""
    from exocrutch.envs.reference import pose

    data, com = mujoco.MjData(model), []
    for p in ref.phase:
        pose(model, data, ref, p)
        data.qpos[0] += ref.surge_at(np.array([p]))[0]
        data.qpos[2] = ref.root_height_at(np.array([p]))[0]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        com.append(data.subtree_com[0][0])
    dt = ref.period / len(ref.phase)
    return ref.velocity + (np.roll(com, -1) - np.roll(com, 1)) / (2 * dt)


def test_even_com_reference_moves_the_whole_bodys_com_at_the_asked_speed():
    plain, even = (Sim(EnvConfig.from_preset("gait_frontal", even_com=e)) for e in (False, True))
    v = plain.ref.velocity
    mape = [100 * np.mean(np.abs(_com_speed(s.model, s.ref) - v)) / v for s in (plain, even)]
    assert mape[0] > 15 and mape[1] < 2, mape  # the limbs' swings move the CoM about an even pelvis
    surge = even.ref.surge_at(even.ref.phase)
    assert abs(surge.mean()) < 1e-9 and 0.01 < np.ptp(surge) < 0.08
    stance = in_stance(even.ref.phase)
    for k in range(4):  # a planted support stays where it is in the world: its place follows the pelvis' surge
        world = even.ref.points[:, k, 0] + v * even.ref.phase * even.ref.period + surge
        inner = stance[:, k] & np.roll(stance[:, k], 1) & np.roll(stance[:, k], -1)
        runs = np.split(world[inner], np.flatnonzero(np.diff(np.flatnonzero(inner)) > 1) + 1)
        assert max(np.ptp(r) for r in runs if len(r)) < 3e-3
    rng = np.random.default_rng(0)
    even.reset_state(0, rng)  # RSI: the pelvis' speed is the reference's at that phase, surge included
    assert even.qvel()[0, 0] == pytest.approx(even.ref.root_speed_at(even.phase[:1])[0], abs=1e-9)


def test_footfall_of_a_start_walk_stop_episode_spans_all_of_it():
    from types import SimpleNamespace

    from exocrutch.study.gait import footfall_window

    modes = np.r_[np.full(50, STAND), np.full(200, START), np.full(600, WALK), np.full(200, STOP), np.full(950, STAND)]
    ga = SimpleNamespace(touchdowns={"foot_r": np.arange(300, 2000, 224)})  # a cycle every 2.24 s
    commanded = SimpleNamespace(extra={"command_mode": modes}, steps=len(modes), dt=0.01)
    walking = SimpleNamespace(extra={"command_mode": np.full(2000, WALK)}, steps=2000, dt=0.01)
    assert footfall_window(commanded, ga) == (0, 2000)  # start, walk, stop and the quiet standing after it
    at_once = SimpleNamespace(extra={"command_mode": modes[50:]}, steps=len(modes) - 50, dt=0.01)
    assert footfall_window(at_once, ga) == (0, 1950)  # walk asked at 0 s: the first step is already the start
    assert footfall_window(walking, ga) == (524, 1196)  # three cycles from the second touchdown, as before


def test_stand_feet_is_off_in_every_preset():
    from exocrutch.envs.config import PRESETS

    assert all(EnvConfig.from_preset(p).scales["stand_feet"] == 0.0 for p in PRESETS)


def test_stand_feet_is_the_feet_distance_the_quiet_standing_criterion_measures_only_while_standing(sim):
    from exocrutch.study.gaitanalysis import SUPPORT_POINTS

    _reset(sim)
    _, q, _ = sim.step_outcome(np.zeros((1, sim.n_act)))
    spheres = sim.foot_sphere_xy[0, :, 0]
    right, left = (spheres[list(SUPPORT_POINTS[f])].mean() for f in ("foot_r", "foot_l"))
    assert sim.commander.mode[0] == STAND and q["stand_feet_apart"][0] == pytest.approx(right - left)
    for _ in range(30):  # starting: the term is off while the reference moves
        sim.step(np.zeros((1, sim.n_act)))
    terms, q, _ = sim.step_outcome(np.zeros((1, sim.n_act)))
    assert sim.commander.mode[0] == START and q["stand_feet_apart"][0] == 0.0 == terms["stand_feet"][0]


def test_closing_step_pose_moves_only_the_right_foot_and_keeps_every_support_on_the_floor():
    from exocrutch.envs.core import reference_gait

    cfg = EnvConfig.from_preset("gait_frontal", command_reference_speeds=GRID, command_schedule=SCHEDULE)
    joints, points = reference_gait(cfg, "close").at(np.array([0.0, 0.1, -0.1]))
    assert np.abs(joints[0]).max() < 1e-9 and np.abs(points[0]).max() < 1e-9  # offset 0: the standing pose
    for k, dx in ((1, 0.1), (2, -0.1)):
        assert points[k, 0, 0] == pytest.approx(dx, abs=0.005)  # the right foot moved by the offset ...
        assert np.abs(points[k, 1:, 0]).max() < 0.005  # ... every other support where it stands ...
        assert np.abs(points[k, :, 1]).max() < 0.005  # ... and all four on the floor
        assert np.abs(joints[k]).max() > 0.05  # the legs' angles do change


def test_closing_step_aims_the_last_foot_beside_the_left_foot_where_it_stands():
    cfg = EnvConfig.from_preset("gait_frontal", command_reference_speeds=GRID, command_schedule=SCHEDULE,
                                command_closing_step=True)
    sim = Sim(cfg, num_envs=1)
    _reset(sim)
    c, left = sim.commander, 1  # SUPPORTS: foot_r, foot_l, ...
    assert c.closing_weight(sim.phase)[0] == 1.0 and c.closing_offset[0] == 0.0  # a standing start: no offset
    stopped, before = False, None
    for _ in range(int(round(5 * c.period(0.3) / sim.dt))):  # start, walk, stop: into standing again
        if c.mode[0] == WALK:
            assert c.closing_weight(sim.phase)[0] == 0.0
        stopped |= c.mode[0] == STOP
        before = sim.support_places[0, left, 0]  # what the commander sees at its last aim
        sim.step(np.zeros((1, sim.n_act)))
        if stopped and c.mode[0] == STAND:
            break
    assert c.mode[0] == STAND
    offset = before - c.stand_points[left, 0]
    assert c.closing_offset[0] == pytest.approx(offset) and abs(offset) > 0.005
    ref = c.reference("points_at", sim.phase)[0]
    # the right foot's reference: beside the left foot as it stood when the stop ended
    assert ref[0, 0] - before == pytest.approx(c.stand_points[0, 0] - c.stand_points[left, 0], abs=0.005)
