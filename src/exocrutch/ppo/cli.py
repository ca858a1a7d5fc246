"""Plain functions behind ``exocrutch train`` / ``exocrutch export`` (wired into typer in exocrutch.cli)."""

from __future__ import annotations

from datetime import datetime
from pathlib import Path

from .config import ConfigError, PPOConfig, check_trusted, parse_overrides

W_CRUTCH_KWARG = "w_crutch_reaction_force"


def build_config(preset: str, w_crutch: float | None = None, seed: int | None = None,
                 overrides: list[str] | None = None, trust_config: bool = False) -> PPOConfig:
    """Preset ``configs/ppo_<preset>.yaml`` (or a path to a YAML file) + ``key=value`` overrides;
    ``env_kwargs.<name>=value`` overrides merge into env_kwargs; ``w_crutch`` sets
    env_kwargs["w_crutch_reaction_force"].

    A YAML file's ``vec_env_fn`` and ``env_id`` (unless an override replaces them) must be the project's own
    (:func:`~exocrutch.ppo.config.check_trusted`) unless ``trust_config``: a run folder from elsewhere names no
    code that runs."""
    from . import preset_path

    from_file = preset.endswith((".yaml", ".yml"))
    path = Path(preset) if from_file else preset_path(preset)
    base = PPOConfig.from_yaml(path).to_dict()
    ov = parse_overrides(overrides)
    if from_file and not trust_config:
        check_trusted({k: base[k] for k in ("vec_env_fn", "env_id") if k not in ov}, path)
    env_kwargs = dict(base.get("env_kwargs") or {})
    env_kwargs.update(ov.pop("env_kwargs", {}))
    if w_crutch is not None:
        env_kwargs[W_CRUTCH_KWARG] = float(w_crutch)
    if seed is not None:
        ov["seed"] = seed
    return PPOConfig.from_dict(base, env_kwargs=env_kwargs, **ov)


def default_run_dir(cfg: PPOConfig, preset: str) -> Path:
    w = cfg.env_kwargs.get(W_CRUTCH_KWARG)
    tag = f"{Path(preset).stem}" + (f"-w{w:g}" if w is not None else "") + f"-s{cfg.seed}"
    return Path("runs") / f"{tag}-{datetime.now():%Y%m%d-%H%M%S}"


def train_command(preset: str = "paper", w_crutch: float | None = None, seed: int = 0,
                  run_dir: Path | None = None, resume: Path | None = None,
                  overrides: list[str] | None = None, trust_config: bool = False) -> Path:
    """Train (or resume the run folder ``resume`` -- its saved config is the base, ``overrides`` may
    change ``total_iterations``, also of a finished run).  Returns the final policy path."""
    from .trainer import train

    if resume is not None:
        resume = Path(resume)
        saved = resume / "config.yaml"
        if not saved.is_file():
            raise ConfigError(f"cannot resume: {saved} not found")
        cfg = build_config(str(saved), w_crutch, None, overrides, trust_config)
        if seed not in (None, 0) and seed != cfg.seed:
            cfg = cfg.with_overrides(seed=seed)  # differs -> train() reports the mismatch
        return train(cfg, resume, resume=True)
    cfg = build_config(preset, w_crutch, seed, overrides, trust_config)
    return train(cfg, Path(run_dir) if run_dir is not None else default_run_dir(cfg, preset))


def export_command(run: Path, onnx: Path) -> Path:
    """Export ``run`` (run folder or policy.pt) to ONNX at ``onnx``."""
    from .export import export_onnx

    return export_onnx(run, onnx)


def convert_command(paths: list[Path]) -> list[tuple[Path, bool]]:
    """Convert version-1 (pickle) policy / checkpoint files, or run folders' files, to the safe format in place;
    returns (file, converted) pairs (False: already safe).  Stops at the first file it cannot convert."""
    from .legacy import convert_file, files_to_convert

    return [(f, convert_file(f)) for p in paths for f in files_to_convert(p)]
