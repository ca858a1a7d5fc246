"""PPO training loop (paper §II-D; CleanRL ppo_continuous_action.py's shape, SB3's split).

One *iteration* = :meth:`RolloutCollector.collect` (``num_envs * num_steps`` transitions with the current
policy, then GAE) and :meth:`Learner.update_job` (``update_epochs`` passes of ``minibatch_size`` clipped-PPO steps).
The paper's "8000 iterations" count these.  :class:`RunLog` writes everything a run logs.

Exact resume: environments cannot in general be serialised, so at every checkpoint iteration
(``iteration % checkpoint_every == 0``, and the last iteration of a run) -- in uninterrupted and resumed runs
alike -- all envs are reset with a seed derived from (seed, iteration) *after* that iteration's update.  The
rollout already ended there with a V(s_T) bootstrap, so this is just a time-limit truncation of the running
episodes (not counted in the episode statistics).  A checkpoint therefore only needs the learner's state
(:meth:`Learner.state_dict`); resuming re-creates the envs and resets them with the same seed, which makes a
resumed run bit-identical to an uninterrupted one.  A finished run extended with a larger ``total_iterations``
equals one uninterrupted run when its length was a multiple of ``checkpoint_every``; otherwise the longer run
has one more such truncation, at the old end.

Ctrl-C keeps what was trained: the trainer holds, in memory, the learner's state at the end of the last finished
iteration and the actions taken since the envs' last deterministic reset, and on the interrupt writes them to
``checkpoints/stopped.pt``. Resuming from it resets the envs as they were reset then, replays those actions
(:meth:`RolloutCollector.replay`; the envs are deterministic given their reset seed and the actions), and loads the
learner's state: the resumed run is bit-identical to an uninterrupted one, whenever the interrupt came. (Not with
``async_update``, whose learner state is one rollout ahead: it resumes from the last regular checkpoint.)
"""

from __future__ import annotations

import contextlib
import copy
import csv
import importlib
import io
import json
import subprocess
import time
from concurrent.futures import ThreadPoolExecutor
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable, Iterator

import gymnasium as gym
import numpy as np
import torch

from .config import CheckpointError, ConfigError, PPOConfig
from .files import CHECKPOINT_FORMAT, atomic_write, load_tree, save_tree
from .learner import Learner
from .networks import NetSpec
from .policy import POLICY_FILE
from .rollout import NEXT_STEP, SAME_STEP, RolloutCollector

#: checkpoints/<this>: the resume point a Ctrl-C writes (module docstring); not one of the kept checkpoints
STOP_FILE = "stopped.pt"
#: progress.csv columns that depend on wall-clock time (excluded from reproducibility checks)
TIMING_COLUMNS = ("time_s", "sps", "sim_s", "policy_s", "update_s")

EnvFn = Callable[[PPOConfig], gym.vector.VectorEnv]
Callback = Callable[[int, dict], Any]


class TrainingInterrupted(KeyboardInterrupt):
    """Ctrl-C during training; the message says where it stopped and how to continue."""


# ==============================================================================================
# environment plug-in point
# ==============================================================================================
def make_vec_env(cfg: PPOConfig) -> gym.vector.VectorEnv:
    """Default vector env: ``cfg.vec_env_fn`` ("module:function", called with cfg) if set, else
    ``gymnasium.make_vec(env_id, num_envs, "sync")`` with same-step autoreset.  (Which names a config read from
    a file may use is decided before: :func:`exocrutch.ppo.config.check_trusted`.)"""
    if cfg.vec_env_fn:
        mod, _, attr = cfg.vec_env_fn.partition(":")
        try:
            fn = getattr(importlib.import_module(mod), attr)
        except (ImportError, AttributeError) as e:
            raise ConfigError(f"cannot import vec_env_fn={cfg.vec_env_fn!r}: {e}") from None
        return fn(cfg)
    try:
        return gym.make_vec(cfg.env_id, num_envs=cfg.num_envs, vectorization_mode="sync",
                            vector_kwargs={"autoreset_mode": SAME_STEP}, **cfg.env_kwargs)
    except gym.error.Error as e:
        raise ConfigError(f"cannot create env_id={cfg.env_id!r}: {str(e).splitlines()[0]}") from None


def env_reset_seed(seed: int, iteration: int) -> int:
    """Seed for the deterministic env reset at the start (iteration 0) and at checkpoint iterations."""
    return int(np.random.SeedSequence([seed, iteration]).generate_state(1)[0] & 0x7FFFFFFF)


@contextlib.contextmanager
def ignore_interrupts() -> Iterator[None]:
    """Ctrl-C pressed again while a resume point is written is ignored until it is (main thread only: signal
    handlers live there)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


@contextlib.contextmanager
def limit_threads(torch_threads: int = 1, blas_threads: int = 1) -> Iterator[None]:
    """torch and numpy's OpenBLAS at these thread counts while training: on small machines OpenBLAS workers
    busy-wait and fight with the simulator (measured on 2 cores: half the throughput)."""
    from threadpoolctl import threadpool_limits

    previous = torch.get_num_threads()
    torch.set_num_threads(torch_threads)
    try:
        with threadpool_limits(limits=blas_threads, user_api="blas"):
            yield
    finally:
        torch.set_num_threads(previous)


def _check_spaces(envs: gym.vector.VectorEnv, cfg: PPOConfig) -> tuple[gym.vector.AutoresetMode, NetSpec]:
    obs_space, act_space = envs.single_observation_space, envs.single_action_space
    if not (isinstance(obs_space, gym.spaces.Box) and len(obs_space.shape) == 1):
        raise ConfigError(f"observation space must be a 1-D Box, got {obs_space}")
    if not (isinstance(act_space, gym.spaces.Box) and len(act_space.shape) == 1):
        raise ConfigError(f"action space must be a 1-D Box, got {act_space}")
    if envs.num_envs != cfg.num_envs:
        raise ConfigError(f"env factory returned {envs.num_envs} envs but num_envs={cfg.num_envs}")
    autoreset = envs.metadata.get("autoreset_mode", NEXT_STEP)
    autoreset = gym.vector.AutoresetMode(autoreset) if isinstance(autoreset, str) else autoreset
    if autoreset not in (SAME_STEP, NEXT_STEP):
        raise ConfigError(f"vector env autoreset_mode {autoreset} not supported (use SAME_STEP or NEXT_STEP)")
    spec = NetSpec(obs_space.shape[0], act_space.shape[0], tuple(cfg.hidden_sizes), cfg.input_activation,
                   cfg.min_std)
    return autoreset, spec


# ==============================================================================================
# run folder: logs and checkpoints
# ==============================================================================================
def _git_commit() -> str | None:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).resolve().parent,
                             capture_output=True, text=True, timeout=10)
        return out.stdout.strip() if out.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


class CsvLog:
    """progress.csv; the header grows (file rewritten) if a new column (reward term) appears."""

    def __init__(self, path: Path):
        self.path = path
        self.columns: list[str] = []
        if path.exists():
            with path.open(newline="") as f:
                self.columns = list(csv.DictReader(f).fieldnames or [])

    def read(self) -> list[dict[str, str]]:
        if not self.path.exists():
            return []
        with self.path.open(newline="") as f:
            return list(csv.DictReader(f))

    def truncate(self, max_iteration: int) -> None:
        self._rewrite([r for r in self.read() if int(r["iteration"]) <= max_iteration])

    def _rewrite(self, rows: list[dict]) -> None:
        text = io.StringIO(newline="")
        writer = csv.DictWriter(text, fieldnames=self.columns, restval="nan")
        writer.writeheader()
        writer.writerows(rows)
        atomic_write(self.path, text.getvalue())

    def append(self, row: dict) -> None:
        new = [k for k in row if k not in self.columns]
        if new or not self.path.exists():
            rows = self.read()
            self.columns += new
            self._rewrite(rows + [row])
            return
        with self.path.open("a", newline="") as f:
            csv.DictWriter(f, fieldnames=self.columns, restval="nan").writerow(row)


class RunLog:
    """Everything a run logs: config.yaml, meta.json, progress.csv (truncated to the checkpoint on resume),
    TensorBoard and the progress bar."""

    def __init__(self, run_dir: Path, cfg: PPOConfig, autoreset: gym.vector.AutoresetMode,
                 start_iteration: int, resumed: bool):
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / "checkpoints").mkdir(exist_ok=True)
        cfg.to_yaml(run_dir / "config.yaml")
        meta_path = run_dir / "meta.json"
        now = datetime.now(timezone.utc).isoformat()
        if not resumed:
            from .. import __version__
            meta = {"exocrutch_version": __version__, "git_commit": _git_commit(), "seed": cfg.seed,
                    "start_time": now, "env_id": cfg.env_id, "torch_version": torch.__version__,
                    "gymnasium_version": gym.__version__, "autoreset_mode": str(autoreset.value), "resumes": []}
        else:
            meta = json.loads(meta_path.read_text()) if meta_path.exists() else {"resumes": []}
            meta.setdefault("resumes", []).append({"time": now, "from_iteration": start_iteration})
        atomic_write(meta_path, json.dumps(meta, indent=2))
        self.csv = CsvLog(run_dir / "progress.csv")
        #: the wall time of the kept iterations before a resume, so that ``time_s`` goes on from it
        self.elapsed_s = 0.0
        if resumed:
            self.csv.truncate(start_iteration)
            kept = self.csv.read()
            self.elapsed_s = float(kept[-1].get("time_s") or 0.0) if kept else 0.0
        self.writer = None
        if cfg.tensorboard:
            from torch.utils.tensorboard import SummaryWriter
            self.writer = SummaryWriter(str(run_dir / "tb"), purge_step=start_iteration + 1 if resumed else None)
        self.bar = None
        if cfg.progress_bar:
            from tqdm.auto import tqdm
            self.bar = tqdm(total=cfg.total_iterations, initial=start_iteration, unit="it", dynamic_ncols=True)

    def write(self, row: dict[str, Any]) -> None:
        self.csv.append(row)
        if self.writer is not None:
            for k, val in row.items():
                if k != "iteration":
                    self.writer.add_scalar(f"train/{k}", val, row["iteration"])
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix(ret=f"{row['ep_return_mean']:.1f}", sps=f"{row['sps']:.0f}", refresh=False)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        if self.writer is not None:
            self.writer.close()


def checkpoint_paths(run_dir: Path) -> list[Path]:
    return sorted((Path(run_dir) / "checkpoints").glob("ckpt_*.pt"))


def can_resume(run_dir: Path) -> bool:
    """``run_dir`` has a resume point: a checkpoint, or the one a Ctrl-C wrote."""
    return bool(checkpoint_paths(run_dir)) or (Path(run_dir) / "checkpoints" / STOP_FILE).is_file()


def checkpoint_tree(iteration: int, env_steps: int, config: dict, net_spec: dict, episode_keys: list[str],
                    learner_state: dict) -> dict:
    """What a checkpoint file holds (also built by legacy.py from a version-1 file)."""
    seed = int(config["seed"])
    return {"iteration": int(iteration), "env_steps": int(env_steps), "config": config, "net_spec": net_spec,
            "episode_keys": list(episode_keys),
            "env_reset_seed": env_reset_seed(seed, int(iteration)),  # envs are reset with this on resume
            "learner": learner_state}


def _save_checkpoint(run_dir: Path, cfg: PPOConfig, iteration: int, env_steps: int, learner: Learner,
                     collector: RolloutCollector) -> Path:
    tree = checkpoint_tree(iteration, env_steps, cfg.to_dict(), learner.spec.to_dict(), collector.episodes.keys,
                           learner.state_dict())
    path = save_tree(run_dir / "checkpoints" / f"ckpt_{iteration:08d}.pt", CHECKPOINT_FORMAT, tree)
    (run_dir / "checkpoints" / STOP_FILE).unlink(missing_ok=True)  # this one is newer
    for old in checkpoint_paths(run_dir)[:-cfg.keep_checkpoints]:
        old.unlink()
    return path


def _save_stop(run_dir: Path, cfg: PPOConfig, stop: dict, learner: Learner, replay_from: int,
               actions: list[np.ndarray]) -> Path:
    """The Ctrl-C resume point: the learner at the end of iteration ``stop["iteration"]`` and the actions of the
    iterations since the envs' reset at ``replay_from`` (module docstring)."""
    tree = checkpoint_tree(stop["iteration"], stop["env_steps"], cfg.to_dict(), learner.spec.to_dict(),
                           stop["episode_keys"], stop["learner"])
    tree.update({"replay_from": int(replay_from), "env_reset_seed": env_reset_seed(cfg.seed, replay_from),
                 "replay_actions": np.stack(actions)})
    return save_tree(run_dir / "checkpoints" / STOP_FILE, CHECKPOINT_FORMAT, tree)


def _read_resume_checkpoint(cfg: PPOConfig, run_dir: Path) -> dict:
    """The last checkpoint of ``run_dir``, after checking that ``cfg`` may continue it; touches nothing."""
    saved_cfg_path = run_dir / "config.yaml"
    if not saved_cfg_path.is_file():
        raise CheckpointError(f"cannot resume: {saved_cfg_path} not found")
    try:
        saved = PPOConfig.from_yaml(saved_cfg_path)
    except ConfigError as e:
        raise CheckpointError(f"cannot resume: saved {saved_cfg_path} is invalid ({e})") from None
    diff = saved.resume_diff(cfg)
    if diff:
        saved_values, given_values = saved.to_dict(), cfg.to_dict()
        parts = [f"{k} (saved {saved_values[k]!r}, given {given_values[k]!r})" if k in saved_values else k
                 for k in diff]
        raise ConfigError(f"cannot resume {run_dir}: config differs from the saved run in {'; '.join(parts)}")
    stop = run_dir / "checkpoints" / STOP_FILE
    paths = checkpoint_paths(run_dir)[-1:] + ([stop] if stop.is_file() else [])  # the last regular one, a Ctrl-C's
    if not paths:
        raise CheckpointError(f"cannot resume: no checkpoint in {run_dir / 'checkpoints'}")
    ckpt = max((_read_checkpoint(p, cfg) for p in paths), key=lambda c: c["iteration"])
    if ckpt["iteration"] > cfg.total_iterations:
        raise ConfigError(f"cannot resume: checkpoint is at iteration {ckpt['iteration']} > total_iterations="
                          f"{cfg.total_iterations}")
    return ckpt


def _read_checkpoint(path: Path, cfg: PPOConfig) -> dict:
    ckpt = load_tree(path, CHECKPOINT_FORMAT)
    try:
        ck_cfg = PPOConfig.from_dict(ckpt["config"])
        ckpt["iteration"] = int(ckpt["iteration"])
    except (KeyError, TypeError, ValueError) as e:
        raise CheckpointError(f"{path} is malformed ({type(e).__name__}: {e})") from None
    if ck_cfg.resume_diff(cfg):
        raise CheckpointError(f"{path} was written with a different config ({', '.join(ck_cfg.resume_diff(cfg))})")
    ckpt["path"] = path
    return ckpt


def _restore(ckpt: dict, spec: NetSpec, learner: Learner) -> tuple[int, int, list[str]]:
    """Load a checkpoint into the learner; returns (iteration, env_steps, episode columns)."""
    try:
        if NetSpec.from_dict(ckpt["net_spec"]) != spec:
            raise CheckpointError(f"{ckpt['path']}: network {ckpt['net_spec']} does not match the env "
                                  f"(obs_dim={spec.obs_dim}, act_dim={spec.act_dim})")
        learner.load_state_dict(ckpt["learner"])
        return int(ckpt["iteration"]), int(ckpt["env_steps"]), [str(k) for k in ckpt["episode_keys"]]
    except CheckpointError:
        raise
    except (KeyError, TypeError, ValueError, RuntimeError) as e:
        raise CheckpointError(f"{ckpt['path']} is malformed ({type(e).__name__}: {str(e).splitlines()[0]})") \
            from None


# ==============================================================================================
# the trainer
# ==============================================================================================
def train(cfg: PPOConfig, run_dir: str | Path, *, resume: bool = False, env_fn: EnvFn | None = None,
          callback: Callback | None = None) -> Path:
    """Train PPO; returns the path of the final ``policy.pt`` in ``run_dir``.

    ``resume``: continue ``run_dir`` from its last checkpoint (``cfg`` may differ from the saved config only in
    ``PPOConfig.RESUME_MUTABLE``, e.g. a larger ``total_iterations``).  ``env_fn(cfg) ->
    gymnasium.vector.VectorEnv`` overrides :func:`make_vec_env`.  ``callback(iteration, row)`` is called after
    each iteration (after its checkpoint); returning ``False`` stops training early (the final checkpoint and
    policy are still written); exceptions propagate.  Ctrl-C raises :class:`TrainingInterrupted`.
    """
    if not isinstance(cfg, PPOConfig):
        raise ConfigError(f"cfg must be a PPOConfig, got {type(cfg).__name__}")
    cfg.validate()
    run_dir = Path(run_dir)
    ckpt = _read_resume_checkpoint(cfg, run_dir) if resume else None  # touches nothing in run_dir
    if not resume and run_dir.exists() and any(run_dir.iterdir()):
        raise ConfigError(f"run dir {run_dir} already exists and is not empty; continue it with "
                          f"`exocrutch train --resume {run_dir}` (train(..., resume=True)) or choose a new directory")
    with limit_threads(cfg.torch_threads, 1):
        envs = (env_fn or make_vec_env)(cfg)
        try:
            return _train(cfg, run_dir, envs, ckpt, callback)
        finally:
            envs.close()


def _start_from_policy(learner: Learner, spec, path: str) -> None:
    """``init_policy``: the saved policy's weights (actor and critic) and observation statistics replace the fresh
    network's; the optimiser, reward scaler and RNG start fresh. A network of another shape is a one-line error."""
    from .policy import load_policy

    policy = load_policy(path)
    if policy.spec.to_dict() != spec.to_dict():
        raise ConfigError(f"init_policy={path!r} has another network ({policy.spec.to_dict()}) than this run "
                          f"({spec.to_dict()})")
    learner.params.data.copy_(policy.params)  # in place: the learner's numpy views see the new weights
    learner.obs_norm.load_state_dict(policy.normalizer.state_dict())


def world_scale(cfg: PPOConfig, iteration: int) -> float:
    """The share of the randomisation ranges for the worlds drawn in ``iteration`` (``randomisation_ramp``): the
    curriculum widens them linearly from the nominal world; a function of the iteration alone, so a resumed run
    draws the same worlds."""
    return 1.0 if cfg.randomisation_ramp == 0 else min(1.0, iteration / cfg.randomisation_ramp)


def _world_scaler(cfg: PPOConfig, envs) -> Callable[[int], None]:
    """``set(iteration)``: the envs' world scale for that iteration; a one-line error for a curriculum on envs
    that cannot take one."""
    target = getattr(envs, "unwrapped", envs)
    if cfg.randomisation_ramp == 0:
        return lambda iteration: None
    if not hasattr(target, "set_world_scale"):
        raise ConfigError(f"randomisation_ramp={cfg.randomisation_ramp} needs the ExoCrutch vector env "
                          f"(vec_env_fn exocrutch.envs.vector:from_ppo_config); {type(target).__name__} has no world scale")
    return lambda iteration: target.set_world_scale(world_scale(cfg, iteration))


def _curriculum_columns(cfg: PPOConfig, iteration: int) -> dict[str, float]:
    """progress.csv's ``world_scale`` column, in runs with a curriculum."""
    return {"world_scale": world_scale(cfg, iteration)} if cfg.randomisation_ramp else {}


def _restart(reset_envs: Callable[[int], None], collector, since_reset: list, reset_at: int,
             set_world: Callable[[int], None]) -> None:
    """The envs' deterministic reset at iteration ``reset_at``, then the rollouts since it (a Ctrl-C resume
    point), each in its own iteration's worlds."""
    reset_envs(reset_at)
    for k, actions in enumerate(since_reset):
        set_world(reset_at + k + 1)
        collector.replay(actions)


def _collect(collector, learner, cfg: PPOConfig, set_world: Callable[[int], None], iteration: int):
    """Iteration ``iteration``'s rollout, episodes that start in it drawn in its curriculum's worlds."""
    set_world(iteration)
    return collector.collect(learner, cfg.gamma, cfg.gae_lambda)


def timed(job: Callable[[], dict]) -> Callable[[], tuple[dict, float]]:
    """``job`` that also returns its own run time in seconds."""
    def run() -> tuple[dict, float]:
        t0 = time.perf_counter()
        return job(), time.perf_counter() - t0
    return run


def _make_learner(cfg: PPOConfig, spec, num_envs: int, ckpt: dict | None) -> tuple[Learner, tuple]:
    """The learner (fresh, started from ``init_policy``, or restored from ``ckpt``) and (start iteration, env
    steps, episode keys)."""
    learner = Learner(cfg, spec, num_envs)
    if ckpt is None and cfg.init_policy is not None:
        _start_from_policy(learner, spec, cfg.init_policy)
    return learner, (_restore(ckpt, spec, learner) if ckpt is not None else (0, 0, []))


def _resume_point(ckpt: dict | None, start: int) -> tuple[int, list]:
    """The iteration whose deterministic reset the envs start from, and the actions to replay after it (a Ctrl-C
    resume point; none otherwise)."""
    if ckpt is not None and "replay_actions" in ckpt:
        return int(ckpt["replay_from"]), list(np.asarray(ckpt["replay_actions"], np.float32))
    return start, []


def _interrupted(cfg: PPOConfig, run_dir: Path, iteration: int, saved: int | None) -> "TrainingInterrupted":
    how = (f"continue from its checkpoint of iteration {saved}: exocrutch train --resume {run_dir}"
           if saved is not None else "no checkpoint was written yet, so there is nothing to resume")
    return TrainingInterrupted(f"training stopped in iteration {iteration} of {cfg.total_iterations}; {how}")


def _iteration_row(it: int, steps: int, rollout, losses: dict, update_s: float, t_start: float,
                   t_iteration: float) -> dict:
    """Iteration ``it``'s line of progress.csv."""
    t_done = time.perf_counter()
    return {"iteration": it, "env_steps": steps, **rollout.episodes, **losses, "time_s": t_done - t_start,
            "sps": rollout.num_samples / (t_done - t_iteration), "sim_s": rollout.sim_s, "policy_s": rollout.policy_s,
            "update_s": update_s}


def _stop_state(it: int, steps: int, collector: RolloutCollector, learner: Learner) -> dict:
    """What a Ctrl-C before the next checkpoint writes: the learner after iteration ``it``."""
    return {"iteration": it, "env_steps": steps, "episode_keys": list(collector.episodes.keys),
            "learner": copy.deepcopy(learner.state_dict())}


def _train(cfg: PPOConfig, run_dir: Path, envs: gym.vector.VectorEnv, ckpt: dict | None,
           callback: Callback | None) -> Path:
    autoreset, spec = _check_spaces(envs, cfg)
    learner, (start, env_steps, episode_keys) = _make_learner(cfg, spec, envs.num_envs, ckpt)
    collector = RolloutCollector(envs, autoreset, cfg.num_steps, cfg.log_episode_means, episode_keys)
    set_world = _world_scaler(cfg, envs)
    log = RunLog(run_dir, cfg, autoreset, start, resumed=ckpt is not None)  # run_dir is written from here on

    def reset_envs(iteration: int) -> None:
        set_world(iteration)
        collector.reset(env_reset_seed(cfg.seed, iteration))
        learner.reward_scaler.reset()

    def checkpoint(iteration: int) -> None:  # the deterministic reset, then the learner's state (module docstring)
        nonlocal reset_at, since_reset, stop
        reset_envs(iteration)
        _save_checkpoint(run_dir, cfg, iteration, env_steps, learner, collector)
        reset_at, since_reset, stop = iteration, [], None

    # the Ctrl-C resume point (module docstring): the envs' last reset, the actions since, the learner after them
    (reset_at, since_reset), stop = _resume_point(ckpt, start), None
    _restart(reset_envs, collector, since_reset, reset_at, set_world)  # a Ctrl-C's: the envs as they were, then the learner
    if since_reset:
        _restore(ckpt, spec, learner)  # after the replay: the global RNGs an env may draw from, too
    t_start = time.perf_counter() - log.elapsed_s  # time_s: the run's training time, over its resumes too
    iteration, saved, pending = start, start if ckpt is not None else None, None
    saved_state_moved_on = False  # async stop: the RNG and normalisers have seen one more rollout
    background = ThreadPoolExecutor(1, thread_name_prefix="ppo-update") if cfg.async_update else None

    def finish(it: int, rollout, update: tuple[dict, float], t_iteration: float, steps: int) -> bool:
        """Iteration ``it``'s log row, checkpoint and callback; False: stop."""
        nonlocal saved, stop
        row = {**_iteration_row(it, steps, rollout, *update, t_start, t_iteration), **_curriculum_columns(cfg, it)}
        log.write(row)
        if cfg.checkpoint_every and it % cfg.checkpoint_every == 0:
            checkpoint(it)
            saved = it
        elif cfg.checkpoint_every and not cfg.async_update:  # a Ctrl-C before the next checkpoint keeps this
            since_reset.append(rollout.actions)
            stop = _stop_state(it, steps, collector, learner)
        return callback is None or callback(it, row) is not False

    try:
        for iteration in range(start + 1, cfg.total_iterations + 1):
            t_iteration = time.perf_counter()
            rollout = _collect(collector, learner, cfg, set_world, iteration)  # overlaps the pending update
            if pending is not None:  # the previous iteration ends when its update does
                future, prev, prev_rollout, t_prev, prev_steps = pending
                pending = None
                if not finish(prev, prev_rollout, future.result(), t_prev, prev_steps):
                    iteration, saved_state_moved_on = prev, True
                    break
            env_steps += rollout.num_samples
            job = timed(learner.update_job(rollout, iteration - 1))
            overlap = background is not None and iteration < cfg.total_iterations and not (
                cfg.checkpoint_every and iteration % cfg.checkpoint_every == 0)  # a checkpoint needs no update running
            if overlap:
                learner.freeze_acting()  # the next rollout acts with the weights from before this update
                # its period: from here (the update's start) to its end, the next rollout in between
                pending = (background.submit(job), iteration, rollout, time.perf_counter(), env_steps)
                continue
            if not finish(iteration, rollout, job(), t_iteration, env_steps):
                break
            if background is not None:
                learner.freeze_acting()
    except KeyboardInterrupt:
        if stop is not None and stop["iteration"] > (saved or 0):
            with ignore_interrupts():
                _save_stop(run_dir, cfg, stop, learner, reset_at, since_reset)
            saved = stop["iteration"]
        raise _interrupted(cfg, run_dir, iteration, saved) from None
    finally:
        if background is not None:
            background.shutdown(wait=True)  # an update still running finishes before the weights are saved
        log.close()
    # a finished run can be resumed and extended; after an async stop only from the last regular checkpoint
    if cfg.checkpoint_every and saved != iteration and not saved_state_moved_on:
        checkpoint(iteration)
    meta = {"env_id": cfg.env_id, "iteration": iteration, "env_steps": env_steps, "config": cfg.to_dict()}
    return learner.policy(collector.action_low, collector.action_high, meta).save(run_dir / POLICY_FILE)
