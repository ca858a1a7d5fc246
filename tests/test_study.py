"""The study tools: Table V metrics by hand, a miniature sweep (processes and Ray), crash/resume, table, plots,
report, render (the CLI's bad-input handling: tests/test_cli.py)."""

from __future__ import annotations

import json
import textwrap

import numpy as np
import pytest

from exocrutch.envs.config import TERMS

from exocrutch.study import evaluate as E
from exocrutch.study import plots as P
from exocrutch.study import sweep as S
from exocrutch.study import table as T

# a training budget of ~1 s per run: 3 iterations x 128 steps, 1 env, no TensorBoard (its import alone is ~1 s)
TINY = ["num_steps=128", "minibatch_size=64", "update_epochs=1", "env_kwargs.preset=tuned", "tensorboard=false"]
EVAL = dict(episodes=2, max_steps=300)


def traj(T_=400, **kw):
    z = np.zeros(T_)
    base = dict(dt=0.01, body_weight=800.0, x_velocity=z + 0.25, x_position=np.linspace(0, 1, T_),
                y_position=z, trunk_pitch=z + 0.35, crutch_displacement_r=z, crutch_displacement_l=z,
                crutch_force_r=z, crutch_force_l=z, foot_force_r=z, foot_force_l=z, torque=z[:, None],
                joint_velocity=z[:, None])
    base.update(kw)
    return E.Trajectory(**base)


# =============================================================================================
# metrics, by hand
# =============================================================================================
def test_table_v_metrics_by_hand():
    # constant 0.2 m/s against 0.25 m/s: 20 % error; trunk at 0.28 rad against 0.35 rad: 20 %
    assert E.velocity_mape(np.full(2000, 0.2), 0.25) == pytest.approx(20.0)
    assert E.orientation_mape(np.full(2000, 0.28), 0.35) == pytest.approx(20.0)
    assert E.velocity_mape([0.25, 0.5], 0.25) == pytest.approx(50.0)  # (0 + 100 %) / 2
    # crutch cost, w = 4e4 on the squared compressions; an extended spring (d < 0) counts 0:
    # steps: 4e4*(0.01²) = 4, 4e4*(0.003²) = 0.36, 4e4*(0.002² + 0.004²) = 0.8  -> mean 1.72
    dr, dl = [0.01, -0.005, 0.002], [0.0, 0.003, 0.004]
    assert E.crutch_cost(dr, dl) == pytest.approx(5.16 / 3)
    assert E.crutch_cost(dr, dl, weight=1e4) == pytest.approx(5.16 / 12)
    assert E.lateral_displacement([0.1, -0.1, 0.05, -0.05]) == pytest.approx(0.075)

    tr = traj(3, crutch_displacement_r=dr, crutch_displacement_l=dl, x_velocity=[0.2] * 3,
              trunk_pitch=[0.28] * 3, y_position=[0.1, -0.1, 0.1])
    m = E.episode_metrics(tr)  # targets: the trajectory's, by default EnvConfig's 0.25 m/s and 0.35 rad
    assert m["crutch_cost"] == pytest.approx(1.72)
    assert m["velocity_mape"] == pytest.approx(20.0)
    assert m["orientation_mape"] == pytest.approx(20.0)
    assert m["lateral_displacement"] == pytest.approx(0.1)
    # eq. 17 satisfied (a crutch compressed >= 3 mm) on all three steps (0.01, 0.003, 0.004)
    assert m["crutch_contact_rate"] == pytest.approx(1.0)
    assert E.crutch_contact_rate([0.001, 0.004, 0.0], [0.002, 0.0, 0.0029]) == pytest.approx(1 / 3)


def test_forces_cot_by_hand():
    T_ = 400  # 4 s at 100 Hz
    t = np.arange(T_)
    right = np.where((t // 50) % 2 == 0, 500.0, 0.0)
    left = 500.0 - right
    omega = np.where(t % 2 == 0, 2.0, -2.0)  # |tau * omega| = 20 W whatever the sign
    tr = traj(T_, foot_force_r=right, foot_force_l=left, x_position=np.linspace(0.0, 1.4, T_),
              torque=np.full((T_, 1), 10.0), joint_velocity=omega[:, None],
              crutch_force_r=np.full(T_, 100.0), crutch_force_l=np.r_[np.full(T_ - 1, 60.0), 300.0])
    m = E.episode_metrics(tr)
    assert m["distance"] == pytest.approx(1.4)
    assert m["mechanical_work"] == pytest.approx(20.0 * 4.0)  # 20 W for 4 s
    assert m["cost_of_transport"] == pytest.approx(80.0 / (800.0 * 1.4))
    assert m["crutch_force_peak"] == pytest.approx(400.0)
    assert m["crutch_force_peak_bw"] == pytest.approx(50.0)
    assert m["crutch_force_mean"] == pytest.approx(160.0 + 240.0 / T_)
    assert m["foot_force_mean_bw"] == pytest.approx(100.0 * 500 / 800)
    assert m["fell"] == 0.0
    # no forward progress: no cost of transport
    assert np.isnan(E.cost_of_transport([[1.0]], [[1.0]], 0.01, 800.0, 0.0))

    agg = E.aggregate([{"crutch_cost": 1.0, "fell": 1.0, "pattern": "none", "crutch_gait": False},
                       {"crutch_cost": 3.0, "fell": 0.0, "pattern": "four-point", "crutch_gait": True}])
    assert agg == {"crutch_cost": 2.0, "fall_rate": 0.5, "crutch_gait_rate": 0.5, "episodes": 2.0}  # text left out


def test_bootstrap_reduction_and_moving_average():
    assert T.reduction([1.0, 1.0], [0.6, 0.6]) == pytest.approx(40.0)
    p, lo, hi = T.bootstrap_reduction([1.0] * 5, [0.5] * 5)
    assert (p, lo, hi) == pytest.approx((50.0, 50.0, 50.0))
    a = T.bootstrap_reduction([0.7, 0.8, 0.75, 0.9, 0.77], [0.5, 0.6, 0.45, 0.55, 0.52], n_boot=2000)
    assert a == T.bootstrap_reduction([0.7, 0.8, 0.75, 0.9, 0.77], [0.5, 0.6, 0.45, 0.55, 0.52], n_boot=2000)
    assert a[1] < a[0] < a[2] and a[1] > 0  # a clear reduction: the interval excludes 0
    b = T.bootstrap_reduction([1.0, 2.0, 1.5], [1.0, 2.0, 1.5])
    assert b[0] == pytest.approx(0.0) and b[1] < 0 < b[2]

    assert P.moving_average([1, 2, 3, 4], 2).tolist() == [1.0, 1.5, 2.5, 3.5]
    assert P.moving_average([1, 2, 3, 4], 100).tolist() == [1.0, 1.5, 2.0, 2.5]  # window min(100, n)
    y = P.moving_average([np.nan, 2, np.nan, 4], 2)
    assert np.isnan(y[0]) and y[1:].tolist() == [2.0, 2.0, 4.0]
    assert T.label(0.0) == "No crutch loss" and T.label(4e4) == "w = 4e4"


def test_rollout_matches_env_reward():
    """The recorded crutch cost is the env's own crutch term rescaled to w = 4e4 (same clamp, same squares)."""
    from exocrutch.envs import ExoCrutchEnv

    class Zero:
        def act(self, obs, deterministic=True):
            return np.zeros(10, np.float32)

    env = ExoCrutchEnv(preset="tuned", w_crutch_reaction_force=1e4)
    tr, _ = E.rollout(Zero(), env, seed=3, max_steps=60)
    assert tr.steps == 60 and tr.torque.shape == (60, 10) and tr.joint_velocity.shape == (60, 10)
    env_cost = -np.mean(tr.extra["reward_crutch_reaction_force"]) * 4e4 / 1e4
    assert E.crutch_cost(tr.crutch_displacement_r, tr.crutch_displacement_l) == pytest.approx(env_cost)
    assert np.abs(tr.joint_velocity).sum() > 0 and tr.body_weight == pytest.approx(env.sim.body_weight)
    m = E.episode_metrics(tr)  # each term's episode sum, and together they are the episode's return (eq. 18)
    shares = {k: v for k, v in m.items() if k.startswith("return_")}
    assert len(shares) == len(TERMS) and m["return_dont_fall"] == pytest.approx(5.0 * 60)
    assert sum(shares.values()) == pytest.approx(m["episode_return"]) and m["return_crutch_reaction_force"] < 0


# =============================================================================================
# sweeps
# =============================================================================================
def _spec(root, weights=(0.0, 1e4), seeds=(0, 1), extra=()):
    return S.SweepSpec(str(root), list(weights), list(seeds), "paper", None, TINY + list(extra), small=True)


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    """2 weights x 2 seeds in processes: first one seed only, then both (the first two are skipped)."""
    root = tmp_path_factory.mktemp("sweep") / "local"
    man1 = S.run_sweep(_spec(root, seeds=[0]), jobs=2, progress=False, echo=lambda s: None)
    assert [r["status"] for r in man1["runs"]] == ["done", "done"]
    mtime = (root / "w0-s0" / "policy.pt").stat().st_mtime_ns
    lines = []
    man = S.run_sweep(_spec(root), jobs=2, progress=False, echo=lines.append)
    assert any("2 of 4 runs already finished" in ln for ln in lines)
    assert (root / "w0-s0" / "policy.pt").stat().st_mtime_ns == mtime  # not retrained
    return root, man


def test_sweep_gives_each_run_its_share_of_threads(tmp_path):
    """More cores than runs: each run gets cores / runs simulator threads (update threads: at most 2); as many
    runs as cores: one each; the sweep's own overrides win."""
    assert S.thread_share(jobs=16, runs=5, cpus=16) == 3
    assert S.thread_share(jobs=2, runs=25, cpus=2) == 1
    assert S.thread_share(jobs=4, runs=25, cpus=2) == 1
    job = _spec(tmp_path).jobs()[0]
    cfg = S.build_run_config(S.with_threads(job, 3))
    assert cfg.env_kwargs["num_threads"] == 3 and cfg.update_threads == 2
    cfg = S.build_run_config(S.with_threads(job, 1))
    assert cfg.env_kwargs["num_threads"] == 1 and cfg.update_threads == 1
    own = _spec(tmp_path, extra=["env_kwargs.num_threads=2", "update_threads=1"]).jobs()[0]
    cfg = S.build_run_config(S.with_threads(own, 8))
    assert cfg.env_kwargs["num_threads"] == 2 and cfg.update_threads == 1


def test_sweep_local_writes_runs_and_manifest(local_sweep):
    root, man = local_sweep
    assert sorted(r["name"] for r in man["runs"]) == ["w0-s0", "w0-s1", "w10000-s0", "w10000-s1"]
    assert all(r["status"] == "done" for r in man["runs"])
    saved = json.loads((root / "sweep.json").read_text())
    assert saved["grid"]["weights"] == [0.0, 1e4] and saved["grid"]["seeds"] == [0, 1]
    assert {r["name"]: r["attempts"] for r in saved["runs"]} == {"w0-s0": 1, "w0-s1": 1, "w10000-s0": 1,
                                                                 "w10000-s1": 1}
    import yaml

    for r in saved["runs"]:
        d = root / r["dir"]
        assert (d / "policy.pt").is_file() and (d / "progress.csv").is_file()
        cfg = yaml.safe_load((d / "config.yaml").read_text())
        assert cfg["seed"] == r["seed"] and cfg["env_kwargs"]["w_crutch_reaction_force"] == r["weight"]
        assert cfg["total_iterations"] == 3 and cfg["num_steps"] == 128  # small budget + overrides
    assert "4 done" in (root / "summary.txt").read_text()


def test_sweep_through_ray_matches_local(local_sweep, tmp_path):
    pytest.importorskip("ray")
    root, _ = local_sweep
    rroot = tmp_path / "ray"
    man = S.run_sweep(_spec(rroot), jobs=2, ray_address="local", progress=False, echo=lambda s: None)
    assert all(r["status"] == "done" for r in man["runs"]) and len(man["runs"]) == 4
    for name in ("w0-s1", "w10000-s0"):  # same seeds, same config -> the same training
        a = P.read_progress(root / name)["ep_return_mean"]
        b = P.read_progress(rroot / name)["ep_return_mean"]
        np.testing.assert_array_equal(a, b)


CRASHER = textwrap.dedent('''
    import os
    import gymnasium as gym
    from exocrutch.ppo.trainer import make_vec_env

    class Crash(gym.vector.VectorWrapper):
        def __init__(self, env, after, hard):
            super().__init__(env)
            self.n, self.after, self.hard = 0, after, hard
        def step(self, a):
            self.n += 1
            if self.n > self.after:
                if self.hard:
                    os._exit(3)  # the worker process dies: no Python traceback, no result
                raise RuntimeError("injected crash")
            return self.env.step(a)

    def make(cfg):
        envs = make_vec_env(cfg.with_overrides(vec_env_fn=None))
        marker = os.environ.get("CRASH_MARKER", "")
        if marker and os.path.exists(marker):
            if cfg.seed == 1:       # crash in iteration 3, after the checkpoint of iteration 2
                return Crash(envs, 300, False)
            if cfg.seed == 2:       # die before the first checkpoint
                return Crash(envs, 10, True)
        return envs
''')


def test_sweep_crash_is_reported_and_resumed(tmp_path, monkeypatch):
    (tmp_path / "crasher_mod.py").write_text(CRASHER)
    marker = tmp_path / "crash-now"
    marker.touch()
    monkeypatch.syspath_prepend(str(tmp_path))  # spawned workers inherit sys.path
    monkeypatch.setenv("CRASH_MARKER", str(marker))
    root = tmp_path / "sw"
    spec = S.SweepSpec(str(root), [1e4], [0, 1, 2], "paper", None,
                       TINY + ["vec_env_fn=crasher_mod:make", "checkpoint_every=1"], small=True)
    lines = []
    man = S.run_sweep(spec, jobs=2, progress=False, echo=lines.append)
    st = {r["name"]: r for r in man["runs"]}
    assert st["w10000-s0"]["status"] == "done"  # the others go on
    assert st["w10000-s1"]["status"] == "failed" and "injected crash" in st["w10000-s1"]["error"]
    assert st["w10000-s2"]["status"] == "failed" and "exit code 3" in st["w10000-s2"]["error"]
    assert "RuntimeError: injected crash" in (root / "w10000-s1" / "error.txt").read_text()
    assert (root / "w10000-s2" / "error.txt").is_file()
    assert S.run_state(root / "w10000-s1") == "resumable" and S.run_state(root / "w10000-s2") == "broken"
    assert any("w10000-s1 failed" in ln for ln in lines)
    summary = (root / "summary.txt").read_text()
    assert "2 failed" in summary and "injected crash" in summary

    marker.unlink()  # the fault is gone: run again
    man = S.run_sweep(spec, jobs=2, progress=False, echo=lines.append)
    st = {r["name"]: r for r in man["runs"]}
    assert all(r["status"] == "done" for r in st.values())
    assert st["w10000-s0"]["attempts"] == 1  # skipped
    assert st["w10000-s1"]["history"][-1]["resumed"] is True
    assert st["w10000-s2"]["history"][-1]["restarted"] is True
    assert not (root / "w10000-s1" / "error.txt").exists()
    meta = json.loads((root / "w10000-s1" / "meta.json").read_text())
    assert meta["resumes"][0]["from_iteration"] == 2
    prog = P.read_progress(root / "w10000-s1")
    assert prog["iteration"].tolist() == [1.0, 2.0, 3.0]


# =============================================================================================
# evaluate, table, plots, report, render
# =============================================================================================
def test_evaluate_table_plot_report(local_sweep, tmp_path):
    root, _ = local_sweep
    res = E.evaluate_run(root / "w10000-s0", progress=False, **EVAL)
    assert res["metric_weight"] == 4e4 and res["trained_w_crutch_reaction_force"] == 1e4
    assert res["env_config"]["c_walk"] == 100.0  # the run's own env config (preset tuned)
    assert res["seeds"] == [10000, 10001] and len(res["episodes"]) == 2
    ev = json.loads((root / "w10000-s0" / "evaluation.json").read_text())
    assert set(k for k, _ in E.TABLE_V) <= set(ev["metrics"])
    # the gait analysis: per episode and per policy, with the thresholds it used (a 3-iteration policy: no gait)
    assert {"step_length", "cadence", "swing_clearance_cm", "foot_slip_cm_per_step", "crutch_gait_rate"} <= set(ev["metrics"])
    assert ev["gait"]["crutch_gait"] is False and ev["gait"]["episodes"] == 2
    assert ev["gait"]["criteria"]["min_step_length"] == 0.20 and ev["gait"]["failed"]
    assert all(e["pattern"] in ("four-point", "two-point", "swing-to", "swing-through", "none") and
               e["crutch_gait"] is False and e["gait_failed"] for e in ev["episodes"])
    csv_text = (root / "w10000-s0" / "evaluation.csv").read_text()
    assert csv_text.count("\n") == 4 and "crutch_gait" in csv_text.splitlines()[0]  # header, 2 episodes, mean
    again = E.evaluate_run(root / "w10000-s0", progress=False, write=False, **EVAL)
    assert again["metrics"] == pytest.approx(res["metrics"], nan_ok=True, rel=0, abs=0)  # deterministic

    md, rows, paths = T.make_table(root, progress=False, n_boot=500, **EVAL)
    assert [p.name for p in paths] == ["table.md", "table.csv", "gait.csv"]
    assert all(p.stat().st_size > 0 for p in paths)
    gait_csv = paths[2].read_text().splitlines()
    cols = gait_csv[0].split(",")
    assert len(gait_csv) == 5 and len(cols) == len(set(cols)) and {"run", "crutch_gait", "step_length"} <= set(cols)
    assert [r["weight"] for r in rows] == [0.0, 1e4] and [r["seeds"] for r in rows] == [2, 2]
    for r in rows:
        costs = [json.loads((root / f"w{r['weight']:g}-s{s}" / "evaluation.json").read_text())["metrics"]["crutch_cost"]
                 for s in (0, 1)]
        assert r["crutch_cost_mean"] == pytest.approx(np.mean(costs))
        assert r["crutch_cost_std"] == pytest.approx(np.std(costs, ddof=1))
    assert np.isfinite(rows[1]["cost_reduction_pct"]) and np.isnan(rows[0]["cost_reduction_pct"])
    assert rows[1]["cost_reduction_lo"] <= rows[1]["cost_reduction_pct"] <= rows[1]["cost_reduction_hi"]
    assert "No crutch loss" in md and "w = 1e4" in md
    # the verdict column: no crutch-gait policy, so no reduction among them
    assert [r["crutch_gait_policies"] for r in rows] == [0, 0] and [r["gait_evaluated_policies"] for r in rows] == [2, 2]
    assert "| 0/2 |" in md and "no crutch-gait policy on both sides" in md and np.isnan(rows[1]["cost_reduction_gait_pct"])
    assert "Gait analysis per policy" in md and md.count("| no (0/2 episodes) |") == 4
    with pytest.raises(S.SweepError, match="unknown weight"):
        T.make_table(root, progress=False, weights=[5e4])

    figs = P.make_plots(root, tmp_path)
    assert [f.name for f in figs] == ["fig4_returns.png", "crutch_training.png", "reward_terms.png",
                                   "weight_tradeoff.png"]
    import imageio.v3 as iio
    for f in figs:
        assert iio.imread(f).ndim == 3

    from exocrutch.study import make_report
    out = make_report(root, tmp_path / "r.html", render=False, progress=False, **EVAL)
    page = out.read_text()
    # Fig. 4, the crutch and reward-term figures, the trade-off, the footfall diagram, the gait-cycle angles
    assert page.count("data:image/png;base64,") == 6 and "term by term" in page and "Table V" in page and "total_iterations" in page
    assert "What the crutch weight costs" in page
    assert "0 of 4 analysed policies walk with a crutch gait" in page and "Footfall" in page
    assert "src=\"http" not in page and "No crutch loss" in page


def test_render_strip_and_video(local_sweep, tmp_path):
    import imageio.v2 as iio2
    import imageio.v3 as iio

    from exocrutch.study import render_run

    root, _ = local_sweep
    res = render_run(root / "w10000-s1", tmp_path, seconds=1.0, strip_frames=4, strip_seconds=0.5, width=64,
                     height=48, fps=25, progress=False)
    strip = iio.imread(res["strip"])  # four frames with their times and loaded supports, drawn by matplotlib
    assert strip.ndim == 3 and strip.shape[1] > 4 * 64 and strip.std() > 0
    for k in ("footfall", "gait_cycle"):
        assert iio.imread(res[k]).shape[0] > 300
    frames = iio2.mimread(res["video"], memtest=False)
    assert len(frames) == res["frames"] >= 3
    assert frames[0].shape[:2] == (48, 64)
    diffs = [np.abs(frames[i].astype(int) - frames[i + 1].astype(int)).mean() for i in range(len(frames) - 1)]
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).mean() > 0.5 and max(diffs) > 0


# =============================================================================================
# choosing the policy by its gait on validation episodes (exocrutch select)
# =============================================================================================
@pytest.fixture(scope="module")
def gait_run(tmp_path_factory):
    """3 iterations of the gait preset, a checkpoint after each."""
    from exocrutch.ppo import PPOConfig, preset_path, train

    cfg = PPOConfig.from_yaml(preset_path("gait"), total_iterations=3, num_envs=2, num_steps=64,
                              minibatch_size=64, update_epochs=1, checkpoint_every=1, tensorboard=False,
                              progress_bar=False)
    run = tmp_path_factory.mktemp("gait") / "run"
    train(cfg, run)
    return run


def test_select_picks_the_checkpoint_that_passes_and_times_it(gait_run, monkeypatch):
    from exocrutch.ppo import load_policy
    from exocrutch.ppo.files import CHECKPOINT_FORMAT, load_tree
    from exocrutch.study import selection as SEL

    real = SEL.analyse
    walks_at = {2}  # pretend only iteration 2's policy walks: the rule must find it, not the last one

    def analyse(tr, criteria):
        g = real(tr, criteria)
        g.checks = {k: (it[0] in walks_at) for k in g.checks}
        return g

    it = [0]  # the iteration being checked
    orig_check = SEL.check_checkpoint

    def check(path, env, seeds, max_steps, criteria):
        it[0] = int(path.stem.split("_")[1])
        return orig_check(path, env, seeds, max_steps, criteria)

    monkeypatch.setattr(SEL, "analyse", analyse)
    monkeypatch.setattr(SEL, "check_checkpoint", check)
    sel = SEL.select_policy(gait_run, episodes=2, max_steps=60, progress=False)
    assert [c["iteration"] for c in sel["checks"]] == [1, 2, 3]
    assert [c["passed"] for c in sel["checks"]] == [0, 2, 0]
    assert sel["selected_iteration"] == 2 and sel["validation_seeds"] == [20000, 20001]
    assert sel["first_passing"]["iteration"] == 2 and sel["first_passing"]["env_steps"] == 2 * 128
    assert sel["first_passing"]["time_s"] > 0  # from progress.csv
    chosen = load_tree(gait_run / "checkpoints" / "ckpt_00000002.pt", CHECKPOINT_FORMAT)
    policy = load_policy(gait_run)
    np.testing.assert_array_equal(policy.params.numpy(), chosen["learner"]["params"])
    assert policy.meta["iteration"] == 2
    rows = (gait_run / SEL.CHECKS_FILE).read_text().splitlines()
    assert rows[0].startswith("iteration,env_steps,time_s,passed") and len(rows) == 4
    assert json.loads((gait_run / SEL.SELECTION_FILE).read_text())["selected_iteration"] == 2
    res = E.evaluate_run(gait_run, episodes=1, max_steps=60, progress=False, write=False)
    assert res["policy_iteration"] == 2


def test_select_checks_as_many_episodes_as_the_run_asks(gait_run, tmp_path):
    """The run's validation_episodes (10 in the gait_frontal preset) sets the default; runs without it get 5."""
    import shutil

    import yaml

    from exocrutch.ppo import PPOConfig, preset_path
    from exocrutch.study import selection as SEL

    assert PPOConfig.from_yaml(preset_path("gait_frontal")).validation_episodes == 10
    assert PPOConfig.from_yaml(preset_path("gait")).validation_episodes == 5
    run = tmp_path / "run"
    shutil.copytree(gait_run, run, ignore=shutil.ignore_patterns("tb"))
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    assert cfg["validation_episodes"] == 5 and cfg["selection_rule"] == "latest"  # the trainer records them
    (run / "config.yaml").write_text(yaml.safe_dump({**cfg, "validation_episodes": 2}))
    sel = SEL.select_policy(run, max_steps=20, progress=False)
    assert sel["validation_seeds"] == [20000, 20001] and sel["rule_name"] == "latest"
    (run / "config.yaml").write_text(yaml.safe_dump({**cfg, "selection_rule": "steadiest"}))
    assert SEL.select_policy(run, episodes=1, max_steps=20, progress=False)["rule_name"] == "steadiest"
    del cfg["validation_episodes"], cfg["selection_rule"]  # a run made before the settings existed
    (run / "config.yaml").write_text(yaml.safe_dump(cfg))
    assert SEL.select_policy(run, max_steps=20, progress=False)["validation_seeds"] == list(range(20000, 20005))
    with pytest.raises(Exception, match="validation_episodes=0"):
        PPOConfig.from_yaml(preset_path("gait"), validation_episodes=0)
    with pytest.raises(Exception, match="selection_rule='best'"):
        PPOConfig.from_yaml(preset_path("gait"), selection_rule="best")
    assert PPOConfig.from_yaml(preset_path("gait_frontal")).selection_rule == "steadiest"


def test_select_steadiest_prefers_a_pass_among_passing_neighbours():
    """gait_frontal v26, baseline seed 2 (10 validation episodes per checkpoint): "latest" takes iteration 400, an
    isolated 10/10 between two 9/10; "steadiest" takes 250, in the middle of three 10/10 checkpoints."""
    from exocrutch.study.selection import choose

    passed = [0, 0, 5, 10, 10, 10, 9, 10, 9, 9]
    checks = [{"passed": p, "iteration": 50 * (i + 1)} for i, p in enumerate(passed)]
    assert choose(checks, "latest")["iteration"] == 400
    assert choose(checks, "steadiest")["iteration"] == 250
    # the most passes still come first: a steadier 9/10 never beats a 10/10
    assert choose([{"passed": 9, "iteration": 1}, {"passed": 9, "iteration": 2}, {"passed": 10, "iteration": 3}],
                  "steadiest")["iteration"] == 3


def test_select_without_a_walking_checkpoint_keeps_the_last(gait_run):
    from exocrutch.study import selection as SEL

    sel = SEL.select_policy(gait_run, episodes=1, max_steps=60, progress=False)  # 3 iterations: no gait
    assert [c["passed"] for c in sel["checks"]] == [0, 0, 0] and sel["first_passing"] is None
    assert sel["selected_iteration"] == 3
    assert "none passes" in SEL.describe(gait_run, sel)
