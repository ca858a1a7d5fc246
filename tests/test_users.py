"""A person from a few numbers (issue 29, docs/users.md): the subject scaled segment by segment with de Leva's
table, read back off the compiled model as a user would measure it."""

import math

import mujoco
import numpy as np
import pytest

from exocrutch import anthropometry as A
from exocrutch import model as M
from exocrutch.cli import main

HUMAN_RGBA = (0.85, 0.7, 0.6, 1)  # _load_human's colour: the human's geoms, not the exoskeleton's or crutches'
#: three users across the allowed range, both sexes
USERS = [(1.62, 55.0, "f"), (1.95, 110.0, "m"), (1.50, 45.0, "f")]
LIMBS = ("thigh", "shank", "upper_arm", "forearm", "foot")


def measure(model: mujoco.MjModel, cfg: M.ModelConfig) -> dict[str, float]:
    """Stature, the right side's segment lengths [m] and the human's segment masses [kg], read off the compiled
    model in its zero pose (legs straight, arms hanging): joint anchors, the geoms' extents, the bodies' masses
    less the exoskeleton's and crutches' parts fused into them."""
    d = mujoco.MjData(model)
    mujoco.mj_kinematics(model, d)
    mujoco.mj_comPos(model, d)
    anchor = lambda j: d.xanchor[model.joint(j).id]  # noqa: E731
    human = [g for g in range(model.ngeom) if np.allclose(model.geom_rgba[g], HUMAN_RGBA)]

    def extent(g, axis):  # half extent of a box along a world axis
        return np.abs(d.geom_xmat[g].reshape(3, 3)[axis]) @ model.geom_size[g]

    def boxes(body):
        return [g for g in human if model.geom_bodyid[g] == model.body(body).id
                and int(model.geom_type[g]) == int(mujoco.mjtGeom.mjGEOM_BOX)]

    head = next(g for g in human if int(model.geom_type[g]) == int(mujoco.mjtGeom.mjGEOM_SPHERE))
    sole = min(d.geom_xpos[model.geom(n).id][2] - model.geom_size[model.geom(n).id][0] for n in M.FOOT_SPRINGS)
    foot, hand = boxes("foot_r"), boxes("forearm_r")[0]
    mass = lambda b: float(model.body_mass[model.body(b).id])  # noqa: E731
    exo, crutch = cfg.exo, cfg.crutch
    return dict(
        stature=d.geom_xpos[head][2] + model.geom_size[head][0] - sole,
        thigh=np.linalg.norm(anchor("hip_r") - anchor("knee_r")),
        shank=np.linalg.norm(anchor("knee_r") - anchor("ankle_r")),
        upper_arm=np.linalg.norm(anchor("shoulder_r") - anchor("elbow_r")),
        forearm=anchor("elbow_r")[2] - (d.geom_xpos[hand][2] + extent(hand, 2)),  # to the hand's top: the wrist
        foot=max(d.geom_xpos[g][0] + extent(g, 0) for g in foot) - min(d.geom_xpos[g][0] - extent(g, 0) for g in foot),
        hip_height=anchor("hip_r")[2] - sole, shoulder_height=anchor("shoulder_r")[2] - sole,
        com_height=d.subtree_com[model.body("Pelvis").id][2] - sole,
        m_thigh=mass("thigh_r") - exo.thigh_mass, m_shank=mass("shank_r") - exo.shank_mass,
        m_foot=mass("foot_r") - exo.foot_mass, m_upper_arm=mass("upper_arm_r"),
        m_forearm_hand=mass("forearm_r") - crutch.mass, m_trunk_head=mass("Pelvis") - exo.pelvis_mass,
        m_human=M.total_mass(model) - exo.total_mass - 2 * crutch.mass - len(M.SPRINGS) * cfg.springs.sphere_mass)


def user(height, mass, sex="m", **kw):
    cfg = M.ModelConfig(height=height, mass=mass, sex=sex, **kw)
    return cfg, M.build_model(cfg)


def standing_loads(model) -> tuple[float, float]:
    """Share of the weight on all springs and on the crutches, mean of the last second of 3 s quiet standing."""
    _, rec = M.stand(model, 3.0)
    forces = rec[-int(1.0 / model.opt.timestep):, 2:2 + len(M.SPRINGS)].mean(0)
    weight = M.total_mass(model) * float(np.linalg.norm(model.opt.gravity))
    return forces.sum() / weight, forces[-2:].sum() / weight


@pytest.mark.parametrize("height,mass,sex", USERS)
def test_user_has_the_asked_mass_stature_and_the_table_segments(height, mass, sex):
    cfg, model = user(height, mass, sex)
    got = measure(model, cfg)
    assert got["m_human"] == pytest.approx(mass, rel=0.01)
    assert got["stature"] == pytest.approx(height, rel=0.01)
    for s in LIMBS:
        assert got[s] == pytest.approx(A.table_length(s, height, sex), rel=0.02), s
    for s in ("thigh", "shank", "foot", "upper_arm"):
        assert got[f"m_{s}"] == pytest.approx(A.table_mass(s, mass, sex), rel=0.02), s
    assert got["m_forearm_hand"] == pytest.approx(A.table_mass("forearm", mass, sex) + A.table_mass("hand", mass, sex),
                                                  rel=0.02)
    trunk = sum(A.table_mass(s, mass, sex) for s in ("head", "upper_trunk", "middle_trunk", "lower_trunk"))
    assert got["m_trunk_head"] == pytest.approx(trunk, rel=0.02)


def test_user_of_the_subjects_height_and_mass_reproduces_the_subject():
    """Mass, stature, CoM and shoulder height within 1 %, hip height within 3 % (the table's thigh is 9 % shorter
    and its shank 5 % longer than the Xsens-derived subject's), the standing crutch share within 3 points."""
    base_cfg = M.ModelConfig()
    base = M.build_model(base_cfg)
    me = measure(base, base_cfg)
    cfg, model = user(me["stature"], me["m_human"], "m")
    got = measure(model, cfg)
    for k in ("m_human", "stature", "com_height", "shoulder_height"):
        assert got[k] == pytest.approx(me[k], rel=0.01), k
    assert got["hip_height"] == pytest.approx(me["hip_height"], rel=0.03)
    assert standing_loads(model)[1] == pytest.approx(standing_loads(base)[1], abs=0.03)


def test_doubling_the_mass_doubles_every_segment_and_keeps_the_lengths():
    (cfg1, m1), (cfg2, m2) = user(1.70, 45.0), user(1.70, 90.0)
    a, b = measure(m1, cfg1), measure(m2, cfg2)
    for k in a:
        if k.startswith("m_"):
            assert b[k] == pytest.approx(2 * a[k], rel=1e-4), k
        elif k != "com_height":  # the same body; the exoskeleton's fixed mass moves the whole CoM
            assert b[k] == pytest.approx(a[k], rel=1e-6), k


def test_segment_lengths_scale_with_height():
    (cfg1, m1), (cfg2, m2) = user(1.55, 60.0, "f"), user(1.86, 60.0, "f")
    a, b = measure(m1, cfg1), measure(m2, cfg2)
    for k in LIMBS + ("stature",):
        assert b[k] / a[k] == pytest.approx(1.86 / 1.55, rel=1e-3), k


def test_springs_carry_a_heavy_users_weight_and_the_crutches_their_usual_share():
    on_springs, on_crutches = standing_loads(user(1.90, 120.0)[1])
    base_springs, base_crutches = standing_loads(M.build_model())
    assert on_springs == pytest.approx(1.0, abs=0.02)
    assert on_springs == pytest.approx(base_springs, abs=0.005)
    assert on_crutches == pytest.approx(base_crutches, abs=0.05)


def test_exoskeleton_follows_the_legs_and_keeps_the_device_motors():
    cfg, model = user(1.95, 110.0)
    base = M.build_model()
    assert np.array_equal(model.actuator_ctrlrange, base.actuator_ctrlrange)
    d = mujoco.MjData(model)
    mujoco.mj_kinematics(model, d)
    bar = model.body("thigh_r").id  # the thigh bar ends 0.42 of the subject's 0.449 m thigh above the knee's level
    bars = [g for g in range(model.ngeom) if model.geom_bodyid[g] == bar
            and int(model.geom_type[g]) == int(mujoco.mjtGeom.mjGEOM_CAPSULE)]
    length = max(2 * model.geom_size[g][1] for g in bars)
    assert length == pytest.approx((0.42 - 0.03) * A.table_length("thigh", 1.95, "m") / 0.44898, rel=0.01)


@pytest.mark.parametrize("kw,word", [(dict(height=0.9, mass=55.0), "height=0.9"),
                                     (dict(height=1.7, mass=400.0), "mass=400"),
                                     (dict(height=math.nan, mass=60.0), "height=nan"),
                                     (dict(height=1.7, mass=60.0, sex="x"), "sex='x'"),
                                     (dict(height=1.5, mass=140.0), "BMI"),
                                     (dict(height=1.7), "needs both")])
def test_bad_user_is_a_model_error_naming_it(kw, word):
    with pytest.raises(M.ModelError, match=word.replace("(", r"\(")):
        M.ModelConfig(**kw)


@pytest.mark.parametrize("args,word", [(["--height", "0.9", "--mass", "55"], "height=0.9"),
                                       (["--height", "1.7", "--mass", "400"], "mass=400"),
                                       (["--height", "nan", "--mass", "60"], "height=nan"),
                                       (["--height", "1.7", "--mass", "60", "--sex", "x"], "sex='x'")])
def test_cli_refuses_a_bad_user_in_one_line(args, word, capsys, tmp_path):
    out = tmp_path / "m.xml"
    with pytest.raises(SystemExit) as e:
        main(["model", *args, "--stand-seconds", "0", "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert e.value.code == 2 and err.startswith("error:") and word in err and "\n" not in err
    assert not out.exists()


def test_cli_builds_a_user(capsys, tmp_path):
    out = tmp_path / "m.xml"
    with pytest.raises(SystemExit) as e:
        main(["model", "--height", "1.62", "--mass", "55", "--sex", "f", "--stand-seconds", "1", "--out", str(out)])
    text = capsys.readouterr().out
    assert e.value.code == 0 and "user: 1.620 m, 55.0 kg, sex f" in text
    model = M.load_compiled(out)
    human = M.total_mass(model) - M.ExoConfig().total_mass - 2 * M.CrutchConfig().mass - 10 * 0.02
    assert human == pytest.approx(55.0, rel=0.01)


def test_env_builds_the_users_model_and_solves_its_reference_gait_with_stance_supports_on_the_floor():
    from exocrutch.envs import EnvConfig
    from exocrutch.envs.core import compiled_model, reference_gait
    from exocrutch.envs.reference import SUPPORTS, in_stance, pose

    cfg = EnvConfig.from_preset("gait", user_height=1.55, user_mass=70.0, user_sex="f")
    model, ref = compiled_model(cfg), reference_gait(cfg)
    base = EnvConfig.from_preset("gait")
    assert M.total_mass(model) != pytest.approx(M.total_mass(compiled_model(base)), abs=1.0)
    assert compiled_model(EnvConfig.from_preset("gait", user_height=1.55, user_mass=70.0, user_sex="f")) is model
    assert compiled_model(EnvConfig.from_preset("gait", user_height=1.55, user_mass=70.0, user_sex="m")) is not model
    d = mujoco.MjData(model)
    for phase in np.linspace(0, 1, 16, endpoint=False):
        pose(model, d, ref, phase)
        bottoms = {s: min(d.geom_xpos[model.geom(n).id][2] - model.geom_size[model.geom(n).id][0]
                          for n in M.SPRINGS if n.startswith(s)) for s in SUPPORTS}
        for s, on in zip(SUPPORTS, in_stance(np.array([phase]))[0]):
            if on:
                assert abs(bottoms[s]) < 3e-3, (phase, s, bottoms[s])
            else:
                assert bottoms[s] > -1e-3, (phase, s)


@pytest.mark.parametrize("kw,word", [(dict(user_height=0.9, user_mass=50.0), "user_height=0.9"),
                                     (dict(user_height=1.7, user_mass=400.0), "user_mass=400"),
                                     (dict(user_height=1.7, user_mass=60.0, user_sex="x"), "user_sex='x'"),
                                     (dict(user_mass=60.0), "needs both")])
def test_env_refuses_a_bad_user(kw, word):
    from exocrutch.envs import EnvConfig, EnvConfigError

    with pytest.raises(EnvConfigError, match=word):
        EnvConfig.from_preset("gait", **kw)


# --------------------------------------------------------------------------------------------- population
def test_population_is_seeded_spans_its_ranges_and_splits_in_two():
    from exocrutch.population import population

    pop = population("clinic", n=20, seed=0, held_out=5)
    assert pop == population("clinic", n=20, seed=0, held_out=5)
    assert population("clinic", n=20, seed=1).users != pop.users
    heights = np.array([u.height for u in pop.users])
    bmis = np.array([u.bmi for u in pop.users])
    assert heights.min() >= 1.50 and heights.max() <= 1.95 and np.ptp(heights) > 0.35  # Latin hypercube: spread
    assert bmis.min() >= 18.0 - 0.1 and bmis.max() <= 32.0 + 0.1 and np.ptp(bmis) > 11  # mass rounded to 0.1 kg
    assert sorted(u.sex for u in pop.users) == ["f"] * 10 + ["m"] * 10
    assert len(pop.held_out) == 5 and len(pop.train) == 15
    assert set(pop.held_out) | set(pop.train) == set(pop.users) and not set(pop.held_out) & set(pop.train)
    held = sorted(u.height for u in pop.held_out)  # one in each fifth of the statures
    assert all(h > lo for h, lo in zip(held, np.quantile(heights, [0, 0.2, 0.4, 0.6, 0.8])))
    assert len({u.name for u in pop.users}) == 20


@pytest.mark.parametrize("kw,word", [(dict(name="gym"), "unknown population"), (dict(n=1), "n=1"),
                                     (dict(held_out=20), "held_out=20"), (dict(seed=-1), "seed=-1")])
def test_bad_population_is_one_line(kw, word, capsys):
    from exocrutch.population import PopulationError, population

    with pytest.raises(PopulationError, match=word):
        population(**kw)
    args = {"name": "--population", "n": "--n", "held_out": "--held-out", "seed": "--seed"}
    with pytest.raises(SystemExit) as e:
        main(["users", *[x for k, v in kw.items() for x in (args[k], str(v))]])
    err = capsys.readouterr().err.strip()
    assert e.value.code == 2 and err.startswith("error:") and "\n" not in err


def test_a_policy_on_a_user_reports_the_load_in_the_users_weight(tmp_path):
    from exocrutch.population import User
    from exocrutch.study.gaitanalysis import GaitCriteria
    from exocrutch.study.users import evaluate_user, write_users

    class Still:  # holds the standing pose: PD targets at the stand keyframe
        def act(self, obs, deterministic=True):
            return np.zeros(10, np.float32)

    (tmp_path / "config.yaml").write_text("env_id: ExoCrutch-v0\nenv_kwargs:\n  preset: tuned\n")
    heavy = User("heavy", 1.80, 110.0, "m")
    row = evaluate_user(Still(), tmp_path, heavy, [0], 30, GaitCriteria())
    system = M.total_mass(M.build_model(M.ModelConfig(height=1.80, mass=110.0, sex="m")))
    assert row["crutch_load_user_bw"] == pytest.approx(row["crutch_load_system_bw"] * system / 110.0, rel=1e-6)
    assert row["crutch_load_user_bw"] > 5 and row["falls"] == 0 and row["episodes"] == 1
    assert not row["crutch_gait"]  # 0.3 s of standing is no gait
    files = write_users([{"run": "r", "split": "held_out", **row}], tmp_path / "out", {})
    assert all(p.stat().st_size > 0 for p in files)
    assert "foot_slip_cm_per_step" in files[0].read_text().splitlines()[0].split(",")


# --------------------------------------------------------------------------------------------- one controller
def test_gait_population_draws_a_training_user_per_episode_with_its_own_body_and_reference():
    from exocrutch.envs.core import reference_gait
    from exocrutch.envs.vector import ExoCrutchVectorEnv
    from exocrutch.population import population

    env = ExoCrutchVectorEnv(6, preset="gait_population", population_size=3, population_held_out=1,
                             crutch_force_reference_mass=79.0)
    sim = env.sim
    train = population("clinic", 3, 0, 1).train
    assert [u.name for u in sim.users] == [u.name for u in train]
    obs, _ = env.reset(seed=3)
    drawn = sim.user_index.copy()
    assert set(drawn) == {0, 1}  # both bodies in use among six copies
    env.reset(seed=3)
    assert np.array_equal(sim.user_index, drawn)  # the draw follows the reset seed
    for i, k in enumerate(drawn):
        u = train[k]
        assert obs[i, -2:] == pytest.approx([u.height, u.mass / 100.0])  # observe_user: the typed-in numbers
        assert M.total_mass(sim.model_of(i)) == pytest.approx(u.mass + M.total_mass(M.build_model()) - 62.2, rel=1e-3)
        ref = reference_gait(sim.cfg.__class__.from_preset("gait_frontal", **u.env_kwargs()))
        assert sim.qpos()[i, 2] == pytest.approx(ref.root_height)  # reset on the user's own reference gait
    _, _, _, _, info = env.step(np.zeros((6, sim.n_act)))
    assert np.all(info["imitation_error"] < 5e-3)  # the targets are each user's reference, not the subject's
    # eq. 15 per body weight: each copy's displacements scaled by 79 kg over its own whole mass
    mass = np.array([M.total_mass(sim.model_of(i)) for i in range(6)])
    d = np.maximum(np.stack([info["crutch_displacement_r"], info["crutch_displacement_l"]]), 0.0) * 79.0 / mass
    assert np.any(d > 0)
    assert info["reward_crutch_reaction_force"] == pytest.approx(-sim.cfg.scales["crutch_reaction_force"]
                                                                 * (d**2).sum(0))
    from exocrutch.envs.core import observation_layout

    assert obs.shape[1] == sum(size for _, size, _ in observation_layout(sim.n_act, True, sim.joints)) + 2


def test_heavy_users_are_drawn_more_often_with_a_mass_power_and_the_draw_follows_the_seed():
    from exocrutch.envs.vector import ExoCrutchVectorEnv

    def shares(power, seed=0):
        env = ExoCrutchVectorEnv(40, preset="gait_population", population_size=3, population_held_out=1,
                                 population_mass_power=power)
        counts = np.zeros(len(env.sim.users))
        for k in range(10):
            env.reset(seed=seed + 100 * k)
            counts += np.bincount(env.sim.user_index, minlength=len(counts))
        return np.array([u.mass for u in env.sim.users]), counts / counts.sum()

    mass, uniform = shares(0.0)
    _, heavy = shares(8.0)
    expected = mass**8 / (mass**8).sum()
    heaviest = int(np.argmax(mass))
    assert mass.max() / mass.min() > 1.1  # two users of different weight
    assert uniform[heaviest] == pytest.approx(0.5, abs=0.1)
    assert heavy[heaviest] == pytest.approx(expected[heaviest], abs=0.1)
    assert heavy[heaviest] > uniform[heaviest] + 0.1
    assert np.array_equal(shares(8.0, seed=7)[1], shares(8.0, seed=7)[1])  # the same seed, the same users


def test_randomised_world_edits_each_drawn_users_own_body_not_the_subjects():
    """A population in a varied world (issue 30: people drawn from the population): the person's mass and the
    motors are scaled on the drawn user's model, and the controller observes through that user's model."""
    from exocrutch.envs.vector import ExoCrutchVectorEnv
    from exocrutch.population import population

    env = ExoCrutchVectorEnv(4, preset="gait_population", population_size=3, population_held_out=1,
                             rand_person_mass=(1.2, 1.2), rand_motor_strength=(0.9, 0.9))
    sim = env.sim
    train = population("clinic", 3, 0, 1).train
    env.reset(seed=3)
    device = M.total_mass(M.build_model()) - 62.2  # exoskeleton and crutches: every user wears the same device
    assert set(sim.user_index) == {0, 1}
    for i, k in enumerate(sim.user_index):
        base = sim.body_model(i)
        assert M.total_mass(base) == pytest.approx(train[k].mass + device, rel=1e-3)  # the user's own body
        assert M.total_mass(sim.model_of(i)) == pytest.approx(1.2 * train[k].mass + device, rel=1e-3)
        assert np.allclose(sim.model_of(i).actuator_gear[:, 0], 0.9 * base.actuator_gear[:, 0])
        assert sim._observed_models[i] is base  # the device knows its user's typed-in body, not the draw
    env.reset(seed=3)  # the same seed, the same users in the same worlds
    assert [M.total_mass(sim.model_of(i)) for i in range(4)] == pytest.approx(
        [1.2 * train[k].mass + device for k in sim.user_index], rel=1e-3)


def test_crutch_penalty_per_body_weight_charges_a_heavy_user_for_the_share_not_the_force():
    from exocrutch.envs import EnvConfig, EnvConfigError
    from exocrutch.envs.rewards import unweighted_terms

    q = {k: np.zeros(2) for k in ("x_velocity", "y_position", "z_position", "trunk_pitch", "foot_flat_r",
                                   "foot_flat_l", "hip_flexion_r", "hip_flexion_l", "imitation_error",
                                   "end_effector_error", "support_match", "foot_support_match", "foot_slip_speed",
                                   "swing_clearance_shortfall")}
    # two copies, the second twice as heavy and pressing its crutch twice as far: the same share of its weight
    q.update(crutch_displacement_r=np.array([0.004, 0.008]), crutch_displacement_l=np.zeros(2),
             system_mass=np.array([79.0, 158.0]))
    paper = unweighted_terms(q, np.zeros((2, 1)), EnvConfig())
    assert paper["crutch_reaction_force"] == pytest.approx([-0.004**2, -0.008**2])  # the force: 4x
    per_bw = unweighted_terms(q, np.zeros((2, 1)), EnvConfig(crutch_force_reference_mass=79.0))
    assert per_bw["crutch_reaction_force"] == pytest.approx([-0.004**2, -0.004**2])  # the share: the same
    assert per_bw["ensure_crutch_contact"] == pytest.approx(paper["ensure_crutch_contact"])  # eq. 17 unchanged
    for bad in (0.0, -5.0, float("nan"), "heavy", True):
        with pytest.raises(EnvConfigError, match="crutch_force_reference_mass"):
            EnvConfig(crutch_force_reference_mass=bad)


@pytest.mark.parametrize("kw,word", [(dict(population="gym"), "unknown population"),
                                     (dict(population="clinic", population_held_out=20), "held_out=20"),
                                     (dict(population="clinic", user_height=1.7, user_mass=70.0), "not with a population"),
                                     (dict(population="clinic", population_mass_power=-1.0), "population_mass_power=-1.0")])
def test_env_refuses_a_bad_population(kw, word):
    from exocrutch.envs import EnvConfig, EnvConfigError

    with pytest.raises(EnvConfigError, match=word):
        EnvConfig.from_preset("gait", **kw)


def test_observing_through_the_subjects_model_changes_the_observation_not_the_physics(tmp_path):
    from exocrutch.population import User
    from exocrutch.study.evaluate import EvaluationError, make_eval_env
    from exocrutch.study.gaitanalysis import GaitCriteria
    from exocrutch.study.users import evaluate_user

    class Still:
        def act(self, obs, deterministic=True):
            return np.zeros(10, np.float32)

    (tmp_path / "config.yaml").write_text("env_id: ExoCrutch-v0\nenv_kwargs:\n  preset: tuned\n")
    heavy = User("heavy", 1.80, 110.0, "m")
    rows = [evaluate_user(Still(), tmp_path, heavy, [0], 20, GaitCriteria(), observed) for observed in ("user", "subject")]
    assert rows[0]["crutch_load_user_bw"] == rows[1]["crutch_load_user_bw"] and rows[1]["observed"] == "subject"
    env, subject = make_eval_env(tmp_path, 20, **heavy.env_kwargs()), make_eval_env(tmp_path, 20)
    from exocrutch.envs.core import observation_layout

    sim = env.unwrapped.sim
    env.reset(seed=0)
    before, qpos, qvel = sim.observation()[0], sim.qpos()[0].copy(), sim.qvel()[0].copy()
    sim.set_copy_model(0, sim.model, observed=subject.unwrapped.sim.model)
    sim.set_qpos_qvel(0, qpos, qvel)  # the same state, the derived quantities computed again
    after = sim.observation()[0]
    starts = np.cumsum([0] + [n for _, n, _ in observation_layout(sim.n_act, sim.has_clock, sim.joints)])
    names = [name for name, _, _ in observation_layout(sim.n_act, sim.has_clock, sim.joints)]
    for name, lo, hi in zip(names, starts[:-1], starts[1:]):
        same = np.allclose(after[lo:hi], before[lo:hi])
        assert same == (name not in ("com_inertia", "com_velocity")), name  # the masses seen are the subject's
    with pytest.raises(EvaluationError, match="observed='x'"):
        evaluate_user(Still(), tmp_path, heavy, [0], 20, GaitCriteria(), "x")


# --------------------------------------------------------------------------------------------- fitting a user
def test_the_fit_times_are_the_first_passing_check_and_the_first_near_the_best_later_cost():
    from exocrutch.study.fit import first_passing, plateau

    row = lambda it, passed, cost: {"iteration": it, "crutch_gait_episodes": passed, "episodes": 5,  # noqa: E731
                                    "crutch_cost": cost}
    rows = [row(0, 0, 1.0), row(5, 5, 30.0), row(10, 4, 5.0), row(15, 5, 20.0), row(20, 5, 19.5), row(25, 5, 20.2)]
    assert first_passing(rows)["iteration"] == 5
    assert plateau(rows)["iteration"] == 15  # 20.0 is within 5 % of the best later (19.5); 30 is not; 4/5 skipped
    assert first_passing(rows[:1]) is None and plateau(rows[:1]) is None


@pytest.fixture(scope="module")
def tiny_frontal_run(tmp_path_factory):
    """2 iterations of gait_frontal on the subject: a policy to fit."""
    from exocrutch.ppo import PPOConfig, preset_path, train

    cfg = PPOConfig.from_yaml(preset_path("gait_frontal"), total_iterations=2, num_envs=2, num_steps=64,
                              minibatch_size=64, update_epochs=1, checkpoint_every=1, tensorboard=False,
                              progress_bar=False, select_after_training=False)
    run = tmp_path_factory.mktemp("frontal") / "run"
    train(cfg, run)
    return run


def test_fit_fine_tunes_the_runs_policy_on_the_users_body_and_checks_it_each_time(tiny_frontal_run, tmp_path):
    from exocrutch.ppo import load_policy
    from exocrutch.population import User
    from exocrutch.study.evaluate import load_run_config, make_eval_env
    from exocrutch.study.fit import fit_user

    out = tmp_path / "fit"
    person = User("light", 1.55, 48.0, "f")
    result = fit_user(tiny_frontal_run, person, out, iterations=2, check_every=1, episodes=1, progress=False)
    assert [r["iteration"] for r in result["checks"]] == [0, 1, 2]
    assert [r["env_steps"] for r in result["checks"]] == [0, 128, 256]
    kw = load_run_config(out)["env_kwargs"]
    assert (kw["user_height"], kw["user_mass"], kw["user_sex"], kw["population"]) == (1.55, 48.0, "f", None)
    env = make_eval_env(out, 1)  # the fit's environment is the user's body
    extra = M.ExoConfig().total_mass + 2 * M.CrutchConfig().mass + len(M.SPRINGS) * M.SpringConfig().sphere_mass
    assert M.total_mass(env.unwrapped.sim.model) - extra == pytest.approx(48.0, rel=0.01)
    env.close()
    start, fitted = load_policy(tiny_frontal_run / "policy.pt"), load_policy(out / "policy.pt")
    assert not np.allclose(start.params.numpy(), fitted.params.numpy())  # it trained ...
    # ... from the run's observation statistics on: their count goes on from the run's, 256 steps further
    assert fitted.normalizer.state_dict()["count"] == pytest.approx(start.normalizer.state_dict()["count"] + 256)
    assert all((out / n).stat().st_size > 0 for n in ("fit.csv", "fit.json", "fit.png"))
    assert result["first_verdict"] is None  # two tiny updates of a 2-iteration policy do not walk


@pytest.mark.parametrize("args,word", [(["--height", "0.9", "--mass", "55"], "height=0.9"),
                                       (["--height", "1.7"], "mass=None"),
                                       (["--user", "clinic-99"], "clinic-99"),
                                       ([], "--user NAME or --height"),
                                       (["--user", "clinic-02", "--iterations", "0"], "--iterations 0")])
def test_fit_refuses_a_bad_user_in_one_line_and_writes_nothing(args, word, capsys, tmp_path):
    out = tmp_path / "fit"
    with pytest.raises(SystemExit) as e:
        main(["fit", str(tmp_path), *args, "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert e.value.code == 2 and err.startswith("error:") and word in err and "\n" not in err
    assert not out.exists()


def test_the_users_summary_counts_the_verdicts_per_run_and_pairs_the_costs_by_user():
    from exocrutch.study.users import summarise_users, summary_lines

    def row(run, w, user, cost, gait, split="held_out"):
        return {"run": run, "trained_w": w, "user": user, "split": split, "crutch_cost": cost, "crutch_gait": gait,
                "falls": 0 if gait else 2, "episodes": 5}

    costs = {"a": 2.0, "b": 4.0, "c": 6.0, "d": 8.0}
    rows = [row("base", 0.0, "subject", 99.0, True, split="subject")]  # the subject counts for nothing
    rows += [row("base", 0.0, u, c, u != "d") for u, c in costs.items()]
    rows += [row("agent", 4e4, u, 0.6 * c, True) for u, c in costs.items()]  # 40 % below on every user
    s = summarise_users(rows)
    base, agent = s["runs"]
    assert (base["verdict_users"], base["users"], base["meets_floor"], base["falls"]) == (3, 4, False, 2)
    assert (agent["verdict_users"], agent["meets_floor"]) == (4, True)
    (red,) = s["reductions"]
    # every user 40 % below: every resample of the users is 40 % below, so the interval has no width
    assert red["reduction_all"] == pytest.approx(40.0) and red["reduction_all_ci"] == pytest.approx([40.0, 40.0])
    assert red["walking_users"] == 3 and red["reduction_walking"] == pytest.approx(40.0)
    rows[-1]["crutch_cost"] = costs["d"]  # no reduction on d: the interval now spans users with and without one
    red = summarise_users(rows)["reductions"][0]
    assert red["reduction_all"] == pytest.approx(100 * (1 - (0.6 * 12 + 8) / 20))
    lo, hi = red["reduction_all_ci"]
    assert lo < red["reduction_all"] < hi <= 40.0 + 1e-9
    assert any("3/4 users" in line and "not met" in line for line in summary_lines(s))
