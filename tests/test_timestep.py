"""A finer simulation of the same body (``EnvConfig.physics_timestep``, ``--physics-timestep``): the control rate
stays the run's, the nominal model stays 2 ms, the physics still stands, and bad steps are one line and exit 2."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from exocrutch.cli import main
from exocrutch.envs import EnvConfig, EnvConfigError, ExoCrutchEnv
from exocrutch.envs.core import compiled_model
from exocrutch.model import spring_forces, total_mass
from exocrutch.study.evaluate import EvaluationError, physics_options

RUN = Path(__file__).resolve().parents[1] / "results" / "gait_frontal" / "runs" / "w40000-s0"


@pytest.mark.parametrize("bad, allowed", [(0.0, r"None or a time step in \(0, 0.01\] s"), (-0.001, "None or a time"),
                                          (0.02, "None or a time"), (float("nan"), "a finite number")])
def test_bad_physics_timestep_is_refused_in_one_line(bad, allowed):
    with pytest.raises(EnvConfigError, match=rf"physics_timestep={bad!r} is not allowed: it must be {allowed}"):
        EnvConfig.from_preset("tuned", physics_timestep=bad)


def _standing_loads(**kwargs) -> tuple[float, float, float]:
    """(env dt, MuJoCo timestep, the ten springs' load over the body weight) after 1 s of quiet standing."""
    env = ExoCrutchEnv(preset="tuned", **kwargs)
    env.reset(seed=0)
    for _ in range(100):
        assert not env.step(np.zeros(env.action_space.shape))[2], "the standing model fell"
    m, d = env.unwrapped.model, env.unwrapped.data
    load = float(spring_forces(m, d).sum()) / (total_mass(m) * -m.opt.gravity[2])
    out = env.dt, float(m.opt.timestep), load
    env.close()
    return out


def test_finer_step_keeps_the_control_rate_and_the_standing_loads():
    coarse = _standing_loads()
    fine = _standing_loads(physics_timestep=0.0005, frame_skip=20)
    assert coarse[:2] == pytest.approx((0.01, 0.002)) and fine[:2] == pytest.approx((0.01, 0.0005))
    # the springs carry the whole weight either way (they are the only contact)
    assert coarse[2] == pytest.approx(1.0, abs=0.03) and fine[2] == pytest.approx(1.0, abs=0.03)
    # the fine model is its own cached copy: the nominal one keeps 2 ms
    assert compiled_model(EnvConfig.from_preset("tuned")).opt.timestep == pytest.approx(0.002)


def test_physics_options_keep_the_runs_control_step(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    shutil.copy(RUN / "config.yaml", run / "config.yaml")
    assert physics_options(run, None) == {}
    assert physics_options(run, 0.001) == {"physics_timestep": 0.001, "frame_skip": 10}
    with pytest.raises(EvaluationError, match=r"physics timestep 0.003 s is not allowed: it must divide the run's "
                                              r"control step of 0.01 s"):
        physics_options(run, 0.003)


@pytest.mark.parametrize("command", ["evaluate", "users"])
def test_cli_bad_physics_timestep_is_one_line_and_exit_2(command, capsys, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(RUN, run)
    before = sorted(p.name for p in run.iterdir())
    args = [command, str(run), "--physics-timestep", "0.003"] + (["--out", str(tmp_path / "out")]
                                                                 if command == "users" else [])
    with pytest.raises(SystemExit) as e:
        main(args)
    err = capsys.readouterr().err
    assert e.value.code == 2 and err.count("\n") == 1 and "physics timestep 0.003 s is not allowed" in err, err
    assert sorted(p.name for p in run.iterdir()) == before and not (tmp_path / "out").exists()


def test_gait_command_training_simulates_at_1_ms_with_the_100_hz_control():
    from exocrutch.ppo import PPOConfig, preset_path

    kwargs = dict(PPOConfig.from_yaml(preset_path("gait_command")).env_kwargs)
    env = ExoCrutchEnv(**kwargs)
    assert env.dt == pytest.approx(0.01) and env.unwrapped.model.opt.timestep == pytest.approx(0.001)
    env.close()
    # the environment preset itself keeps the model's 2 ms (the runs of 20-21 Dec reproduce from their configs)
    assert compiled_model(EnvConfig.from_preset("gait_command")).opt.timestep == pytest.approx(0.002)


def test_gait_population_training_simulates_at_1_ms_with_the_100_hz_control():
    from exocrutch.ppo import PPOConfig, preset_path

    ppo = PPOConfig.from_yaml(preset_path("gait_population"))
    kwargs = dict(ppo.env_kwargs)
    assert ppo.total_iterations == 1000
    # the population's 15 models take minutes to build: the subject's body stands for them (same step and skip)
    kwargs.pop("num_threads")  # the simulator's, not the model's
    cfg = EnvConfig.from_preset(kwargs.pop("preset"), **{**kwargs, "population": None, "observe_user": False})
    model = compiled_model(cfg)
    assert model.opt.timestep == pytest.approx(0.001) and cfg.frame_skip * model.opt.timestep == pytest.approx(0.01)
    assert compiled_model(EnvConfig.from_preset("gait_population", population=None,
                                                observe_user=False)).opt.timestep == pytest.approx(0.002)
