"""The whole PPO update of one iteration, compiled with numba (``update_impl="fused"``, 1 hidden layer).

:func:`ppo_update` runs all ``update_epochs`` x minibatch steps of one iteration in one compiled call:
gather the minibatch, forward both MLPs, clipped-PPO loss (eqs. 2-4 of the paper with Table II's
coefficients), hand-written backward (the gradient of :func:`exocrutch.ppo.networks.ppo_loss_autograd`,
against which the tests check it), global gradient-norm clip (the rule of
``torch.nn.utils.clip_grad_norm_``) and Adam (the arithmetic of torch's fused CPU Adam, state kept in the
torch optimizer's own tensors, so checkpoints are unchanged).  The minibatch order (``perms``) is drawn by
the caller from the trainer's RNG, exactly as in the torch paths.

Why: with 64-sample minibatches and a 237-input network every torch op is tiny; the torch path spent
~2/3 of its ~1.2 ms per minibatch in per-op dispatch overhead.  Here the two large products (first layer
forward ``B x D @ D x 2H`` and its weight gradient ``2H x B @ B x D``) go to numpy's OpenBLAS ``sgemm``
(called by symbol from compiled code, no Python in between), everything else is fused loops.

Threads: the actor and the critic share no parameter, only the global gradient norm of the clip.  With
``threads=2`` (``PPOConfig.update_threads``) one thread computes the actor's gradient and Adam step and another the
critic's (and, to even the load, half of the actor's first-layer weight gradient); in every minibatch step they
meet twice: the actor hands over its dL/d(pre-activation), and they exchange their squared norms (spin-waits on
atomics, then ``sched_yield``).
One thread runs the same two halves one after the other, so both give the same bits.

Numerics: float32 (the parameter dtype) or float64 (used by the tests for a tight comparison with the
autograd reference).  tanh in float32 is a rational approximation (Eigen's/XLA's, max rel. error ~3e-7,
vectorisable); in float64 it is libm's.  fastmath is restricted to re-association/contraction/reciprocal
(no "no-NaN"/"no-inf" assumptions).  A run is deterministic on one machine.  If numpy's OpenBLAS cannot be
found the products fall back to plain compiled loops (correct, slower).

:func:`compiled_update` is the Python side: it checks the torch optimizer, builds the kernel's arguments (the
parameter and gradient views of :class:`Net`, the Adam state, the samples, the coefficients) and counts the
Adam steps.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor, wait
from typing import NamedTuple

import numpy as np
import torch
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic, overload

from .networks import LOG_2PI, LossCoefs, NetSpec, views

FASTMATH = {"nsz", "arcp", "contract", "reassoc"}


# ------------------------------------------------------------------------------------------------
# BLAS: numpy's bundled OpenBLAS, called by symbol (cacheable)
# ------------------------------------------------------------------------------------------------
def _find_blas():
    """Return (sgemm, dgemm) numba external functions from numpy's OpenBLAS, or (None, None).

    threadpoolctl finds the OpenBLAS that numpy loaded (the same search limits its threads while training)."""
    try:
        import llvmlite.binding as ll
        from threadpoolctl import threadpool_info
    except ImportError:  # pragma: no cover
        return None, None
    numpy_root = os.path.dirname(os.path.dirname(np.__file__))
    paths = sorted((i["filepath"] for i in threadpool_info() if i.get("internal_api") == "openblas"),
                   key=lambda p: not p.startswith(numpy_root))  # numpy's own first
    for path in paths:
        try:
            ll.load_library_permanently(path)
        except RuntimeError:
            continue
        for prefix, suffix, int_t in (("scipy_cblas_", "64_", types.int64), ("cblas_", "64_", types.int64),
                                      ("scipy_cblas_", "", types.int32), ("cblas_", "", types.int32)):
            names = [f"{prefix}{t}gemm{suffix}" for t in "sd"]
            if all(ll.address_of_symbol(n) for n in names):
                fns = []
                for n, ft in zip(names, (types.float32, types.float64)):
                    sig = types.void(types.int32, types.int32, types.int32, int_t, int_t, int_t, ft, types.voidptr,
                                     int_t, types.voidptr, int_t, ft, types.voidptr, int_t)
                    fns.append(types.ExternalFunction(n, sig))
                return fns[0], fns[1]
    return None, None


if os.environ.get("EXOCRUTCH_NO_BLAS"):  # test hook: force the plain-loop products
    _SGEMM = _DGEMM = None
else:
    _SGEMM, _DGEMM = _find_blas()
HAVE_BLAS = _SGEMM is not None
# numba's on-disk cache is keyed by this file, not by the BLAS found: only the BLAS build is cached (the
# plain-loop build must never be loaded by a process that has BLAS, nor the reverse)
_JIT = dict(cache=HAVE_BLAS, fastmath=FASTMATH, error_model="numpy", nogil=True)
# the kernel's pieces are inlined into ppo_update in numba's IR: the compiled code, and so the rounding that fastmath
# allows, is that of one function (compiled as separate functions, a run's bits change: measured)
_PIECE = dict(inline="always", **_JIT)
_ROW_MAJOR, _NO_TRANS, _TRANS = 101, 111, 112


def _gemm(ta, tb, a, b, c):
    """c = op(a) @ op(b) (op = transpose where ta/tb); 2-D arrays with unit column stride."""
    c[...] = (a.T if ta else a) @ (b.T if tb else b)


@overload(_gemm, jit_options=dict(fastmath=FASTMATH, error_model="numpy"))
def _gemm_ov(ta, tb, a, b, c):
    fn = {types.float32: _SGEMM, types.float64: _DGEMM}.get(a.dtype)
    if fn is not None:
        def blas_impl(ta, tb, a, b, c):
            M, N = c.shape
            K = a.shape[0] if ta else a.shape[1]
            isz = a.itemsize
            fn(_ROW_MAJOR, _TRANS if ta else _NO_TRANS, _TRANS if tb else _NO_TRANS, M, N, K, 1.0, a.ctypes,
               max(a.strides[0] // isz, 1), b.ctypes, max(b.strides[0] // isz, 1), 0.0, c.ctypes,
               max(c.strides[0] // isz, 1))
        return blas_impl

    def loop_impl(ta, tb, a, b, c):
        M, N = c.shape
        K = a.shape[0] if ta else a.shape[1]
        zero = c.dtype.type(0.0)
        for i in range(M):
            for j in range(N):
                c[i, j] = zero
            for k in range(K):
                aik = a[k, i] if ta else a[i, k]
                if tb:
                    for j in range(N):
                        c[i, j] += aik * b[j, k]
                else:
                    for j in range(N):
                        c[i, j] += aik * b[k, j]
    return loop_impl


# ------------------------------------------------------------------------------------------------
# tanh: vectorisable rational approximation in float32, libm in float64
# ------------------------------------------------------------------------------------------------
def _tanh(x):
    return math.tanh(x)


_F32 = np.float32
_TC = _F32(7.99881172180175781)
_TA = tuple(map(_F32, (4.89352455891786e-03, 6.37261928875436e-04, 1.48572235717979e-05, 5.12229709037114e-08,
                       -8.60467152213735e-11, 2.00018790482477e-13, -2.76076847742355e-16)))
_TB = tuple(map(_F32, (4.89352518554385e-03, 2.26843463243900e-03, 1.18534705686654e-04, 1.19825839466702e-06)))
A1, A3, A5, A7, A9, A11, A13 = _TA
B0, B2, B4, B6 = _TB


@overload(_tanh, inline="always", jit_options=dict(fastmath=FASTMATH, error_model="numpy"))
def _tanh_ov(x):
    if x == types.float32:
        def tanh32(x):
            x = min(max(x, -_TC), _TC)
            x2 = x * x
            p = ((((((A13 * x2 + A11) * x2 + A9) * x2 + A7) * x2 + A5) * x2 + A3) * x2 + A1) * x
            q = ((B6 * x2 + B4) * x2 + B2) * x2 + B0
            return p / q
        return tanh32
    return lambda x: math.tanh(x)


@njit(**_JIT)
def tanh_array(x, out):
    """out[:] = tanh(x[:]) with the kernel's tanh (1-D arrays; for tests)."""
    for i in range(x.shape[0]):
        out[i] = _tanh(x[i])


# ------------------------------------------------------------------------------------------------
# the kernel's arguments
# ------------------------------------------------------------------------------------------------
class Net(NamedTuple):
    """A one-hidden-layer actor-critic pair as views of one flat vector (the parameters, or their gradient), in
    the layout of :class:`exocrutch.ppo.networks.NetSpec` (Table III: one tanh hidden layer per net)."""

    flat: np.ndarray  # the whole vector (gradient clip and Adam run over it)
    in_W: np.ndarray  # 2H x D: first layers of actor (rows < H) and critic (rows >= H)
    in_b: np.ndarray  # 2H
    actor_W: np.ndarray  # 2A x H: mean head (rows < A), std head pre-softplus (rows >= A)
    actor_b: np.ndarray  # 2A
    critic_W: np.ndarray  # H
    critic_b: np.ndarray  # 1

    @classmethod
    def of(cls, flat: np.ndarray, spec: NetSpec) -> "Net":
        v = {k: t.numpy() for k, t in views(torch.from_numpy(flat), spec).items()}
        return cls(flat, v["in.W"], v["in.b"], v["a_out.W"], v["a_out.b"], v["c_out.W"].reshape(-1), v["c_out.b"])


class Adam(NamedTuple):
    """torch.optim.Adam's state tensors (as numpy views) and hyper-parameters."""

    exp_avg: np.ndarray
    exp_avg_sq: np.ndarray
    steps_done: float
    lr: float
    beta1: float
    beta2: float
    eps: float


class Samples(NamedTuple):
    """The iteration's n training samples (rows)."""

    u: np.ndarray  # n x D preprocessed policy inputs
    a: np.ndarray  # n x A sampled actions
    logp: np.ndarray  # their log-probabilities when sampled
    adv: np.ndarray  # GAE advantages
    ret: np.ndarray  # value targets (advantages + values)
    v: np.ndarray  # values when sampled


class Coefs(NamedTuple):
    """Loss coefficients (:class:`exocrutch.ppo.networks.LossCoefs`) and the rest of the step's settings."""

    clip_coef: float
    ent_coef: float
    vf_coef: float
    norm_adv: bool
    clip_vloss: bool
    vf_clip_coef: float
    max_grad_norm: float
    min_std: float
    minibatch_size: int


# ------------------------------------------------------------------------------------------------
# two threads: the actor's and the critic's half of every minibatch step
# ------------------------------------------------------------------------------------------------
#: the parts of the update a call computes (bit flags): the two nets share only the global gradient norm
ACTOR, CRITIC = 1, 2
BOTH = ACTOR | CRITIC
#: spin-wait iterations at a meeting point before each ``sched_yield`` (so that two parts on one busy core
#: still make progress)
SPINS_BEFORE_YIELD = 2000


@njit(**_PIECE)
def shared_rows(hidden):
    """The actor's first-layer weight-gradient rows from this one on are computed in the critic's thread (the
    critic's own gradient costs ~3/4 of the actor's, which has the heads and the loss); in one thread the same two
    products run one after the other."""
    return hidden // 2


def _find_yield():
    import ctypes.util

    import llvmlite.binding as ll

    try:
        ll.load_library_permanently(ctypes.util.find_library("c") or "libc.so.6")
    except RuntimeError:  # pragma: no cover
        return None
    return types.ExternalFunction("sched_yield", types.int32()) if ll.address_of_symbol("sched_yield") else None


_SCHED_YIELD = _find_yield()


def _yield():
    pass


@overload(_yield, inline="always")
def _yield_ov():
    fn = _SCHED_YIELD
    if fn is None:  # pragma: no cover - spin only
        return lambda: None
    return lambda: fn()


@intrinsic
def _load_acquire(typingctx, arr, i):
    """arr[i] (int64, 1-D) read with acquire ordering: what the other thread wrote before its release is seen."""
    def codegen(context, builder, sig, args):
        ary = context.make_array(sig.args[0])(context, builder, args[0])
        ptr = cgutils.get_item_pointer(context, builder, sig.args[0], ary, [args[1]])
        return builder.load_atomic(ptr, "acquire", 8)
    return types.int64(arr, i), codegen


@intrinsic
def _store_release(typingctx, arr, i, value):
    """arr[i] = value (int64, 1-D) with release ordering."""
    def codegen(context, builder, sig, args):
        ary = context.make_array(sig.args[0])(context, builder, args[0])
        ptr = cgutils.get_item_pointer(context, builder, sig.args[0], ary, [args[1]])
        builder.store_atomic(args[2], ptr, "release", 8)
        return context.get_dummy_value()
    return types.void(arr, i, types.int64), codegen


class Sync(NamedTuple):
    """Where two calls running one part each meet in every minibatch step (:func:`new_sync`)."""

    flags: np.ndarray  # int64, each on its own cache line: [0] steps the actor posted its norm, [8] the critic's,
    #                    [16] abort, [24] steps the actor posted gz
    sq: np.ndarray  # float64 (3, 2): [norm part, step parity] the squared gradient norm of part 0, 1, 2 (blocks)
    gz: np.ndarray  # (minibatch, H): the actor's dL/d(pre-activation), whose second half of columns' weight
    #                 gradient the critic's thread computes (the critic has less to do)


def new_sync(minibatch_size: int, hidden: int, dtype) -> Sync:
    return Sync(np.zeros(32, np.int64), np.zeros((3, 2), np.float64), np.empty((minibatch_size, hidden), dtype))


@njit(**_PIECE)
def _post(sync, flag, step):
    _store_release(sync.flags, flag, step + 1)


@njit(**_PIECE)
def _wait(sync, flag, step):
    """Wait until the other thread posted ``flag`` for ``step``; False if the caller aborted the update."""
    spins = 0
    while _load_acquire(sync.flags, flag) < step + 1:
        if _load_acquire(sync.flags, 16) != 0:
            return False
        spins += 1
        if spins >= SPINS_BEFORE_YIELD:
            _yield()
    return True


@njit(**_PIECE)
def _exchange(sync, sq, is_actor, step):
    """Post this thread's squared norms (actor: sq[0]; critic: sq[1], sq[2]) for minibatch step ``step`` and
    read the other's; False if the caller aborted the update instead."""
    slot = step % 2  # two slots: a thread may post step+1 before the other has read step's values
    mine = (0, 0) if is_actor else (1, 2)
    for k in mine:
        sync.sq[k, slot] = sq[k]
    _post(sync, 0 if is_actor else 8, step)
    if not _wait(sync, 8 if is_actor else 0, step):
        return False
    for k in range(3):
        if k != mine[0] and k != mine[1]:
            sq[k] = sync.sq[k, slot]
    return True


# ------------------------------------------------------------------------------------------------
# the update
# ------------------------------------------------------------------------------------------------
@njit(**_JIT)
def ppo_update(net, grad, adam, samples, perms, c, stats, blocks, part, sync):
    """All minibatch steps of one iteration, in place on ``net`` (parameters) and ``adam`` (moments).

    net, grad: :class:`Net` views of the parameters and of a gradient buffer of the same layout; adam:
    :class:`Adam`; samples: :class:`Samples`; perms (K x n): the sample order of each epoch; c: :class:`Coefs`;
    stats (5,) float64: sums over minibatches of [pg_loss, v_loss, entropy, approx_kl, clipfrac]; blocks
    (3, R, 2) int64: the [start, end) ranges of the flat vector in each part of the gradient norm
    (:func:`part_blocks`).

    ``part``: BOTH, or ACTOR / CRITIC for one of two concurrent calls (threads) that share ``sync``: each
    computes its net's gradient (the critic's thread also the actor's first-layer weight gradient of the rows from
    :func:`shared_rows` on, from ``sync.gz``), they exchange the squared norms (the clip is global) and each steps
    Adam on its own net.  The arithmetic of every part is the same either way, so the result is bit-identical.
    Returns the number of minibatch steps (-1: aborted through ``sync``).
    """
    dtype, mb = net.flat.dtype, c.minibatch_size
    H2, D = net.in_W.shape
    H, A2 = H2 // 2, net.actor_W.shape[0]
    Hs = shared_rows(H)
    ub, h, gz = np.empty((mb, D), dtype), np.empty((mb, H), dtype), np.empty((mb, H), dtype)
    out, gout = np.empty((mb, A2), dtype), np.empty((mb, A2), dtype)
    v, gv, advb = np.empty(mb, dtype), np.empty(mb, dtype), np.empty(mb, dtype)
    sq = np.zeros(3)
    K, n = perms.shape
    steps = 0
    for e in range(K):
        for s in range(0, n, mb):
            B = min(mb, n - s)
            idx = perms[e, s:s + B]
            for b in range(B):  # gather the minibatch
                ub[b, :] = samples.u[idx[b], :]
            if part & ACTOR:  # gradient of norm part 0; sync.gz for part 1
                _actor_gradient(net, grad, ub[:B], h[:B], sync.gz[:B], out[:B], gout[:B], advb, idx, samples, c,
                                stats, Hs)
                _post(sync, 24, steps)
                sq[0] = _sum_squares(grad.flat, blocks[0])
            if part & CRITIC:  # gradient of norm parts 1 (the actor's, from sync.gz) and 2 (the critic's)
                _critic_gradient(net, grad, ub[:B], h[:B], gz[:B], v, gv, idx, samples, c, stats)
                if part != BOTH and not _wait(sync, 24, steps):
                    return -1
                _gemm(True, False, sync.gz[:B, Hs:], ub[:B], grad.in_W[Hs:H])
                sq[1] = _sum_squares(grad.flat, blocks[1])
                sq[2] = _sum_squares(grad.flat, blocks[2])
            if part != BOTH and not _exchange(sync, sq, part == ACTOR, steps):
                return -1
            t, total = adam.steps_done + steps + 1, sq[0] + sq[1] + sq[2]
            if part & ACTOR:
                _clip_and_adam(net.flat, grad.flat, adam, blocks[0], total, c.max_grad_norm, t)
                _clip_and_adam(net.flat, grad.flat, adam, blocks[1], total, c.max_grad_norm, t)
            if part & CRITIC:
                _clip_and_adam(net.flat, grad.flat, adam, blocks[2], total, c.max_grad_norm, t)
            steps += 1
    return steps


@njit(**_PIECE)
def _actor_gradient(net, grad, ub, h, gz, out, gout, advb, idx, samples, c, stats, rows):
    """The actor on the minibatch ub (B x D): forward (h = its hidden layer, out = mean | std pre-activation),
    the clipped surrogate and entropy terms (into stats), and the gradient of its parameters, into grad (of the
    first-layer weights only rows < ``rows``; gz keeps dL/d(pre-activation) for the others)."""
    B, H = h.shape
    A2 = out.shape[1]
    F = h.dtype.type
    one, zero = F(1.0), F(0.0)
    _gemm(False, True, ub, net.in_W[:H], h)
    for b in range(B):
        for j in range(H):
            h[b, j] = _tanh(h[b, j] + net.in_b[j])
    _gemm(False, True, h, net.actor_W, out)
    for b in range(B):
        for k in range(A2):
            out[b, k] += net.actor_b[k]
        advb[b] = samples.adv[idx[b]]
    if c.norm_adv:
        _normalize_advantages(advb, B)
    _policy_loss(out, advb, idx, samples, c, gout, stats)
    _gemm(True, False, gout, h, grad.actor_W)  # head weights
    for k in range(A2):
        grad.actor_b[k] = zero
    for b in range(B):
        for k in range(A2):
            grad.actor_b[k] += gout[b, k]
    _gemm(False, False, gout, net.actor_W, gz)  # dL/dh
    for b in range(B):
        for j in range(H):
            hj = h[b, j]
            gz[b, j] *= one - hj * hj
    _first_layer_gradient(gz, ub, grad.in_W[:H], grad.in_b[:H], rows)  # rows from ``rows`` on: ppo_update


@njit(**_PIECE)
def _critic_gradient(net, grad, ub, h, gz, v, gv, idx, samples, c, stats):
    """The critic on the minibatch ub: forward (h its hidden layer, v the value), the value loss (into stats[1])
    and the gradient of its parameters, into grad."""
    B, H = h.shape
    F = h.dtype.type
    one, zero = F(1.0), F(0.0)
    _gemm(False, True, ub, net.in_W[H:], h)
    for b in range(B):
        for j in range(H):
            h[b, j] = _tanh(h[b, j] + net.in_b[H + j])
    for b in range(B):
        acc = zero
        for j in range(H):
            acc += h[b, j] * net.critic_W[j]
        v[b] = acc + net.critic_b[0]
    _value_loss(v, idx, samples, c, gv, stats)
    for j in range(H):
        grad.critic_W[j] = zero
    gcb = zero
    for b in range(B):
        for j in range(H):
            grad.critic_W[j] += gv[b] * h[b, j]
        gcb += gv[b]
    grad.critic_b[0] = gcb
    for b in range(B):
        for j in range(H):
            hj = h[b, j]
            gz[b, j] = gv[b] * net.critic_W[j] * (one - hj * hj)  # dL/dh
    _first_layer_gradient(gz, ub, grad.in_W[H:], grad.in_b[H:], H)


@njit(**_PIECE)
def _first_layer_gradient(gz, ub, gW, gb, rows):
    """gW[:rows] = gz[:, :rows]^T ub, gb = column sums of gz (dL/d(pre-activation) gz, B x H)."""
    B, H = gz.shape
    zero = gz.dtype.type(0.0)
    _gemm(True, False, gz[:, :rows], ub, gW[:rows])
    for j in range(H):
        gb[j] = zero
    for b in range(B):
        for j in range(H):
            gb[j] += gz[b, j]


@njit(**_PIECE)
def _normalize_advantages(advb, B):
    """Per-minibatch advantage normalisation (sample std + 1e-8, CleanRL), in place on advb[:B]."""
    F = advb.dtype.type
    m = 0.0
    for b in range(B):
        m += advb[b]
    m /= B
    if B >= 2:
        var = 0.0
        for b in range(B):
            var += (advb[b] - m) ** 2
        sd = math.sqrt(var / (B - 1)) + 1e-8
        for b in range(B):
            advb[b] = F((advb[b] - m) / sd)
    else:
        for b in range(B):
            advb[b] = F(advb[b] - m)


@njit(**_PIECE)
def _policy_loss(out, advb, idx, samples, c, gout, stats):
    """Clipped surrogate and entropy (eqs. 2-4) per sample, in float64: adds the minibatch means to stats[0, 2,
    3, 4] (pg loss, entropy, approx. KL, clip fraction) and writes dL/d(actor heads) to gout."""
    B, A = idx.shape[0], out.shape[1] // 2
    F = out.dtype.type
    cst = 0.5 * A * LOG_2PI
    lo, hi = 1.0 - c.clip_coef, 1.0 + c.clip_coef
    pg_sum = ent_sum = kl_sum = cf_sum = 0.0
    for b in range(B):
        i = idx[b]
        logp = -cst
        slog = 0.0
        for k in range(A):
            sp = out[b, A + k]
            std = (sp if sp > 20.0 else math.log1p(math.exp(sp))) + c.min_std
            z = (samples.a[i, k] - out[b, k]) / std
            ls = math.log(std)
            logp -= 0.5 * z * z + ls
            slog += ls
        logratio = logp - samples.logp[i]
        ratio = math.exp(logratio)
        a_ = advb[b]
        pg1 = -a_ * ratio
        pg2 = -a_ * min(max(ratio, lo), hi)
        pg_sum += max(pg1, pg2)
        ent_sum += slog
        kl_sum += (ratio - 1.0) - logratio
        if abs(ratio - 1.0) > c.clip_coef:
            cf_sum += 1.0
        g_logp = (-a_ if pg1 >= pg2 else 0.0) * ratio / B
        for k in range(A):
            sp = out[b, A + k]
            std = (sp if sp > 20.0 else math.log1p(math.exp(sp))) + c.min_std
            inv = 1.0 / std
            z = (samples.a[i, k] - out[b, k]) * inv
            gout[b, k] = F(g_logp * z * inv)
            g_std = (g_logp * (z * z - 1.0) - c.ent_coef / B) * inv
            gout[b, A + k] = F(g_std / (1.0 + math.exp(-sp)))  # softplus' = sigmoid
    stats[0] += pg_sum / B
    stats[2] += ent_sum / B + 0.5 * A * (1.0 + LOG_2PI)
    stats[3] += kl_sum / B
    stats[4] += cf_sum / B


@njit(**_PIECE)
def _value_loss(v, idx, samples, c, gv, stats):
    """Value loss (eq. 5, optionally clipped) per sample: adds the minibatch mean to stats[1], dL/dV to gv."""
    B = idx.shape[0]
    F = v.dtype.type
    zero = F(0.0)
    vl_sum = 0.0
    for b in range(B):
        i = idx[b]
        ret, v_old = samples.ret[i], samples.v[i]
        err = v[b] - ret
        if c.clip_vloss:
            dv = v[b] - v_old
            vc = v_old + min(max(dv, -c.vf_clip_coef), c.vf_clip_coef)
            l1, l2 = err * err, (vc - ret) ** 2
            vl_sum += 0.5 * max(l1, l2)
            if l1 >= l2:
                gv[b] = F(err * (c.vf_coef / B))
            elif abs(dv) <= c.vf_clip_coef:  # clipped branch; the clamp passes the gradient
                gv[b] = F((vc - ret) * (c.vf_coef / B))
            else:
                gv[b] = zero
        else:
            vl_sum += 0.5 * err * err
            gv[b] = F(err * (c.vf_coef / B))
    stats[1] += vl_sum / B


@njit(**_PIECE)
def _sum_squares(grad, blocks):
    """Sum of grad[p]**2 (float64) over the [start, end) ranges ``blocks``, in a fixed order."""
    sq = 0.0
    for r in range(blocks.shape[0]):
        sq += _sum_squares_of(grad[blocks[r, 0]:blocks[r, 1]])
    return sq


# (the loops over a range run over views: a loop ``range(start, end)`` with a start read from an array is not
# vectorised, 4x slower)
@njit(**_PIECE)
def _sum_squares_of(g):
    sq = 0.0
    for p in range(g.shape[0]):
        sq += np.float64(g[p]) * np.float64(g[p])
    return sq


@njit(**_PIECE)
def _clip_and_adam(params, grad, adam, blocks, sq, max_grad_norm, t):
    """Global gradient-norm clip (torch.nn.utils.clip_grad_norm_'s rule; ``sq``: the squared norm of the whole
    gradient), then Adam step t (torch's fused CPU arithmetic), in place on the ranges ``blocks`` of params and
    adam's moments."""
    F = params.dtype.type
    coef = F(1.0)
    if max_grad_norm > 0:
        clip = max_grad_norm / (math.sqrt(sq) + 1e-6)
        if clip < 1.0:
            coef = F(clip)
    for r in range(blocks.shape[0]):
        lo, hi = blocks[r, 0], blocks[r, 1]
        _adam(params[lo:hi], grad[lo:hi], adam.exp_avg[lo:hi], adam.exp_avg_sq[lo:hi], adam, coef, t)


@njit(**_PIECE)
def _adam(params, grad, exp_avg, exp_avg_sq, adam, coef, t):
    F = params.dtype.type
    one_m_b1, one_m_b2, b2, eps = F(1.0 - adam.beta1), F(1.0 - adam.beta2), F(adam.beta2), F(adam.eps)
    bc2s = F(math.sqrt(1.0 - adam.beta2 ** t))
    step_size = F(adam.lr / (1.0 - adam.beta1 ** t))
    for p in range(params.shape[0]):
        g = grad[p] * coef
        mp = exp_avg[p] + one_m_b1 * (g - exp_avg[p])
        vp = exp_avg_sq[p] * b2 + one_m_b2 * g * g
        exp_avg[p] = mp
        exp_avg_sq[p] = vp
        params[p] -= step_size * mp / (math.sqrt(vp) / bc2s + eps)


# ------------------------------------------------------------------------------------------------
# the Python side: torch optimizer -> kernel arguments
# ------------------------------------------------------------------------------------------------
def adam_state(optimizer: torch.optim.Adam, p: torch.Tensor) -> dict:
    """The optimizer's state for ``p``, created as torch's Adam creates it on its first step if missing."""
    st = optimizer.state[p]
    if not st:
        group = optimizer.param_groups[0]
        if group.get("fused") or group.get("capturable"):
            try:
                from torch.optim.optimizer import _get_scalar_dtype
                dtype = _get_scalar_dtype(is_fused=bool(group.get("fused")))
            except (ImportError, TypeError):  # pragma: no cover
                dtype = torch.float32
            st["step"] = torch.zeros((), dtype=dtype, device=p.device)
        else:
            st["step"] = torch.tensor(0.0)
        st["exp_avg"] = torch.zeros_like(p, memory_format=torch.preserve_format)
        st["exp_avg_sq"] = torch.zeros_like(p, memory_format=torch.preserve_format)
    return st


def part_blocks(spec: NetSpec) -> np.ndarray:
    """(3, 4, 2) int64: the [start, end) ranges of the flat parameter vector in the three parts of the gradient
    norm -- 0: the actor's a0.W rows < shared_rows, a0.b, a_out.W, a_out.b; 1: the other a0.W rows (their
    gradient computed in the critic's thread); 2: the critic's c0.W, c0.b, c_out.W, c_out.b (empty ranges pad)."""
    ranges, i = {}, 0
    for name, shape in spec.layout():
        ranges[name] = (i, i + math.prod(shape))
        i += math.prod(shape)
    H, D = spec.hidden_sizes[0], spec.obs_dim
    split = ranges["a0.W"][0] + shared_rows(H) * D
    actor = [(ranges["a0.W"][0], split)] + [ranges[k] for k in ("a0.b", "a_out.W", "a_out.b")]
    shared = [(split, ranges["a0.W"][1])] + [(0, 0)] * 3
    critic = [ranges[k] for k in ("c0.W", "c0.b", "c_out.W", "c_out.b")]
    return np.array([actor, shared, critic], np.int64)


_WORKER = None  # the thread that runs the critic's part of a two-thread update (made on first use)


def _worker():
    global _WORKER
    if _WORKER is None:
        _WORKER = ThreadPoolExecutor(max_workers=1, thread_name_prefix="exocrutch-update")
    return _WORKER


def _run_update(args: tuple, threads: int) -> int:
    """ppo_update over ``args`` in this thread (threads 1), or its actor part here and its critic part in the
    worker thread (threads 2); if either side fails the other is released and the error raised."""
    sync = new_sync(args[5].minibatch_size, args[0].in_W.shape[0] // 2, args[0].flat.dtype)
    if threads == 1:
        return ppo_update(*args, BOTH, sync)

    def abort(_=None) -> None:
        sync.flags[16] = 1

    critic = _worker().submit(ppo_update, *args, CRITIC, sync)
    critic.add_done_callback(lambda f: abort() if f.exception() is not None else None)
    try:
        steps = ppo_update(*args, ACTOR, sync)
    except BaseException:
        abort()  # the worker returns once it sees this
        wait([critic])
        raise
    critic_steps = critic.result()  # raises the worker's error
    if steps < 0 or critic_steps != steps:
        raise RuntimeError("the two-thread update was aborted")
    return steps


def compiled_update(optimizer: torch.optim.Adam, samples: Samples, perms: np.ndarray, minibatch_size: int,
                    coefs: LossCoefs, spec: NetSpec, max_grad_norm: float, threads: int = 1) -> tuple[np.ndarray, int]:
    """All ``len(perms)`` epochs of minibatch steps (gradient, clip, Adam) in one numba call, in place on the
    optimizer's parameter and state (so checkpoints hold them as for any torch optimizer).

    The optimizer holds one flat parameter vector (layout of ``spec``, one hidden layer); ``perms[e]`` is the
    sample order of epoch e.  ``threads`` 2: the actor's and the critic's gradient and Adam step run in two
    threads (the same arithmetic: the result is bit-identical to ``threads`` 1).  Returns (sums of the
    per-minibatch stats [pg, v, entropy, kl, clipfrac] in float64, number of minibatch steps).
    """
    if len(spec.hidden_sizes) != 1:
        raise ValueError("the compiled update supports exactly one hidden layer")
    if threads not in (1, 2):
        raise ValueError(f"threads={threads!r}: the compiled update runs in 1 or 2 threads (actor | critic)")
    if len(optimizer.param_groups) != 1 or len(optimizer.param_groups[0]["params"]) != 1:
        raise ValueError("the compiled update needs an optimizer over one flat parameter vector")
    group = optimizer.param_groups[0]
    params = group["params"][0]
    if params.numel() != spec.num_params or not params.is_contiguous():
        raise ValueError(f"parameter vector has {params.numel()} elements; the network needs {spec.num_params}")
    if group.get("weight_decay", 0) or group.get("amsgrad") or group.get("maximize"):
        raise ValueError("the compiled update implements plain Adam only")
    st = adam_state(optimizer, params)
    flat = params.detach().numpy()
    dtype = flat.dtype
    samples = Samples(*(np.ascontiguousarray(x, dtype=dtype) for x in samples))
    b1, b2 = group["betas"]
    adam = Adam(st["exp_avg"].numpy(), st["exp_avg_sq"].numpy(), float(st["step"]), float(group["lr"]), float(b1),
                float(b2), float(group["eps"]))
    c = Coefs(float(coefs.clip_coef), float(coefs.ent_coef), float(coefs.vf_coef), bool(coefs.norm_adv),
              bool(coefs.clip_vloss), float(coefs.vf_clip_coef), float(max_grad_norm), float(spec.min_std),
              int(minibatch_size))
    stats = np.zeros(5, np.float64)
    args = (Net.of(flat, spec), Net.of(np.zeros_like(flat), spec), adam, samples,
            np.ascontiguousarray(perms, dtype=np.int64), c, stats, part_blocks(spec))
    n_mb = _run_update(args, threads)
    st["step"] += n_mb
    return stats, int(n_mb)
