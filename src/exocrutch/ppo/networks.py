"""Actor and critic MLPs (paper Table III) stored in ONE flat float32 parameter vector.

Layout (H_k = hidden_sizes[k], D = obs dim, A = action dim)::

    a0.W (H0 x D), c0.W (H0 x D), a0.b, c0.b      first layers adjacent -> also viewed as one
                                                  (2 H0 x D) matrix "in.W" / "in.b" (one product for both)
    actor:  a1.W, a1.b, ..., a_out.W (2A x H_last), a_out.b (2A)   rows 0..A-1 = mean head,
                                                                   rows A..2A-1 = std head
    critic: c1.W, c1.b, ..., c_out.W (1 x H_last), c_out.b (1)

Forward (x = normalised observation)::

    u   = tanh(x)                     # "input layer activation: tanh" (input_activation="tanh")
    h   = tanh(W_k h + b_k)           # hidden layer(s), tanh
    mu  = a_out.W[:A] h + a_out.b[:A]                 # linear mean head
    std = softplus(a_out.W[A:] h + a_out.b[A:]) + min_std   # "output activation: softplus"
    V   = c_out.W h_c + c_out.b       # critic output linear

The flat layout lets the compiled update (:mod:`exocrutch.ppo.fastupdate`) run gradient clipping and Adam as one
loop over one vector, and the rollout read the weights through zero-copy numpy views.

The forward pass is written twice, for two reasons:
  * :func:`np_forward`     numpy: acting during rollouts and inference (a few microseconds per call, no
                           torch dispatch);
  * :func:`torch_forward`  torch: the autograd loss :func:`ppo_loss_autograd` (the reference every faster path
                           is tested against) and the ONNX export.
The compiled update has its own fused forward and hand-written backward in numba; tests compare its parameters
after a whole update with this autograd reference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

LOG_2PI = math.log(2.0 * math.pi)


@dataclass(frozen=True)
class NetSpec:
    obs_dim: int
    act_dim: int
    hidden_sizes: tuple[int, ...]
    input_activation: str = "tanh"
    min_std: float = 1e-3

    def layout(self) -> list[tuple[str, tuple[int, ...]]]:
        H0, D = self.hidden_sizes[0], self.obs_dim
        out: list[tuple[str, tuple[int, ...]]] = [
            ("a0.W", (H0, D)), ("c0.W", (H0, D)), ("a0.b", (H0,)), ("c0.b", (H0,))]
        for net, head in (("a", 2 * self.act_dim), ("c", 1)):
            prev = H0
            for k, h in enumerate(self.hidden_sizes[1:], start=1):
                out += [(f"{net}{k}.W", (h, prev)), (f"{net}{k}.b", (h,))]
                prev = h
            out += [(f"{net}_out.W", (head, prev)), (f"{net}_out.b", (head,))]
        return out

    @property
    def num_params(self) -> int:
        return sum(math.prod(s) for _, s in self.layout())

    def to_dict(self) -> dict:
        return {"obs_dim": self.obs_dim, "act_dim": self.act_dim, "hidden_sizes": list(self.hidden_sizes),
                "input_activation": self.input_activation, "min_std": self.min_std}

    @classmethod
    def from_dict(cls, d: dict) -> "NetSpec":
        return cls(int(d["obs_dim"]), int(d["act_dim"]), tuple(int(h) for h in d["hidden_sizes"]),
                   str(d["input_activation"]), float(d["min_std"]))


def views(flat: torch.Tensor, spec: NetSpec) -> dict[str, torch.Tensor]:
    """Named views into a flat parameter (or gradient) vector."""
    out, i = {}, 0
    for name, shape in spec.layout():
        n = math.prod(shape)
        out[name] = flat[i:i + n].view(shape)
        i += n
    assert i == flat.numel(), (i, flat.numel())
    H0, D = spec.hidden_sizes[0], spec.obs_dim
    out["in.W"] = flat[: 2 * H0 * D].view(2 * H0, D)  # a0.W and c0.W stacked (both first layers in one product)
    out["in.b"] = flat[2 * H0 * D: 2 * H0 * D + 2 * H0]
    return out


def softplus_inv(y: float) -> float:
    return y + math.log(-math.expm1(-y))


def init_params(spec: NetSpec, init_std: float, generator: torch.Generator) -> torch.Tensor:
    """Orthogonal init (Baselines/CleanRL): gain sqrt(2) hidden, 0.01 actor heads, 1 critic head;
    zero biases except the std head, whose bias makes the initial std equal ``init_std``."""
    flat = torch.zeros(spec.num_params, dtype=torch.float32)
    p = views(flat, spec)
    A = spec.act_dim
    for net in ("a", "c"):
        for k in range(len(spec.hidden_sizes)):
            torch.nn.init.orthogonal_(p[f"{net}{k}.W"], gain=math.sqrt(2.0), generator=generator)
    torch.nn.init.orthogonal_(p["a_out.W"][:A], gain=0.01, generator=generator)
    torch.nn.init.orthogonal_(p["a_out.W"][A:], gain=0.01, generator=generator)
    p["a_out.b"][A:] = softplus_inv(init_std - spec.min_std)
    torch.nn.init.orthogonal_(p["c_out.W"], gain=1.0, generator=generator)
    return flat


def preprocess_np(x: np.ndarray, spec: NetSpec) -> np.ndarray:
    return np.tanh(x) if spec.input_activation == "tanh" else x


def preprocess_torch(x: torch.Tensor, spec: NetSpec) -> torch.Tensor:
    return torch.tanh(x) if spec.input_activation == "tanh" else x


# --------------------------------------------------------------------------------------------
# numpy forward (rollouts, inference)
# --------------------------------------------------------------------------------------------
def _np_softplus(x: np.ndarray) -> np.ndarray:
    return np.logaddexp(x, 0.0).astype(x.dtype, copy=False)


def np_forward(p: dict[str, np.ndarray], u: np.ndarray, spec: NetSpec, critic: bool = True):
    """u: preprocessed inputs (N x D) float32 -> (mu, std, value or None)."""
    L, H0, A = len(spec.hidden_sizes), spec.hidden_sizes[0], spec.act_dim
    if critic:  # first layers of both nets in one matmul
        h0 = np.tanh(u @ p["in.W"].T + p["in.b"])
        h, hc = h0[:, :H0], h0[:, H0:]
    else:
        h = np.tanh(u @ p["a0.W"].T + p["a0.b"])
    for k in range(1, L):
        h = np.tanh(h @ p[f"a{k}.W"].T + p[f"a{k}.b"])
    out = h @ p["a_out.W"].T + p["a_out.b"]
    mu, std = out[:, :A], _np_softplus(out[:, A:]) + np.float32(spec.min_std)
    v = None
    if critic:
        for k in range(1, L):
            hc = np.tanh(hc @ p[f"c{k}.W"].T + p[f"c{k}.b"])
        v = (hc @ p["c_out.W"].T + p["c_out.b"])[:, 0]
    return mu, std, v


def np_gaussian_logp(a: np.ndarray, mu: np.ndarray, std: np.ndarray) -> np.ndarray:
    z = (a - mu) / std
    return -0.5 * (z * z).sum(1) - np.log(std).sum(1) - 0.5 * mu.shape[1] * LOG_2PI


# --------------------------------------------------------------------------------------------
# torch forward (autograd reference; also used by export)
# --------------------------------------------------------------------------------------------
def torch_forward(p: dict[str, torch.Tensor], u: torch.Tensor, spec: NetSpec, critic: bool = True):
    """u: preprocessed inputs (N x D) -> (mu, std, value or None); the actor's parameters suffice without critic."""
    L, A = len(spec.hidden_sizes), spec.act_dim
    h = u
    for k in range(L):
        h = torch.tanh(F.linear(h, p[f"a{k}.W"], p[f"a{k}.b"]))
    out = F.linear(h, p["a_out.W"], p["a_out.b"])
    mu, std = out[:, :A], F.softplus(out[:, A:]) + spec.min_std
    if not critic:
        return mu, std, None
    h = u
    for k in range(L):
        h = torch.tanh(F.linear(h, p[f"c{k}.W"], p[f"c{k}.b"]))
    v = F.linear(h, p["c_out.W"], p["c_out.b"])[:, 0]
    return mu, std, v


@dataclass
class LossCoefs:
    clip_coef: float
    ent_coef: float
    vf_coef: float
    norm_adv: bool = True
    clip_vloss: bool = False
    vf_clip_coef: float = 0.2


def clipped_surrogate(ratio: torch.Tensor, adv: torch.Tensor, clip_coef: float) -> torch.Tensor:
    """Per-sample PPO policy loss  -min(r A, clip(r, 1-eps, 1+eps) A)  (negated eq. 2)."""
    return torch.max(-adv * ratio, -adv * torch.clamp(ratio, 1 - clip_coef, 1 + clip_coef))


def normalize_adv(adv: torch.Tensor) -> torch.Tensor:
    if adv.numel() < 2:
        return adv - adv.mean()
    return (adv - adv.mean()) / (adv.std() + 1e-8)


def ppo_loss_autograd(p: dict[str, torch.Tensor], batch: dict[str, torch.Tensor], c: LossCoefs, spec: NetSpec):
    """Reference total loss (eq. 3 negated): L = pg + c1 * 0.5 (V - V_targ)^2 - c2 * H."""
    mu, std, v = torch_forward(p, batch["u"], spec)
    dist = torch.distributions.Normal(mu, std)
    logp = dist.log_prob(batch["a"]).sum(1)
    entropy = dist.entropy().sum(1).mean()
    logratio = logp - batch["logp"]
    ratio = logratio.exp()
    adv = normalize_adv(batch["adv"]) if c.norm_adv else batch["adv"]
    pg_loss = clipped_surrogate(ratio, adv, c.clip_coef).mean()
    if c.clip_vloss:
        v_clipped = batch["v"] + torch.clamp(v - batch["v"], -c.vf_clip_coef, c.vf_clip_coef)
        v_loss = 0.5 * torch.max((v - batch["ret"]) ** 2, (v_clipped - batch["ret"]) ** 2).mean()
    else:
        v_loss = 0.5 * ((v - batch["ret"]) ** 2).mean()
    loss = pg_loss + c.vf_coef * v_loss - c.ent_coef * entropy
    with torch.no_grad():
        approx_kl = ((ratio - 1) - logratio).mean()
        clipfrac = ((ratio - 1.0).abs() > c.clip_coef).float().mean()
    stats = torch.stack([pg_loss.detach(), v_loss.detach(), entropy.detach(), approx_kl, clipfrac])
    return loss, stats


@torch.no_grad()
def clip_grad_norm_(grad: torch.Tensor, max_norm: float) -> torch.Tensor:
    """Same rule as torch.nn.utils.clip_grad_norm_ (coef = max/(norm+1e-6), capped at 1)."""
    norm = torch.linalg.vector_norm(grad)
    if max_norm > 0:
        grad.mul_(torch.clamp(max_norm / (norm + 1e-6), max=1.0))
    return norm
