"""The perturbation engine and the stress suite: known answers (envs/perturb.py, study/stress.py)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from exocrutch.envs.config import EnvConfig
from exocrutch.envs.core import Sim, load_model
from exocrutch.envs.perturb import Kick, Perturbation, Perturber, device_parts, perturbed_model, set_friction, \
    tilt_gravity
from exocrutch.model import SPRINGS, Indices, spring_forces, total_mass
from exocrutch.study.stress import RECORDED, run_batch


class Zero:
    """A policy that sends zero actions: with PD motors it holds the standing pose (or the reference gait)."""

    def __init__(self, n_act):
        self.n_act = n_act

    def act(self, obs, deterministic=True):
        return np.zeros((len(obs), self.n_act))


def _statue(cfg: EnvConfig, mass_factor: float = 1.0) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The standing pose frozen: every hinge a stiff, damped spring about the keyframe (integrated implicitly)."""
    sim = Sim(cfg)
    m = perturbed_model(sim, Perturbation(person_mass=mass_factor)) if mass_factor != 1.0 else load_model(cfg)
    key = m.key("stand").id
    hinges = [j for j in range(m.njnt) if int(m.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_HINGE)]
    m.jnt_stiffness[hinges] = 5000.0
    m.dof_damping[m.jnt_dofadr[hinges]] = 300.0
    m.qpos_spring[:] = m.key_qpos[key]
    m.actuator_gainprm[:] = 0.0
    m.actuator_biasprm[:] = 0.0
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, key)
    return m, d


def _settle(m, d, seconds):
    for _ in range(int(seconds / m.opt.timestep)):
        mujoco.mj_step(m, d)


def test_zero_kick_is_the_nominal_episode_bit_for_bit():
    cfg = EnvConfig.from_preset("gait_frontal")
    policy = Zero(Sim(cfg).n_act)
    seeds = [30_000, 30_001]
    _, nominal, ends0, _, _ = run_batch(policy, cfg, [Perturbation()] * 2, seeds, 60)
    zero = Perturbation(kicks=(Kick(20, 0.0, 0.0),), latency_steps=0, noise_level=0.0)
    _, kicked, ends1, _, _ = run_batch(policy, cfg, [zero] * 2, seeds, 60)
    assert np.array_equal(ends0, ends1)
    for key in RECORDED + ("torque", "contact_load", "joint_angle"):
        assert np.array_equal(nominal[key], kicked[key]), key
    # ... and both are the plain simulator's episode, stepped without the engine
    from gymnasium.utils import seeding

    sim = Sim(cfg, num_envs=2)
    for i, s in enumerate(seeds):
        sim.reset_state(i, seeding.np_random(s)[0])
    for t in range(60):
        a = policy.act(sim.observation())
        sim.step(a)
        q = sim.step_outcome(a)[1]
        for key in RECORDED:
            assert np.array_equal(q[key], kicked[key][t]), (key, t)
    # and a real kick does change the episode
    _, moved, _, _, _ = run_batch(policy, cfg, [Perturbation(kicks=(Kick(20, 0.0, 0.2),))] * 2, seeds, 60)
    assert not np.array_equal(nominal["y_position"], moved["y_position"])


def _kicked_standing(v: float) -> tuple[bool, float]:
    cfg = EnvConfig.from_preset("tuned")
    sim = Sim(cfg)
    _, rec, ends, fell, _ = run_batch(Zero(sim.n_act), cfg, [Perturbation(kicks=(Kick(50, v, 0.0),))], [0], 300)
    return bool(fell[0]), float(rec["x_position"][int(ends[0]) - 1, 0])


def test_pd_held_standing_pose_survives_a_small_kick_and_falls_from_a_large_one():
    fell, _ = _kicked_standing(0.0)
    assert not fell
    fell, _ = _kicked_standing(0.1)
    assert not fell
    fell, _ = _kicked_standing(2.0)
    assert fell


@pytest.mark.parametrize("ratio", [0.9, 1.1, 1.5])
def test_statue_on_a_tilted_floor_slides_exactly_when_tan_theta_exceeds_friction(ratio):
    """A rigid body on a plane tilted by θ with friction μ: at rest for tan θ < μ, else sliding down with
    acceleration g (sin θ − μ cos θ) (downhill, where the crutches ahead keep the statue from toppling)."""
    mu = 0.1
    theta = np.arctan(ratio * mu)
    m, d = _statue(EnvConfig.from_preset("tuned"))
    set_friction(m, mu)
    tilt_gravity(m, -np.degrees(theta))
    _settle(m, d, 2.0)
    v0 = d.qvel[0]
    _settle(m, d, 1.0)
    accel = d.qvel[0] - v0
    want = 9.81 * (np.sin(theta) - mu * np.cos(theta))
    if ratio < 1:
        assert abs(accel) < 0.02 and abs(d.qvel[0]) < 0.03, (accel, d.qvel[0])
    else:
        assert accel == pytest.approx(want, rel=0.1)


def test_person_mass_changes_the_springs_total_load_by_the_human_share():
    cfg = EnvConfig.from_preset("tuned")
    sim = Sim(cfg)
    parts = device_parts(sim)
    device = sum(p[0] for p in parts.values())
    springs = sum(float(sim.model.body_mass[sim.model.body(s).id]) for s in SPRINGS)
    human = total_mass(sim.model) - device - springs
    g = float(np.linalg.norm(sim.model.opt.gravity))
    loads = {}
    for f in (1.0, 1.2):
        m, d = _statue(cfg, f)
        assert total_mass(m) == pytest.approx(total_mass(sim.model) + (f - 1.0) * human, rel=1e-9)
        _settle(m, d, 2.0)
        loads[f] = spring_forces(m, d, Indices.of(m)).sum()
    assert loads[1.2] - loads[1.0] == pytest.approx(0.2 * human * g, rel=0.01)
    assert 40.0 < human < 70.0 and device == pytest.approx(16.6, abs=0.01)  # 15.4 kg exoskeleton, 1.2 kg crutches


@pytest.mark.parametrize("k", [1, 3])
def test_latency_of_k_steps_delays_the_applied_action_by_exactly_k_steps(k):
    cfg = EnvConfig.from_preset("tuned")
    sim = Sim(cfg)
    perturber = Perturber(sim)
    sim.reset_state(0, np.random.default_rng(0))
    perturber.reset(0, Perturbation(latency_steps=k))
    actions = np.random.default_rng(1).uniform(-0.2, 0.2, (12, 1, sim.n_act))
    applied = []
    for a in actions:
        sent = perturber.action(a)
        perturber.before_step()
        sim.step(sent)
        perturber.after_step()
        applied.append(sim.ctrl[0, sim.actuated].copy())
    for t in range(len(actions)):
        want = sim.pd_targets(actions[t - k] if t >= k else np.zeros((1, sim.n_act)))[0]
        assert np.array_equal(applied[t], want), t


@pytest.mark.parametrize("slope", [4.0, -3.0])
def test_on_a_slope_the_imu_reports_the_trunk_pitch_relative_to_gravity(slope):
    """Slope is tilted gravity, so the simulator's world is the floor's frame; the observed orientation is the
    gravity-aligned one a trunk IMU measures: a body upright on an uphill floor reads as leaning back by the slope."""
    cfg = EnvConfig.from_preset("tuned")
    sim = Sim(cfg)
    perturber = Perturber(sim)
    sim.reset_state(0, np.random.default_rng(0))
    floor = sim.observation()
    perturber.reset(0, Perturbation(slope_deg=slope))
    seen = perturber.observe(sim.observation())
    sl = perturber._slices["root_quaternion"]
    pitch = lambda q: np.degrees(np.arctan2(2 * (q[1] * q[3] + q[0] * q[2]), 1 - 2 * (q[1] ** 2 + q[2] ** 2)))
    assert pitch(seen[0, sl]) == pytest.approx(pitch(floor[0, sl]) - slope, abs=1e-9)
    rest = np.ones(floor.shape[1], bool)
    rest[sl] = False
    np.testing.assert_array_equal(seen[0, rest], floor[0, rest])
    assert np.array_equal(Perturber(sim, level_imu=False).observe(floor), floor)


# --------------------------------------------------------------------------------------------- the suite
def test_margins_are_the_largest_magnitude_survived_and_the_survived_range():
    from exocrutch.study.stress import FAMILIES, margin

    kick = FAMILIES["kick"]
    assert margin({0.15: 1.0, 0.3: 1.0, 0.45: 0.6, 0.6: 1.0}, kick) == 0.3  # the first failure ends it
    assert margin({0.15: 0.8, 0.3: 1.0}, kick) == 0.0
    mass = FAMILIES["person_mass"]
    assert margin({0.7: 0.0, 0.8: 1.0, 0.9: 1.0, 1.1: 1.0, 1.2: 0.8, 1.3: 1.0}, mass) == (0.8, 1.1)


def test_the_everyday_verdict_failures_count_each_criterion_of_the_upright_episodes_only():
    from exocrutch.study.stress import summarise_policy
    from exocrutch.study.stress_report import failures_section

    def ep(family, magnitude, upright, failed):
        return {"condition": f"{family}@{magnitude}", "family": family, "direction": None, "magnitude": magnitude,
                "upright": upright, "time_to_fall": None if upright else 3.0, "speed": 0.25, "crutch_mean_bw": 20.0,
                "crutch_peak_bw": 50.0, "crutch_gait": not failed, "gait_failed": failed,
                "foot_slip_cm_per_step": 1.5 if "foot_slip" in failed else 0.5}

    records = [ep("latency", 20.0, True, "foot_slip speed"), ep("latency", 20.0, True, "foot_slip"),
               ep("latency", 30.0, True, "cadence"),  # beyond the everyday range
               ep("slope", 3.0, False, "no_fall pattern"),  # fell: counted as a fall, not as a criterion
               ep("noise", 1.0, True, "")]
    summary = summarise_policy(records)
    assert summary["everyday_gait_failed"] == {"foot_slip": 2, "speed": 1}
    assert list(summary["everyday_gait_failed"]) == ["foot_slip", "speed"]  # most frequent first
    slip = {c["condition"]: c["foot_slip_cm_per_step"] for c in summary["conditions"]}
    assert slip["latency@20.0"] == 1.5 and slip["noise@1.0"] == 0.5 and slip["slope@3.0"] is None  # upright only
    text = "\n".join(failures_section({"r": {"run": "w0-s0", **summary}}))
    assert "| w0-s0 | foot_slip 2, speed 1 |" in text
    assert failures_section({"r": {"run": "old", "margins": {}}}) == []  # a file from before: no section


def _cli(args, capsys):
    from exocrutch.cli import main

    with pytest.raises(SystemExit) as e:
        main(["stress", *args])
    out = capsys.readouterr()
    return e.value.code, out.out, out.err


@pytest.mark.parametrize("args, word", [
    (["--families", "kick,jump"], "jump"),
    (["--magnitudes", "slope=-90"], "-90"),
    (["--magnitudes", "person_mass=0"], "person_mass"),
    (["--magnitudes", "kick=fast"], "kick=fast"),
    (["--magnitudes", "wind=3"], "wind"),
    (["--episodes", "0"], "episodes"),
])
def test_bad_family_names_and_magnitudes_exit_2_with_one_line(args, word, capsys, tmp_path):
    code, out, err = _cli([str(tmp_path), *args], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and word in lines[0], err
    assert not list(tmp_path.iterdir())  # nothing written


def test_stress_command_writes_the_runs_file(capsys, tmp_path):
    import shutil
    from pathlib import Path

    src = Path(__file__).parents[1] / "results" / "gait_frontal" / "runs" / "w40000-s0"
    for name in ("config.yaml", "policy.pt"):
        shutil.copy(src / name, tmp_path / name)
    code, out, err = _cli([str(tmp_path), "--families", "latency", "--magnitudes", "latency=20", "--episodes", "1",
                           "--jobs", "1", "--no-pictures"], capsys)
    assert code == 0, err
    from exocrutch.study.stress import load_result

    res = load_result(tmp_path / "stress.json")
    assert [c["condition"] for c in res["conditions"]] == ["nominal@0", "latency@20"]
    assert res["margins"]["latency"] in (0.0, 20.0) and "latency" in out
    ep = res["episodes_detail"][0]
    assert ep["seed"] == 30_000 and (ep["upright"] or ep["time_to_fall"] > 0)
    # each episode names the gait criteria it failed, none exactly when the verdict holds
    assert all((e["gait_failed"] == "") == e["crutch_gait"] for e in res["episodes_detail"])
    # another family later: the run keeps the first one's episodes (same seeds), the nominal ones run again
    code, out, err = _cli([str(tmp_path), "--families", "noise", "--magnitudes", "noise=1", "--episodes", "1",
                           "--jobs", "1", "--no-pictures"], capsys)
    assert code == 0, err
    both = load_result(tmp_path / "stress.json")
    assert sorted(c["condition"] for c in both["conditions"]) == ["latency@20", "noise@1", "nominal@0"]
    assert both["families"] == ["latency", "noise"] and len(both["episodes_detail"]) == 3


def test_report_gains_a_robustness_section_only_when_the_suite_has_run(tmp_path):
    from exocrutch.study.stress_report import report_section

    assert report_section(tmp_path) == []
    (tmp_path / "stress.md").write_text("| run | kick |\n")
    html = "\n".join(report_section(tmp_path))
    assert "Robustness" in html and "| run | kick |" in html


def test_a_quick_suites_pictures_draw_the_four_kick_directions_it_ran(tmp_path, monkeypatch):
    from pathlib import Path

    from exocrutch.study import plots
    from exocrutch.study.stress_report import load_results, plot_kick_polar, plot_survival

    run = Path(__file__).parents[1] / "results" / "gait_robust" / "from_scratch_1ms" / "runs" / "w40000-s0-1ms"
    results = load_results([run])  # a --quick suite: kicks forward, left, back and right
    figures = []
    real = plots.save_figure
    monkeypatch.setattr(plots, "save_figure", lambda plt, fig, out: (figures.append(fig), real(plt, fig, out))[1])
    plot_kick_polar(results, tmp_path / "polar.png")
    polar = figures[-1].axes[0]
    assert [t.get_text() for t in polar.get_xticklabels()] == ["forward", "left", "back", "right"]
    median = [line for line in polar.get_lines() if line.get_label().startswith("w = 40000")]
    assert len(median) == 1 and len(median[0].get_xdata()) == 5  # four directions, closed
    plot_survival(results, tmp_path / "survival.png")
    assert "mean over 4 directions" in figures[-1].axes[0].get_title()
