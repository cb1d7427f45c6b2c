"""A fast formulation of the VIN's value iteration (and of its reward layers) for CPUs.

The same function as :func:`vin_jax.models.vin.value_iteration_reference`, tested equal in values and
gradients. What makes it fast:

- Planes with the batch innermost ([H, W, B]): a small transition kernel becomes shifted
  multiply-adds over whole planes and the max over Q channels an elementwise maximum, so each
  iteration is one fused, vectorised loop. ``conv(R, W_r)`` is computed once, not every iteration.
- A hand-written VJP (``jax.custom_vjp``). The forward pass keeps only V_0..V_{K-1}. The backward
  pass recomputes each step's argmax channel (int8, a step ahead, so that it is materialised once),
  routes the cotangent of V_k to it (as ``max`` does; ties go to the lowest channel, where
  ``jnp.max`` would split them), takes the transition-weight gradient as one small matmul per step
  and propagates to V_{k-1} with the transposed stencil. Autodiff through ``max`` and shifted
  slices, and XLA's CPU convolution backward, are many times slower.
- ``remat``: keep only every C-th V (C ~ sqrt(K)) and recompute each segment in the backward pass.
- :func:`reward_image` folds the two linear reward layers (no nonlinearity between them), so the
  l_h-channel hidden image never exists.

Kernels with more than ``MAX_STENCIL_TAPS`` taps (20x20 options kernels) are not stencils worth
unrolling: :func:`value_iteration` runs the reference recurrence with FFT convolutions for them
(:func:`fft_value_iteration`, differentiated by autodiff).

Planning code that calls this module is jitted with :func:`vin_jax.models.common.plan_jit`.
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp

# Kernels up to this many taps (7x7) run as unrolled stencils.
MAX_STENCIL_TAPS = 49
_HI = jax.lax.Precision.HIGHEST


# --- planes, shifts, stencils --------------------------------------------------------------------


def offsets(kh: int, kw: int, dilation: int = 1) -> tuple[tuple[int, int], ...]:
    """(d_row, d_col) of each tap of a SAME kernel, row-major: ``out[p] += k[t] * x[p + o_t]``.

    Matches :func:`vin_jax.models.common.conv_same`: the dilated kernel is padded ``(e - 1) // 2``
    before, ``e // 2`` after.

    Args:
      kh, kw: ints, the kernel's height and width in taps.
      dilation: int >= 1, the kernel's dilation.

    Returns:
      A tuple of ``kh * kw`` (d_row, d_col) int pairs.
    """
    ph = (dilation * (kh - 1)) // 2
    pw = (dilation * (kw - 1)) // 2
    return tuple((u * dilation - ph, v * dilation - pw) for u in range(kh) for v in range(kw))


def _negate(offs):
    return tuple((-dr, -dc) for dr, dc in offs)


def _shifted(x: jax.Array, offs, first: int = 0) -> list[jax.Array]:
    """``x[i + dr, j + dc]`` for each offset, zero off the grid; (i, j) are axes first, first+1."""
    h, w = x.shape[first : first + 2]
    top = max(0, -min(o[0] for o in offs))
    bottom = max(0, max(o[0] for o in offs))
    left = max(0, -min(o[1] for o in offs))
    right = max(0, max(o[1] for o in offs))
    pad = [(0, 0)] * x.ndim
    pad[first : first + 2] = [(top, bottom), (left, right)]
    xp = jnp.pad(x, pad)
    lead = (slice(None),) * first
    return [
        xp[(*lead, slice(top + dr, top + dr + h), slice(left + dc, left + dc + w))]
        for dr, dc in offs
    ]


def _shift_sum(planes, offs) -> jax.Array:
    """``sum_t planes[t][p + o_t]`` (zero off the grid): the transpose of ``_shifted``'s taps."""
    out = None
    for p, o in zip(planes, offs, strict=True):
        term = _shifted(p, (o,))[0]
        out = term if out is None else out + term
    return out


def _stencil(planes, weights: jax.Array, base=None) -> list[jax.Array]:
    """``out[a] = base[a] + sum_t weights[t, a] * planes[t]`` for each output channel a."""
    out = []
    for a in range(weights.shape[1]):
        acc = None if base is None else base[a]
        for t, p in enumerate(planes):
            term = weights[t, a] * p
            acc = term if acc is None else acc + term
        out.append(acc)
    return out


def _stencil_planes(planes, weights: jax.Array, base=None) -> jax.Array:
    """``_stencil`` as one [L, H, W, B] array: a smaller program (compiles faster), a little slower
    to run; for the one-off stencils outside the iteration loop."""
    out = base
    for t, p in enumerate(planes):
        term = weights[t].reshape((-1,) + (1,) * p.ndim) * p[None]
        out = term if out is None else out + term
    return out


def _max_argmax(q) -> tuple[jax.Array, jax.Array]:
    """Elementwise max over a list of planes and the first channel that reaches it (int8)."""
    best, idx = q[0], jnp.zeros(q[0].shape, jnp.int8)
    for a in range(1, len(q)):
        better = q[a] > best
        best = jnp.where(better, q[a], best)
        idx = jnp.where(better, jnp.int8(a), idx)
    return best, idx


def _flat(x: jax.Array) -> jax.Array:
    return x.reshape(x.shape[0], -1)


def _weight_grad(planes: jax.Array, g: jax.Array) -> jax.Array:
    """``sum_p planes[t, p] * g[a, p]`` -> [T, L]: the gradient of a stencil's weights."""
    return jax.lax.dot_general(_flat(planes), _flat(g), (((1,), (1,)), ((), ())), precision=_HI)


def _stencil_transpose(g: jax.Array, weights: jax.Array, offs) -> jax.Array:
    """The cotangent of a stencil's input plane given the cotangents g [L, H, W, B] of its outputs."""
    per_tap = jnp.dot(weights, _flat(g), precision=_HI).reshape((weights.shape[0],) + g.shape[1:])
    return _shift_sum(list(per_tap), _negate(offs))


def _one_hot_times(idx: jax.Array, g: jax.Array, num: int) -> jax.Array:
    """[num, H, W, B]: g where idx == channel, else 0 (the cotangent routed through a max)."""
    channels = jnp.arange(num, dtype=idx.dtype).reshape((num,) + (1,) * idx.ndim)
    return jnp.where(idx[None] == channels, g[None], jnp.zeros((), g.dtype))


# --- the recurrence ------------------------------------------------------------------------------


def _step(q_r, w_v, v, offs):
    return _max_argmax(_stencil(_shifted(v, offs), w_v, base=q_r))


def _run(q_r, w_v, v, n, offs, keep: bool):
    """n steps from v: (v_n, stacked inputs v, ..., v_{n-1} if keep)."""

    def body(v, _):
        return _step(q_r, w_v, v, offs)[0], (v if keep else None)

    return jax.lax.scan(body, v, None, length=n)


def _segments(n: int) -> tuple[int, int, int]:
    """(first, length, count): a first segment of ``first`` steps, then ``count`` of ``length``."""
    length = max(1, math.isqrt(n))
    count = n // length
    return n - count * length, length, count


def _backward(carry, q_r, w_v, vs, offs):
    """Backpropagate through the steps whose inputs are ``vs`` [n, H, W, B] (in order).

    carry = (g_v [H, W, B], g_qr [L, H, W, B], g_wv [T, L]) with g_v the cotangent of the last
    step's output. The argmax of step j is computed while handling step j + 1 and carried, so it
    is materialised once and not recomputed inside each consumer.
    """
    num_q = w_v.shape[1]
    idx_last = _max_argmax(_stencil_planes(_shifted(vs[-1], offs), w_v, base=q_r))[1]
    earlier = jnp.concatenate([jnp.zeros_like(vs[:1]), vs[:-1]])

    def body(carry, x):
        g_v, g_qr, g_wv, idx = carry
        v_prev, v_prev2 = x
        g_q = _one_hot_times(idx, g_v, num_q)
        g_wv = g_wv + _weight_grad(jnp.stack(_shifted(v_prev, offs)), g_q)
        g_v = _stencil_transpose(g_q, w_v, offs)
        idx = _step(q_r, w_v, v_prev2, offs)[1]
        return (g_v, g_qr + g_q, g_wv, idx), None

    out = jax.lax.scan(body, (*carry, idx_last), (vs, earlier), reverse=True)[0]
    return out[:3]


@functools.partial(jax.custom_vjp, nondiff_argnums=(3, 4, 5))
def _vi_planes(r, w_r, w_v, k, offs, remat):
    """K steps of VI on planes: r [H, W, B], w_r, w_v [T, L] -> (q [L, H, W, B], v [H, W, B])."""
    q_r = _stencil_planes(_shifted(r, offs), w_r)
    v = jnp.zeros_like(r)
    if k > 1:  # v_1 = max_a q_r: the first step's stencil of v_0 = 0 is skipped
        v = _run(q_r, w_v, _max_argmax(list(q_r))[0], k - 2, offs, keep=False)[0]
    q = _stencil_planes(_shifted(v, offs), w_v, base=q_r)
    return q, _max_argmax(q)[0]


def _vi_fwd(r, w_r, w_v, k, offs, remat):
    q_r = _stencil_planes(_shifted(r, offs), w_r)
    v0 = jnp.zeros_like(r)
    n = k - 1
    if not remat:
        v, saved = _run(q_r, w_v, v0, n, offs, keep=True)
    else:
        first, length, count = _segments(n)
        v = _run(q_r, w_v, v0, first, offs, keep=False)[0]

        def segment(v, _):
            return _run(q_r, w_v, v, length, offs, keep=False)[0], v

        v, saved = jax.lax.scan(segment, v, None, length=count)
    q = _stencil_planes(_shifted(v, offs), w_v, base=q_r)
    v_out, idx = _max_argmax(q)
    return (q, v_out), (r, w_r, w_v, q_r, v, idx, saved)


def _vi_bwd(k, offs, remat, res, cotangents):
    r, w_r, w_v, q_r, v_last, idx_last, saved = res
    g_q_out, g_v_out = cotangents
    num_q = w_v.shape[1]
    # The last step: Q_K is an output itself, and V_K = max_a Q_K.
    g_q = g_q_out + _one_hot_times(idx_last, g_v_out, num_q)
    g_wv = _weight_grad(jnp.stack(_shifted(v_last, offs)), g_q)
    carry = (_stencil_transpose(g_q, w_v, offs), g_q, g_wv)
    n = k - 1
    if n > 0 and not remat:
        carry = _backward(carry, q_r, w_v, saved, offs)
    elif n > 0:
        first, length, count = _segments(n)

        def segment(carry, v_start):
            vs = _run(q_r, w_v, v_start, length, offs, keep=True)[1]
            return _backward(carry, q_r, w_v, vs, offs), None

        carry = jax.lax.scan(segment, carry, saved, reverse=True)[0]
        if first:
            vs = _run(q_r, w_v, jnp.zeros_like(r), first, offs, keep=True)[1]
            carry = _backward(carry, q_r, w_v, vs, offs)
    _, g_qr, g_wv = carry
    g_wr = _weight_grad(jnp.stack(_shifted(r, offs)), g_qr)
    g_r = _stencil_transpose(g_qr, w_r, offs)
    return g_r, g_wr, g_wv


_vi_planes.defvjp(_vi_fwd, _vi_bwd)


# --- large kernels: FFT convolutions --------------------------------------------------------------


def _fft_length(n: int) -> int:
    """The smallest 2^a 3^b 5^c >= n (a fast FFT length)."""
    while True:
        m = n
        for p in (2, 3, 5):
            while m % p == 0:
                m //= p
        if m == 1:
            return n
        n += 1


def fft_value_iteration(
    reward: jax.Array,
    kernel_r: jax.Array,
    kernel_v: jax.Array,
    k: int,
    dilation: int = 1,
    remat: bool = False,
) -> tuple[jax.Array, jax.Array]:
    """The reference recurrence with each convolution done by FFTs (for kernels over 7x7).

    Zero padding stays exact: transforms of length >= H + (effective kernel) - 1 never wrap.
    Differentiated by autodiff (the FFT's transpose is an FFT).

    Args:
      reward: float32[B, H, W].
      kernel_r, kernel_v: float32[kh, kw, 1, l_q], the transition kernels applied to R and V.
      k: static, number of iterations (>= 1).
      dilation: static kernel dilation.
      remat: static; rematerialise each iteration in the backward pass (``jax.checkpoint``).

    Returns:
      ``(q float32[B, H, W, l_q], v float32[B, H, W])`` after K iterations, as
      :func:`value_iteration`.
    """
    b, h, w = reward.shape
    kh, kw, _, num_q = kernel_v.shape
    offs = offsets(kh, kw, dilation)
    n_h = _fft_length(h + dilation * (kh - 1))
    n_w = _fft_length(w + dilation * (kw - 1))
    rows = [(-dr) % n_h for dr, _ in offs]
    cols = [(-dc) % n_w for _, dc in offs]

    def spectrum(kernel):
        # out[p] = sum_t k[t] x[p + o_t] is a circular convolution with k[t] placed at -o_t.
        taps = kernel.reshape(kh * kw, num_q).T.astype(reward.dtype)
        image = jnp.zeros((num_q, n_h, n_w), reward.dtype).at[:, rows, cols].add(taps)
        return jnp.fft.rfft2(image)

    spec_r, spec_v = spectrum(kernel_r), spectrum(kernel_v)

    def conv(x, spec):  # [B, H, W] -> [B, L, H, W]
        y = jnp.fft.irfft2(jnp.fft.rfft2(x, s=(n_h, n_w))[:, None] * spec, s=(n_h, n_w))
        return y[:, :, :h, :w]

    q_r = conv(reward, spec_r)

    def body(v, _):
        return jnp.max(q_r + conv(v, spec_v), axis=1), None

    if remat:
        body = jax.checkpoint(body)
    v = jax.lax.scan(body, jnp.zeros_like(reward), None, length=k - 1)[0]
    q = jnp.moveaxis(q_r + conv(v, spec_v), 1, -1)
    return q, jnp.max(q, axis=-1)


# --- public entry points -------------------------------------------------------------------------


def value_iteration(
    reward: jax.Array,
    kernel_r: jax.Array,
    kernel_v: jax.Array,
    k: int,
    dilation: int = 1,
    remat: bool = False,
) -> tuple[jax.Array, jax.Array]:
    """K steps of the VI module; the contract of ``vin.value_iteration_reference``.

    Args:
      reward: float32[B, H, W].
      kernel_r, kernel_v: float32[kh, kw, 1, l_q], the transition kernels applied to R and V.
      k: static, number of iterations (>= 1).
      dilation: static kernel dilation.
      remat: static; keep only every ~sqrt(K)-th V for the backward pass.

    Returns:
      ``(q float32[B, H, W, l_q], v float32[B, H, W])`` after K iterations.
    """
    kh, kw, _, num_q = kernel_v.shape
    if kh * kw > MAX_STENCIL_TAPS:
        return fft_value_iteration(reward, kernel_r, kernel_v, k, dilation, remat)
    offs = offsets(kh, kw, dilation)
    w_r = kernel_r.reshape(kh * kw, num_q).astype(reward.dtype)
    w_v = kernel_v.reshape(kh * kw, num_q).astype(reward.dtype)
    q, v = _vi_planes(jnp.transpose(reward, (1, 2, 0)), w_r, w_v, k, offs, remat)
    return jnp.transpose(q, (3, 1, 2, 0)), jnp.transpose(v, (2, 0, 1))


def _inside(n: int, deltas, dtype) -> jax.Array:
    """[len(deltas), n]: 1 where 0 <= i + delta < n."""
    i = jnp.arange(n)[None] + jnp.asarray(deltas)[:, None]
    return ((i >= 0) & (i < n)).astype(dtype)


def reward_image(
    obs: jax.Array, h_kernel: jax.Array, h_bias: jax.Array, r_kernel: jax.Array
) -> jax.Array:
    """``conv(conv(obs, h_kernel) + h_bias, r_kernel)`` (both SAME, zero padded) -> [B, H, W].

    The two linear layers folded: with A[p, u] = sum_j r_kernel[p, j] h_kernel[u, :, j], the
    reward is ``sum_p shift_p(Y_p)`` with ``Y_p = sum_u A[p, u] . shift_u(obs)``: the shift by
    the reward tap p happens after Y is computed on the grid, so the hidden layer's zero padding
    is exact; the bias becomes ``sum_p (r_kernel[p] . h_bias) * [p + o_p on the grid]``.

    Args:
      obs: float32[B, H, W, C].
      h_kernel: [kh, kw, C, l_h]; h_bias: [l_h]; r_kernel: [rh, rw, l_h, 1].

    Returns:
      float32[B, H, W], the reward image R.
    """
    kh, kw, c, l_h = h_kernel.shape
    rh, rw = r_kernel.shape[:2]
    h_offs, r_offs = offsets(kh, kw), offsets(rh, rw)
    b, h, w, _ = obs.shape
    dtype = obs.dtype
    w_r = r_kernel.reshape(rh * rw, l_h).astype(dtype)
    fold = jnp.einsum("pj,ucj->puc", w_r, h_kernel.reshape(kh * kw, c, l_h), precision=_HI)
    # The shifted observations, sliced in obs's own layout, then one transpose to planes.
    taps = jnp.stack(_shifted(obs, h_offs, first=1))  # [U, B, H, W, C]
    taps = jnp.transpose(taps, (0, 4, 2, 3, 1)).reshape(kh * kw * c, -1)  # [(U, C), H W B]
    y = jnp.dot(fold.reshape(rh * rw, kh * kw * c), taps, precision=_HI).reshape(-1, h, w, b)
    # Tap (dr, dc) of the reward kernel sees the hidden bias only where (i + dr, j + dc) is on the
    # grid; that indicator is separable: rows[dr, i] * cols[dc, j].
    beta = jnp.dot(w_r, h_bias.astype(dtype), precision=_HI).reshape(rh, rw)
    rows = _inside(h, [dr for dr, _ in r_offs[::rw]], dtype)
    cols = _inside(w, [dc for _, dc in r_offs[:rw]], dtype)
    bias = jnp.dot(jnp.dot(rows.T, beta, precision=_HI), cols, precision=_HI)
    reward = _shift_sum(list(y), r_offs) + bias[..., None]
    return jnp.transpose(reward, (2, 0, 1))
