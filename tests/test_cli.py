"""The command line as a user meets it: every command walked through its bad inputs (one line, exit 2, nothing
written), ``play`` live and to a video, a single run folder for table/plot/report, the sweep's progress, and
MUJOCO_GL left alone by the import and picked when rendering starts."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from exocrutch.cli import main

TINY = ["--set", "num_steps=128", "--set", "minibatch_size=64", "--set", "update_epochs=1",
        "--set", "env_kwargs.preset=tuned"]


def cli(args, capsys) -> tuple[int, str, str]:
    """Run the console script's ``main`` in this process: (exit status, stdout, stderr)."""
    try:
        main([str(a) for a in args])
        code = 0
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else 1
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    """A one-run sweep (baseline, seed 0, 3 tiny iterations) made by the CLI in a subprocess (as a user runs
    it), and its stderr: the progress bar."""
    root = tmp_path_factory.mktemp("cli") / "sweep"
    r = subprocess.run([sys.executable, "-m", "exocrutch.cli", "sweep", str(root), "--weights", "0", "--seeds", "0",
                        "--small", "--jobs", "1", *TINY], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    return root, r.stderr


def snapshot(*roots: Path) -> dict[str, int]:
    return {str(p): p.stat().st_mtime_ns for root in roots for p in Path(root).rglob("*")}


def test_every_command_refuses_bad_input_in_one_line(sweep, tmp_path, capsys, monkeypatch):
    root, _ = sweep
    run = root / "w0-s0"
    nope = tmp_path / "nope"
    half = tmp_path / "half"  # a run folder that never finished: config.yaml, nothing else
    half.mkdir()
    (half / "config.yaml").write_text("seed: 0\n")
    bare = tmp_path / "bare"
    bare.mkdir()
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot><link")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    out = tmp_path / "out"  # no case may create it
    cases = [
        # usage errors: unknown command / option, a value of the wrong type, a missing argument
        (["bogus"], "No such command 'bogus'"),
        (["train", "--seed", "abc"], "--seed 'abc'"),
        (["train", "--nope"], "No such option: --nope"),
        (["render"], "Missing argument 'run'"),
        # model
        (["model", "--urdf", nope / "x.urdf"], "subject URDF not found"),
        (["model", "--urdf", "humanSubject09.urdf"], "bundled subject: humanSubject01_48dof.urdf"),
        (["model", "--urdf", broken], "malformed URDF"),
        (["model", "--stand-seconds", "-1"], "--stand-seconds -1 must be >= 0"),
        (["model", "--stand-seconds", "nan"], "--stand-seconds nan must be a finite number >= 0"),
        (["model", "--out", out / "m.txt"], "must end in .xml"),
        (["model", "--out", tmp_path], "is a folder"),
        (["model", "--image", out / "m.bmp"], "must end in .png or .jpg"),
        # train
        (["train", "--preset", "nope", "--run-dir", out], "unknown preset 'nope'"),
        (["train", "--set", "no_such_field=1", "--run-dir", out], "unknown config field"),
        (["train", "--set", "seed", "--run-dir", out], "must look like key=value"),
        (["train", "--set", "env_kwargs.urdf=missing.urdf", "--run-dir", out], "missing.urdf: subject URDF not found"),
        (["train", "--set", "env_kwargs.xml_file=missing.xml", "--run-dir", out], "missing.xml: model XML not found"),
        (["train", "--set", "env_kwargs.w_walkk=1", "--run-dir", out], "unknown environment option"),
        (["train", "--w-crutch", "-1", "--run-dir", out], "--w-crutch -1 must be >= 0"),
        # non-finite numbers and non-booleans, on every path a number takes into training
        (["train", "--w-crutch", "nan", "--run-dir", out], "--w-crutch nan must be a finite number >= 0"),
        (["train", "--w-crutch", "inf", "--run-dir", out], "--w-crutch inf must be a finite number >= 0"),
        (["train", "--w-crutch", "1e400", "--run-dir", out], "--w-crutch inf must be a finite number >= 0"),
        (["train", "--set", "env_kwargs.w_crutch_reaction_force=.nan", "--run-dir", out],
         "w_crutch_reaction_force=nan is not allowed: it must be a finite number >= 0"),
        (["train", "--set", "env_kwargs.desired_velocity=.inf", "--run-dir", out],
         "desired_velocity=inf is not allowed: it must be a finite number"),
        (["train", "--set", "env_kwargs.c_walk=1e400", "--run-dir", out], "c_walk='1e400' is not allowed"),
        (["train", "--set", "env_kwargs.healthy_z_range=[0.5, .nan]", "--run-dir", out],
         "must be a pair of finite numbers"),
        (["train", "--set", "env_kwargs.frontal_plane='no'", "--run-dir", out],
         "frontal_plane='no' is not allowed: it must be true or false"),
        (["train", "--set", "learning_rate=1e400", "--run-dir", out], "learning_rate='1e400': must be finite"),
        (["train", "--set", "clip_coef=.nan", "--run-dir", out], "clip_coef=nan: must be finite"),
        (["train", "--set", "norm_obs='no'", "--run-dir", out], "norm_obs='no': must be true or false"),
        (["train", "--resume", nope], "run folder not found"),
        (["train", "--run-dir", run], "already exists"),
        # export
        (["export", nope, "--onnx", out / "p.onnx"], "no policy.pt"),
        (["export", run, "--onnx", out / "p.txt"], "must end in .onnx"),
        # convert
        (["convert", nope], "file not found"),
        (["convert", bare], "no policy.pt or checkpoints"),
        # sweep
        (["sweep", out, "--weights", "0,abc"], "not a comma-separated list"),
        (["sweep", out, "--weights", "-1"], "weights must be finite numbers >= 0"),
        (["sweep", out, "--weights", "nan"], "--weights: 'nan' must be finite numbers"),
        (["sweep", out, "--weights", "0,1e400"], "--weights: '0,1e400' must be finite numbers"),
        (["sweep", out, "--seeds", "inf"], "not a comma-separated list"),
        (["sweep", out, "--set", "env_kwargs.c_walk=.nan"], "c_walk=nan is not allowed"),
        (["sweep", out, "--weights", "0,0"], "must not repeat"),
        (["sweep", out, "--seeds", "1.5"], "must be integers"),
        (["sweep", out, "--jobs", "0"], "--jobs must be >= 1"),
        (["sweep", out, "--set", "no_such_field=1"], "unknown config field"),
        (["sweep", out, "--preset", "nope"], "unknown preset"),
        (["sweep", out, "--env-preset", "nope"], "unknown preset 'nope'"),
        (["sweep", out, "--set", "env_kwargs.w_walkk=1"], "unknown environment option"),
        (["sweep", out, "--set", "env_kwargs.urdf=missing.urdf"], "missing.urdf: subject URDF not found"),
        # evaluate
        (["evaluate", nope], "run folder not found"),
        (["evaluate", half], "no policy.pt"),
        (["evaluate", run, "--episodes", "0"], "--episodes 0 must be >= 1"),
        (["evaluate", run, "--seeds", "a,b"], "not a comma-separated list"),
        (["evaluate", run, "--weight", "-1"], "--weight -1 must be >= 0"),
        (["evaluate", run, "--weight", "inf"], "--weight inf must be a finite number >= 0"),
        (["evaluate", run, "--gait", "min_step=0.1"], "unknown gait criterion 'min_step=0.1'"),
        (["evaluate", run, "--gait", "max_cadence=fast"], "'fast' is not a number"),
        # select
        (["select", nope], "not a run folder with checkpoints"),
        (["select", half], "not a run folder with checkpoints"),
        (["select", run, "--episodes", "0"], "--episodes 0 must be >= 1"),
        (["select", run, "--seeds", "a,b"], "not a comma-separated list"),
        (["select", run, "--rule", "best"], "--rule 'best' must be one of: latest, steadiest"),
        (["select", run, "--gait", "min_step=0.1"], "unknown gait criterion 'min_step=0.1'"),
        # table
        (["table", nope], "sweep folder not found"),
        (["table", bare], "neither a sweep nor a run folder"),
        (["table", root, "--weights", "5e4"], "unknown weight"),
        (["table", root, "--boot", "0"], "--boot 0 must be >= 1"),
        (["table", half], "no finished run"),
        # plot
        (["plot", nope], "sweep folder not found"),
        (["plot", half], "no run has a progress.csv"),
        (["plot", root, "--weights", "5e4"], "unknown weight"),
        (["plot", root, "--window", "0"], "--window 0 must be >= 1"),
        # render
        (["render", nope], "run folder not found"),
        (["render", half], "no policy.pt"),
        (["render", root, "--weight", "3e4"], "unknown weight"),
        (["render", root, "--seed", "7"], "no run with weight 0 and seed 7"),
        (["render", run, "--camera", "top"], "--camera 'top': allowed side, front"),
        (["render", run, "--frames", "0"], "--frames 0 must be >= 1"),
        (["render", run, "--seconds", "0"], "--seconds 0 must be > 0"),
        (["render", run, "--seconds", "nan"], "--seconds nan must be a finite number > 0"),
        (["render", run, "--strip-start", "inf"], "--strip-start inf must be a finite number >= 0"),
        # report
        (["report", nope], "sweep folder not found"),
        (["report", half], "no finished run"),
        (["report", root, "--episodes", "0"], "--episodes 0 must be >= 1"),
        (["report", root, "--out", out / "r.txt"], "must end in .html"),
        # play
        (["play", nope], "run folder not found"),
        (["play", half], "no policy.pt"),
        (["play", run, "--camera", "top"], "--camera 'top': allowed side, front"),
        (["play", run, "--seconds", "0"], "--seconds 0 must be > 0"),
        (["play", run, "--seconds", "inf"], "--seconds inf must be a finite number > 0"),
        (["play", run, "--fps", "0"], "--fps 0 must be >= 1"),
        (["play", run, "--video", out / "v.avi"], "must end in .mp4"),
        (["play", run], "needs a display"),  # live, without a display
        # stress and users (their own tests: test_stress.py, test_users.py)
        (["stress", nope], "sweep folder not found"),
        (["stress", root, "--episodes", "0"], "--episodes 0 must be >= 1"),
        (["recovery", nope], "folder not found"),  # its own tests: test_recovery.py
        (["recovery", run, "--speed", "-1"], "--speed -1.0 is not allowed"),
        (["users", nope], "--out is needed with runs"),
        (["users", "--n", "0"], "n=0 is not allowed"),
        (["fit", nope, "--user", "clinic-02", "--out", out / "fit"], "run folder not found"),
        (["fit", half, "--user", "clinic-02", "--out", out / "fit"], "no policy.pt"),
        (["fit", run, "--out", out / "fit"], "give either --user NAME or --height and --mass"),
    ]
    before = snapshot(root, tmp_path)
    for args, words in cases:
        code, _, err = cli(args, capsys)
        assert code == 2, (args, err)
        assert err.startswith("error: ") and err.strip().count("\n") == 0, (args, err)  # one line, no traceback
        assert words in err, (args, err)
    assert snapshot(root, tmp_path) == before and not out.exists()  # nothing written
    commands = {args[0] for args, _ in cases}
    from exocrutch.cli import app

    assert commands == {c.name or c.callback.__name__ for c in app.registered_commands} | {"bogus"}  # every one


def test_bad_mujoco_gl_is_one_line_and_import_leaves_it_alone(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    r = subprocess.run([sys.executable, "-m", "exocrutch.cli", "model"], capture_output=True, text=True,
                       env={**env, "MUJOCO_GL": "nosuch"})
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "MUJOCO_GL='nosuch'" in r.stderr
    assert "egl, osmesa, glfw" in r.stderr
    code = ("import os, exocrutch, exocrutch.envs, exocrutch.render; assert 'MUJOCO_GL' not in os.environ; "
            "e = exocrutch.envs.ExoCrutchEnv(render_mode='rgb_array', width=64, height=48); e.reset(seed=0); "
            "f = e.render(); print(e.viewer.backend, f.shape, f.std() > 5)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    backend, rest = r.stdout.split(" ", 1)
    assert backend in ("egl", "osmesa") and rest.strip() == "(48, 64, 3) True"  # picked at the first frame


def test_help_lists_every_command(capsys):
    code, out, _ = cli(["--help"], capsys)
    assert code == 0
    for command in ("model", "train", "export", "convert", "sweep", "evaluate", "select", "table", "plot", "render",
                    "report", "play"):
        assert command in out


def test_sweep_shows_iterations_and_writes_logs_and_tensorboard(sweep):
    root, stderr = sweep
    assert "sweep" in stderr and "3/3" in stderr, stderr  # one bar over all runs' iterations
    log = (root / "logs" / "w0-s0.log").read_text()
    assert "iteration 3/3: mean episode return" in log
    assert list((root / "w0-s0" / "tb").glob("events.out.tfevents.*")), "no TensorBoard log"


def test_play_video_shows_the_loads(sweep, tmp_path, capsys):
    import imageio.v2 as iio2

    root, _ = sweep
    video = tmp_path / "play.mp4"
    code, out, err = cli(["play", root, "--video", video, "--seconds", "0.4"], capsys)
    assert code == 0, err
    frames = iio2.mimread(video, memtest=False)
    assert len(frames) == 10 and frames[0].shape == (480, 640, 3) and "10 frames of 40 steps" in out
    # the loads' text box (dark, top right) over the bright sky, where the top left is sky alone
    box, sky = frames[-1][10:150, 400:630].mean(), frames[-1][10:150, 10:200].mean()
    assert box < sky - 30


def test_loads_text_reads_the_sensors():
    from exocrutch.envs import ExoCrutchEnv
    from exocrutch.study.play import loads_text

    e = ExoCrutchEnv(preset="tuned")
    e.reset(seed=0)
    for _ in range(100):
        e.step(np.zeros(10))
    labels, values = loads_text(e.data, e.sim.body_weight)
    assert labels.splitlines() == ["time", "crutch R", "crutch L", "foot R", "foot L", "CoM speed"]
    crutch_r = e.data.sensor("crutch_r_force").data[0]
    assert values.splitlines()[0] == "1.00 s"
    assert values.splitlines()[1].split() == [f"{crutch_r:.0f}", "N", f"{100 * crutch_r / e.sim.body_weight:.0f}",
                                              "%", "BW"]


def test_play_live_drives_mujocos_viewer(sweep, monkeypatch, capsys):
    """Headless, with a stand-in for mujoco.viewer.launch_passive: the policy plays in the env's own model and
    data, the viewer is synced every step and shows the loads as labels of its user scene."""
    import contextlib

    import mujoco.viewer

    root, _ = sweep
    seen = {"sync": 0, "labels": []}

    class FakeHandle:
        def __init__(self, model):
            self.user_scn = mujoco.MjvScene(model, maxgeom=10)
            self.cam = mujoco.MjvCamera()

        def is_running(self):
            return True

        def lock(self):
            return contextlib.nullcontext()

        def sync(self):
            seen["sync"] += 1
            seen["labels"].append([self.user_scn.geoms[i].label for i in range(self.user_scn.ngeom)])

        def close(self):
            pass

    def launch_passive(model, data, **kw):
        return FakeHandle(model)

    monkeypatch.setenv("DISPLAY", ":99")
    monkeypatch.setattr("glfw.init", lambda: True)
    monkeypatch.setattr(mujoco.viewer, "launch_passive", launch_passive)
    code, out, err = cli(["play", root, "--seconds", "0.1"], capsys)
    assert code == 0, err
    assert "played 10 steps" in out and seen["sync"] == 11  # a reset and 10 steps
    crutches, feet = seen["labels"][-1]
    assert crutches.startswith("crutch R ") and " L " in crutches and "% BW" in crutches
    assert feet.startswith("foot R ")


def test_table_plot_report_take_a_single_run_folder(sweep, tmp_path, capsys):
    root, _ = sweep
    run = root / "w0-s0"
    code, out, err = cli(["table", run, "--episodes", "1", "--steps", "50", "--boot", "100", "--out", tmp_path],
                         capsys)
    assert code == 0, err
    row = next(ln for ln in out.splitlines() if ln.startswith("| No crutch loss"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1:3] == ["1", "3"]  # n = 1 seed, 3 iterations trained
    assert "±" not in row and "With n = 1" in out  # no made-up spread
    code, _, err = cli(["plot", run, "--out", tmp_path], capsys)
    assert code == 0, err
    code, _, err = cli(["report", run, "--out", tmp_path / "r.html", "--no-render"], capsys)
    assert code == 0, err
    page = (tmp_path / "r.html").read_text()
    assert "With n = 1" in page and "Iterations" in page


def test_sweep_runs_select_when_its_preset_asks(sweep):
    """The default preset (gait_frontal) asks for `select` after training: `sweep` then `table` is the pipeline."""
    import json

    root, _ = sweep
    sel = json.loads((root / "w0-s0" / "selection.json").read_text())
    assert sel["rule_name"] == "steadiest" and len(sel["validation_seeds"]) == 1  # the preset's rule, --small's 1
    assert "validation episodes" in (root / "logs" / "w0-s0.log").read_text()


def test_help_texts_show_real_defaults(capsys):
    """Defaults a user can read (no internal names), every environment preset listed from envs.config.PRESETS."""
    from exocrutch.envs.config import PRESETS

    _, sweep_help, _ = cli(["sweep", "--help"], capsys)
    text = " ".join(sweep_help.replace("│", " ").split())
    assert "study.PAPER" not in text and "default: 0,40000" in text and "default: gait_frontal" in text
    assert "environment preset (" + " | ".join(PRESETS) + ")" in text
    _, select_help, _ = cli(["select", "--help"], capsys)
    text = " ".join(select_help.replace("│", " ").split())
    assert "default: the run's validation_episodes" in text and "default: the run's selection_rule" in text
    _, train_help, _ = cli(["train", "--help"], capsys)
    assert "default: gait_frontal" in " ".join(train_help.replace("│", " ").split())


def test_ctrl_c_stops_a_sweep_cleanly_and_the_same_command_continues(tmp_path):
    """Ctrl-C (SIGINT to the terminal's process group) during a sweep's first iterations: one line saying how to
    go on, no worker traceback, the run "stopped" with its resume point (not "failed", no error.txt); the same
    command then finishes it."""
    import json
    import signal
    import time

    root = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "exocrutch.cli", "sweep", str(root), "--weights", "0", "--jobs", "1", *TINY,
           "--set", "num_envs=1", "--set", "total_iterations=12", "--set", "checkpoint_every=10",
           "--set", "select_after_training=false"]
    # as a terminal starts it: SIGINT at its default, even where this suite runs as a background job of a
    # non-interactive shell (`cmd &`), whose children inherit SIGINT ignored
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    progress = root / "w0-s0" / "progress.csv"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (progress.is_file() and len(progress.read_text().splitlines()) > 2):
        time.sleep(0.05)
    os.killpg(p.pid, signal.SIGINT)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert "stopped; run the same command to continue" in err and "Traceback" not in out + err, err
    man = json.loads((root / "sweep.json").read_text())
    assert [r["status"] for r in man["runs"]] == ["stopped"]
    assert not (root / "w0-s0" / "error.txt").exists()
    assert (root / "w0-s0" / "checkpoints" / "stopped.pt").is_file()
    assert "stopped in iteration" in (root / "logs" / "w0-s0.log").read_text()
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert [r["status"] for r in json.loads((root / "sweep.json").read_text())["runs"]] == ["done"]


def test_evaluate_writes_beside_a_committed_evaluation(sweep, tmp_path, capsys):
    """A run whose evaluation.json git tracks (results/...) keeps it: evaluate writes evaluation.local.json beside
    it; --overwrite replaces the committed file."""
    import shutil

    root, _ = sweep
    run = tmp_path / "repo" / "run"
    shutil.copytree(root / "w0-s0", run, ignore=shutil.ignore_patterns("checkpoints", "tb"))
    assert cli(["evaluate", run, "--episodes", "1", "--steps", "20"], capsys)[0] == 0
    git = ["git", "-c", "user.name=t", "-c", "user.email=t@t", "-C", str(run.parent)]
    subprocess.run(git + ["init", "-q"], check=True)
    subprocess.run(git + ["add", "run/evaluation.json"], check=True)
    subprocess.run(git + ["commit", "-q", "-m", "results"], check=True)
    committed = (run / "evaluation.json").read_bytes()
    code, out, err = cli(["evaluate", run, "--episodes", "1", "--steps", "30"], capsys)
    assert code == 0, err
    assert "evaluation.local.json (beside the committed evaluation.json" in out
    assert (run / "evaluation.json").read_bytes() == committed and (run / "evaluation.local.csv").is_file()
    assert cli(["evaluate", run, "--episodes", "1", "--steps", "30", "--overwrite"], capsys)[0] == 0
    assert (run / "evaluation.json").read_bytes() != committed


def test_mujoco_gl_glfw_without_a_display_says_what_to_do(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "PYOPENGL_PLATFORM")}
    r = subprocess.run([sys.executable, "-m", "exocrutch.cli", "model", "--stand-seconds", "0", "--image",
                        str(tmp_path / "m.png")], capture_output=True, text=True, env={**env, "MUJOCO_GL": "glfw"})
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "MUJOCO_GL=glfw cannot render here" in r.stderr and "unset MUJOCO_GL" in r.stderr
    assert "MUJOCO_GL=egl" in r.stderr and not (tmp_path / "m.png").exists()
