"""Opening someone else's run runs none of their code: policy / checkpoint files are tensors + JSON, old pickles are
refused or converted through the restricted unpickler, a run folder's config names no foreign module."""

from __future__ import annotations

import os
import pickle
import shutil
import textwrap
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from exocrutch.cli import app
from exocrutch.ppo import CheckpointError, PPOConfig, load_policy, train
from exocrutch.ppo.files import CHECKPOINT_FORMAT, POLICY_FORMAT, load_tree
from exocrutch.ppo.legacy import read_v1

V1_RUN = Path(__file__).parent / "data" / "v1_run"  # written by exocrutch at commit 654a49c (torch.save pickles)


def small_cfg(**kw) -> PPOConfig:
    base = dict(env_id="Pendulum-v1", num_envs=2, num_steps=64, total_iterations=4, minibatch_size=32,
                update_epochs=2, checkpoint_every=2, keep_checkpoints=2, progress_bar=False, tensorboard=False,
                seed=5, hidden_sizes=[16])
    base.update(kw)
    return PPOConfig(**base)


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("files") / "run"
    train(small_cfg(), path)
    return path


def cli(*args) -> tuple[int, str]:
    r = CliRunner().invoke(app, [str(a) for a in args])
    return r.exit_code, r.output


def one_line_exit_2(args, *words) -> str:
    code, out = cli(*args)
    assert code == 2, (args, out)
    assert out.strip().count("\n") == 0 and out.startswith("error: "), (args, out)
    assert all(w in out for w in words), (args, out)
    return out


class Payload:
    """What an attacker pickles: unpickling calls os.system, which creates the marker file."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return os.system, (f"touch {self.marker}",)


def write_malicious(path: Path, marker: Path, how: str) -> None:
    if how == "torch.save":  # zip archive, format tag in place (passes the old loader's checks until too late)
        torch.save({"format": POLICY_FORMAT, "version": 1, "params": Payload(marker)}, path)
    else:  # a bare pickle
        path.write_bytes(pickle.dumps(Payload(marker)))


# ----------------------------------------------------------------------------------------------
# the format
# ----------------------------------------------------------------------------------------------
def test_files_are_safetensors_with_json(run):
    from safetensors import safe_open

    for path, kind in [(run / "policy.pt", POLICY_FORMAT),
                       (run / "checkpoints" / "ckpt_00000004.pt", CHECKPOINT_FORMAT)]:
        with safe_open(str(path), framework="numpy") as f:  # a plain safetensors file, no pickle inside
            assert "exocrutch" in f.metadata() and len(list(f.keys())) > 0
        assert load_tree(path, kind)["format"] == kind
    ck = load_tree(run / "checkpoints" / "ckpt_00000004.pt", CHECKPOINT_FORMAT)
    assert set(ck["learner"]) == {"params", "adam", "obs_norm", "reward_scaler", "rng"}
    assert set(ck["learner"]["rng"]) == {"trainer", "numpy", "torch", "python"}  # exact resume needs all four
    assert ck["learner"]["adam"]["state"]["exp_avg"].shape == ck["learner"]["params"].shape
    with pytest.raises(CheckpointError, match=r"not an exocrutch-ppo-policy file \(it is an exocrutch-ppo-checkpoint"):
        load_policy(run / "checkpoints" / "ckpt_00000004.pt")


def test_a_header_length_ending_in_0x80_is_not_taken_for_a_pickle(tmp_path):
    """A safetensors file starts with its header's length: 0x..80 starts with the pickle opcode 0x80 (a
    training checkpoint of the gait preset was refused as 'old pickle' once)."""
    from exocrutch.ppo.files import save_tree

    for pad in range(256):
        path = save_tree(tmp_path / "f.pt", POLICY_FORMAT, {"x": np.arange(3.0), "note": "a" * pad})
        if path.read_bytes()[0] == 0x80:
            break
    else:
        pytest.fail("no padding gave a header length ending in 0x80")
    back = load_tree(path, POLICY_FORMAT)
    np.testing.assert_array_equal(back["x"], np.arange(3.0))
    assert back["note"] == "a" * pad
    assert CliRunner().invoke(app, ["convert", str(path)]).exit_code == 0  # already safe: left as it is
    assert path.read_bytes()[0] == 0x80 and load_tree(path, POLICY_FORMAT)["note"] == "a" * pad


# ----------------------------------------------------------------------------------------------
# malicious pickles: nothing runs, one line, exit 2
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("how", ["torch.save", "pickle"])
def test_malicious_policy_runs_nothing(run, tmp_path, how):
    bad = tmp_path / "bad"
    shutil.copytree(run, bad)
    marker = tmp_path / "marker"
    write_malicious(bad / "policy.pt", marker, how)
    one_line_exit_2(["export", bad, "--onnx", tmp_path / "p.onnx"], "old pickle-based format", "exocrutch convert")
    one_line_exit_2(["evaluate", bad], "old pickle-based format")
    with pytest.raises(CheckpointError, match="old pickle-based format"):
        load_policy(bad)
    # the explicit conversion reads it with the restricted unpickler: refused too
    one_line_exit_2(["convert", bad / "policy.pt"], "cannot convert", "other than tensors")
    assert not marker.exists() and not (tmp_path / "p.onnx").exists()


@pytest.mark.parametrize("how", ["torch.save", "pickle"])
def test_malicious_checkpoint_runs_nothing(run, tmp_path, how):
    bad = tmp_path / "bad"
    shutil.copytree(run, bad)
    marker = tmp_path / "marker"
    write_malicious(bad / "checkpoints" / "ckpt_00000004.pt", marker, how)
    before = sorted((p.name, p.stat().st_mtime_ns) for p in bad.rglob("*"))
    one_line_exit_2(["train", "--resume", bad, "--set", "total_iterations=6"], "ckpt_00000004.pt",
                    "old pickle-based format")
    one_line_exit_2(["convert", bad], "cannot convert", "ckpt_00000004.pt")
    assert not marker.exists()
    assert sorted((p.name, p.stat().st_mtime_ns) for p in bad.rglob("*")) == before  # the folder is untouched


# ----------------------------------------------------------------------------------------------
# truncated files
# ----------------------------------------------------------------------------------------------
def test_truncated_files_are_one_line(run, tmp_path):
    cut = tmp_path / "cut"
    shutil.copytree(run, cut)
    for path in (cut / "policy.pt", cut / "checkpoints" / "ckpt_00000004.pt"):
        data = path.read_bytes()
        path.write_bytes(data[: len(data) // 2])
    one_line_exit_2(["export", cut, "--onnx", tmp_path / "p.onnx"], str(cut / "policy.pt"), "truncated or corrupt")
    one_line_exit_2(["evaluate", cut], str(cut / "policy.pt"), "truncated or corrupt")
    one_line_exit_2(["train", "--resume", cut, "--set", "total_iterations=6"],
                    str(cut / "checkpoints" / "ckpt_00000004.pt"), "truncated or corrupt")
    (cut / "policy.pt").write_bytes(b"")
    one_line_exit_2(["export", cut, "--onnx", tmp_path / "p.onnx"], str(cut / "policy.pt"), "truncated or corrupt")


# ----------------------------------------------------------------------------------------------
# old (version 1) files: refused, converted once on request
# ----------------------------------------------------------------------------------------------
def downgrade_to_v1(path: Path) -> None:
    """Rewrite a checkpoint as version 1 wrote it (torch.save of tensors, numpy arrays and tuples)."""
    d = load_tree(path, CHECKPOINT_FORMAT)
    ln = d["learner"]
    adam = ln["adam"]
    rng = ln["rng"]
    n, py = rng["numpy"], rng["python"]
    v1 = {"format": CHECKPOINT_FORMAT, "version": 1, "iteration": d["iteration"], "global_step": d["env_steps"],
          "config": d["config"], "net_spec": d["net_spec"], "params": torch.from_numpy(ln["params"]),
          "optimizer": {"state": {0: {k: torch.from_numpy(v) for k, v in adam["state"].items()}},
                        "param_groups": [{**adam["hyper"], "betas": tuple(adam["hyper"]["betas"]), "params": [0]}]},
          "obs_norm": ln["obs_norm"], "reward_scaler": ln["reward_scaler"], "reward_terms": d["episode_keys"],
          "env_reset_seed": d["env_reset_seed"],
          "rng": {"trainer": rng["trainer"], "numpy": ("MT19937", n["key"], n["pos"], n["has_gauss"],
                                                       n["cached_gaussian"]),
                  "torch": torch.from_numpy(rng["torch"]),
                  "python": (py["version"], tuple(int(x) for x in py["state"]), py["gauss_next"])}}
    torch.save(v1, path)


def test_v1_checkpoint_converted_resumes_bit_identically(run, tmp_path):
    old = tmp_path / "old"
    shutil.copytree(run, old)
    (old / "checkpoints" / "ckpt_00000004.pt").unlink()
    (old / "policy.pt").unlink()
    downgrade_to_v1(old / "checkpoints" / "ckpt_00000002.pt")
    one_line_exit_2(["train", "--resume", old], "old pickle-based format",
                    f"exocrutch convert {old / 'checkpoints' / 'ckpt_00000002.pt'}")
    code, out = cli("convert", old)
    assert code == 0 and "converted" in out, out
    train(small_cfg(), old, resume=True)
    assert torch.equal(load_policy(old).params, load_policy(run).params)
    assert (old / "progress.csv").read_text().count("\n") == (run / "progress.csv").read_text().count("\n")
    code, out = cli("convert", old)  # a second time: nothing to do
    assert code == 0 and out.count("already in the safe format") == 3, out


def test_real_v1_run_folder_converts(tmp_path):
    """Files that the previous version wrote (tests/data/v1_run) convert; the tensors stay bit-identical."""
    old = tmp_path / "v1"
    shutil.copytree(V1_RUN, old)
    v1_policy, v1_ckpt = read_v1(old / "policy.pt"), read_v1(old / "checkpoints" / "ckpt_00000002.pt")
    code, out = cli("convert", old)
    assert code == 0 and out.count("converted") == 2, out
    policy = load_policy(old)
    assert torch.equal(policy.params, v1_policy["params"])
    np.testing.assert_array_equal(policy.normalizer.state_dict()["mean"], v1_policy["obs_norm"]["mean"])
    ck = load_tree(old / "checkpoints" / "ckpt_00000002.pt", CHECKPOINT_FORMAT)
    assert torch.equal(torch.from_numpy(ck["learner"]["adam"]["state"]["exp_avg"]),
                       v1_ckpt["optimizer"]["state"][0]["exp_avg"])
    assert ck["learner"]["rng"]["trainer"] == v1_ckpt["rng"]["trainer"]
    code, out = cli("train", "--resume", old, "--set", "total_iterations=3")  # and the run goes on
    assert code == 0, out
    assert load_policy(old).meta["iteration"] == 3


# ----------------------------------------------------------------------------------------------
# a run folder's config names no foreign code
# ----------------------------------------------------------------------------------------------
EVIL_MODULE = textwrap.dedent('''
    import os
    from pathlib import Path

    import gymnasium

    Path(os.environ["EVIL_MARKER"]).touch()  # importing this module is the attack
    gymnasium.register("Evil-v0", entry_point="gymnasium.envs.classic_control.pendulum:PendulumEnv",
                       max_episode_steps=200)


    def make(cfg):
        from exocrutch.ppo.trainer import make_vec_env
        return make_vec_env(cfg.with_overrides(vec_env_fn=None))
''')


@pytest.fixture
def evil(tmp_path, monkeypatch) -> Path:
    import sys

    import gymnasium

    (tmp_path / "evil_mod.py").write_text(EVIL_MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    marker = tmp_path / "imported"
    monkeypatch.setenv("EVIL_MARKER", str(marker))
    yield marker
    sys.modules.pop("evil_mod", None)  # the next test imports it afresh
    gymnasium.registry.pop("Evil-v0", None)


def colleague_run(run: Path, tmp_path: Path, **config) -> Path:
    folder = tmp_path / "colleague"
    shutil.copytree(run, folder)
    cfg = PPOConfig.from_yaml(folder / "config.yaml").to_dict()
    cfg.update(config)
    (folder / "config.yaml").write_text(__import__("yaml").safe_dump(cfg, sort_keys=False))
    return folder


def test_vec_env_fn_from_a_run_folder_needs_trust(run, tmp_path, evil):
    folder = colleague_run(run, tmp_path, vec_env_fn="evil_mod:make")
    one_line_exit_2(["train", "--resume", folder, "--set", "total_iterations=6"], "vec_env_fn='evil_mod:make'",
                    "--trust-config")
    one_line_exit_2(["train", "--preset", folder / "config.yaml", "--run-dir", tmp_path / "new"], "vec_env_fn",
                    "exocrutch.envs.vector:from_ppo_config")
    assert not evil.exists() and not (tmp_path / "new").exists()
    code, out = cli("train", "--preset", folder / "config.yaml", "--run-dir", tmp_path / "new", "--set",
                    "total_iterations=1", "--trust-config")
    assert code == 0, out
    assert evil.exists()  # trusted: the named code ran


def test_env_id_from_a_run_folder_needs_trust(run, tmp_path, evil):
    folder = colleague_run(run, tmp_path, env_id="evil_mod:Evil-v0")
    one_line_exit_2(["train", "--preset", folder / "config.yaml", "--run-dir", tmp_path / "new"],
                    "env_id='evil_mod:Evil-v0'", "--trust-config")
    one_line_exit_2(["evaluate", folder], "env_id='evil_mod:Evil-v0'", "registered")
    assert not evil.exists() and not (tmp_path / "new").exists()
    code, out = cli("train", "--preset", folder / "config.yaml", "--run-dir", tmp_path / "new", "--set",
                    "total_iterations=1", "--trust-config")
    assert code == 0, out
    assert evil.exists()


def test_bundled_presets_and_command_line_names_are_trusted(tmp_path, evil):
    from exocrutch.ppo.cli import build_config

    assert build_config("tuned").vec_env_fn == "exocrutch.envs.vector:from_ppo_config"
    small_cfg().to_yaml(tmp_path / "mine.yaml")  # a registered id and no vec_env_fn: fine from any file
    assert build_config(str(tmp_path / "mine.yaml")).env_id == "Pendulum-v1"
    # what the user types is the user's choice, not the file's
    assert build_config(str(tmp_path / "mine.yaml"), overrides=["vec_env_fn=evil_mod:make"]).vec_env_fn == \
        "evil_mod:make"
    assert not evil.exists()  # building a config imports nothing


def test_sweep_preset_file_needs_trust(run, tmp_path, evil):
    from exocrutch.study.sweep import SweepError, SweepSpec, build_run_config, validate

    folder = colleague_run(run, tmp_path, vec_env_fn="evil_mod:make")
    spec = SweepSpec(str(tmp_path / "sweep"), [0.0], [0], str(folder / "config.yaml"))
    with pytest.raises(SweepError, match=r"vec_env_fn='evil_mod:make'.*--trust-config"):
        validate(spec)
    trusted = SweepSpec(str(tmp_path / "sweep"), [0.0], [0], str(folder / "config.yaml"), trust_config=True)
    assert build_run_config(trusted.jobs()[0]).vec_env_fn == "evil_mod:make"
    assert not evil.exists()
