"""ONNX export of the deterministic policy (mean action), obs normalisation + clips inside the graph."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from .networks import preprocess_torch, torch_forward, views
from .policy import Policy, load_policy


class DeterministicActor(torch.nn.Module):
    """raw obs -> (action clipped to the action bounds, unclipped mean)."""

    def __init__(self, policy: Policy):
        super().__init__()
        self.spec = policy.spec
        st = policy.normalizer.state_dict()
        enabled = bool(st["enabled"])
        mean = torch.tensor(st["mean"], dtype=torch.float64) if enabled else torch.zeros(self.spec.obs_dim,
                                                                                         dtype=torch.float64)
        scale = (1.0 / torch.sqrt(torch.tensor(st["var"], dtype=torch.float64) + st["eps"])) if enabled \
            else torch.ones(self.spec.obs_dim, dtype=torch.float64)
        self.register_buffer("obs_mean", mean.float())
        self.register_buffer("obs_scale", scale.float())
        self.clip = float(st["clip"]) if enabled else float("inf")
        self.register_buffer("act_low", torch.as_tensor(policy.action_low, dtype=torch.float32))
        self.register_buffer("act_high", torch.as_tensor(policy.action_high, dtype=torch.float32))
        self.names = [k for k in views(policy.params, self.spec) if k.startswith("a")]  # actor only
        for i, k in enumerate(self.names):
            self.register_buffer(f"p{i}", views(policy.params, self.spec)[k].clone())

    def forward(self, obs: torch.Tensor):
        x = (obs - self.obs_mean) * self.obs_scale
        if self.clip != float("inf"):
            x = torch.clamp(x, -self.clip, self.clip)
        p = {k: getattr(self, f"p{i}") for i, k in enumerate(self.names)}
        mean = torch_forward(p, preprocess_torch(x, self.spec), self.spec, critic=False)[0]
        action = torch.maximum(torch.minimum(mean, self.act_high), self.act_low)
        return action, mean


def export_onnx(policy_path: str | Path, onnx_path: str | Path, check: bool = True) -> Path:
    """Export ``policy.pt`` (or a run folder) to ONNX with input ``obs`` (N x obs_dim, float32) and
    outputs ``action`` (clipped mean) and ``mean``.  With ``check`` the graph is run in onnxruntime
    and compared with :meth:`Policy.act` on random observations."""
    policy = load_policy(policy_path)
    onnx_path = Path(onnx_path)
    onnx_path.parent.mkdir(parents=True, exist_ok=True)
    module = DeterministicActor(policy).eval()
    example = torch.zeros(2, policy.spec.obs_dim)
    torch.onnx.export(module, (example,), str(onnx_path), input_names=["obs"], output_names=["action", "mean"],
                      dynamic_axes={"obs": {0: "batch"}, "action": {0: "batch"}, "mean": {0: "batch"}},
                      opset_version=17, dynamo=False)
    if check:
        import onnxruntime as ort

        sess = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
        obs = np.random.default_rng(0).normal(size=(16, policy.spec.obs_dim)).astype(np.float32) * 3
        act, _ = sess.run(None, {"obs": obs})
        ref = policy.act(obs, deterministic=True)
        err = float(np.max(np.abs(act - ref)))
        if not err <= 1e-4:
            raise RuntimeError(f"ONNX check failed: max |onnx - torch| = {err:.3g}")
    return onnx_path


class OnnxPolicy:
    """An exported ``policy.onnx`` in onnxruntime, called as the env's observations come: ``OnnxPolicy(path)(obs)``
    takes one observation or a batch, in any float dtype (the env's float64 is cast to the graph's float32 input),
    and returns the deterministic action(s), float32."""

    def __init__(self, path: str | Path):
        import onnxruntime as ort

        self.session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])

    def __call__(self, obs) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float32)
        action, _ = self.session.run(None, {"obs": x[None] if x.ndim == 1 else x})
        return action[0] if x.ndim == 1 else action

