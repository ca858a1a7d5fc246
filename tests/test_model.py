"""The model's physics and anthropometry (issue: paper §II-A, §II-B, Table I)."""

import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pytest

from exocrutch import model as M

URDF2 = Path(M.ASSETS / "humanSubject02_48dof.urdf")


@pytest.fixture(scope="module")
def model():
    return M.build_model()


@pytest.fixture(scope="module")
def upright(model):
    """The model in the URDF's zero pose (arms lowered), soles on the floor."""
    data = mujoco.MjData(model)
    q = M._lift_onto_floor(model, data, model.qpos0.copy(), M.FOOT_SPRINGS)
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    return data


def _world_aabb(model, data, body):
    """World-frame bounding box of all geoms fused into ``body`` (excluding the exoskeleton's)."""
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for g in range(model.ngeom):
        if model.geom_bodyid[g] != model.body(body).id or model.geom(g).name.startswith(("exo", "crutch")):
            continue
        c, h = model.geom_aabb[g][:3], model.geom_aabb[g][3:]
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h + c
        world = corners @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g]
        lo, hi = np.minimum(lo, world.min(0)), np.maximum(hi, world.max(0))
    return lo, hi


def test_human_mass_matches_table_I(model):
    cfg = M.ModelConfig()
    human = M.total_mass(model) - cfg.exo.total_mass - 2 * cfg.crutch.mass - len(M.SPRINGS) * cfg.springs.sphere_mass
    assert human == pytest.approx(62.2, abs=0.05)
    assert M.total_mass(model) == pytest.approx(62.2 + cfg.exo.total_mass + 2 * cfg.crutch.mass + 0.2, abs=0.05)


def test_joint_heights_match_table_I(model, upright):
    knee = upright.xanchor[model.joint("knee_r").id][2]
    hip = upright.xanchor[model.joint("hip_r").id][2]
    ankle = upright.xanchor[model.joint("ankle_r").id][2]
    assert knee == pytest.approx(0.485, abs=0.01)
    assert abs(hip - 0.91) <= 0.025
    assert ankle == pytest.approx(0.08, abs=0.01)


def test_foot_length_and_arm_span_match_table_I(model, upright):
    lo, hi = _world_aabb(model, upright, "foot_r")
    assert hi[0] - lo[0] == pytest.approx(0.24, abs=0.01)
    # arms hang in our model: span = 2 × (shoulder joint's lateral offset + shoulder-to-fingertip length)
    shoulder = upright.xanchor[model.joint("shoulder_r").id]
    lo, _ = _world_aabb(model, upright, "forearm_r")
    span = 2 * (abs(shoulder[1]) + shoulder[2] - lo[2])
    assert span == pytest.approx(1.63, abs=0.01)


def test_ten_sagittal_joints_with_urdf_limits(model, upright):
    urdf = {j.get("name"): j for j in ET.parse(M.DEFAULT_URDF).getroot().iter("joint")}
    hinges = [model.joint(i).name for i in range(model.njnt) if model.jnt_type[i] == mujoco.mjtJoint.mjJNT_HINGE]
    assert sorted(hinges) == sorted(M.JOINTS)
    for short, urdf_name in M.JOINTS.items():
        j = model.joint(short)
        limit = urdf[urdf_name].find("limit")
        assert model.jnt_range[j.id] == pytest.approx([float(limit.get("lower")), float(limit.get("upper"))])
        axis = upright.xaxis[j.id]
        assert abs(axis[1]) == pytest.approx(1.0, abs=1e-6), f"{short} turns about {axis}, not the lateral axis"
    # positive hip = extension: the knee moves backward
    data = mujoco.MjData(model)
    data.qpos[:] = upright.qpos
    data.qpos[model.joint("hip_r").qposadr[0]] = 0.2
    mujoco.mj_kinematics(model, data)
    assert data.xanchor[model.joint("knee_r").id][0] < upright.xanchor[model.joint("knee_r").id][0] - 0.05


def test_other_joints_fixed_root_free_and_motors_not_capped(model):
    kinds = {model.joint(i).name: model.jnt_type[i] for i in range(model.njnt)}
    assert kinds.pop("root") == mujoco.mjtJoint.mjJNT_FREE
    assert model.jnt_bodyid[model.joint("root").id] == model.body("Pelvis").id
    slides = {n for n, t in kinds.items() if t == mujoco.mjtJoint.mjJNT_SLIDE}
    assert slides == set(M.SPRINGS)
    assert len(kinds) == 20 and model.nq == 7 + 20
    assert not model.jnt_actfrclimited.any(), "the URDF's effort=30 would clamp the motors"
    assert model.actuator_ctrlrange[model.actuator("hip_r").id][1] > 30


def test_only_contact_spheres_touch_the_floor(model):
    floor = model.geom("floor").id
    spheres = {model.geom(n).id for n in M.SPRINGS}
    for g in range(model.ngeom):
        if g == floor:
            continue
        collides = (model.geom_contype[g] & model.geom_conaffinity[floor]) or (
            model.geom_contype[floor] & model.geom_conaffinity[g])
        assert bool(collides) == (g in spheres), model.geom(g).name
        if g in spheres:
            assert model.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE


def test_crutches_fitted_by_the_clinical_rule(model):
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("stand").id)
    mujoco.mj_forward(model, data)
    for s in "rl":
        tip = data.geom_xpos[model.geom(f"crutch_{s}").id]
        foot = _world_aabb(model, data, f"foot_{s}")
        assert tip[0] > foot[1][0] + 0.1, "tip ahead of the toes"
        outer = foot[0][1] if s == "r" else foot[1][1]
        assert abs(tip[1]) > abs(outer), "tip beside the foot"
        assert tip[2] == pytest.approx(M.ModelConfig().springs.crutch_radius, abs=2e-3), "tip on the floor"


def test_quiet_standing_springs_carry_the_weight(model, capsys):
    data, rec = M.stand(model, 5.0)
    k = len(M.SPRINGS)
    assert rec[:, 1].min() > 0.85, "fell"
    last = rec[-int(1.0 / model.opt.timestep):]
    springs, contacts = last[:, 2:2 + k].mean(0), last[:, 2 + k:2 + 2 * k].mean(0)
    weight = M.total_mass(model) * 9.81
    groups = {"right foot": springs[:4].sum(), "left foot": springs[4:8].sum(),
              "right crutch": springs[8], "left crutch": springs[9]}
    for name, f in groups.items():
        assert f > 20.0, f"{name} unloaded ({f:.1f} N)"
    assert springs.sum() == pytest.approx(weight, rel=0.03)
    loaded = contacts > 5.0
    assert loaded.sum() >= 6
    np.testing.assert_allclose(springs[loaded], contacts[loaded], rtol=0.05)
    # the PD hold stays within the motors' limits
    limits = model.actuator_ctrlrange[[model.actuator(n).id for n in M.LEG_JOINTS + M.ARM_JOINTS], 1]
    assert (np.abs(rec[:, 2 + 2 * k:]) <= limits).all()
    with capsys.disabled():
        print(f"\n  quiet standing: crutches carry {springs[8:].sum():.1f} N = "
              f"{100 * springs[8:].sum() / weight:.1f} % of body weight")


def test_second_subject_builds_and_stands():
    m = M.build_model(M.ModelConfig(urdf=str(URDF2)))
    assert M.total_mass(m) - M.ModelConfig().exo.total_mass - 1.4 == pytest.approx(79.4, abs=0.3)
    _, rec = M.stand(m, 2.0)
    assert rec[:, 1].min() > 0.85


def test_bundled_subjects_by_bare_name(tmp_path, monkeypatch):
    assert M.bundled_subjects() == ["humanSubject01_48dof.urdf", "humanSubject02_48dof.urdf"]
    r = subprocess.run([sys.executable, "-m", "exocrutch.cli", "model", "--urdf", "humanSubject02_48dof.urdf",
                        "--stand-seconds", "0"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("total mass 96.20 kg")  # subject 02: 79.4 kg + exoskeleton + crutches + spheres
    monkeypatch.chdir(tmp_path)  # no such file here: the bundled one is meant
    spec = M.build_spec(M.ModelConfig(urdf="humanSubject02_48dof.urdf"))
    assert spec.modelname == "exocrutch_humanSubject02_48dof"
    (tmp_path / "humanSubject02_48dof.urdf").write_text("<robot/>")  # a file of that name here wins
    with pytest.raises(M.ModelError, match="lacks required joint"):
        M.build_spec(M.ModelConfig(urdf="humanSubject02_48dof.urdf"))


def _broken(tmp_path, text, name="bad.urdf"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_bad_subject_files_fail_with_one_clear_line(tmp_path):
    good = M.DEFAULT_URDF.read_text()
    cases = {
        tmp_path / "missing.urdf": "not found",
        _broken(tmp_path, good[: len(good) // 2], "truncated.urdf"): "malformed",
        _broken(tmp_path, "<mujoco/>", "notrobot.urdf"): "not a URDF",
        _broken(tmp_path, good.replace('"jRightKnee_roty"', '"jRightKnee_other"'), "noknee.urdf"):
            "jRightKnee_roty",
    }
    for path, words in cases.items():
        with pytest.raises(M.ModelError) as e:
            M.build_model(M.ModelConfig(urdf=str(path)))
        msg = str(e.value)
        assert "\n" not in msg and str(path) in msg and words in msg, msg


def test_cli_model_writes_mjcf_and_image(tmp_path):
    out, img = tmp_path / "m.xml", tmp_path / "m.png"
    r = subprocess.run([sys.executable, "-m", "exocrutch.cli", "model", "--out", str(out), "--image", str(img),
                        "--stand-seconds", "1"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "crutches" in r.stdout and "% of body weight" in r.stdout
    m = mujoco.MjModel.from_xml_path(str(out))
    assert m.nq == 27 and m.nu == 10 and m.nkey == 1
    import imageio.v3 as iio

    pixels = iio.imread(img)
    assert pixels.shape[1] == 2 * pixels.shape[0] and pixels.std() > 10


def test_cli_bad_urdf_is_one_line(tmp_path):
    r = subprocess.run([sys.executable, "-m", "exocrutch.cli", "model", "--urdf", str(tmp_path / "x.urdf")],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "x.urdf" in r.stderr and "not found" in r.stderr


# ----------------------------------------------------------------------------------- contact that holds
def _loaded_block(cfg: M.ModelConfig, kind: str, mass: float):
    """A block free to move forward and up, standing on the model's own contact spheres (four foot spheres or
    one crutch tip), with the model's own contact options."""
    sc = cfg.springs
    spec = mujoco.MjSpec()
    M.set_options(spec, cfg)
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05], contype=0,
                            conaffinity=M.FLOOR_GROUP, condim=3)
    block = spec.worldbody.add_body(name="block", pos=[0, 0, 0.06])
    for axis in ([1, 0, 0], [0, 0, 1]):
        block.add_joint(type=mujoco.mjtJoint.mjJNT_SLIDE, axis=axis)
    block.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.1, 0.05, 0.01], mass=mass, contype=0, conaffinity=0)
    if kind == "foot":
        corners = [(-0.08, -0.03), (-0.08, 0.03), (0.08, -0.03), (0.08, 0.03)]
        for i, (x, y) in enumerate(corners):
            M._add_spring(block, f"s{i}", [x, y, -0.022], [1, 0, 0, 0], sc.foot_stiffness, sc.foot_damping,
                          sc.foot_radius, sc)
    else:
        M._add_spring(block, "tip", [0, 0, -0.025], [1, 0, 0, 0], sc.crutch_stiffness, sc.crutch_damping,
                      sc.crutch_radius, sc)
    return spec.compile()


def _slide_under_push(cfg: M.ModelConfig, kind: str, mass: float, push_over_mu_n: float) -> float:
    """mm the loaded block moves in 3 s under a steady tangential push of ``push_over_mu_n``·μ·N."""
    model = _loaded_block(cfg, kind, mass)
    data = mujoco.MjData(model)
    mujoco.mj_step(model, data, 500)  # settle on the springs
    x0 = data.qpos[0]
    normal = M.total_mass(model) * 9.81
    data.xfrc_applied[model.body("block").id, 0] = push_over_mu_n * cfg.springs.friction * normal
    mujoco.mj_step(model, data, int(3.0 / model.opt.timestep))
    return 1000 * abs(data.qpos[0] - x0)


@pytest.mark.parametrize("kind,mass", [("foot", 40.0), ("crutch", 8.0)])
def test_loaded_contact_holds_under_tangential_force(kind, mass):
    cfg = M.ModelConfig()
    for push in (0.3, 0.8):
        assert _slide_under_push(cfg, kind, mass, push) < 2.0, (kind, push)


def test_old_pyramidal_contact_lets_a_loaded_foot_slide():
    # the setting the gait analysis caught skating: the same foot, pushed at 0.6 μN, slides
    old = M.ModelConfig(cone="pyramidal", impratio=1.0, noslip_iterations=3)
    assert _slide_under_push(old, "foot", 40.0, 0.6) > 50.0


def test_bad_contact_options_fail_clearly():
    with pytest.raises(M.ModelError, match="cone='soft'"):
        M.ModelConfig(cone="soft")
    with pytest.raises(M.ModelError, match="impratio=0.5"):
        M.ModelConfig(impratio=0.5)
