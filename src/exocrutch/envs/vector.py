"""``ExoCrutchVectorEnv``: the batched simulator behind Gymnasium's vector-env interface, with autoreset."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from exocrutch import EPISODE_STEPS
from exocrutch.envs.config import EnvConfig
from exocrutch.envs.core import Sim
from exocrutch.envs.perturb import Randomiser


class ExoCrutchVectorEnv(VectorEnv):
    """N copies of ``ExoCrutch-v0`` in one process; physics of all copies in ``num_threads`` native threads.

    Given the same seeds and actions it produces exactly the trajectories of N single environments (env i is
    seeded with ``seed + i``, as in Gymnasium's vector envs). Episodes end as in the single env, plus the
    ``max_episode_steps`` time limit (truncation). ``autoreset_mode`` is ``"same_step"`` (default: the returned
    observation is already the next episode's; the last one is in ``info["final_obs"]``) or ``"next_step"``
    (Gymnasium's default: the step after a done step resets and returns reward 0).

    ``info`` holds every ``reward_<term>`` and raw quantity as an ``(N,)`` array (all envs valid), plus
    ``info["final_obs"]``/``info["_final_obs"]`` in same-step mode.
    """

    def __init__(self, num_envs: int = 1, preset: str = "paper", num_threads: int = 1,
                 max_episode_steps: int = EPISODE_STEPS, autoreset_mode: str | AutoresetMode = AutoresetMode.SAME_STEP,
                 render_mode: str | None = None, **kwargs):
        self.config = EnvConfig.from_preset(preset, **kwargs)
        self.sim = Sim(self.config, num_envs=num_envs, num_threads=num_threads)
        self.num_envs = num_envs
        if isinstance(autoreset_mode, str) and not isinstance(autoreset_mode, AutoresetMode):
            names = {"same_step": AutoresetMode.SAME_STEP, "next_step": AutoresetMode.NEXT_STEP,
                     "disabled": AutoresetMode.DISABLED}
            names.update({m.value: m for m in AutoresetMode})
            if autoreset_mode not in names:
                raise ValueError(f"autoreset_mode={autoreset_mode!r} is not one of 'same_step', 'next_step'")
            autoreset_mode = names[autoreset_mode]
        self.autoreset_mode = AutoresetMode(autoreset_mode)
        if self.autoreset_mode == AutoresetMode.DISABLED:
            raise ValueError("autoreset_mode='disabled' is not supported; use 'same_step' or 'next_step'")
        self.metadata = {"autoreset_mode": self.autoreset_mode, "render_modes": []}
        self.render_mode = render_mode
        if max_episode_steps < 1:
            raise ValueError(f"max_episode_steps={max_episode_steps} must be >= 1")
        self.max_episode_steps = int(max_episode_steps)
        # a varied world (rand_* ranges, kicks): each copy's drawn again at every reset of that copy
        self.randomiser = Randomiser(self.sim, self.max_episode_steps) if self.config.randomised else None
        self.single_action_space = spaces.Box(-1.0, 1.0, (self.sim.n_act,), np.float32)
        self.single_observation_space = spaces.Box(-np.inf, np.inf, (self.sim.obs_dim,), np.float64)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self._rngs = [np.random.default_rng() for _ in range(num_envs)]
        self._elapsed = np.zeros(num_envs, dtype=np.int64)
        self._needs_reset = np.zeros(num_envs, dtype=bool)

    def set_world_scale(self, scale: float) -> None:
        """A curriculum's share of the randomisation ranges for the worlds drawn at the next resets (0: nominal,
        1: the ranges as set; ``perturb.draw``). The trainer calls it per iteration (``randomisation_ramp``)."""
        if not 0.0 <= scale <= 1.0:
            raise ValueError(f"world scale {scale!r} must be in [0, 1]")
        if self.randomiser is not None:
            self.randomiser.scale = float(scale)

    def _reset_envs(self, which):
        for i in which:
            self.sim.reset_state(int(i), self._rngs[int(i)])
            if self.randomiser is not None:
                self.randomiser.reset(int(i), self._rngs[int(i)])
        self._elapsed[which] = 0

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        if seed is not None:
            seeds = [seed + i for i in range(self.num_envs)] if isinstance(seed, int) else list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"got {len(seeds)} seeds for {self.num_envs} envs")
            # the same bit generator a single gymnasium env makes from its seed
            from gymnasium.utils import seeding

            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        self._reset_envs(np.arange(self.num_envs))
        self._needs_reset[:] = False
        quantities = self.sim.quantities()
        return self._observation(), quantities

    def _observation(self) -> np.ndarray:
        obs = self.sim.observation()
        return obs if self.randomiser is None else self.randomiser.observe(obs)

    def step(self, actions):
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"actions have shape {a.shape}; expected {self.action_space.shape}")
        pending = np.flatnonzero(self._needs_reset)  # next-step mode: these envs only reset this step
        unstable = self.sim.step(a) if self.randomiser is None else self.randomiser.step(a)
        terms, quantities, healthy = self.sim.step_outcome(a)
        for v in terms.values():
            v[unstable] = 0.0
        reward = sum(terms.values())
        terminated = unstable | (self.config.terminate_when_unhealthy & ~healthy)
        self._elapsed += 1
        truncated = (self._elapsed >= self.max_episode_steps) & ~terminated
        info = {f"reward_{k}": v for k, v in terms.items()}
        info.update(quantities)
        info["unstable"] = unstable
        done = terminated | truncated
        if self.autoreset_mode == AutoresetMode.SAME_STEP:
            obs = self._observation()
            if done.any():
                # the info above already describes the final step; Gymnasium's vector envs also give it here
                info["final_info"] = dict(info)
                info["final_obs"] = obs.copy()
                info["_final_obs"] = done.copy()
                self._reset_envs(np.flatnonzero(done))
                obs = self._observation()
        else:
            if len(pending):
                self._reset_envs(pending)
                reward[pending] = 0.0
                terminated[pending] = truncated[pending] = False
                done[pending] = False
            obs = self._observation()
            self._needs_reset = done
        return obs, reward, terminated, truncated, info


def from_ppo_config(cfg) -> ExoCrutchVectorEnv:
    """The trainer's plug-in point (``vec_env_fn: exocrutch.envs.vector:from_ppo_config``): ``cfg.num_envs``
    copies with ``cfg.env_kwargs`` (which may hold ``num_threads``, ``preset`` and any ``EnvConfig`` field)."""
    kwargs = dict(cfg.env_kwargs)
    return ExoCrutchVectorEnv(num_envs=cfg.num_envs, **kwargs)
