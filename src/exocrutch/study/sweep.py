"""The Table IV sweep: ``w_crutch_reaction_force`` × seeds, one PPO training run each.

Layout of a sweep folder::

    SWEEP/sweep.json            manifest: the grid, every run's folder and status
    SWEEP/w0-s0/ ...            one trainer run folder per (weight, seed): config.yaml, progress.csv, tb/
    SWEEP/w10000-s0/ ...        (TensorBoard), checkpoints/, policy.pt (finished), error.txt (last attempt crashed)
    SWEEP/logs/w0-s0.log        the run's stdout/stderr, a line per iteration; logs/<run>.result.json its outcome

While it runs, one progress bar counts the iterations of all runs to do (read from their progress.csv) and
shows each running run's iteration and latest mean episode return.

``table``, ``plot`` and ``report`` also take a single run folder (no sweep.json): a sweep of that one run.

Runs execute in separate processes (``jobs`` at a time, each with its share of the CPUs as simulator and update
threads: :func:`thread_share`) or as Ray tasks (``ray_address``).  A run that
crashes (exception or dead process) is reported and the others go on; running the sweep again skips
finished runs (``policy.pt`` present), resumes unfinished ones from their last checkpoint and restarts
those that crashed before their first checkpoint.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import sys
import time
import traceback
from dataclasses import asdict, dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable

#: Table IV (+ the baseline without the crutch term)
PAPER_WEIGHTS = (0.0, 1.0e4, 2.0e4, 3.0e4, 4.0e4)
PAPER_SEEDS = (0, 1, 2, 3, 4)
#: the command line's grid for every preset but ``paper``: the baseline and agent 1, one seed (two runs, about
#: 15 minutes on 2 cores with ``gait_frontal``); ``--preset paper`` takes the paper's grid above
FIRST_WEIGHTS = (0.0, 4.0e4)
FIRST_SEEDS = (0,)
W_KEY = "w_crutch_reaction_force"
MANIFEST = "sweep.json"

#: ``small=True``: a budget that finishes in seconds (smoke tests, CI); user overrides still win
SMALL_BUDGET = {"total_iterations": 3, "num_envs": 1, "num_steps": 256, "minibatch_size": 64,
                "update_epochs": 2, "checkpoint_every": 1, "validation_episodes": 1}
#: sweep runs draw no bar of their own (parallel bars would interleave; the sweep draws one for all), and log
#: to TensorBoard (``tensorboard --logdir SWEEP``); both fields may change on resume
SWEEP_DEFAULTS = {"progress_bar": False, "tensorboard": True}


class SweepError(ValueError):
    """Bad sweep input (one-line message)."""


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C: every running run kept its resume point and stopped; the message says how to go on."""

    MESSAGE = "stopped; run the same command to continue"


def default_grid(preset: str) -> tuple[tuple[float, ...], tuple[int, ...]]:
    """The weights and seeds a sweep of ``preset`` trains when none are given: the paper's Table IV grid for
    ``paper``, :data:`FIRST_WEIGHTS` x :data:`FIRST_SEEDS` for the others."""
    return (PAPER_WEIGHTS, PAPER_SEEDS) if preset == "paper" else (FIRST_WEIGHTS, FIRST_SEEDS)


def run_name(weight: float, seed: int) -> str:
    return f"w{float(weight):g}-s{int(seed)}"


@dataclass
class SweepSpec:
    sweep_dir: str
    weights: list[float] = field(default_factory=lambda: list(PAPER_WEIGHTS))
    seeds: list[int] = field(default_factory=lambda: list(PAPER_SEEDS))
    preset: str = "paper"  # PPO preset name (configs/ppo_<preset>.yaml) or a YAML path
    env_preset: str | None = None  # env preset ("paper" | "tuned") -> env_kwargs["preset"]
    overrides: list[str] = field(default_factory=list)  # "key=value" / "env_kwargs.name=value"
    small: bool = False
    trust_config: bool = False  # a YAML preset may name its own vec_env_fn / env_id module (ppo.config.check_trusted)

    def __post_init__(self):
        self.weights = [float(w) for w in self.weights]
        self.seeds = [int(s) for s in self.seeds]
        if not self.weights or not self.seeds:
            raise SweepError("the sweep needs at least one weight and one seed")
        if any(not math.isfinite(w) or w < 0 for w in self.weights):
            raise SweepError(f"weights must be finite numbers >= 0, got {self.weights}")
        if len(set(self.weights)) != len(self.weights) or len(set(self.seeds)) != len(self.seeds):
            raise SweepError("weights and seeds must not repeat")

    def overrides_for(self) -> list[str]:
        ov = [f"{k}={v}" for k, v in SWEEP_DEFAULTS.items()]
        if self.small:
            ov += [f"{k}={v}" for k, v in SMALL_BUDGET.items()]
        if self.env_preset:
            ov.append(f"env_kwargs.preset={self.env_preset}")
        return ov + list(self.overrides)

    def jobs(self) -> list[dict[str, Any]]:
        root = Path(self.sweep_dir).resolve()
        out = []
        for w in self.weights:
            for s in self.seeds:
                name = run_name(w, s)
                out.append({"name": name, "weight": w, "seed": s, "run_dir": str(root / name),
                            "log_dir": str(root / "logs"), "preset": self.preset,
                            "overrides": self.overrides_for(), "trust_config": self.trust_config})
        return out


def build_run_config(job: dict[str, Any]):
    """The PPOConfig of one sweep run: preset < sweep defaults < small budget < user overrides, then the
    run's seed and weight."""
    from exocrutch.ppo.cli import build_config

    return build_config(job["preset"], w_crutch=job["weight"], seed=job["seed"], overrides=job["overrides"],
                        trust_config=job.get("trust_config", False))


def validate(spec: SweepSpec) -> None:
    """Fail early (SweepError, one line) on a preset / override that does not make a valid config."""
    try:
        cfg = build_run_config(spec.jobs()[0])
        if cfg.env_id == "ExoCrutch-v0":  # bad env options: fail before any run
            from exocrutch.envs.exo_env import task_config

            _check_model_files(task_config(**cfg.env_kwargs))
    except Exception as e:  # noqa: BLE001 - ConfigError & co.
        raise SweepError(str(e).splitlines()[0] if str(e) else type(e).__name__) from None


def _check_model_files(env_cfg) -> None:
    """The subject URDF or compiled XML the runs would load exists and is one (ModelError otherwise)."""
    from exocrutch.model import ModelError, check_subject

    if env_cfg.xml_file is not None:
        if not Path(env_cfg.xml_file).is_file():
            raise ModelError(f"{env_cfg.xml_file}: model XML not found")
    elif env_cfg.urdf is not None:
        check_subject(env_cfg.urdf)


# =============================================================================================
# one run (executed in a worker process or a Ray task)
# =============================================================================================
def run_state(run_dir: Path) -> str:
    """"done" (policy.pt, and selection.json if its config asks for ``select_after_training``), "select"
    (trained, not yet chosen), "resumable" (a checkpoint), "broken" (files, no checkpoint) or "new"."""
    run_dir = Path(run_dir)
    if (run_dir / "policy.pt").is_file():
        return "select" if _wants_selection(run_dir) else "done"
    from exocrutch.ppo.trainer import can_resume

    if can_resume(run_dir):  # a checkpoint, or the resume point of a Ctrl-C
        return "resumable"
    if run_dir.exists() and any(run_dir.iterdir()):
        return "broken"
    return "new"


def _wants_selection(run_dir: Path) -> bool:
    """The run's config asks ``exocrutch select`` to choose its policy and it has not been chosen yet."""
    from exocrutch.study.selection import SELECTION_FILE, run_setting

    return (not (run_dir / SELECTION_FILE).is_file() and (run_dir / "config.yaml").is_file()
            and run_setting(run_dir, "select_after_training") is True)


def _select(run_dir: Path) -> None:
    """``exocrutch select RUN`` with the run's own settings, its line into the run's log."""
    from exocrutch.study.selection import describe, select_policy

    print(describe(run_dir, select_policy(run_dir, progress=False)), flush=True)


def run_job(job: dict[str, Any], redirect: bool = True) -> dict[str, Any]:
    """Train one run, resuming if possible. Never raises: returns {"name", "status" ("done" | "skipped" |
    "stopped" (Ctrl-C: the trainer kept its resume point) | "failed"), "error", "resumed", "time_s"} and writes it
    to logs/<name>.result.json; a crash also writes ``run_dir/error.txt`` (traceback)."""
    run_dir, log_dir = Path(job["run_dir"]), Path(job["log_dir"])
    log_dir.mkdir(parents=True, exist_ok=True)
    res: dict[str, Any] = {"name": job["name"], "status": "failed", "error": None, "resumed": False,
                           "restarted": False, "time_s": 0.0, "pid": os.getpid()}
    t0 = time.time()
    state = run_state(run_dir)
    if state == "done":
        res["status"] = "skipped"
        _write_result(log_dir, res)
        return res
    log = (log_dir / f"{job['name']}.log").open("a") if redirect else None
    old_out, old_err = sys.stdout, sys.stderr
    if log is not None:
        log.write(f"\n===== {datetime.now(timezone.utc).isoformat()} {job['name']} ({state}) pid {os.getpid()}\n")
        log.flush()
        sys.stdout = sys.stderr = log
    try:
        from exocrutch.ppo import train

        cfg = build_run_config(job)
        if state == "broken":  # crashed before its first checkpoint: nothing to resume, start again
            shutil.rmtree(run_dir)
            res["restarted"] = True
        resume = state == "resumable"
        res["resumed"] = resume
        if state != "select":
            train(cfg, run_dir, resume=resume, callback=_log_iteration(cfg.total_iterations))
        if _wants_selection(run_dir):
            _select(run_dir)
        (run_dir / "error.txt").unlink(missing_ok=True)
        res["status"] = "done"
    except KeyboardInterrupt as e:  # Ctrl-C is no crash: the trainer kept what it trained
        res["status"] = "stopped"
        print(str(e) or "stopped", flush=True)
    except BaseException:  # noqa: BLE001 - report every crash
        e = sys.exc_info()[1]
        res["error"] = f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}".strip()
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / "error.txt").write_text(f"{datetime.now(timezone.utc).isoformat()}\n{traceback.format_exc()}")
        if log is not None:
            traceback.print_exc(file=log)
    finally:
        if log is not None:
            sys.stdout, sys.stderr = old_out, old_err
            log.close()
        res["time_s"] = time.time() - t0
        _write_result(log_dir, res)
    return res


def _log_iteration(total: int) -> Callable[[int, dict], None]:
    """The trainer callback that prints one line per iteration (into the run's log)."""
    def log(iteration: int, row: dict) -> None:
        print(f"iteration {iteration}/{total}: mean episode return {row.get('ep_return_mean', float('nan')):.1f}, "
              f"{row.get('episodes', 0)} episodes, {row.get('sps', float('nan')):.0f} steps/s", flush=True)
    return log


def _write_result(log_dir: Path, res: dict) -> None:
    from exocrutch.ppo.files import atomic_write

    atomic_write(log_dir / f"{res['name']}.result.json", json.dumps(res, indent=2))


def _child(job: dict[str, Any]) -> None:  # multiprocessing target
    try:
        run_job(job)
    except KeyboardInterrupt:  # a Ctrl-C after run_job's own handler (writing the result): no traceback
        pass


# =============================================================================================
# manifest
# =============================================================================================
def load_manifest(sweep_dir: str | Path) -> dict[str, Any]:
    """The sweep's manifest; for a single run folder (config.yaml, no sweep.json) a manifest of that one run."""
    if not Path(sweep_dir).is_dir():
        raise SweepError(f"sweep folder not found: {sweep_dir}")
    p = Path(sweep_dir) / MANIFEST
    if not p.is_file() and (Path(sweep_dir) / "config.yaml").is_file():
        return single_run_manifest(Path(sweep_dir))
    if not p.is_file():
        raise SweepError(f"{sweep_dir}: no {MANIFEST} and no config.yaml (neither a sweep nor a run folder)")
    try:
        return json.loads(p.read_text())
    except json.JSONDecodeError as e:
        raise SweepError(f"{p} is not valid JSON ({e.msg})") from None


def single_run_manifest(run_dir: Path) -> dict[str, Any]:
    """A one-run manifest for a trainer run folder: its weight and seed from its config.yaml."""
    import yaml

    try:
        cfg = yaml.safe_load((run_dir / "config.yaml").read_text()) or {}
    except yaml.YAMLError as e:
        raise SweepError(f"{run_dir / 'config.yaml'} is not valid YAML: {str(e).splitlines()[0]}") from None
    kwargs = dict(cfg.get("env_kwargs") or {})
    weight = kwargs.get(W_KEY)
    if weight is None:  # the environment preset's own weight
        from exocrutch.envs import EnvConfig

        weight = getattr(EnvConfig.from_preset(kwargs.get("preset", "paper")), W_KEY)
    seed = int(cfg.get("seed", 0))
    status = "done" if (run_dir / "policy.pt").is_file() else "pending"
    return {"grid": {"run": str(run_dir)}, "weights": [float(weight)], "seeds": [seed],
            "runs": [{"name": run_dir.resolve().name, "weight": float(weight), "seed": seed, "dir": ".",
                      "status": status}]}


def save_manifest(sweep_dir: Path, manifest: dict) -> None:
    from exocrutch.ppo.files import atomic_write

    manifest["updated"] = datetime.now(timezone.utc).isoformat()
    atomic_write(Path(sweep_dir) / MANIFEST, json.dumps(manifest, indent=2))


def _init_manifest(spec: SweepSpec, jobs: list[dict]) -> dict:
    root = Path(spec.sweep_dir)
    man = None
    if (root / MANIFEST).is_file():  # a broken manifest starts over (the run folders say what is done)
        try:
            man = load_manifest(root)
        except SweepError:
            pass
    if man is None:
        man = {"created": datetime.now(timezone.utc).isoformat(), "runs": []}
    grid = asdict(spec)
    grid.pop("sweep_dir")
    man["grid"] = grid
    man["weights"] = sorted(set(man.get("weights", [])) | set(spec.weights))
    man["seeds"] = sorted(set(man.get("seeds", [])) | set(spec.seeds))
    runs = {r["name"]: r for r in man.get("runs", [])}
    for j in jobs:
        r = runs.setdefault(j["name"], {"name": j["name"], "weight": j["weight"], "seed": j["seed"],
                                        "dir": j["name"], "attempts": 0, "history": []})
        r["status"] = "done" if run_state(Path(j["run_dir"])) == "done" else r.get("status", "pending")
        if r["status"] == "running":  # a previous sweep process died while this ran
            r["status"] = "interrupted"
    man["runs"] = sorted(runs.values(), key=lambda r: (r["weight"], r["seed"]))
    return man


def _record(man: dict, res: dict) -> None:
    for r in man["runs"]:
        if r["name"] == res["name"]:
            if res["status"] == "skipped":
                r["status"] = "done"
                return
            r["attempts"] = r.get("attempts", 0) + 1
            r["status"] = res["status"]
            r["error"] = res.get("error")
            r.setdefault("history", []).append({k: res.get(k) for k in ("status", "error", "resumed",
                                                                         "restarted", "time_s")}
                                               | {"time": datetime.now(timezone.utc).isoformat()})
            return


# =============================================================================================
# executors
# =============================================================================================
def run_sweep(spec: SweepSpec, jobs: int | None = None, ray_address: str | None = None,
              progress: bool = True, echo: Callable[[str], None] = print) -> dict[str, Any]:
    """Run (or continue) the sweep; returns the manifest. ``jobs``: parallel processes (default: CPU count)
    or, with Ray, the CPUs of a ``"local"`` instance. ``ray_address``: None (processes), "local" (start a
    local Ray instance), "auto" or a cluster address (``ray.init(address=...)``)."""
    validate(spec)
    root = Path(spec.sweep_dir)
    root.mkdir(parents=True, exist_ok=True)
    all_jobs = spec.jobs()
    man = _init_manifest(spec, all_jobs)
    save_manifest(root, man)
    todo = [j for j in all_jobs if run_state(Path(j["run_dir"])) != "done"]
    n_skip = len(all_jobs) - len(todo)
    if n_skip:
        echo(f"{n_skip} of {len(all_jobs)} runs already finished: skipped")
    jobs = max(1, jobs or os.cpu_count() or 1)
    if not ray_address:  # (a Ray task takes one CPU and the run's own thread settings)
        todo = [with_threads(j, thread_share(jobs, len(todo))) for j in todo]
    ray_started = _ray_connect(ray_address, jobs) if (ray_address and todo) else False
    bar = IterationBar(todo, enabled=progress and bool(todo))

    def started(name: str) -> None:
        for r in man["runs"]:
            if r["name"] == name:
                r["status"] = "running"
        save_manifest(root, man)
        bar.start(name)

    def finished(res: dict) -> None:
        _record(man, res)
        save_manifest(root, man)
        bar.finish(res["name"])
        if res["status"] == "failed":
            echo(f"run {res['name']} failed: {res.get('error')}")

    interrupted = False
    try:
        if not todo:
            pass
        elif ray_address:
            _run_ray(todo, started, finished, bar.poll)
        else:
            _run_processes(todo, jobs, started, finished, bar.poll)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        bar.close()
        save_manifest(root, man)
        if ray_started:
            import ray
            ray.shutdown()
    write_summary(root, man, echo)
    if interrupted:
        raise SweepInterrupted(SweepInterrupted.MESSAGE)
    return man


def last_progress(run_dir: Path) -> dict[str, str] | None:
    """The last row of a run's progress.csv (header and last line only: the file grows while the run trains);
    None if there is none yet or the last line is still being written."""
    try:
        with (Path(run_dir) / "progress.csv").open("rb") as f:
            header = f.readline().decode().strip().split(",")
            f.seek(0, os.SEEK_END)
            f.seek(max(0, f.tell() - 16384))
            lines = f.read().decode(errors="replace").strip().splitlines()
    except OSError:
        return None
    last = lines[-1].split(",") if lines else []
    if len(last) != len(header) or last == header:
        return None
    return dict(zip(header, last))


class IterationBar:
    """One tqdm bar over the PPO iterations of every run to do, read from their progress.csv (the runs train in
    other processes); its postfix names each running run's iteration and latest mean episode return."""

    def __init__(self, jobs: list[dict[str, Any]], enabled: bool = True, every_s: float = 1.0):
        self.dirs = {j["name"]: Path(j["run_dir"]) for j in jobs}
        self.done = {name: self._iteration(d) for name, d in self.dirs.items()}  # resumed runs: where they are
        self.returns: dict[str, str] = {}
        self.running: list[str] = []
        self.every_s, self._last = every_s, 0.0
        self.bar = None
        if enabled:
            from tqdm.auto import tqdm

            total = sum(build_run_config(j).total_iterations for j in jobs)
            self.bar = tqdm(total=total, initial=sum(self.done.values()), desc="sweep", unit="it",
                            dynamic_ncols=True)

    def _iteration(self, run_dir: Path) -> int:
        row = last_progress(run_dir)
        try:
            return int(float(row["iteration"])) if row else 0
        except (KeyError, ValueError):
            return 0

    def start(self, name: str) -> None:
        self.running.append(name)

    def finish(self, name: str) -> None:
        self.poll(force=True)
        if name in self.running:
            self.running.remove(name)
        self._draw()

    def poll(self, force: bool = False) -> None:
        if self.bar is None or (not force and time.monotonic() - self._last < self.every_s):
            return
        self._last = time.monotonic()
        for name in self.running:
            row = last_progress(self.dirs[name])
            if row:
                self.done[name] = self._iteration(self.dirs[name])
                ret = row.get("ep_return_mean", "nan")
                self.returns[name] = f"it {self.done[name]} return {float(ret):.0f}" if ret != "nan" else \
                    f"it {self.done[name]}"
        self._draw()

    def _draw(self) -> None:
        if self.bar is None:
            return
        self.bar.update(sum(self.done.values()) - self.bar.n)
        self.bar.set_postfix_str(" | ".join(f"{n}: {self.returns[n]}" for n in self.running if n in self.returns))

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def thread_share(jobs: int, runs: int, cpus: int | None = None) -> int:
    """Threads for each run: the machine's CPUs divided among the runs that train at once (at least 1; on a
    machine with as many runs as cores, one each)."""
    cpus = cpus or os.cpu_count() or 1
    return max(1, cpus // max(1, min(jobs, runs)))


def with_threads(job: dict[str, Any], threads: int) -> dict[str, Any]:
    """The job with its share of ``threads``: the batched simulator's ``env_kwargs.num_threads`` and the fused
    update's ``update_threads`` (at most 2), unless the sweep's overrides set them.  Neither changes a run's
    result, so a sweep may be resumed on another machine."""
    from exocrutch.ppo.config import SIM_THREADS_KEY, TRUSTED_VEC_ENV_FNS, UPDATE_THREADS

    cfg = build_run_config(job)
    given = {o.split("=", 1)[0].strip() for o in job["overrides"]}
    extra = []
    if cfg.vec_env_fn in TRUSTED_VEC_ENV_FNS and f"env_kwargs.{SIM_THREADS_KEY}" not in given:
        extra.append(f"env_kwargs.{SIM_THREADS_KEY}={threads}")
    if cfg.update_impl == "fused" and "update_threads" not in given:
        extra.append(f"update_threads={min(threads, max(UPDATE_THREADS))}")
    return {**job, "overrides": extra + list(job["overrides"])}


def _run_processes(todo: list[dict], jobs: int, started, finished, tick=lambda: None) -> None:
    """At most ``jobs`` spawned processes at a time, one per run; a process that dies without a result
    (segfault, kill -9, out of memory) counts as a failed run."""
    import multiprocessing as mp

    ctx = mp.get_context("spawn")  # no fork after torch/OpenMP were initialised in this process
    queue = list(todo)
    running: dict[str, tuple[Any, dict]] = {}
    try:
        while queue or running:
            while queue and len(running) < jobs:
                job = queue.pop(0)
                rp = Path(job["log_dir"]) / f"{job['name']}.result.json"
                rp.unlink(missing_ok=True)
                p = ctx.Process(target=_child, args=(job,), name=f"exocrutch-{job['name']}")
                p.start()
                running[job["name"]] = (p, job)
                started(job["name"])
            time.sleep(0.1)
            tick()
            for name in list(running):
                p, job = running[name]
                if p.is_alive():
                    continue
                p.join()
                del running[name]
                finished(_collect(job, p.exitcode))
    except KeyboardInterrupt:
        from exocrutch.ppo.trainer import ignore_interrupts

        with ignore_interrupts():
            _stop_children(running, finished)
        raise
    finally:
        for p, _ in running.values():  # any other exit: stop our own children
            p.terminate()
            p.join(5)


def _stop_children(running: dict[str, tuple[Any, dict]], finished, grace_s: float = 60.0) -> None:
    """Ctrl-C: each child writes its run's resume point and stops (one the terminal's Ctrl-C did not reach, as
    when only this process was signalled, is sent its own); each is recorded "stopped" (or "interrupted" if it
    left no result), not "failed"."""
    import signal

    for p, _ in running.values():
        p.join(1.0)
        if p.is_alive():
            os.kill(p.pid, signal.SIGINT)
    for name in list(running):
        p, job = running.pop(name)
        p.join(grace_s)
        if p.is_alive():
            p.terminate()
            p.join(5)
        finished(_collect(job, p.exitcode, interrupted=True))


def _collect(job: dict, exitcode: int | None, interrupted: bool = False) -> dict:
    """A finished worker's result; one that died without one is "failed" (error.txt), or "interrupted" after a
    Ctrl-C of the sweep (no error: the run resumes from its last checkpoint)."""
    rp = Path(job["log_dir"]) / f"{job['name']}.result.json"
    if rp.is_file():
        try:
            return json.loads(rp.read_text())
        except json.JSONDecodeError:
            pass
    if interrupted:
        return {"name": job["name"], "status": "interrupted", "resumed": False, "restarted": False, "time_s": None,
                "error": None}
    res = {"name": job["name"], "status": "failed", "resumed": False, "restarted": False, "time_s": None,
           "error": f"worker process died (exit code {exitcode}) without a result"}
    run_dir = Path(job["run_dir"])
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "error.txt").write_text(f"{datetime.now(timezone.utc).isoformat()}\n{res['error']}\n")
    _write_result(Path(job["log_dir"]), res)
    return res


def _ray_connect(address: str, jobs: int) -> bool:
    """``ray.init`` for ``address`` ("local": a new local instance with ``jobs`` CPUs); True if this call
    started/connected Ray (and should shut it down)."""
    try:
        import ray
    except ImportError:
        raise SweepError("--ray needs Ray: pip install 'exocrutch[ray]'") from None
    if ray.is_initialized():
        return False
    kw = {"include_dashboard": False, "log_to_driver": False}
    try:
        if address == "local":
            ray.init(num_cpus=jobs, **kw)
        else:
            ray.init(address=address, **kw)
    except Exception as e:  # noqa: BLE001 - ConnectionError, bad address, ...
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise SweepError(f"cannot connect to Ray at {address!r}: {msg}") from None
    return True


def _run_ray(todo: list[dict], started, finished, tick=lambda: None) -> None:
    """One Ray task (1 CPU) per run. The sweep folder must be visible to every node at the same path, and
    exocrutch installed there."""
    import ray

    task = ray.remote(num_cpus=1, max_retries=0)(run_job)
    refs = {}
    for job in todo:
        refs[task.remote(job)] = job
        started(job["name"])
    pending = list(refs)
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1, timeout=1.0)
            tick()
            for ref in done:
                job = refs[ref]
                try:
                    res = ray.get(ref)
                except Exception as e:  # noqa: BLE001 - worker died, task cancelled, ...
                    res = _collect(job, None)
                    res["error"] = f"Ray task failed: {type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}"
                finished(res)
    except KeyboardInterrupt:  # ray.cancel raises KeyboardInterrupt in each task: its trainer keeps its work
        for ref in pending:
            ray.cancel(ref)
        ray.wait(pending, num_returns=len(pending), timeout=60.0)
        for ref in pending:
            finished(_collect(refs[ref], None, interrupted=True))
        raise


def write_summary(root: Path, man: dict, echo: Callable[[str], None] = print) -> str:
    runs = man["runs"]
    counts: dict[str, int] = {}
    for r in runs:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    lines = [f"sweep {root}: " + ", ".join(f"{v} {k}" for k, v in sorted(counts.items()))]
    for r in runs:
        if r["status"] != "done":
            lines.append(f"  {r['name']}: {r['status']}" + (f" -- {r['error']}" if r.get("error") else "")
                         + (f" (see {root / r['dir'] / 'error.txt'})" if r["status"] == "failed" else ""))
    text = "\n".join(lines)
    (root / "summary.txt").write_text(text + "\n")
    for ln in lines:
        echo(ln)
    return text


# =============================================================================================
# reading a sweep
# =============================================================================================
def sweep_runs(sweep_dir: str | Path, weights: list[float] | None = None) -> list[dict[str, Any]]:
    """Runs of a sweep folder (from its manifest): dicts with name, weight, seed, dir (absolute Path),
    status; only those of ``weights`` if given (a weight the sweep does not have is a SweepError)."""
    root = Path(sweep_dir)
    if not root.is_dir():
        raise SweepError(f"sweep folder not found: {root}")
    man = load_manifest(root)
    have = sorted({float(r["weight"]) for r in man.get("runs", [])})
    if weights:
        bad = [w for w in weights if float(w) not in have]
        if bad:
            raise SweepError(f"unknown weight(s) {', '.join(f'{w:g}' for w in bad)}; the sweep has "
                             f"{', '.join(f'{w:g}' for w in have)}")
    out = []
    for r in man.get("runs", []):
        if weights and float(r["weight"]) not in [float(w) for w in weights]:
            continue
        d = root / r["dir"]
        out.append({**r, "dir": d, "status": "done" if (d / "policy.pt").is_file() else r.get("status")})
    return out
