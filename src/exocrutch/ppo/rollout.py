"""The env side of a PPO iteration: collect ``num_steps`` steps of every env with the current policy, with the
episode statistics, then the GAE targets (paper §II-D, Table II: lambda)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np

SAME_STEP = gym.vector.AutoresetMode.SAME_STEP
NEXT_STEP = gym.vector.AutoresetMode.NEXT_STEP


def compute_gae(rewards: np.ndarray, values: np.ndarray, dones: np.ndarray, boot_values: np.ndarray,
                last_values: np.ndarray, gamma: float, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """Generalised advantage estimation over a (T, N) rollout.

    ``dones[t]`` marks that the episode ended at step t (terminated or truncated); the next value
    is then ``boot_values[t]`` -- 0 for a termination, V(final_obs) for a time-limit truncation --
    and the GAE recursion is cut.  Otherwise the next value is ``values[t+1]`` (``last_values``
    after the last step).  Returns (advantages, returns = advantages + values).
    """
    T = rewards.shape[0]
    adv = np.zeros(rewards.shape, np.float64)
    last = np.zeros(rewards.shape[1:], np.float64)
    for t in range(T - 1, -1, -1):
        next_v = last_values if t == T - 1 else values[t + 1]
        next_v = np.where(dones[t], boot_values[t], next_v)
        delta = rewards[t] + gamma * next_v - values[t]
        last = delta + gamma * lam * (1.0 - dones[t]) * last
        adv[t] = last
    return adv, adv + values


@dataclass
class Rollout:
    """One iteration's transitions, (T, N) arrays of T steps of N envs, and their GAE targets."""

    inputs: np.ndarray  # T x N x D policy inputs (normalised, preprocessed observations), float32
    actions: np.ndarray  # T x N x A sampled actions (unclipped), float32
    logp: np.ndarray  # their log-probabilities, float32
    values: np.ndarray  # V(s_t), float32
    rewards: np.ndarray  # scaled rewards, float64
    dones: np.ndarray  # the episode ended at t, or t was a reset step: the GAE recursion is cut
    boot_values: np.ndarray  # V(final observation) at a time-limit truncation, 0 otherwise
    valid: np.ndarray  # a training sample (False: the reset step of a next-step autoreset)
    advantages: np.ndarray | None = None  # float64, set by RolloutCollector.collect
    returns: np.ndarray | None = None
    episodes: dict = field(default_factory=dict)  # progress.csv columns of the episodes that ended
    sim_s: float = 0.0  # seconds in envs.step
    policy_s: float = 0.0  # seconds choosing actions

    @classmethod
    def empty(cls, T: int, N: int, D: int, A: int) -> "Rollout":
        f32 = np.float32
        return cls(np.zeros((T, N, D), f32), np.zeros((T, N, A), f32), np.zeros((T, N), f32), np.zeros((T, N), f32),
                   np.zeros((T, N), np.float64), np.zeros((T, N), bool), np.zeros((T, N), f32),
                   np.zeros((T, N), bool))

    @property
    def num_samples(self) -> int:
        return int(self.valid.sum())


class EpisodeSums:
    """Per-env sums of the running episodes -- return, length, every ``info["reward_*"]`` term and the
    ``log_episode_means`` keys -- and the episodes that ended during the current rollout.

    ``keys`` (the term columns, in the order first seen) is part of a checkpoint: progress.csv keeps its columns.
    """

    def __init__(self, num_envs: int, mean_keys: list[str], keys: list[str]):
        self.mean_keys = set(mean_keys)  # logged as per-episode means; reward_* as per-episode sums
        self.keys = list(keys)
        self.ret, self.length = np.zeros(num_envs), np.zeros(num_envs, np.int64)
        self.sums = {k: np.zeros(num_envs) for k in self.keys}
        self.start_rollout()

    def start_rollout(self) -> None:
        self.finished_ret: list[float] = []
        self.finished_len: list[int] = []
        self.finished: dict[str, list[float]] = {k: [] for k in self.keys}

    def zero(self) -> None:
        self.ret[:], self.length[:] = 0.0, 0
        for k in self.keys:
            self.sums[k][:] = 0.0

    def add(self, reward: np.ndarray, valid: np.ndarray) -> None:
        self.ret[valid] += reward[valid]
        self.length[valid] += 1

    def add_info(self, info: dict, rows: np.ndarray) -> None:
        for k in [k for k in info if k[:7] == "reward_" or k in self.mean_keys]:
            mask = info.get("_" + k)
            if k not in self.sums:
                self.sums[k] = np.zeros(len(rows))
                self.keys.append(k)
            np.add(self.sums[k], info[k], out=self.sums[k], where=rows if mask is None else rows & mask)

    def end(self, done: np.ndarray) -> None:
        for i in np.flatnonzero(done):
            self.finished_ret.append(float(self.ret[i]))
            self.finished_len.append(int(self.length[i]))
            for k in self.keys:
                v = float(self.sums[k][i])
                self.finished.setdefault(k, []).append(v / self.length[i] if k in self.mean_keys else v)
        self.ret[done], self.length[done] = 0.0, 0
        for k in self.keys:
            self.sums[k][done] = 0.0

    def summary(self) -> dict[str, float]:
        """progress.csv's episode columns: count, mean return and length, mean of every term (nan: none ended)."""
        def mean(v: list) -> float:
            return float(np.mean(v)) if v else float("nan")

        row = {"episodes": len(self.finished_ret), "ep_return_mean": mean(self.finished_ret),
               "ep_length_mean": mean(self.finished_len)}
        row.update({k: mean(self.finished.get(k, [])) for k in self.keys})
        return row


class RolloutCollector:
    """The vector env, its autoreset mode, the observation to act on next and the running episodes.

    With NEXT_STEP autoreset (Gymnasium's default) the step after an episode's end only resets that env; it is
    not a training sample (``valid`` False).  With SAME_STEP the final observation is in ``info["final_obs"]``
    and the final step's terms in ``info["final_info"]``.
    """

    def __init__(self, envs: gym.vector.VectorEnv, autoreset: gym.vector.AutoresetMode, num_steps: int,
                 mean_keys: list[str], episode_keys: list[str]):
        self.envs, self.autoreset, self.num_steps = envs, autoreset, num_steps
        space = envs.single_action_space
        self.action_low = np.asarray(space.low, np.float32)
        self.action_high = np.asarray(space.high, np.float32)
        self.episodes = EpisodeSums(envs.num_envs, mean_keys, episode_keys)
        self._no_pending = np.zeros(envs.num_envs, bool)
        self.next_obs, self.pending = None, self._no_pending

    def reset(self, seed: int) -> None:
        """Reset every env with ``seed`` (seed + i for env i); the running episodes are dropped."""
        obs, _ = self.envs.reset(seed=seed)
        self.next_obs, self.pending = np.asarray(obs), self._no_pending
        self.episodes.zero()

    def collect(self, learner, gamma: float, gae_lambda: float) -> Rollout:
        """``num_steps`` steps of every env with ``learner``'s policy, then the GAE targets."""
        N, T = self.envs.num_envs, self.num_steps
        rollout = Rollout.empty(T, N, learner.spec.obs_dim, learner.spec.act_dim)
        self.episodes.start_rollout()
        for t in range(T):
            t0 = time.perf_counter()
            valid = ~self.pending
            rollout.inputs[t], rollout.actions[t], rollout.logp[t], rollout.values[t] = learner.act(
                np.asarray(self.next_obs, np.float64), valid)
            t1 = time.perf_counter()
            reward, term, done, info = self._env_step(rollout.actions[t], valid)
            rollout.policy_s += t1 - t0
            rollout.sim_s += time.perf_counter() - t1
            truncated = done & ~term  # bootstrap with V(final observation); a termination's next value is 0
            if truncated.any():
                rollout.boot_values[t][truncated] = learner.value(self._final_obs(info, truncated))
            rollout.rewards[t] = learner.reward_scaler(reward, done, valid)
            rollout.dones[t] = done | ~valid  # invalid (reset) steps are cut out of the GAE recursion
            rollout.valid[t] = valid
        last_values = learner.value(self.next_obs)
        rollout.advantages, rollout.returns = compute_gae(
            rollout.rewards, rollout.values.astype(np.float64), rollout.dones, rollout.boot_values.astype(np.float64),
            last_values.astype(np.float64), gamma, gae_lambda)
        rollout.episodes = self.episodes.summary()
        return rollout

    def _env_step(self, actions: np.ndarray, valid: np.ndarray):
        """One step of every env with ``actions`` (clipped to the action space), the running episodes and the
        next observation updated; returns (raw reward, terminated, done, info)."""
        next_obs, reward, term, trunc, info = self.envs.step(np.clip(actions, self.action_low, self.action_high))
        self.next_obs = np.asarray(next_obs)
        reward = np.asarray(reward, np.float64)
        term, trunc = np.asarray(term, bool), np.asarray(trunc, bool)
        done = (term | trunc) & valid
        self._count_episodes(reward, valid, done, info)
        self.pending = done if self.autoreset == NEXT_STEP else self._no_pending
        return reward, term, done, info

    def replay(self, actions: np.ndarray) -> None:
        """Step the envs through one iteration's recorded actions (T x N x A) as :meth:`collect` did, without a
        policy. After the same deterministic reset this rebuilds the envs' state and the running episodes exactly:
        a Ctrl-C's resume point (trainer.py) needs no env state in its file."""
        self.episodes.start_rollout()
        for a in actions:
            self._env_step(a, ~self.pending)

    def _final_obs(self, info: dict, which: np.ndarray) -> np.ndarray:
        if self.autoreset == SAME_STEP:
            return np.stack([np.asarray(info["final_obs"][i], np.float64) for i in np.flatnonzero(which)])
        return self.next_obs[which]

    def _count_episodes(self, reward: np.ndarray, valid: np.ndarray, done: np.ndarray, info: dict) -> None:
        """Episode statistics in raw (unscaled) rewards."""
        episodes = self.episodes
        episodes.add(reward, valid)
        if self.autoreset == SAME_STEP:
            episodes.add_info(info, valid & ~done)
            if done.any() and "final_info" in info:
                episodes.add_info(info["final_info"], done)
        else:
            episodes.add_info(info, valid)
        if done.any():
            episodes.end(done)
