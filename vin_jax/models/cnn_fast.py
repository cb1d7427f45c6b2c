"""A fast XLA:CPU formulation of the CNN recurrence of :mod:`vin_jax.models.cnn`, with its own backward.

The same function as ``cnn.recurrence_reference`` (tested equal, values and gradients), written
so that XLA:CPU runs it well:

1. The first conv is linear in its input, so ``conv([obs, s]) = conv(obs, W_obs) + conv(s, W_s)``
   and the obs term ``A = conv(obs, W_obs) + b1`` is computed once per map, not K times. A step is
   then a per-cell MLP 9 -> L -> 9 between two 3x3 stencils of the 1-channel state image:
       T = im2col(s)              [9, N]   the 9 shifted copies of s (N = cells in the chunk)
       z = A + U^T T              [L, N]   U = W_s as [9, L]: 9 broadcast multiply-adds, which
                                           XLA fuses with the add of A and the relu
       g = V^T relu(z)            [9, N]   V^T = the second conv's taps as [9, L]: a GEMM
       s' = col2im(g) + b2                 s'[p] = sum_d g[d, p + offset_d]
   Activations are channels-first ([L, N], cells minor), which XLA vectorises best.
2. The backward (``jax.custom_vjp``) stores only the K state images (K * B * H * W floats) and
   recomputes z one step at a time while walking back. Per step: two [L, N] loops (relu(z), and
   da = [z > 0] * (V dg) with 9 broadcast multiply-adds), the running sum of da, and three skinny
   GEMMs (dV += relu(z) dg^T, dU += da T^T, dT = U da). The obs kernel's gradient comes once per
   chunk from the sum of da over the steps. The loops are software-pipelined so that every input
   of an [L, N] loop is read from memory (a loop carry): XLA otherwise fuses cheap producers into
   the [L, N] loops, recomputing them per element.
3. The batch is processed in chunks of ``chunk`` maps (a ``lax.scan`` over chunks, forward and
   backward), so that a step's [L, N] arrays stay in cache instead of streaming from memory.

FLOPs executed per cell and step (L = 250): forward 2 * 9 * L * 2 = 9000; backward 22500
(the recompute of z and four products of 2 * 9 * L each); 31500 in all, against 67500 for
training the literal formulation (forward ``2 * 9 * (C + 1) * L + 2 * 9 * L = 22500``, times 3).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

DEFAULT_CHUNK = 2


def _taps(s: jax.Array) -> jax.Array:
    """im2col of 1-channel images by slicing: s [..., n, H, W] -> [..., 9, n * H * W].

    Row d holds s shifted by offset d (row-major over (di, dj) in {-1, 0, 1}^2, the order of an
    HWIO kernel reshaped to [9, ...]); off-grid cells read zero. XLA fuses these slices into their
    consumers, which is slow in an [L, N] loop, so the result is only fed to such loops through
    a loop carry (materialised).
    """
    *lead, n, h, w = s.shape
    sp = jnp.pad(s, [(0, 0)] * (len(lead) + 1) + [(1, 1), (1, 1)])
    t = jnp.stack([sp[..., i : i + h, j : j + w] for i in range(3) for j in range(3)], axis=-4)
    return t.reshape(*lead, 9, n * h * w)


def _col2im(g: jax.Array, shape: tuple[int, int, int]) -> jax.Array:
    """``s[p] = sum_d g[d, p + offset_d]`` (zero off-grid): g [9, N] -> s [n, H, W].

    The second conv once ``g = V^T h`` holds each tap's contribution. Since offset 8 - d is
    minus offset d, its transpose is ``_taps(ds)[::-1]`` and ``_col2im(dt[::-1])`` is the
    transpose of :func:`_taps`.
    """
    n, h, w = shape
    gp = jnp.pad(g.reshape(9, n, h, w), ((0, 0), (0, 0), (1, 1), (1, 1)))
    return sum(gp[3 * i + j, :, i : i + h, j : j + w] for i in range(3) for j in range(3))


def _rows_dot(m: jax.Array, x: jax.Array) -> jax.Array:
    """``m.T @ x`` for m [9, L], x [9, N] -> [L, N] as 9 broadcast multiply-adds (fusible)."""
    out = m[0][:, None] * x[0][None, :]
    for d in range(1, m.shape[0]):
        out = out + m[d][:, None] * x[d][None, :]
    return out


def _obs_taps(obs: jax.Array) -> jax.Array:
    """im2col of the observation: [n, H, W, C] -> [9 * C, N], rows ordered (di, dj, c)."""
    n, h, w, c = obs.shape
    op = jnp.pad(obs, ((0, 0), (1, 1), (1, 1), (0, 0)))
    cols = [op[:, i : i + h, j : j + w, :] for i in range(3) for j in range(3)]
    return jnp.concatenate(cols, axis=-1).reshape(n * h * w, 9 * c).T


def _split(kernel1, kernel2, c):
    """HWIO kernels -> (W_obs [9C, L], U [9, L], V^T [9, L])."""
    w_obs = kernel1[:, :, :c, :].reshape(9 * c, -1)
    u = kernel1[:, :, c, :].reshape(9, -1)
    vt = kernel2[..., 0].reshape(9, -1)
    return w_obs, u, vt


def _chunked(x: jax.Array, chunk: int) -> jax.Array:
    """[B, ...] -> [B / chunk, chunk, ...], zero-padding B to a multiple of chunk."""
    pad = (-x.shape[0]) % chunk
    if pad:
        x = jnp.concatenate([x, jnp.zeros((pad,) + x.shape[1:], x.dtype)])
    return x.reshape((-1, chunk) + x.shape[1:])


def _unchunked(x: jax.Array, b: int) -> jax.Array:
    return x.reshape((-1,) + x.shape[2:])[:b]


def _forward(obs, kernel1, bias1, kernel2, bias2, k, chunk, keep_states):
    """Returns s_K [B, H, W] and, if ``keep_states``, s_0..s_{K-1} as [B, K, H, W]."""
    b, h, w, c = obs.shape
    w_obs, u, vt = _split(kernel1, kernel2, c)

    def one_chunk(_, obs_c):
        a = jnp.dot(w_obs.T, _obs_taps(obs_c)) + bias1[:, None]  # [L, N]

        def step(carry, _):
            s, taps = carry  # taps = _taps(s), made by the previous iteration
            hid = jax.nn.relu(a + _rows_dot(u, taps))
            s_new = _col2im(jnp.dot(vt, hid), s.shape) + bias2[0]
            return (s_new, _taps(s_new)), (s if keep_states else None)

        s0 = jnp.zeros(obs_c.shape[:3], obs.dtype)
        (s, _), states = jax.lax.scan(step, (s0, _taps(s0)), None, length=k)
        return None, (s, jnp.moveaxis(states, 0, 1) if keep_states else None)

    _, (s, states) = jax.lax.scan(one_chunk, None, _chunked(obs, chunk))
    return _unchunked(s, b), (_unchunked(states, b) if keep_states else None)


@functools.partial(jax.custom_vjp, nondiff_argnums=(5, 6))
def _recurrence(obs, kernel1, bias1, kernel2, bias2, k, chunk):
    return _forward(obs, kernel1, bias1, kernel2, bias2, k, chunk, keep_states=False)[0]


def _recurrence_fwd(obs, kernel1, bias1, kernel2, bias2, k, chunk):
    s, states = _forward(obs, kernel1, bias1, kernel2, bias2, k, chunk, keep_states=True)
    return s, (obs, kernel1, bias1, kernel2, states)


def _recurrence_bwd(k, chunk, res, ds_final):
    obs, kernel1, bias1, kernel2, states = res
    b, h, w, c = obs.shape
    w_obs, u, vt = _split(kernel1, kernel2, c)
    l = u.shape[-1]
    zeros = functools.partial(jnp.zeros, dtype=obs.dtype)

    def one_chunk(grads, xs):
        obs_c, states_c, ds_c = xs
        shape = obs_c.shape[:3]
        obs_taps = _obs_taps(obs_c)
        a = jnp.dot(w_obs.T, obs_taps) + bias1[:, None]

        def hidden(taps, after=0.0):
            return jax.nn.relu((a + after) + _rows_dot(u, taps))

        def step(carry, taps_prev3):
            # Iteration k (K..1) needs hid_k = relu(z_k), taps_{k-1} = im2col(s_{k-1}) and
            # dg_k = im2col(ds_k)[::-1] (the transpose of _col2im). All come in the carry with
            # taps_{k-2}; the iteration makes hid_{k-1} and dg_{k-1} for the next one.
            dg, taps, taps_prev2, hid, da_sum, dut, dv, db2 = carry
            da = jnp.where(hid > 0, _rows_dot(vt, dg), 0.0)
            ds_prev = _col2im(jnp.dot(u, da)[::-1], shape)  # the transpose of _taps
            dut = dut + jnp.dot(da, taps.T)
            dv = dv + jnp.dot(hid, dg.T)
            db2 = db2 + jnp.sum(dg[4])  # the centre tap is ds itself
            # The zero term orders the next hidden after the last reads of this one, so that XLA
            # reuses its buffer instead of copying both into the carry (one add per element).
            hid = hidden(taps_prev2, after=0.0 * (dv[0, 0] + ds_prev[0, 0, 0]))
            dg = _taps(ds_prev)[::-1]
            return (dg, taps_prev2, taps_prev3, hid, da_sum + da, dut, dv, db2), None

        # taps_j = im2col(s_j) sits at index j + 2, after two zero entries read only when k < 3.
        taps_all = _taps(jnp.moveaxis(states_c, 1, 0))  # [K, 9, N]
        taps_all = jnp.concatenate([jnp.zeros_like(taps_all[:2]), taps_all])
        init = (_taps(ds_c)[::-1], taps_all[k + 1], taps_all[k], hidden(taps_all[k + 1]))
        init += (zeros(a.shape), zeros((l, 9)), zeros((l, 9)), zeros(()))
        (_, _, _, _, da_sum, dut, dv, db2), _ = jax.lax.scan(step, init, taps_all[:k], reverse=True)
        dw_obs_t = jnp.dot(da_sum, obs_taps.T)  # [L, 9C]
        dt = jnp.dot(w_obs, da_sum).reshape(9, c, -1)  # [9, C, N]
        dobs = jnp.stack([_col2im(dt[::-1, j], shape) for j in range(c)], axis=-1)
        g_w_obs, g_u, g_vt, g_b1, g_b2 = grads
        grads = (g_w_obs + dw_obs_t.T, g_u + dut.T, g_vt + dv.T, g_b1 + da_sum.sum(1), g_b2 + db2)
        return grads, dobs

    grads0 = (zeros(w_obs.shape), zeros(u.shape), zeros(vt.shape), zeros(bias1.shape), zeros(()))
    xs = tuple(_chunked(x, chunk) for x in (obs, states, ds_final))
    (dw_obs, du, dvt, db1, db2), dobs = jax.lax.scan(one_chunk, grads0, xs)
    dkernel1 = jnp.concatenate([dw_obs.reshape(3, 3, c, l), du.reshape(3, 3, 1, l)], axis=2)
    dkernel2 = dvt.reshape(3, 3, l, 1)
    return _unchunked(dobs, b), dkernel1, db1, dkernel2, db2.reshape(1)


_recurrence.defvjp(_recurrence_fwd, _recurrence_bwd)


def recurrence(
    obs: jax.Array,
    kernel1: jax.Array,
    bias1: jax.Array,
    kernel2: jax.Array,
    bias2: jax.Array,
    k: int,
    chunk: int = DEFAULT_CHUNK,
) -> jax.Array:
    """K tied steps, the same function as ``cnn.recurrence_reference`` (see the module docstring).

    Args:
      obs: float32[B, H, W, C].
      kernel1: float32[3, 3, C + 1, L]; bias1: float32[L].
      kernel2: float32[3, 3, L, 1]; bias2: float32[1].
      k: static, number of steps (>= 1).
      chunk: static, maps per chunk (the batch is zero-padded to a multiple of it).

    Returns:
      float32[B, H, W], the state image s_K.
    """
    return _recurrence(obs, kernel1, bias1, kernel2, bias2, k, max(1, min(chunk, obs.shape[0])))
