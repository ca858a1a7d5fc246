"""Bad values given through the Python API, not the command line: gym.make's keywords, EnvConfig, ModelConfig,
SweepSpec. Each is one ValueError subclass naming the value and what is allowed, raised before anything runs."""

from __future__ import annotations

import gymnasium as gym
import pytest

import exocrutch  # noqa: F401  (registers ExoCrutch-v0)
from exocrutch.envs import EnvConfig, EnvConfigError
from exocrutch.model import CrutchConfig, ModelConfig, ModelError, PoseConfig
from exocrutch.ppo import ConfigError, PPOConfig
from exocrutch.study import SweepError, SweepSpec

NAN, INF = float("nan"), float("inf")


@pytest.mark.parametrize("kwargs, words", [
    ({"w_crutch_reaction_force": NAN}, "w_crutch_reaction_force=nan is not allowed: it must be a finite number"),
    ({"w_walk": INF}, "w_walk=inf is not allowed"),
    ({"desired_velocity": NAN}, "desired_velocity=nan is not allowed: it must be a finite number"),
    ({"c_walk": float("1e400")}, "c_walk=inf is not allowed"),
    ({"orientation_target": -INF}, "orientation_target=-inf"),
    ({"crutch_tip_lateral": NAN}, "crutch_tip_lateral=nan"),
    ({"healthy_z_range": (0.6, INF)}, "healthy_z_range=(0.6, inf) is not allowed: it must be a pair of finite"),
    ({"healthy_pitch_range": (NAN, 1.0)}, "healthy_pitch_range=(nan, 1.0)"),
    ({"frontal_plane": "no"}, "frontal_plane='no' is not allowed: it must be true or false"),
    ({"gait_clock": 1}, "gait_clock=1 is not allowed: it must be true or false"),
    ({"terminate_when_unhealthy": "false"}, "terminate_when_unhealthy='false'"),
    ({"desired_velocity": "fast"}, "desired_velocity='fast' is not allowed"),
])
def test_env_values_must_be_finite_and_of_their_type(kwargs, words):
    with pytest.raises(EnvConfigError, match=words.replace("(", r"\(").replace(")", r"\)")):
        EnvConfig.from_preset("paper", **kwargs)
    with pytest.raises(EnvConfigError):
        gym.make("ExoCrutch-v0", **kwargs)


def test_a_yaml_no_is_false_and_still_accepted():
    assert EnvConfig.from_preset("paper", gait_clock=False).gait_clock is False


@pytest.mark.parametrize("kwargs, words", [
    ({"frontal_plane": "no"}, "frontal_plane='no' is not allowed: it must be true or false"),
    ({"frontal_plane": 1}, "frontal_plane=1 is not allowed"),
    ({"timestep": NAN}, "timestep=nan is not allowed: it must be a finite number"),
    ({"impratio": INF}, "impratio=inf"),
    ({"arm_elbow_torque": "30"}, "arm_elbow_torque='30' is not allowed: it must be a number"),
    ({"crutch": CrutchConfig(mass=NAN)}, "crutch.mass=nan is not allowed"),
    ({"pose": PoseConfig(trunk_pitch=INF)}, "pose.trunk_pitch=inf is not allowed"),
])
def test_model_config_values_must_be_finite_and_booleans_booleans(kwargs, words):
    with pytest.raises(ModelError, match=words):
        ModelConfig(**kwargs)


@pytest.mark.parametrize("kwargs, words", [
    ({"learning_rate": NAN}, "learning_rate=nan: must be finite"),
    ({"gamma": INF}, "gamma=inf: must be finite"),
    ({"norm_obs": "no"}, "norm_obs='no': must be true or false"),
])
def test_ppo_config_values_must_be_finite_and_booleans_booleans(kwargs, words):
    with pytest.raises(ConfigError, match=words):
        PPOConfig(**kwargs)


@pytest.mark.parametrize("weights", [[NAN], [0.0, INF], [float("1e400")]])
def test_sweep_weights_must_be_finite(weights, tmp_path):
    with pytest.raises(SweepError, match="weights must be finite numbers >= 0"):
        SweepSpec(str(tmp_path / "s"), weights, [0])
    assert not (tmp_path / "s").exists()
