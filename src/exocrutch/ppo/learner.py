"""The PPO learner: what a checkpoint holds -- weights, Adam, normalisers, RNGs -- and the two things PPO does
with it: act during rollouts, and update on a rollout (paper §II-D, Tables II-III)."""

from __future__ import annotations

import random
from typing import Any, Callable

import numpy as np
import torch

from .config import PPOConfig
from .fastupdate import Samples, compiled_update
from .networks import (LossCoefs, NetSpec, clip_grad_norm_, init_params, np_forward, np_gaussian_logp,
                       ppo_loss_autograd, preprocess_np, views)
from .normalize import ObsNormalizer, RewardScaler
from .policy import Policy
from .rollout import Rollout

#: the loss statistics of an update, in progress.csv's order
LOSS_STATS = ("policy_loss", "value_loss", "entropy", "approx_kl", "clip_frac")


#: c2 below this is taken as 0. Its gradient can no longer move a float32 weight (Adam's step would be ~1e-17 of
#: it), and near 1e-30 (the paper's decay reaches it at iteration ~6000) the entropy gradient of clipped samples
#: goes subnormal in the float32 backward pass, which made each update 5x slower on the CPU (docs/paper.md).
ENT_COEF_FLOOR = 1e-20


def entropy_coef(cfg: PPOConfig, iterations_done: int) -> float:
    """Table II: c2 starts at ent_coef and is multiplied by ent_coef_decay after every iteration (0 once it is
    below ``ENT_COEF_FLOOR``)."""
    c2 = cfg.ent_coef * cfg.ent_coef_decay**iterations_done
    return c2 if c2 >= ENT_COEF_FLOOR else 0.0


def learning_rate(cfg: PPOConfig, iterations_done: int) -> float:
    if not cfg.anneal_lr:
        return cfg.learning_rate
    return cfg.learning_rate * (1.0 - iterations_done / max(cfg.total_iterations, 1))


def explained_variance(y_pred: np.ndarray, y: np.ndarray) -> float:
    var_y = np.var(y)
    return float("nan") if var_y == 0 else float(1.0 - np.var(y - y_pred) / var_y)


def autograd_gradient(params: torch.Tensor, batch: dict[str, torch.Tensor], coefs: LossCoefs,
                      spec: NetSpec) -> tuple[torch.Tensor, torch.Tensor]:
    """(flat gradient of the PPO loss, stats [pg, v, entropy, kl, clipfrac]) by autograd: the reference path."""
    leaf = params.detach().requires_grad_(True)
    loss, stats = ppo_loss_autograd(views(leaf, spec), batch, coefs, spec)
    (grad,) = torch.autograd.grad(loss, leaf)
    return grad, stats


class Learner:
    """Actor and critic in one flat parameter vector (:mod:`exocrutch.ppo.networks`), its Adam optimizer, the
    observation normaliser and reward scaler, and the RNG that draws action noise and minibatch order."""

    def __init__(self, cfg: PPOConfig, spec: NetSpec, num_envs: int):
        self.cfg, self.spec = cfg, spec
        self.params = torch.nn.Parameter(init_params(spec, cfg.init_std, torch.Generator().manual_seed(cfg.seed)))
        self.np_params = {k: v.numpy() for k, v in views(self.params.data, spec).items()}  # zero-copy, for acting
        self.optimizer = torch.optim.Adam([self.params], lr=cfg.learning_rate, eps=cfg.adam_eps, fused=True)
        self.obs_norm = ObsNormalizer((spec.obs_dim,), cfg.norm_obs, cfg.clip_obs)
        self.reward_scaler = RewardScaler(num_envs, cfg.gamma, cfg.norm_reward, cfg.clip_reward)
        self.rng = np.random.default_rng(np.random.SeedSequence(cfg.seed))  # action noise + minibatch order
        # the global RNGs too: an env or callback that draws from them resumes exactly as well
        random.seed(cfg.seed)
        np.random.seed(cfg.seed % 2**32)
        torch.manual_seed(cfg.seed)
        self.coefs = LossCoefs(cfg.clip_coef, cfg.ent_coef, cfg.vf_coef, cfg.norm_adv, cfg.clip_vloss,
                               cfg.vf_clip_coef)

    # ------------------------------------------------------------------------------------ acting
    def act(self, raw_obs: np.ndarray, valid: np.ndarray):
        """Sample actions for a batch of raw observations; the valid ones update the observation statistics.

        Returns (policy inputs, actions, their log-probabilities, values)."""
        if self.cfg.norm_obs and valid.any():
            self.obs_norm.update(raw_obs if valid.all() else raw_obs[valid])
        inputs = preprocess_np(self.obs_norm(raw_obs), self.spec)
        mu, std, values = np_forward(self.np_params, inputs, self.spec)
        actions = mu + std * self.rng.standard_normal(mu.shape, dtype=np.float32)
        return inputs, actions, np_gaussian_logp(actions, mu, std), values

    def value(self, raw_obs: np.ndarray) -> np.ndarray:
        return np_forward(self.np_params, preprocess_np(self.obs_norm(raw_obs), self.spec), self.spec)[2]

    def policy(self, action_low: np.ndarray, action_high: np.ndarray, meta: dict) -> Policy:
        return Policy(self.spec, self.params.data, self.obs_norm.state_dict(), action_low, action_high, meta)

    def freeze_acting(self) -> None:
        """Act with a copy of the current weights until the next call (``async_update``: the update then changes
        the weights while the next rollout is collected)."""
        self.np_params = {k: v.numpy().copy() for k, v in views(self.params.data, self.spec).items()}

    # ------------------------------------------------------------------------------------ update
    def update_job(self, rollout: Rollout, iterations_done: int) -> Callable[[], dict[str, float]]:
        """The update: ``update_epochs`` passes of minibatch clipped-PPO steps over the rollout's valid samples
        (Table II: K epochs, minibatch L), in two halves.  This call does what draws from the RNG or sets the
        schedule (learning rate, entropy coefficient, minibatch order); the returned function runs the steps and
        returns progress.csv's loss columns, possibly in another thread (it touches only the weights, Adam and
        the samples, never the RNG or the normalisers, so acting may go on meanwhile)."""
        cfg = self.cfg
        lr = learning_rate(cfg, iterations_done)
        self.optimizer.param_groups[0]["lr"] = lr
        self.coefs.ent_coef = entropy_coef(cfg, iterations_done)
        idx = np.flatnonzero(rollout.valid.reshape(-1))
        samples = Samples(rollout.inputs.reshape(-1, self.spec.obs_dim)[idx],
                          rollout.actions.reshape(-1, self.spec.act_dim)[idx], rollout.logp.reshape(-1)[idx],
                          rollout.advantages.reshape(-1)[idx].astype(np.float32),
                          rollout.returns.reshape(-1)[idx].astype(np.float32), rollout.values.reshape(-1)[idx])
        perms = np.stack([self.rng.permutation(len(idx)) for _ in range(cfg.update_epochs)])
        ent_coef = self.coefs.ent_coef

        def run() -> dict[str, float]:
            if cfg.update_impl == "fused":  # all epochs x minibatches in one numba call (same maths, same RNG draws)
                stats_sum, n_mb = compiled_update(self.optimizer, samples, perms, cfg.minibatch_size, self.coefs,
                                                  self.spec, cfg.max_grad_norm, cfg.update_threads)
            else:
                stats_sum, n_mb = self._autograd_update(samples, perms)
            row = dict(zip(LOSS_STATS, (stats_sum / max(n_mb, 1)).tolist()))
            row["ent_coef"] = ent_coef
            row["learning_rate"] = lr
            row["explained_variance"] = explained_variance(rollout.values.reshape(-1)[idx],
                                                           rollout.returns.reshape(-1)[idx])
            return row
        return run

    def _autograd_update(self, samples: Samples, perms: np.ndarray) -> tuple[np.ndarray, int]:
        """The reference: autograd gradient, global-norm clip, torch's fused Adam, minibatch by minibatch."""
        data = {k: torch.from_numpy(x) for k, x in samples._asdict().items()}
        stats_sum, n_mb, size = np.zeros(5, np.float64), 0, self.cfg.minibatch_size
        for perm in perms:
            shuffled = {k: x.index_select(0, torch.from_numpy(perm)) for k, x in data.items()}
            for start in range(0, len(perm), size):
                batch = {k: x[start:start + size] for k, x in shuffled.items()}
                self.params.grad, stats = autograd_gradient(self.params, batch, self.coefs, self.spec)
                stats_sum += stats.numpy()
                clip_grad_norm_(self.params.grad, self.cfg.max_grad_norm)
                self.optimizer.step()
                n_mb += 1
        return stats_sum, n_mb

    # ------------------------------------------------------------------------------------ checkpoint
    def state_dict(self) -> dict[str, Any]:
        """Tensors and plain data only (:func:`exocrutch.ppo.files.save_tree`); restores bit-exactly."""
        return pack_state(self.params.detach().clone(), self.optimizer.state_dict(), self.obs_norm.state_dict(),
                          self.reward_scaler.state_dict(),
                          {"trainer": self.rng.bit_generator.state, "numpy": np.random.get_state(),
                           "torch": torch.get_rng_state(), "python": random.getstate()})

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Inverse of :meth:`state_dict` (arrays may be numpy); KeyError/ValueError/RuntimeError if malformed."""
        params = torch.from_numpy(np.asarray(state["params"]))
        if params.shape != self.params.shape:
            raise ValueError(f"{params.numel()} parameters, the network has {self.params.numel()}")
        self.params.data.copy_(params)
        adam = state["adam"]
        hyper = {**adam["hyper"], "betas": tuple(adam["hyper"]["betas"]), "params": [0]}
        adam_state = {0: {k: torch.from_numpy(np.asarray(v)) for k, v in adam["state"].items()}} if adam["state"] \
            else {}
        self.optimizer.load_state_dict({"state": adam_state, "param_groups": [hyper]})
        self.obs_norm.load_state_dict(state["obs_norm"])
        self.reward_scaler.load_state_dict(state["reward_scaler"])
        rng = state["rng"]
        self.rng.bit_generator.state = rng["trainer"]
        np_rng = rng["numpy"]
        np.random.set_state(("MT19937", np.asarray(np_rng["key"], np.uint32), np_rng["pos"], np_rng["has_gauss"],
                             np_rng["cached_gaussian"]))
        torch.set_rng_state(torch.from_numpy(np.asarray(rng["torch"], np.uint8)))
        py_rng = rng["python"]
        random.setstate((py_rng["version"], tuple(int(x) for x in py_rng["state"]), py_rng["gauss_next"]))


def pack_state(params: torch.Tensor, optimizer: dict, obs_norm: dict, reward_scaler: dict, rng: dict) -> dict:
    """A learner's checkpoint entry from torch's, numpy's and random's own state objects (``optimizer`` as
    ``Adam.state_dict()``; ``rng``: trainer bit-generator state, ``np.random.get_state()``,
    ``torch.get_rng_state()``, ``random.getstate()``), as plain data and arrays: dict keys are strings, tuples
    become named fields.  The inverse is :meth:`Learner.load_state_dict`; legacy.py converts old files with it."""
    np_key, np_pos, np_has_gauss, np_gauss = rng["numpy"][1:]
    py_version, py_state, py_gauss = rng["python"]
    return {
        "params": params,
        "adam": {"state": dict(optimizer["state"].get(0, {})),
                 "hyper": {k: v for k, v in optimizer["param_groups"][0].items() if k != "params"}},
        "obs_norm": obs_norm, "reward_scaler": reward_scaler,
        "rng": {"trainer": rng["trainer"],
                "numpy": {"key": np.asarray(np_key), "pos": int(np_pos), "has_gauss": int(np_has_gauss),
                          "cached_gaussian": float(np_gauss)},
                "torch": rng["torch"],
                "python": {"version": int(py_version), "state": np.asarray(py_state, np.uint32),
                           "gauss_next": py_gauss}},
    }
