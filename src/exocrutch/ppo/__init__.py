"""PPO trainer for exocrutch (Utku et al. §II-D, Tables II-III).

    from exocrutch.ppo import PPOConfig, train, load_policy, export_onnx
    cfg = PPOConfig.from_yaml(preset_path("paper"), seed=1)
    policy_path = train(cfg, "runs/paper-s1")
"""

from .config import CheckpointError, ConfigError, PPOConfig, parse_overrides
from .export import OnnxPolicy, export_onnx
from .learner import entropy_coef
from .policy import Policy, checkpoint_policy, load_policy
from .rollout import compute_gae
from .trainer import TIMING_COLUMNS, TrainingInterrupted, make_vec_env, train


def preset_path(name: str):
    """Path of the bundled preset ``src/exocrutch/configs/ppo_<name>.yaml``."""
    from pathlib import Path

    p = Path(__file__).resolve().parent.parent / "configs" / f"ppo_{name}.yaml"
    if not p.is_file():
        avail = sorted(q.stem[4:] for q in p.parent.glob("ppo_*.yaml"))
        raise ConfigError(f"unknown preset {name!r}; available: {', '.join(avail) or 'none'}")
    return p


__all__ = ["PPOConfig", "ConfigError", "CheckpointError", "train", "load_policy", "checkpoint_policy", "Policy", "export_onnx",
           "OnnxPolicy",
           "make_vec_env", "compute_gae", "entropy_coef", "parse_overrides", "preset_path", "TIMING_COLUMNS",
           "TrainingInterrupted"]
