"""Saved policy file (policy.pt): network weights + observation-normalisation statistics + action bounds.

The file is tensors and JSON only (:mod:`exocrutch.ppo.files`): loading one runs no code from it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from .config import CheckpointError
from .files import CHECKPOINT_FORMAT, POLICY_FORMAT, load_tree, save_tree
from .networks import NetSpec, np_forward, preprocess_np, views
from .normalize import ObsNormalizer

POLICY_FILE = "policy.pt"  # in a run folder (the name predates the format; the content is safetensors)


class Policy:
    """Inference wrapper: ``act(obs)`` normalises ``obs`` with the saved statistics, runs the actor and
    returns the action clipped to the action-space bounds (what the env received in training)."""

    def __init__(self, spec: NetSpec, params: torch.Tensor | np.ndarray, obs_norm: dict, action_low: np.ndarray,
                 action_high: np.ndarray, meta: dict | None = None):
        self.spec = spec
        self.params = torch.as_tensor(params).detach().to(torch.float32).clone().contiguous()
        self._np = {k: v.numpy() for k, v in views(self.params, spec).items()}
        self.normalizer = ObsNormalizer((spec.obs_dim,))
        self.normalizer.load_state_dict(obs_norm)
        self.action_low = np.asarray(action_low, np.float32)
        self.action_high = np.asarray(action_high, np.float32)
        self.meta = meta or {}
        self._rng = np.random.default_rng(0)

    def seed(self, seed: int) -> None:
        self._rng = np.random.default_rng(seed)

    def distribution(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Unclipped Gaussian mean and std for a batch (N x obs_dim) of raw observations."""
        u = preprocess_np(self.normalizer(np.atleast_2d(obs)), self.spec)
        mu, std, _ = np_forward(self._np, u, self.spec, critic=False)
        return mu, std

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        obs = np.asarray(obs)
        if obs.shape[-1] != self.spec.obs_dim or obs.ndim not in (1, 2):
            raise ValueError(f"obs must have shape ({self.spec.obs_dim},) or (N, {self.spec.obs_dim}), "
                             f"got {obs.shape}")
        mu, std = self.distribution(obs)
        a = mu if deterministic else mu + std * self._rng.standard_normal(mu.shape, dtype=np.float32)
        a = np.clip(a, self.action_low, self.action_high)
        return a[0] if obs.ndim == 1 else a

    def value(self, obs: np.ndarray) -> np.ndarray:
        u = preprocess_np(self.normalizer(np.atleast_2d(obs)), self.spec)
        return np_forward(self._np, u, self.spec)[2]

    # ---------------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {"net_spec": self.spec.to_dict(), "params": self.params.clone(),
                "obs_norm": self.normalizer.state_dict(), "action_low": self.action_low.copy(),
                "action_high": self.action_high.copy(), "meta": dict(self.meta)}

    def save(self, path: str | Path) -> Path:
        return save_tree(path, POLICY_FORMAT, self.to_dict())


def _policy_from_tree(path: Path, d: dict, entries) -> Policy:
    """A Policy from a loaded file ``d``: ``entries(d)`` -> (params, obs_norm, action_low, action_high, meta);
    a missing or malformed entry is a one-line CheckpointError naming ``path``."""
    try:
        spec = NetSpec.from_dict(d["net_spec"])
        params, obs_norm, low, high, meta = entries(d)
        params = np.asarray(params)
        if params.shape != (spec.num_params,):
            raise CheckpointError(f"{path}: parameter shape {params.shape} does not match its network spec "
                                  f"({spec.num_params},)")
        return Policy(spec, params, obs_norm, low, high, meta)
    except CheckpointError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError) as e:
        raise CheckpointError(f"{path} is missing or has a malformed entry ({type(e).__name__}: {e})") from None


def load_policy(path: str | Path) -> Policy:
    """Load ``policy.pt`` (or a run folder containing one); a one-line CheckpointError if it cannot be."""
    path = Path(path)
    if path.is_dir():
        path = path / POLICY_FILE
    return _policy_from_tree(path, load_tree(path, POLICY_FORMAT), lambda d: (
        d["params"], d["obs_norm"], d["action_low"], d["action_high"], d.get("meta")))


def checkpoint_policy(path: str | Path, action_low: np.ndarray, action_high: np.ndarray) -> Policy:
    """The policy of a training checkpoint (``checkpoints/ckpt_*.pt``): what ``policy.pt`` would hold had
    training stopped there. The checkpoint does not store the action bounds: pass the env's action space's."""
    path = Path(path)
    return _policy_from_tree(path, load_tree(path, CHECKPOINT_FORMAT), lambda d: (
        d["learner"]["params"], d["learner"]["obs_norm"], action_low, action_high,
        {"env_id": d["config"].get("env_id"), "iteration": int(d["iteration"]), "env_steps": int(d["env_steps"]),
         "config": d["config"]}))
