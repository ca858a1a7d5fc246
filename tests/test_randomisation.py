"""Training in a varied world (issue 30): per-episode randomisation drawn from the seed, applied by envs.perturb."""

import numpy as np
import pytest

from exocrutch.envs import ExoCrutchEnv, ExoCrutchVectorEnv
from exocrutch.envs.config import NOMINAL_WORLD, PRESETS, EnvConfig, EnvConfigError
from exocrutch.envs.perturb import draw

WORLD = dict(rand_person_mass=(0.8, 1.2), rand_friction=(0.5, 1.0), rand_slope_deg=(-4.0, 4.0),
             rand_motor_strength=(0.9, 1.1), rand_latency_steps=2, rand_noise_level=1.0, kick_speed=0.3)


def test_only_the_robust_preset_randomises():
    assert [p for p in PRESETS if EnvConfig.from_preset(p).randomised] == ["gait_robust"]
    assert not EnvConfig.from_preset("gait_robust", **NOMINAL_WORLD).randomised


def test_draw_respects_the_ranges_and_takes_nothing_when_off():
    cfg = EnvConfig.from_preset("tuned", **WORLD)
    rng = np.random.default_rng(0)
    for _ in range(50):
        p = draw(cfg, rng, episode_steps=2000, dt=0.01)
        assert 0.8 <= p.person_mass <= 1.2 and 0.5 <= p.friction <= 1.0 and -4 <= p.slope_deg <= 4
        assert 0.9 <= p.motor_strength <= 1.1 and p.latency_steps in (0, 1, 2) and 0 <= p.noise_level <= 1
        steps = [k.step for k in p.kicks]
        gaps = np.diff([0] + steps) * 0.01
        assert len(steps) >= 3 and np.all(gaps >= 3.0 - 0.01) and np.all(gaps <= 5.0 + 0.01) and steps[-1] < 2000
        assert all(np.hypot(k.vx, k.vy) <= 0.3 + 1e-12 for k in p.kicks)
    off = np.random.default_rng(1)
    before = off.bit_generator.state
    assert draw(EnvConfig.from_preset("tuned"), off, 2000, 0.01) == draw.__globals__["Perturbation"]()
    assert off.bit_generator.state == before


def test_the_world_follows_the_seed_and_differs_between_copies():
    def run(seed):
        env = ExoCrutchVectorEnv(num_envs=3, preset="tuned", **WORLD)
        obs, _ = env.reset(seed=seed)
        for _ in range(20):
            obs, *_ = env.step(np.zeros((3, env.single_action_space.shape[0])))
        return obs, env.sim.body_weights.copy()

    (a, wa), (b, wb), (c, wc) = run(7), run(7), run(8)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(wa, wb)
    assert len(set(np.round(wa, 6))) == 3 and not np.array_equal(wa, wc)
    nominal = ExoCrutchVectorEnv(num_envs=1, preset="tuned").sim.body_weight
    human_share = 62.2 * 9.81 / nominal  # the subject's mass; the exoskeleton and crutches are not scaled
    assert np.all(np.abs(wa / nominal - 1) <= 0.2 * human_share + 1e-9)


def test_single_env_equals_vector_copy_zero_in_a_varied_world():
    single = ExoCrutchEnv(preset="tuned", **WORLD)
    vector = ExoCrutchVectorEnv(num_envs=2, preset="tuned", **WORLD)
    o1, _ = single.reset(seed=3)
    ov, _ = vector.reset(seed=3)
    np.testing.assert_array_equal(o1, ov[0])
    rng = np.random.default_rng(0)
    for _ in range(30):
        a = rng.uniform(-1, 1, (2, single.action_space.shape[0]))
        o1, *_ = single.step(a[0])
        ov, *_ = vector.step(a)
    np.testing.assert_array_equal(o1, ov[0])


def test_evaluation_runs_the_nominal_world(tmp_path):
    import yaml

    from exocrutch.study.evaluate import make_eval_env

    (tmp_path / "config.yaml").write_text(yaml.safe_dump(
        {"env_id": "ExoCrutch-v0", "env_kwargs": {"preset": "gait_robust", "kick_speed": 0.5}}))
    env = make_eval_env(tmp_path, 10)
    assert env.unwrapped.randomiser is None and not env.unwrapped.config.randomised
    assert env.unwrapped.config.lateral_sway == PRESETS["gait_robust"]["lateral_sway"]  # the rest of the preset


@pytest.mark.parametrize("kwargs, name", [({"rand_friction": (1.0, 0.5)}, "rand_friction"),
                                          ({"rand_person_mass": (0.0, 1.2)}, "rand_person_mass"),
                                          ({"rand_slope_deg": (-50.0, 4.0)}, "rand_slope_deg"),
                                          ({"rand_latency_steps": 1.5}, "rand_latency_steps"),
                                          ({"kick_speed": -0.1}, "kick_speed"),
                                          ({"rand_noise_level": float("nan")}, "rand_noise_level")])
def test_bad_ranges_name_the_field(kwargs, name):
    with pytest.raises(EnvConfigError, match=name):
        EnvConfig.from_preset("tuned", **kwargs)


def test_init_policy_starts_from_the_saved_weights(tmp_path):
    from exocrutch.ppo import PPOConfig, load_policy, preset_path, train
    from exocrutch.ppo.config import ConfigError

    small = dict(num_envs=2, num_steps=64, minibatch_size=64, update_epochs=1, checkpoint_every=1,
                 tensorboard=False, progress_bar=False)
    first = train(PPOConfig.from_yaml(preset_path("tuned"), total_iterations=1, **small), tmp_path / "a")
    started = train(PPOConfig.from_yaml(preset_path("tuned"), total_iterations=0, init_policy=str(first),
                                        seed=5, **small), tmp_path / "b")
    a, b = load_policy(first), load_policy(started)
    np.testing.assert_array_equal(a.params.numpy(), b.params.numpy())
    obs = np.random.default_rng(0).normal(size=(4, a.spec.obs_dim))
    np.testing.assert_array_equal(a.act(obs), b.act(obs))
    with pytest.raises(ConfigError, match="init_policy"):  # another network shape
        train(PPOConfig.from_yaml(preset_path("tuned"), total_iterations=1, init_policy=str(first),
                                  hidden_sizes=[32], update_impl="autograd", **small), tmp_path / "c")


def test_a_lighter_person_is_simulated_light_but_observed_through_the_nominal_model():
    """The device is not told the person's mass: physics and loads follow the true body, the observation's CoM
    inertia (masses included) the controller's nominal model."""
    from exocrutch.envs.core import OBSERVED_BODIES, Sim, observation_layout
    from exocrutch.envs.perturb import Perturbation, Perturber

    cfg = EnvConfig.from_preset("tuned")
    sim = Sim(cfg, num_envs=2)
    perturber = Perturber(sim)
    for i, p in enumerate([Perturbation(), Perturbation(person_mass=0.8)]):
        sim.reset_state(i, np.random.default_rng(0))
        perturber.reset(i, p)
    assert sim.body_weights[1] < 0.9 * sim.body_weights[0]
    assert sim.model_of(1).body_mass.sum() < 0.9 * sim.model.body_mass.sum()
    layout = observation_layout(sim.n_act, sim.has_clock, sim.joints)
    names = [name for name, _, _ in layout]
    start = sum(size for _, size, _ in layout[:names.index("com_inertia")])
    masses = sim.observation()[:, start:start + 10 * len(OBSERVED_BODIES)].reshape(2, -1, 10)[:, :, 9]
    np.testing.assert_array_equal(masses[0], masses[1])
    np.testing.assert_allclose(masses[0], sim.model.body_mass[sim._observed_ids])


def test_a_curriculum_scale_shrinks_every_range_towards_the_nominal_world():
    cfg = EnvConfig.from_preset("tuned", **WORLD)
    assert draw(cfg, np.random.default_rng(0), 2000, 0.01, scale=0.0) == draw.__globals__["Perturbation"](
        person_mass=1.0, friction=1.0, slope_deg=0.0, motor_strength=1.0, latency_steps=0, noise_level=0.0,
        kicks=draw(cfg, np.random.default_rng(0), 2000, 0.01, scale=0.0).kicks)
    rng = np.random.default_rng(1)
    for _ in range(50):
        p = draw(cfg, rng, episode_steps=2000, dt=0.01, scale=0.5)
        assert 0.9 <= p.person_mass <= 1.1 and 0.75 <= p.friction <= 1.0 and -2 <= p.slope_deg <= 2
        assert 0.95 <= p.motor_strength <= 1.05 and p.latency_steps in (0, 1) and 0 <= p.noise_level <= 0.5
        assert all(np.hypot(k.vx, k.vy) <= 0.15 + 1e-12 for k in p.kicks)
    full, same = draw(cfg, np.random.default_rng(2), 2000, 0.01), draw(cfg, np.random.default_rng(2), 2000, 0.01, 1.0)
    assert full == same


def test_the_trainer_ramps_the_world_and_resumes_on_the_same_worlds(tmp_path):
    """randomisation_ramp: the world scale logged per iteration rises linearly; a run resumed from a checkpoint
    ends bit-identical to the one trained straight through (the worlds follow the iteration)."""
    import csv

    from exocrutch.ppo import PPOConfig, load_policy, preset_path, train
    from exocrutch.ppo.trainer import world_scale

    small = dict(num_envs=2, num_steps=32, minibatch_size=64, update_epochs=1, checkpoint_every=2, keep_checkpoints=5,
                 tensorboard=False, progress_bar=False, randomisation_ramp=4,
                 env_kwargs={"preset": "tuned", "num_threads": 1, **{k: list(v) if isinstance(v, tuple) else v
                                                                      for k, v in WORLD.items()}})
    cfg = PPOConfig.from_yaml(preset_path("tuned"), total_iterations=4, **small)
    assert [world_scale(cfg, i) for i in (0, 1, 2, 4, 9)] == [0.0, 0.25, 0.5, 1.0, 1.0]
    straight = train(cfg, tmp_path / "a")
    rows = list(csv.DictReader(open(tmp_path / "a" / "progress.csv")))
    assert [float(r["world_scale"]) for r in rows] == [0.25, 0.5, 0.75, 1.0]
    train(PPOConfig.from_yaml(preset_path("tuned"), total_iterations=2, **small), tmp_path / "b")
    from exocrutch.ppo.cli import train_command

    resumed = train_command("tuned", None, 0, None, tmp_path / "b", ["total_iterations=4"], False)
    np.testing.assert_array_equal(load_policy(straight).params.numpy(), load_policy(resumed).params.numpy())


def test_action_rate_pays_for_the_change_of_the_action_the_motors_receive():
    """legged_gym's action-rate penalty: −Σ(a_t − a_t−1)², against a zero action after a reset; off (0) in every
    preset, so no committed result changes."""
    assert all(EnvConfig.from_preset(p).scales["action_rate"] == 0.0 for p in PRESETS)
    env = ExoCrutchEnv(preset="tuned", w_action_rate=2.0)
    env.reset(seed=0)
    a = np.full(env.action_space.shape, 0.3)
    rewards = []
    for action in (a, a, -a, 3 * a):  # 3a is clipped to 0.9 before it reaches the motors
        _, r, _, _, info = env.step(action)
        rewards.append(info["reward_action_rate"])
    n = a.size
    assert rewards == pytest.approx([-2.0 * n * 0.09, 0.0, -2.0 * n * 0.36, -2.0 * n * 1.44])
    env.reset(seed=1)
    _, _, _, _, info = env.step(a)
    assert info["reward_action_rate"] == pytest.approx(-2.0 * n * 0.09)  # the last episode's action forgotten
