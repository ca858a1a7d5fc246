"""Tests of the PPO trainer (exocrutch.ppo).  Small budgets; behaviour only, never wall-clock."""

from __future__ import annotations

import csv
import hashlib
import json
import math
import shutil
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

from exocrutch.ppo import (TIMING_COLUMNS, CheckpointError, ConfigError, PPOConfig, compute_gae, entropy_coef,
                           export_onnx, load_policy, preset_path, train)
from exocrutch.ppo.cli import build_config, export_command
from exocrutch.ppo.fastupdate import Samples, compiled_update
from exocrutch.ppo.learner import autograd_gradient
from exocrutch.ppo.networks import (LossCoefs, NetSpec, clip_grad_norm_, clipped_surrogate, init_params, torch_forward,
                                    views)


# ----------------------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------------------
def small_cfg(**kw) -> PPOConfig:
    base = dict(env_id="Pendulum-v1", num_envs=2, num_steps=64, total_iterations=6, minibatch_size=32,
                update_epochs=2, checkpoint_every=2, keep_checkpoints=2, progress_bar=False, tensorboard=False,
                seed=3)
    base.update(kw)
    return PPOConfig(**base)


def rows(run: Path) -> list[dict[str, str]]:
    with (run / "progress.csv").open() as f:
        return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in csv.DictReader(f)]


def weights(run: Path) -> torch.Tensor:
    return load_policy(run).params


def snapshot(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest() + str(p.stat().st_mtime_ns)
            for p in sorted(folder.rglob("*")) if p.is_file()}


def evaluate(policy, env_id: str, episodes: int = 3, seed: int = 100) -> float:
    env = gym.make(env_id)
    total = []
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        ret, done = 0.0, False
        while not done:
            obs, r, term, trunc, _ = env.step(policy(obs))
            ret += float(r)
            done = term or trunc
        total.append(ret)
    env.close()
    return float(np.mean(total))


@pytest.fixture(scope="module")
def ref_run(tmp_path_factory) -> Path:
    """Uninterrupted reference run (Pendulum: time-limit truncations -> bootstrap path)."""
    run = tmp_path_factory.mktemp("ref") / "run"
    train(small_cfg(), run)
    return run


# ----------------------------------------------------------------------------------------------
# loss pieces vs hand-computed values
# ----------------------------------------------------------------------------------------------
def test_clipped_surrogate_hand_values():
    eps = 0.2
    ratio = torch.tensor([0.5, 1.0, 1.5, 0.5, 1.0, 1.5], requires_grad=True)
    adv = torch.tensor([1.0, 1.0, 1.0, -1.0, -1.0, -1.0])
    loss = clipped_surrogate(ratio, adv, eps)
    # -min(r A, clip(r, .8, 1.2) A)
    expected = torch.tensor([-0.5, -1.0, -1.2, 0.8, 1.0, 1.5])
    torch.testing.assert_close(loss, expected)
    loss.sum().backward()
    # A>0: r>1+eps clipped (no gradient); A<0: r<1-eps clipped (no gradient)
    torch.testing.assert_close(ratio.grad, torch.tensor([-1.0, -1.0, 0.0, 0.0, 1.0, 1.0]))


def test_gae_truncation_and_termination():
    gamma, lam = 0.9, 0.8
    r = np.ones((4, 1))
    v = np.array([[0.5], [0.6], [0.7], [0.8]])
    dones = np.array([[False], [True], [False], [True]])  # t=1 truncated, t=3 terminated
    boot = np.array([[0.0], [2.0], [0.0], [0.0]])  # V(final_obs) at truncation, 0 at termination
    adv, ret = compute_gae(r, v, dones, boot, np.array([9.0]), gamma, lam)
    a3 = 1 + 0 - 0.8
    a2 = (1 + gamma * 0.8 - 0.7) + gamma * lam * a3
    a1 = 1 + gamma * 2.0 - 0.6  # bootstrap with V(final), recursion cut
    a0 = (1 + gamma * 0.6 - 0.5) + gamma * lam * a1
    np.testing.assert_allclose(adv[:, 0], [a0, a1, a2, a3], rtol=0, atol=1e-12)
    np.testing.assert_allclose(ret, adv + v)
    # not done at the end of the rollout -> bootstrap with last_values
    adv2, _ = compute_gae(r[:1], v[:1], np.array([[False]]), np.zeros((1, 1)), np.array([3.0]), gamma, lam)
    assert adv2[0, 0] == pytest.approx(1 + gamma * 3.0 - 0.5)


def test_entropy_coef_decay(ref_run):
    cfg = small_cfg()
    assert entropy_coef(cfg, 0) == 1e-3
    assert entropy_coef(cfg, 5) == pytest.approx(1e-3 * 0.99**5, rel=1e-12)
    # the paper's 8000 iterations: c2 decays to 1e-38 (subnormal gradients); below 1e-20 it is exactly off
    assert entropy_coef(cfg, 3800) > 1e-20 and entropy_coef(cfg, 3900) == 0.0 == entropy_coef(cfg, 8000)
    coefs = [float(r["ent_coef"]) for r in rows(ref_run)]
    np.testing.assert_allclose(coefs, [1e-3 * 0.99**i for i in range(6)], rtol=1e-12)


# ----------------------------------------------------------------------------------------------
# compiled (numba) update == autograd reference + clip + torch Adam
# ----------------------------------------------------------------------------------------------
def update_problem(dtype, n=200, D=17, A=3, H=48, seed=0):
    """A random PPO minibatch problem; n=200 with minibatch 64 leaves a partial last minibatch (8)."""
    g = torch.Generator().manual_seed(seed)
    spec = NetSpec(D, A, (H,))
    flat = init_params(spec, 1.0, g).to(dtype)
    flat += 0.2 * torch.randn(flat.shape, generator=g, dtype=dtype)
    data = {"u": torch.tanh(2 * torch.randn(n, D, generator=g, dtype=dtype)),
            "a": torch.randn(n, A, generator=g, dtype=dtype),
            "adv": 3 * torch.randn(n, generator=g, dtype=dtype), "ret": torch.randn(n, generator=g, dtype=dtype)}
    with torch.no_grad():  # old log-probs / values near the current ones: ratios and values on both sides of the clips
        mu, std, v = torch_forward(views(flat, spec), data["u"], spec)
        data["logp"] = (torch.distributions.Normal(mu, std).log_prob(data["a"]).sum(1)
                        + 0.3 * torch.randn(n, generator=g, dtype=dtype))
        data["v"] = v + 0.3 * torch.randn(n, generator=g, dtype=dtype)
    perms = np.stack([np.random.default_rng(seed + e).permutation(n) for e in range(2)])
    return spec, flat, data, perms


def samples_of(data: dict[str, torch.Tensor]) -> Samples:
    return Samples(*(data[k].numpy() for k in Samples._fields))


def reference_update(spec, flat, data, perms, mb, c, max_grad_norm):
    """The trainer's autograd path: per minibatch autograd gradient, global-norm clip, torch fused Adam."""
    p = torch.nn.Parameter(flat.clone())
    opt = torch.optim.Adam([p], lr=1e-2, eps=1e-5, fused=True)
    stats_sum, norms = torch.zeros(5, dtype=torch.float64), []
    for perm in perms:
        shuffled = {k: x[torch.from_numpy(perm)] for k, x in data.items()}
        for s in range(0, len(perm), mb):
            p.grad, stats = autograd_gradient(p, {k: x[s:s + mb] for k, x in shuffled.items()}, c, spec)
            stats_sum += stats
            norms.append(float(clip_grad_norm_(p.grad, max_grad_norm)))
            opt.step()
    return p, opt, stats_sum, norms


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
@pytest.mark.parametrize("clip_vloss,norm_adv,max_grad_norm", [(False, True, 0.5), (True, False, 0.5),
                                                               (True, True, 0.0), (False, True, 1e6)])
def test_compiled_update_equals_autograd(dtype, clip_vloss, norm_adv, max_grad_norm):
    spec, flat, data, perms = update_problem(dtype)
    c = LossCoefs(0.2, 1e-2, 0.5, norm_adv, clip_vloss, 0.2)
    p_ref, opt_ref, stats_ref, norms = reference_update(spec, flat, data, perms, 64, c, max_grad_norm)
    if max_grad_norm == 0.5:
        assert max(norms) > 0.5  # clipping was active
    p = torch.nn.Parameter(flat.clone())
    opt = torch.optim.Adam([p], lr=1e-2, eps=1e-5, fused=True)
    stats, n_mb = compiled_update(opt, samples_of(data), perms, 64, c, spec, max_grad_norm)
    stats = torch.from_numpy(stats)
    assert n_mb == 8 == len(norms)
    st, st_ref = opt.state[p], opt_ref.state[p_ref]
    assert float(st["step"]) == float(st_ref["step"]) == 8 and st["step"].dtype == st_ref["step"].dtype
    if dtype == torch.float64:
        tol = dict(rtol=1e-10, atol=1e-12)
        torch.testing.assert_close(p.data, p_ref.data, **tol)
        torch.testing.assert_close(st["exp_avg"], st_ref["exp_avg"], **tol)
        torch.testing.assert_close(st["exp_avg_sq"], st_ref["exp_avg_sq"], **tol)
        torch.testing.assert_close(stats, stats_ref, rtol=1e-10, atol=1e-10)
    else:  # float32: ~1e-5 relative to the parameters' scale
        scale = float(p_ref.data.abs().max())
        torch.testing.assert_close(p.data, p_ref.data, rtol=1e-5, atol=1e-5 * scale)
        assert float((p.data - p_ref.data).norm() / p_ref.data.norm()) < 1e-5
        assert float((p.data - p_ref.data).norm() / (p_ref.data - flat).norm()) < 1e-3  # of the change itself
        torch.testing.assert_close(stats, stats_ref, rtol=1e-4, atol=1e-4)
    assert not torch.equal(p.data, flat)


def test_compiled_update_without_blas_matches(tmp_path):
    """The plain compiled-loop products (used when numpy's OpenBLAS is not found) give the same update."""
    import subprocess
    import sys

    spec, flat, data, perms = update_problem(torch.float64, n=70, D=5, A=2, H=6)
    c = LossCoefs(0.2, 1e-2, 0.5, True, True, 0.2)
    np.savez(tmp_path / "prob.npz", flat=flat.numpy(), perms=perms, **{k: v.numpy() for k, v in data.items()})
    code = f"""
import torch, numpy as np
from exocrutch.ppo import fastupdate
assert not fastupdate.HAVE_BLAS
from exocrutch.ppo.networks import LossCoefs, NetSpec
d = np.load({str(tmp_path / "prob.npz")!r})
p = torch.nn.Parameter(torch.from_numpy(d["flat"])); opt = torch.optim.Adam([p], lr=1e-2, eps=1e-5, fused=True)
fastupdate.compiled_update(opt, fastupdate.Samples(*(d[k] for k in fastupdate.Samples._fields)), d["perms"], 64,
                           LossCoefs(0.2, 1e-2, 0.5, True, True, 0.2), NetSpec(5, 2, (6,)), 0.5)
np.save({str(tmp_path / "out.npy")!r}, p.data.numpy())
"""
    env = {**__import__("os").environ, "EXOCRUTCH_NO_BLAS": "1"}
    subprocess.run([sys.executable, "-c", code], check=True, env=env, timeout=600)
    p_ref, *_ = reference_update(spec, flat, data, perms, 64, c, 0.5)
    torch.testing.assert_close(torch.from_numpy(np.load(tmp_path / "out.npy")), p_ref.data, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_two_thread_update_is_bit_identical(dtype):
    """threads=2 (the actor's and the critic's half in two threads) gives the one-thread result bit for bit."""
    spec, flat, data, perms = update_problem(dtype, n=300)  # 5 minibatches per epoch, the last of 44
    c = LossCoefs(0.2, 1e-2, 0.5, True, True, 0.2)
    out = []
    for threads in (1, 2):
        p = torch.nn.Parameter(flat.clone())
        opt = torch.optim.Adam([p], lr=1e-2, eps=1e-5, fused=True)
        stats, n_mb = compiled_update(opt, samples_of(data), perms, 64, c, spec, 0.5, threads=threads)
        st = opt.state[p]
        out.append((n_mb, p.data, st["exp_avg"], st["exp_avg_sq"], torch.from_numpy(stats)))
    assert out[0][0] == out[1][0] == 10
    assert all(torch.equal(a, b) for a, b in zip(out[0][1:], out[1][1:]))
    assert not torch.equal(out[1][1], flat)
    with pytest.raises(ValueError, match="threads=3"):
        compiled_update(opt, samples_of(data), perms, 64, c, spec, 0.5, threads=3)


def test_compiled_tanh_accuracy():
    from exocrutch.ppo.fastupdate import tanh_array

    x = np.linspace(-12, 12, 100_001).astype(np.float32)
    out = np.empty_like(x)
    tanh_array(x, out)
    exact = np.tanh(x.astype(np.float64))
    assert np.max(np.abs(out - exact) / np.maximum(np.abs(exact), 1e-30)) < 1e-6
    assert np.all(np.abs(out) <= 1.0)


def test_update_impls_agree_in_training(tmp_path):
    """One iteration (same rollout): the compiled and the autograd update give the same weights."""
    w = {}
    for impl in ("fused", "autograd"):
        train(small_cfg(total_iterations=1, update_impl=impl), tmp_path / impl)
        w[impl] = weights(tmp_path / impl)
    torch.testing.assert_close(w["fused"], w["autograd"], rtol=1e-5, atol=1e-5)
    assert not torch.equal(w["fused"], init_params(NetSpec(3, 1, (200,)), 1.0, torch.Generator().manual_seed(3)))


# ----------------------------------------------------------------------------------------------
# learning
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("async_update", [False, True])
def test_learns_inverted_pendulum(tmp_path, async_update):
    # the async update acts one iteration behind: a few more iterations (on gymnasium 1.4 / mujoco 4.1 it reached a
    # return of 184 by iteration 20, the synchronous update above 200)
    iterations = 30 if async_update else 20
    cfg = PPOConfig(env_id="InvertedPendulum-v5", num_envs=2, num_steps=512, total_iterations=iterations,
                    checkpoint_every=0, progress_bar=False, tensorboard=True, seed=1, async_update=async_update)
    policy = load_policy(train(cfg, tmp_path / "run"))
    space = gym.make("InvertedPendulum-v5").action_space
    space.seed(0)
    random_return = evaluate(lambda o: space.sample(), "InvertedPendulum-v5", episodes=10)
    trained_return = evaluate(lambda o: policy.act(o, deterministic=True), "InvertedPendulum-v5", episodes=3)
    assert random_return < 20
    assert trained_return > 200, (random_return, trained_return)
    r = rows(tmp_path / "run")
    assert len(r) == iterations and "reward_survive" in r[0]  # info["reward_*"] terms logged per episode
    # InvertedPendulum-v5 pays 1 per step except the terminating one
    last = r[-1]
    if last["episodes"] != "0":
        assert float(last["reward_survive"]) == pytest.approx(float(last["ep_return_mean"]))
    assert any((tmp_path / "run" / "tb").iterdir())


# ----------------------------------------------------------------------------------------------
# reproducibility and resume
# ----------------------------------------------------------------------------------------------
def test_run_folder_contents(ref_run):
    meta = json.loads((ref_run / "meta.json").read_text())
    assert meta["seed"] == 3 and "exocrutch_version" in meta and "start_time" in meta and "git_commit" in meta
    assert PPOConfig.from_yaml(ref_run / "config.yaml") == small_cfg()
    ckpts = sorted(p.name for p in (ref_run / "checkpoints").iterdir())
    assert ckpts == ["ckpt_00000004.pt", "ckpt_00000006.pt"]  # every 2 iterations, keep last 2
    r = rows(ref_run)
    assert [int(x["iteration"]) for x in r] == [1, 2, 3, 4, 5, 6]
    assert [int(x["env_steps"]) for x in r] == [128 * i for i in range(1, 7)]
    assert all(math.isfinite(float(x["policy_loss"])) and math.isfinite(float(x["approx_kl"])) for x in r)


def test_same_seed_identical(ref_run, tmp_path):
    train(small_cfg(), tmp_path / "again")
    assert rows(tmp_path / "again") == rows(ref_run)
    assert torch.equal(weights(tmp_path / "again"), weights(ref_run))
    train(small_cfg(seed=4), tmp_path / "other")
    assert not torch.equal(weights(tmp_path / "other"), weights(ref_run))


def test_resume_after_interrupt_equals_uninterrupted(ref_run, tmp_path):
    run = tmp_path / "run"

    def interrupt(it, row):
        if it == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(small_cfg(), run, callback=interrupt)
    assert len(rows(run)) == 3  # iteration 3 was logged but is after the last checkpoint (2)
    train(small_cfg(), run, resume=True)
    assert rows(run) == rows(ref_run)
    assert torch.equal(weights(run), weights(ref_run))
    with (run / "progress.csv").open() as f:
        times = [float(r["time_s"]) for r in csv.DictReader(f)]
    assert times == sorted(times) and times[2] > times[1] > 0  # the training time goes on over the resume


def stop_at(*iterations):
    """A callback that raises KeyboardInterrupt (Ctrl-C) after the first of ``iterations`` it meets, once each."""
    left = list(iterations)

    def interrupt(it, row):
        if left and it == left[0]:
            left.pop(0)
            raise KeyboardInterrupt
    return interrupt


def test_ctrl_c_before_the_first_checkpoint_keeps_the_iterations_and_resumes_exactly(tmp_path):
    """checkpoint_every=4: a Ctrl-C after iteration 1, and again after iteration 3 of the resumed run, each
    leave a resume point (checkpoints/stopped.pt) and the run ends equal to an uninterrupted one."""
    cfg = small_cfg(checkpoint_every=4)
    train(cfg, tmp_path / "whole")
    run = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt, match="stopped in iteration 1 of 6.*checkpoint of iteration 1"):
        train(cfg, run, callback=stop_at(1))
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == ["stopped.pt"]
    with pytest.raises(KeyboardInterrupt, match="checkpoint of iteration 3"):
        train(cfg, run, resume=True, callback=stop_at(3))
    train(cfg, run, resume=True)
    assert rows(run) == rows(tmp_path / "whole")
    assert torch.equal(weights(run), weights(tmp_path / "whole"))
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == ["ckpt_00000004.pt", "ckpt_00000006.pt"]


def test_ctrl_c_resume_is_exact_on_the_exocrutch_env(tmp_path):
    """The same on the batched ExoCrutch env with the walking preset (reference gait, random reset phases,
    falls and autoresets within the rollouts): the resumed run's log and weights equal the uninterrupted one's."""
    cfg = small_cfg(env_id="ExoCrutch-v0", vec_env_fn="exocrutch.envs.vector:from_ppo_config", num_steps=48,
                    env_kwargs={"preset": "gait_frontal", "max_episode_steps": 40}, total_iterations=3,
                    checkpoint_every=3, minibatch_size=48, update_epochs=1)
    train(cfg, tmp_path / "whole")
    assert int(float(rows(tmp_path / "whole")[0]["episodes"])) > 0  # episodes ended (and reset) within a rollout
    with pytest.raises(KeyboardInterrupt):
        train(cfg, tmp_path / "run", callback=stop_at(2))
    train(cfg, tmp_path / "run", resume=True)
    assert rows(tmp_path / "run") == rows(tmp_path / "whole")
    assert torch.equal(weights(tmp_path / "run"), weights(tmp_path / "whole"))


def test_resume_with_longer_total_equals_uninterrupted(ref_run, tmp_path):
    run = tmp_path / "run"
    train(small_cfg(total_iterations=4), run)
    train(small_cfg(), run, resume=True)
    assert rows(run) == rows(ref_run)
    assert torch.equal(weights(run), weights(ref_run))
    assert len(json.loads((run / "meta.json").read_text())["resumes"]) == 1


def test_update_threads_change_nothing_and_may_change_on_resume(ref_run, tmp_path):
    """update_threads=2 trains the same run; a run may be resumed with another thread count."""
    run = tmp_path / "run"
    train(small_cfg(total_iterations=4, update_threads=2), run)
    train(small_cfg(update_threads=1), run, resume=True)
    assert rows(run) == rows(ref_run)
    assert torch.equal(weights(run), weights(ref_run))


def test_async_update_lags_one_iteration_deterministically(ref_run, tmp_path):
    """async_update: iteration 1 is the synchronous run's (same rollout, same update); iteration 2's rollout is
    collected with the weights from before update 1, so the runs part; the same seed repeats bit for bit, and a
    resumed async run equals an uninterrupted one (checkpoint iterations run synchronously)."""
    train(small_cfg(async_update=True), tmp_path / "a")
    sync, lagged = rows(ref_run), rows(tmp_path / "a")
    assert [r["iteration"] for r in lagged] == [r["iteration"] for r in sync]
    assert [r["env_steps"] for r in lagged] == [r["env_steps"] for r in sync]
    assert lagged[0] == sync[0]
    assert lagged[1]["ep_return_mean"] != sync[1]["ep_return_mean"] or lagged[1]["policy_loss"] != sync[1]["policy_loss"]
    assert not torch.equal(weights(tmp_path / "a"), weights(ref_run))
    train(small_cfg(async_update=True), tmp_path / "b")
    assert rows(tmp_path / "b") == lagged and torch.equal(weights(tmp_path / "b"), weights(tmp_path / "a"))

    def interrupt(it, row):
        if it == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(small_cfg(async_update=True), tmp_path / "c", callback=interrupt)
    train(small_cfg(async_update=True), tmp_path / "c", resume=True)
    assert rows(tmp_path / "c") == lagged and torch.equal(weights(tmp_path / "c"), weights(tmp_path / "a"))


def test_async_update_stops_on_callback_with_the_finished_iterations(tmp_path):
    """A callback stop while the next rollout is already collected keeps only the finished iterations, writes no
    checkpoint of the stop (the RNG and normalisers have moved on), and resumes from the last regular one
    exactly."""
    run = tmp_path / "run"
    train(small_cfg(async_update=True), run, callback=lambda it, row: it < 3)
    r = rows(run)
    assert [int(x["iteration"]) for x in r] == [1, 2, 3] and int(r[-1]["env_steps"]) == 3 * 128
    assert load_policy(run).meta["iteration"] == 3
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == ["ckpt_00000002.pt"]
    train(small_cfg(async_update=True), run, resume=True)
    train(small_cfg(async_update=True), tmp_path / "whole")
    assert rows(run) == rows(tmp_path / "whole") and torch.equal(weights(run), weights(tmp_path / "whole"))


def test_next_step_autoreset_env(tmp_path):
    """A NEXT_STEP vector env (gymnasium's default) works: reset steps are not training samples."""
    def env_fn(cfg):
        return gym.make_vec(cfg.env_id, num_envs=cfg.num_envs, vectorization_mode="sync",
                            vector_kwargs={"autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP})

    cfg = PPOConfig(env_id="InvertedPendulum-v5", num_envs=2, num_steps=128, total_iterations=2, minibatch_size=64,
                    update_epochs=1, checkpoint_every=0, progress_bar=False, tensorboard=False)
    train(cfg, tmp_path / "run", env_fn=env_fn)
    r = rows(tmp_path / "run")
    episodes = sum(int(x["episodes"]) for x in r)
    assert episodes > 0
    # every finished episode costs one extra (ignored) reset step
    assert int(r[-1]["env_steps"]) <= 2 * 2 * 128 - episodes + 2
    for x in r:
        if x["episodes"] != "0":
            assert float(x["ep_length_mean"]) == pytest.approx(float(x["ep_return_mean"]) + 1)


# ----------------------------------------------------------------------------------------------
# export
# ----------------------------------------------------------------------------------------------
def test_onnx_matches_torch_policy(ref_run, tmp_path):
    import onnxruntime as ort

    onnx_path = export_command(ref_run, tmp_path / "policy.onnx")
    policy = load_policy(ref_run / "policy.pt")
    obs = np.random.default_rng(1).normal(scale=2.0, size=(256, 3)).astype(np.float32)
    sess = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    action, mean = sess.run(None, {"obs": obs})
    np.testing.assert_allclose(action, policy.act(obs, deterministic=True), rtol=0, atol=1e-5)
    np.testing.assert_allclose(mean, policy.distribution(obs)[0], rtol=0, atol=1e-5)
    # single observation API
    assert policy.act(obs[0]).shape == (1,)



def test_onnx_policy_takes_the_env_observations_as_they_come(ref_run, tmp_path):
    """The env's observations are float64; the graph's input is float32: OnnxPolicy casts, one or a batch."""
    from exocrutch.ppo import OnnxPolicy

    onnx = OnnxPolicy(export_command(ref_run, tmp_path / "policy.onnx"))
    policy = load_policy(ref_run)
    env = gym.make("Pendulum-v1")
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float32 and np.asarray(obs, np.float64).dtype == np.float64
    obs64 = np.random.default_rng(2).normal(size=(5, 3))  # float64, as ExoCrutch-v0 gives
    np.testing.assert_allclose(onnx(obs64), policy.act(obs64, deterministic=True), rtol=0, atol=1e-5)
    assert onnx(obs64[0]).shape == (1,) and onnx(obs64).shape == (5, 1) and onnx(obs64).dtype == np.float32


# ----------------------------------------------------------------------------------------------
# bad input -> one-line errors, run folder untouched
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kw,words", [
    ({"learning_rate": -0.1}, ["learning_rate", "-0.1", "> 0"]),
    ({"gamma": 1.5}, ["gamma", "1.5", "[0, 1]"]),
    ({"update_impl": "jax"}, ["update_impl", "'fused'", "'autograd'"]),
    ({"update_impl": "torch_fused"}, ["update_impl", "'fused'", "'autograd'"]),  # retired
    ({"hidden_sizes": [16, 8], "update_impl": "fused"}, ["update_impl='fused'", "one hidden layer",
                                                         "update_impl='autograd'"]),
    ({"num_envs": 0}, ["num_envs", ">= 1"]),
    ({"hidden_sizes": []}, ["hidden_sizes"]),
    ({"minibatch_size": 1000}, ["minibatch_size", "128"]),
    ({"update_threads": 4}, ["update_threads=4", "allowed: 1, 2"]),
    ({"update_threads": 2, "update_impl": "autograd"}, ["update_threads=2", "update_impl='fused'"]),
])
def test_bad_values(kw, words):
    with pytest.raises(ConfigError) as e:
        small_cfg(**kw)
    msg = str(e.value)
    assert "\n" not in msg and all(w in msg for w in words), msg


def test_the_update_fits_the_network_unless_one_is_asked_for(tmp_path):
    """CleanRL's MuJoCo network (two hidden layers of 64) trains as given: the default update_impl "auto" is the
    fused update for one hidden layer (Table III) and autograd for more."""
    assert small_cfg().update_impl == "fused" and small_cfg(hidden_sizes=[64, 64]).update_impl == "autograd"
    assert small_cfg(hidden_sizes=[64], update_impl="autograd").update_impl == "autograd"
    train(small_cfg(hidden_sizes=[64, 64], total_iterations=1), tmp_path / "run")
    assert load_policy(tmp_path / "run").spec.hidden_sizes == (64, 64)


def test_unknown_field_and_overrides():
    with pytest.raises(ConfigError, match=r"unknown config field.*'lr'.*allowed: env_id"):
        PPOConfig.from_dict({"lr": 1e-3})
    with pytest.raises(ConfigError, match="key=value"):
        build_config("paper", overrides=["learning_rate"])
    with pytest.raises(ConfigError, match=r"unknown preset 'nope'; available: (\w+, )*paper, tuned"):
        build_config("nope")
    cfg = build_config("paper", w_crutch=3e4, seed=5, overrides=["learning_rate=1e-4", "env_kwargs.foo=2"])
    assert cfg.env_kwargs == {"w_crutch_reaction_force": 30000.0, "foo": 2}
    assert cfg.seed == 5 and cfg.learning_rate == 1e-4


def test_paper_preset():
    cfg = PPOConfig.from_yaml(preset_path("paper"))
    # dataclass defaults are the paper preset, which plugs in our batched simulator
    assert cfg == PPOConfig(vec_env_fn="exocrutch.envs.vector:from_ppo_config", num_envs=16, num_steps=128)
    assert cfg.batch_size == 2048
    assert (cfg.clip_coef, cfg.update_epochs, cfg.minibatch_size, cfg.ent_coef, cfg.ent_coef_decay,
            cfg.gae_lambda, cfg.hidden_sizes, cfg.total_iterations) == (0.2, 10, 64, 1e-3, 0.99, 0.95, [200], 8000)
    assert cfg.env_id == "ExoCrutch-v0"


def test_resume_with_different_config_fails_untouched(ref_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(ref_run, run)
    before = snapshot(run)
    with pytest.raises(ConfigError) as e:
        train(small_cfg(learning_rate=1e-3), run, resume=True)
    assert "learning_rate (saved 0.0003, given 0.001)" in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(ConfigError, match=r"already exists.*exocrutch train --resume"):
        train(small_cfg(), run)  # fresh run into a used folder
    assert snapshot(run) == before


def test_corrupt_checkpoint_fails_untouched(ref_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(ref_run, run)
    (run / "checkpoints" / "ckpt_00000006.pt").write_bytes(b"not a checkpoint")
    before = snapshot(run)
    with pytest.raises(CheckpointError) as e:
        train(small_cfg(total_iterations=8), run, resume=True)
    msg = str(e.value)  # (the tmp folder's name has "corrupt" in it too)
    assert "ckpt_00000006.pt is truncated or corrupt" in msg and "\n" not in msg, msg
    assert snapshot(run) == before
    for p in (run / "checkpoints").iterdir():
        p.unlink()
    with pytest.raises(CheckpointError, match="no checkpoint"):
        train(small_cfg(total_iterations=8), run, resume=True)
    with pytest.raises(CheckpointError, match="config.yaml is truncated or corrupt"):
        load_policy(run / "checkpoints" / "../config.yaml")


def test_episode_means_of_info_keys_are_logged(tmp_path):
    """progress.csv carries the per-episode mean crutch load (info["crutch_load_bw"]) beside the reward sums."""
    import csv

    from exocrutch.ppo.cli import build_config

    cfg = build_config("tuned", w_crutch=0.0, seed=0, overrides=[
        "total_iterations=2", "num_envs=2", "num_steps=64", "minibatch_size=64", "update_epochs=1",
        "env_kwargs.max_episode_steps=40", "progress_bar=false", "tensorboard=false", "checkpoint_every=0"])
    train(cfg, tmp_path / "run")
    rows = list(csv.DictReader(open(tmp_path / "run" / "progress.csv")))
    load = [float(r["crutch_load_bw"]) for r in rows]
    assert all(np.isfinite(load)) and all(0.0 <= v < 300.0 for v in load)
    assert all(np.isfinite(float(r["x_velocity"])) for r in rows)
    assert float(rows[0]["reward_crutch_reaction_force"]) == 0.0  # baseline: the term is off, the load is not
    assert max(load) > 0.0


# ----------------------------------------------------------------------------------------------
# finished runs, Ctrl-C (the CLI)
# ----------------------------------------------------------------------------------------------
def cli(*args: str):
    from typer.testing import CliRunner

    from exocrutch.cli import app

    return CliRunner().invoke(app, list(args))


def test_finished_run_is_extended_with_resume(tmp_path):
    run = tmp_path / "run"
    small_cfg(total_iterations=3).to_yaml(tmp_path / "short.yaml")
    r = cli("train", "--preset", str(tmp_path / "short.yaml"), "--run-dir", str(run))
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == ["ckpt_00000002.pt", "ckpt_00000003.pt"]
    r = cli("train", "--resume", str(run), "--set", "total_iterations=5")  # the final checkpoint makes this work
    assert r.exit_code == 0, r.output
    assert [int(x["iteration"]) for x in rows(run)] == [1, 2, 3, 4, 5]
    assert [int(x["env_steps"]) for x in rows(run)] == [128 * i for i in range(1, 6)]
    assert load_policy(run).meta["iteration"] == 5
    assert json.loads((run / "meta.json").read_text())["resumes"][0]["from_iteration"] == 3


def test_ctrl_c_says_where_it_stopped_and_how_to_resume(tmp_path, monkeypatch):
    from exocrutch.ppo.learner import Learner

    update, calls = Learner.update_job, []

    def interrupted_update(self, rollout, done):
        calls.append(done)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return update(self, rollout, done)

    monkeypatch.setattr(Learner, "update_job", interrupted_update)
    small_cfg().to_yaml(tmp_path / "cfg.yaml")
    r = cli("train", "--preset", str(tmp_path / "cfg.yaml"), "--run-dir", str(tmp_path / "run"))
    assert r.exit_code == 130, r.output
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and "stopped in iteration 3 of 6" in lines[0] and "checkpoint of iteration 2" in lines[0]
    assert f"exocrutch train --resume {tmp_path / 'run'}" in lines[0]
    monkeypatch.setattr(Learner, "update_job", update)
    assert cli("train", "--resume", str(tmp_path / "run")).exit_code == 0
    assert len(rows(tmp_path / "run")) == 6
