"""Typed, validated PPO configuration (paper Tables II-III + documented Baselines defaults).

Every hyper-parameter of the trainer is a field of :class:`PPOConfig`.  Values the
paper states carry a ``# paper`` comment; the others follow OpenAI Baselines' PPO2
MuJoCo defaults (the implementation the paper says it follows) and are marked
``# unstated``.  See docs/ppo.md for the mapping table.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml


UPDATE_IMPLS = ("fused", "autograd")
#: ``update_impl`` that picks the one that fits the network: fused for one hidden layer, autograd for more
AUTO_UPDATE = "auto"
UPDATE_THREADS = (1, 2)
#: tie-breaks of `exocrutch select` among the checkpoints passing the most validation episodes (study/selection.RULES)
SELECTION_RULES = ("latest", "steadiest")
#: the env_kwargs key of the batched simulator's thread count (``ExoCrutchVectorEnv(num_threads=...)``)
SIM_THREADS_KEY = "num_threads"
#: the vector-env builders a config read from a file may name without --trust-config (issue: opening a colleague's
#: run folder must not import their code)
TRUSTED_VEC_ENV_FNS = ("exocrutch.envs.vector:from_ppo_config",)


class ConfigError(ValueError):
    """Invalid or incompatible PPO configuration (one-line message)."""


class CheckpointError(ValueError):
    """Missing, corrupt or mismatched checkpoint / policy file (one-line message)."""


@dataclass
class PPOConfig:
    # --- environment -------------------------------------------------------------------
    env_id: str = "ExoCrutch-v0"
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    num_envs: int = 1
    # "package.module:function" returning a gymnasium.vector.VectorEnv given the config;
    # None -> exocrutch.ppo.trainer.make_vec_env (gymnasium.make_vec, sync).
    vec_env_fn: str | None = None
    seed: int = 0

    # --- schedule ----------------------------------------------------------------------
    total_iterations: int = 8000  # paper: 8000 iterations (1 iteration = rollout + update)
    num_steps: int = 2048  # unstated: steps per env per iteration (Baselines nsteps=2048)

    # --- PPO, Table II -----------------------------------------------------------------
    clip_coef: float = 0.2  # paper: epsilon
    update_epochs: int = 10  # paper: K_epochs
    minibatch_size: int = 64  # paper: L_a = L_c = 64 (actor and critic minibatch size)
    ent_coef: float = 1e-3  # paper: entropy coefficient c2 (initial)
    ent_coef_decay: float = 0.99  # paper: c2 <- c2 * decay after every iteration
    gae_lambda: float = 0.95  # paper: lambda

    # --- PPO, unstated (OpenAI Baselines ppo2 mujoco defaults) -------------------------
    gamma: float = 0.99
    learning_rate: float = 3e-4
    anneal_lr: bool = False  # linear decay to 0 over total_iterations
    adam_eps: float = 1e-5
    vf_coef: float = 0.5  # c1; value loss is 0.5*(V - V_targ)^2 as in Baselines
    clip_vloss: bool = False
    vf_clip_coef: float = 0.2
    max_grad_norm: float = 0.5  # global norm over actor+critic gradients; 0 disables
    norm_adv: bool = True  # per-minibatch advantage normalisation
    norm_obs: bool = True  # running mean/std observation normalisation
    clip_obs: float = 10.0
    norm_reward: bool = True  # divide rewards by running std of the discounted return
    clip_reward: float = 10.0

    # --- networks, Table III -----------------------------------------------------------
    hidden_sizes: list[int] = field(default_factory=lambda: [200])  # paper: 1 x 200
    input_activation: str = "tanh"  # paper: "input layer activation tanh" ("tanh"|"none")
    min_std: float = 1e-3  # std = softplus(linear(h)) + min_std  (paper: softplus output)
    init_std: float = 1.0  # initial std (sets the std-head bias)

    # --- implementation / bookkeeping ----------------------------------------------------
    # "fused": the whole K-epoch update as one numba-compiled call with a hand-written backward
    # (ppo/fastupdate.py; one hidden layer, Table III).  "autograd": torch autograd, the reference (any depth).
    # "auto" (the default) picks fused for one hidden layer, autograd for more (CleanRL's [64, 64] just works)
    update_impl: str = AUTO_UPDATE
    torch_threads: int = 1
    # threads of the fused update: 2 computes the actor's and the critic's gradient and Adam step side by side
    # (bit-identical to 1; docs/throughput.md)
    update_threads: int = 1
    # True (APPO / Sample Factory style, never a preset's default): the update of iteration k runs in a background
    # thread while iteration k+1's rollout is collected with the policy from before that update (one iteration of
    # policy lag; the stored log-probabilities are the lagged policy's, so the PPO ratio corrects for it).
    # Checkpoint iterations and the last one run synchronously, so resume stays exact.  docs/throughput.md
    async_update: bool = False
    checkpoint_every: int = 100  # iterations; 0 disables checkpoints (and resume)
    keep_checkpoints: int = 3
    #: episodes per checkpoint on which `exocrutch select` checks the gait (study/selection.py); not used in training
    validation_episodes: int = 5
    #: how `exocrutch select` breaks ties among the checkpoints passing the most episodes: "latest" or
    #: "steadiest" (the one whose neighbouring checkpoints pass the most; study/selection.RULES)
    selection_rule: str = "latest"
    #: `exocrutch sweep` runs `exocrutch select` on each run when it has trained (the walking presets ask for it;
    #: `sweep` then `table` is then the whole pipeline); not used in training
    select_after_training: bool = False
    #: a policy.pt (or run folder) whose weights and observation normalisation start the run instead of a fresh
    #: network: a curriculum (``gait_robust`` starts from the nominal ``gait_frontal`` policy); None: fresh
    init_policy: str | None = None
    #: a curriculum of the training randomisation (``gait_robust``): its ranges widen linearly from the nominal
    #: world at iteration 0 to the full ranges at this iteration (``trainer.world_scale``); 0: full from the start
    randomisation_ramp: int = 0
    tensorboard: bool = True
    progress_bar: bool = True
    #: per-step ``info`` keys logged as per-episode means in progress.csv (when the env provides them), beside
    #: the per-episode sums of every ``reward_*`` term
    log_episode_means: list = dataclasses.field(default_factory=lambda: ["crutch_load_bw", "x_velocity"])

    # fields that may differ between a run and its resumption
    RESUME_MUTABLE = ("total_iterations", "keep_checkpoints", "tensorboard", "progress_bar", "log_episode_means",
                      "update_threads", "validation_episodes", "selection_rule", "select_after_training")

    def __post_init__(self) -> None:
        self.validate()

    # ------------------------------------------------------------------------------------
    @property
    def batch_size(self) -> int:
        return self.num_envs * self.num_steps

    def _check_start(self, fail) -> None:
        """How the run starts: from a saved policy or not, and its world's curriculum."""
        if self.init_policy is not None and not (isinstance(self.init_policy, str) and self.init_policy):
            fail("init_policy", "must be null or the path of a policy.pt or run folder")
        if self.randomisation_ramp < 0:
            fail("randomisation_ramp", "must be >= 0 iterations (0: no curriculum)")

    def validate(self) -> None:
        def fail(name: str, msg: str) -> None:
            raise ConfigError(f"invalid config value {name}={getattr(self, name)!r}: {msg}")

        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            t = f.type if isinstance(f.type, str) else str(f.type)
            if t == "bool" and not isinstance(v, bool):
                fail(f.name, "must be true or false")
            if t == "int" and (isinstance(v, bool) or not isinstance(v, int)):
                fail(f.name, "must be an integer")
            if t == "float":
                if isinstance(v, str):  # PyYAML reads "3e-4" (no dot) as a string
                    try:
                        v = float(v)
                    except ValueError:
                        pass
                if isinstance(v, bool) or not isinstance(v, (int, float)):
                    fail(f.name, "must be a number")
                if not math.isfinite(float(v)):
                    fail(f.name, "must be finite")
                object.__setattr__(self, f.name, float(v))
            if t == "str" and not isinstance(v, str):
                fail(f.name, "must be a string")
        if not self.env_id:
            fail("env_id", "must be a non-empty gymnasium id")
        self._check_start(fail)
        if not isinstance(self.log_episode_means, list) or not all(isinstance(k, str) for k in self.log_episode_means):
            fail("log_episode_means", "must be a list of info key names")
        if not isinstance(self.env_kwargs, dict) or not all(isinstance(k, str) for k in self.env_kwargs):
            fail("env_kwargs", "must be a mapping with string keys")
        if self.selection_rule not in SELECTION_RULES:
            fail("selection_rule", f"must be one of {', '.join(SELECTION_RULES)}")
        if self.vec_env_fn is not None and (not isinstance(self.vec_env_fn, str) or ":" not in self.vec_env_fn):
            fail("vec_env_fn", "must be null or 'package.module:function'")
        for name in ("num_envs", "num_steps", "update_epochs", "minibatch_size", "torch_threads",
                     "keep_checkpoints", "validation_episodes"):
            if getattr(self, name) < 1:
                fail(name, "must be >= 1")
        for name in ("total_iterations", "checkpoint_every", "seed"):
            if getattr(self, name) < 0:
                fail(name, "must be >= 0")
        if self.seed >= 2**32:
            fail("seed", "must be < 2**32")
        if self.learning_rate <= 0:
            fail("learning_rate", "must be > 0")
        for name in ("clip_coef", "vf_clip_coef", "adam_eps", "clip_obs", "clip_reward", "min_std",
                     "init_std"):
            if getattr(self, name) <= 0:
                fail(name, "must be > 0")
        if self.init_std <= self.min_std:
            fail("init_std", f"must be > min_std={self.min_std}")
        for name in ("ent_coef", "vf_coef", "max_grad_norm"):
            if getattr(self, name) < 0:
                fail(name, "must be >= 0")
        for name in ("gamma", "gae_lambda", "ent_coef_decay"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                fail(name, "must be in [0, 1]")
        if self.minibatch_size > self.batch_size:
            fail("minibatch_size", f"must be <= num_envs*num_steps={self.batch_size}")
        if (not isinstance(self.hidden_sizes, (list, tuple)) or not self.hidden_sizes
                or not all(isinstance(h, int) and not isinstance(h, bool) and h >= 1 for h in self.hidden_sizes)):
            fail("hidden_sizes", "must be a non-empty list of positive integers")
        self.hidden_sizes = list(self.hidden_sizes)
        if self.input_activation not in ("tanh", "none"):
            fail("input_activation", "allowed: 'tanh', 'none'")
        if self.update_impl == AUTO_UPDATE and isinstance(self.hidden_sizes, list):
            self.update_impl = "fused" if len(self.hidden_sizes) == 1 else "autograd"
        if self.update_impl not in UPDATE_IMPLS:
            fail("update_impl", f"allowed: {', '.join(map(repr, (AUTO_UPDATE, *UPDATE_IMPLS)))}")
        if self.update_threads not in UPDATE_THREADS:
            fail("update_threads", f"allowed: {', '.join(map(str, UPDATE_THREADS))} (the fused update runs the actor "
                                   "and the critic side by side)")
        if self.update_threads > 1 and self.update_impl != "fused":
            fail("update_threads", "more than 1 needs update_impl='fused' (the autograd reference uses torch_threads)")
        if self.update_impl == "fused" and len(self.hidden_sizes) != 1:
            fail("update_impl", f"the compiled update needs one hidden layer, hidden_sizes={self.hidden_sizes} has "
                                f"{len(self.hidden_sizes)}; use update_impl='autograd'")

    # ------------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["env_kwargs"] = dict(self.env_kwargs)
        return d

    @classmethod
    def field_names(cls) -> list[str]:
        return [f.name for f in dataclasses.fields(cls)]

    @classmethod
    def from_dict(cls, data: dict[str, Any], **overrides: Any) -> "PPOConfig":
        if not isinstance(data, dict):
            raise ConfigError(f"config must be a mapping, got {type(data).__name__}")
        merged = {**data, **overrides}
        names = cls.field_names()
        unknown = sorted(set(merged) - set(names))
        if unknown:
            raise ConfigError(f"unknown config field(s) {', '.join(map(repr, unknown))}; "
                              f"allowed: {', '.join(names)}")
        return cls(**merged)

    @classmethod
    def from_yaml(cls, path: str | Path, **overrides: Any) -> "PPOConfig":
        path = Path(path)
        try:
            data = yaml.safe_load(path.read_text()) or {}
        except FileNotFoundError:
            raise ConfigError(f"config file not found: {path}") from None
        except yaml.YAMLError as e:
            raise ConfigError(f"config file {path} is not valid YAML: {str(e).splitlines()[0]}") from None
        return cls.from_dict(data, **overrides)

    def to_yaml(self, path: str | Path) -> None:
        from .files import atomic_write

        atomic_write(path, yaml.safe_dump(self.to_dict(), sort_keys=False))

    def with_overrides(self, **overrides: Any) -> "PPOConfig":
        return self.from_dict(self.to_dict(), **overrides)

    def resume_diff(self, other: "PPOConfig") -> list[str]:
        """Fields (other than RESUME_MUTABLE) whose values differ."""
        a, b = self.to_dict(), other.to_dict()
        for d in (a, b):  # the simulator's thread count does not change a trajectory (envs/core.py)
            d["env_kwargs"] = {k: v for k, v in d["env_kwargs"].items() if k != SIM_THREADS_KEY}
        diff = [k for k in a if k not in self.RESUME_MUTABLE and a[k] != b[k]]
        if self.anneal_lr and a["total_iterations"] != b["total_iterations"]:
            diff.append("total_iterations (anneal_lr schedule depends on it)")
        return diff


def parse_overrides(items: list[str] | None) -> dict[str, Any]:
    """Parse ``key=value`` strings (value parsed as YAML); ``env_kwargs.name=value`` nests."""
    out: dict[str, Any] = {}
    for item in items or []:
        if "=" not in item:
            raise ConfigError(f"override {item!r} must look like key=value")
        key, raw = item.split("=", 1)
        key = key.strip().replace("-", "_")
        try:
            value = yaml.safe_load(raw) if raw.strip() else None
        except yaml.YAMLError:
            raise ConfigError(f"override {item!r}: value is not valid YAML") from None
        if key.startswith("env_kwargs."):
            out.setdefault("env_kwargs", {})[key.split(".", 1)[1]] = value
        else:
            out[key] = value
    return out


def check_trusted(values: dict[str, Any], source: str | Path, hint: str = "pass --trust-config to allow it") -> None:
    """Refuse the names in a config read from ``source`` (a file) that would import code: a ``vec_env_fn`` other
    than the project's own builders, an ``env_id`` that is not already in Gymnasium's registry or that has the
    ``module:EnvName`` form (gymnasium.make imports the module).  ``--trust-config`` skips this check."""
    import gymnasium

    import exocrutch  # noqa: F401  (registers ExoCrutch-v0)

    fn = values.get("vec_env_fn")
    if fn is not None and fn not in TRUSTED_VEC_ENV_FNS:
        raise ConfigError(f"{source}: vec_env_fn={fn!r} would import and run code the file names; allowed: null, "
                          f"{', '.join(TRUSTED_VEC_ENV_FNS)}; {hint}")
    env_id = values.get("env_id", "ExoCrutch-v0")
    if not isinstance(env_id, str) or ":" in env_id or env_id not in gymnasium.registry:
        raise ConfigError(f"{source}: env_id={env_id!r} is not a registered environment (a 'module:Env' id imports "
                          f"that module); allowed: registered ids such as ExoCrutch-v0; {hint}")
