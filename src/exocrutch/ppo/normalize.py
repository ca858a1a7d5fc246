"""Running statistics for observation normalisation and reward scaling (Baselines VecNormalize)."""

from __future__ import annotations

import math

import numpy as np


class RunningMeanStd:
    """Parallel-update running mean/variance (Chan et al.), float64, as in Baselines.

    Not Gymnasium's ``gymnasium.wrappers.utils.RunningMeanStd``: that one rounds the same formula in another
    order (``delta * n / N`` here ``delta * (n / N)``), which changes every run's bits from the first iteration
    (measured); switch when reference runs are regenerated anyway (a physics change).
    """

    def __init__(self, shape: tuple[int, ...] = (), epsilon: float = 1e-4):
        self.mean = np.zeros(shape, np.float64)
        self.var = np.ones(shape, np.float64)
        self.count = float(epsilon)

    def update(self, x: np.ndarray) -> None:
        x = np.asarray(x, np.float64)
        batch_count = x.shape[0]
        if batch_count == 1:  # fast path (one env): same formula with batch_var = 0
            batch_mean, batch_var = x[0], 0.0
        else:
            batch_mean = x.mean(axis=0)
            batch_var = x.var(axis=0)
        delta = batch_mean - self.mean
        tot = self.count + batch_count
        new_mean = self.mean + delta * (batch_count / tot)
        m2 = self.var * self.count + batch_var * batch_count + delta**2 * (self.count * batch_count / tot)
        self.mean, self.var, self.count = new_mean, m2 / tot, tot

    def state_dict(self) -> dict:
        return {"mean": self.mean.copy(), "var": self.var.copy(), "count": self.count}

    def load_state_dict(self, d: dict) -> None:
        self.mean = np.array(d["mean"], np.float64)
        self.var = np.array(d["var"], np.float64)
        self.count = float(d["count"])


class ObsNormalizer:
    """obs -> clip((obs - mean) / sqrt(var + eps), -clip, clip); identity when disabled."""

    EPS = 1e-8

    def __init__(self, shape: tuple[int, ...], enabled: bool = True, clip: float = 10.0):
        self.rms = RunningMeanStd(shape)
        self.enabled = enabled
        self.clip = float(clip)
        self._refresh()

    def _refresh(self) -> None:
        self._inv_std = 1.0 / np.sqrt(self.rms.var + self.EPS)

    def update(self, obs: np.ndarray) -> None:
        self.rms.update(obs)
        self._refresh()

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, np.float64)
        if not self.enabled:
            return obs.astype(np.float32)
        out = (obs - self.rms.mean) * self._inv_std
        np.minimum(out, self.clip, out=out)
        np.maximum(out, -self.clip, out=out)
        return out.astype(np.float32)

    def state_dict(self) -> dict:
        return {"enabled": self.enabled, "clip": self.clip, "eps": self.EPS, **self.rms.state_dict()}

    def load_state_dict(self, d: dict) -> None:
        self.enabled = bool(d["enabled"])
        self.clip = float(d["clip"])
        self.rms.load_state_dict(d)
        self._refresh()


class RewardScaler:
    """Scale rewards by the running std of the discounted return (no mean subtraction).

    ``ret`` is the per-env discounted return accumulator, reset when an episode ends.
    """

    EPS = 1e-8

    def __init__(self, num_envs: int, gamma: float, enabled: bool = True, clip: float = 10.0):
        self.rms = RunningMeanStd((1,))
        self.ret = np.zeros(num_envs, np.float64)
        self.gamma = float(gamma)
        self.enabled = enabled
        self.clip = float(clip)

    def __call__(self, reward: np.ndarray, done: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
        reward = np.asarray(reward, np.float64)
        if not self.enabled:
            return reward
        if valid is None or valid.all():
            self.ret = self.ret * self.gamma + reward
            self.rms.update(self.ret[:, None])
        else:
            self.ret = np.where(valid, self.ret * self.gamma + reward, self.ret)
            if valid.any():
                self.rms.update(self.ret[valid][:, None])
        scaled = reward / math.sqrt(float(self.rms.var[0]) + self.EPS)
        np.minimum(scaled, self.clip, out=scaled)
        np.maximum(scaled, -self.clip, out=scaled)
        self.ret[done] = 0.0
        return scaled

    def reset(self) -> None:
        self.ret[:] = 0.0

    def state_dict(self) -> dict:
        return {"ret": self.ret.copy(), **self.rms.state_dict()}

    def load_state_dict(self, d: dict) -> None:
        self.ret = np.array(d["ret"], np.float64)
        self.rms.load_state_dict(d)
