"""The fast formulation (vin_jax.models.fast_vi) equals the reference one: values and gradients."""

import dataclasses
import functools

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vin_jax.models import fast_vi, vin
from vin_jax.models.common import conv_same

# Compile-bound (small maps, many programs): 96 s optimised, 52 s without most optimisations.
pytestmark = pytest.mark.usefixtures("fast_compiles")


def rel_err(a, b) -> float:
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-30))


def vi_inputs(seed, b, h, w, l_q, ks):
    rng = np.random.default_rng(seed)
    reward = rng.standard_normal((b, h, w)).astype(np.float32)
    kr = (0.5 * rng.standard_normal((ks, ks, 1, l_q))).astype(np.float32)
    kv = (0.5 * rng.standard_normal((ks, ks, 1, l_q)) / ks).astype(np.float32)
    return jnp.asarray(reward), jnp.asarray(kr), jnp.asarray(kv)


def vi_loss(fn, k, dilation, remat):
    """A loss that touches every output: q at all cells and channels, and v."""

    def loss(reward, kr, kv):
        q, v = fn(reward, kr, kv, k, dilation, remat)
        return jnp.sum(jnp.sin(q)) + jnp.sum(jnp.cos(v) * v)

    return loss


CASES = [
    # (batch, h, w, l_q, kernel, dilation, k, remat)
    (3, 7, 9, 10, 3, 1, 9, False),
    (3, 7, 9, 10, 3, 1, 9, True),
    (2, 9, 8, 6, 5, 1, 12, False),
    (2, 9, 9, 4, 3, 2, 11, True),
    (1, 6, 6, 8, 3, 1, 1, False),
    (2, 6, 5, 8, 3, 1, 2, True),
    (2, 21, 20, 9, 20, 1, 4, True),  # FFT convolutions (kernels over 7x7)
    (2, 13, 12, 4, 8, 2, 5, False),  # an even, dilated large kernel
]


@pytest.mark.parametrize("b,h,w,l_q,ks,dilation,k,remat", CASES)
def test_value_iteration_equals_reference(b, h, w, l_q, ks, dilation, k, remat):
    reward, kr, kv = vi_inputs(0, b, h, w, l_q, ks)
    fast = jax.jit(fast_vi.value_iteration, static_argnums=(3, 4, 5))
    ref = jax.jit(vin.value_iteration_reference, static_argnums=(3, 4, 5))
    q, v = fast(reward, kr, kv, k, dilation, remat)
    q_ref, v_ref = ref(reward, kr, kv, k, dilation, remat)
    assert q.shape == (b, h, w, l_q) and v.shape == (b, h, w)
    assert rel_err(q, q_ref) < 1e-5 and rel_err(v, v_ref) < 1e-5

    args = (k, dilation, remat)
    grads = jax.jit(jax.grad(vi_loss(fast_vi.value_iteration, *args), argnums=(0, 1, 2)))
    grads_ref = jax.jit(jax.grad(vi_loss(vin.value_iteration_reference, *args), argnums=(0, 1, 2)))
    for g, g_ref in zip(grads(reward, kr, kv), grads_ref(reward, kr, kv), strict=True):
        assert rel_err(g, g_ref) < 1e-5


def test_remat_equals_no_remat_and_saves_memory():
    reward, kr, kv = vi_inputs(1, 4, 24, 24, 10, 3)
    k = 40

    def compiled(remat):
        loss = vi_loss(fast_vi.value_iteration, k, 1, remat)
        return jax.jit(jax.grad(loss, argnums=(0, 1, 2))).lower(reward, kr, kv).compile()

    plain, rematted = compiled(False), compiled(True)
    for a, b in zip(plain(reward, kr, kv), rematted(reward, kr, kv), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-6 * np.abs(a).max())
    # The stored values: K planes without remat, ~2 sqrt(K) with it.
    mem_plain = plain.memory_analysis().temp_size_in_bytes
    mem_remat = rematted.memory_analysis().temp_size_in_bytes
    plane = reward.size * 4
    assert mem_plain > k * plane
    assert mem_remat < mem_plain - (k // 2) * plane


def test_gradient_routes_to_the_first_of_tied_channels():
    # Channels 0 and 1 are identical, so they tie everywhere: the fast path gives the whole
    # cotangent to channel 0 (jnp.max would split it); the sum over the tied pair is the same.
    reward, kr, kv = vi_inputs(2, 2, 5, 5, 3, 3)
    kr = kr.at[..., 1].set(kr[..., 0])
    kv = kv.at[..., 1].set(kv[..., 0])

    def loss(fn):
        return lambda kr, kv: fn(reward, kr, kv, 4)[1].sum()

    assert rel_err(jax.jit(loss(fast_vi.value_iteration))(kr, kv),
                   jax.jit(loss(vin.value_iteration_reference))(kr, kv)) < 1e-6  # fmt: skip
    g_kr, g_kv = jax.jit(jax.grad(loss(fast_vi.value_iteration), argnums=(0, 1)))(kr, kv)
    r_kr, r_kv = jax.jit(jax.grad(loss(vin.value_iteration_reference), argnums=(0, 1)))(kr, kv)
    assert float(jnp.abs(g_kr[..., 1]).max()) == 0.0 and float(jnp.abs(g_kv[..., 1]).max()) == 0.0
    assert float(jnp.abs(r_kr[..., 1]).max()) > 0.0
    for g, r in ((g_kr, r_kr), (g_kv, r_kv)):
        assert rel_err(g[..., 0] + g[..., 1], r[..., 0] + r[..., 1]) < 1e-5
        assert rel_err(g[..., 2], r[..., 2]) < 1e-5


@pytest.mark.parametrize("r_kernel", [1, 3])
def test_reward_fold_equals_two_convolutions(r_kernel):
    rng = np.random.default_rng(3)
    obs = jnp.asarray(rng.random((3, 6, 8, 3)) < 0.4, jnp.float32)
    h_kernel = jnp.asarray(rng.standard_normal((3, 3, 3, 16)), jnp.float32)
    h_bias = jnp.asarray(rng.standard_normal(16), jnp.float32)
    r_k = jnp.asarray(rng.standard_normal((r_kernel, r_kernel, 16, 1)), jnp.float32)

    def two_convs(hk, hb, rk):
        return conv_same(conv_same(obs, hk) + hb, rk)[..., 0]

    def folded(hk, hb, rk):
        return fast_vi.reward_image(obs, hk, hb, rk)

    expected = jax.jit(two_convs)(h_kernel, h_bias, r_k)
    assert rel_err(jax.jit(folded)(h_kernel, h_bias, r_k), expected) < 1e-5
    # The bias term is an image: the border cells see fewer hidden cells than the interior.
    if r_kernel > 1:
        bias_image = jax.jit(folded)(h_kernel * 0, h_bias, r_k)[0]
        assert float(jnp.ptp(bias_image)) > 0.1

    def loss(fn):
        return lambda *p: jnp.sum(jnp.sin(fn(*p)))

    grads = jax.jit(jax.grad(loss(folded), argnums=(0, 1, 2)))(h_kernel, h_bias, r_k)
    grads_ref = jax.jit(jax.grad(loss(two_convs), argnums=(0, 1, 2)))(h_kernel, h_bias, r_k)
    for g, g_ref in zip(grads, grads_ref, strict=True):
        assert rel_err(g, g_ref) < 1e-4


def test_auto_impl_is_fast_for_every_kernel():
    for kernel_size, dilation in ((3, 1), (5, 1), (3, 2), (20, 1)):
        for impl in ("auto", "fast"):
            cfg = vin.VINConfig(kernel_size=kernel_size, dilation=dilation, impl=impl)
            assert cfg.resolved_impl == "fast"
        assert dataclasses.replace(cfg, impl="reference").resolved_impl == "reference"


def test_offsets_match_the_reference_padding():
    # A one-hot kernel at tap t reads x[p + o_t], for odd, even and dilated kernels.
    x = jnp.arange(2 * 7 * 6, dtype=jnp.float32).reshape(2, 7, 6)
    for kh, dilation in ((3, 1), (4, 1), (3, 2)):
        for t, (dr, dc) in enumerate(fast_vi.offsets(kh, kh, dilation)):
            kernel = jnp.zeros((kh * kh, 1, 1)).at[t].set(1.0).reshape(kh, kh, 1, 1)
            out = conv_same(x[..., None], kernel, dilation)[..., 0]
            planes = jnp.transpose(x, (1, 2, 0))
            shifted = fast_vi._shifted(planes, [(dr, dc)])[0]
            np.testing.assert_array_equal(out, jnp.transpose(shifted, (2, 0, 1)))


# --- through the model ------------------------------------------------------------------------


def model_inputs(seed, b=4, size=7, channels=3):
    rng = np.random.default_rng(seed)
    obs = jnp.asarray(rng.random((b, size, size, channels)) < 0.3, jnp.float32)
    pos = jnp.asarray(rng.integers(0, size, (b, 2)), jnp.int32)
    labels = jnp.asarray(rng.integers(0, 8, b), jnp.int32)
    return obs, pos, labels


def random_params(config, obs_shape, seed, scale=0.3):
    """Random weights in vin.init's tree (NumPy RNG: compiling jax.random takes seconds)."""
    rng = np.random.default_rng(seed)
    shapes = jax.eval_shape(lambda: vin.init(jax.random.key(0), config, obs_shape))
    return jax.tree.map(
        lambda s: jnp.asarray(scale * rng.standard_normal(s.shape), jnp.float32), shapes
    )


def test_init_does_not_depend_on_impl():
    cfg = vin.VINConfig(k=2, l_h=4, l_q=10, r_kernel=3)
    params = [
        vin.init(jax.random.key(3), dataclasses.replace(cfg, impl=impl), (5, 5, 3))
        for impl in ("reference", "fast")
    ]
    assert jax.tree.structure(params[0]) == jax.tree.structure(params[1])
    assert jax.tree.all(jax.tree.map(jnp.array_equal, *params))


@functools.partial(jax.jit, static_argnums=4)
def outputs_and_grads(params, obs, pos, labels, cfg):
    def loss(p):
        out = vin.apply(p, obs, pos, cfg)
        ce = -jnp.take_along_axis(jax.nn.log_softmax(out.logits), labels[:, None], 1).mean()
        return ce + 0.01 * jnp.sum(jnp.tanh(out.policy_logits)) + 0.01 * jnp.sum(out.value), out

    return jax.grad(loss, has_aux=True)(params)


@pytest.mark.parametrize(
    "head,l_q,r_kernel,kernel_size,impls",
    [
        ("linear", 10, 3, 3, ("fast", "auto")),
        ("mlp", 12, 1, 3, ("fast",)),
        ("direct", 8, 3, 5, ("fast",)),
        ("linear", 9, 3, 20, ("auto",)),  # FFT value iteration
    ],
)
def test_model_fast_and_auto_equal_reference(head, l_q, r_kernel, kernel_size, impls):
    size = 20 if kernel_size == 20 else 7
    obs, pos, labels = model_inputs(4, size=size)
    ref_cfg = vin.VINConfig(
        k=6, l_h=20, l_q=l_q, head=head, r_kernel=r_kernel, kernel_size=kernel_size,
        mlp_hidden=7,
    )  # fmt: skip
    params = random_params(ref_cfg, obs.shape[1:], 5)
    grads_ref, out_ref = outputs_and_grads(params, obs, pos, labels, ref_cfg)
    for impl in impls:
        cfg = dataclasses.replace(ref_cfg, impl=impl)
        grads, out = outputs_and_grads(params, obs, pos, labels, cfg)
        for name, a, b in zip(out._fields, out, out_ref, strict=True):
            assert rel_err(a, b) < 1e-5, (impl, name)
        errs = jax.tree.map(rel_err, grads, grads_ref)
        assert max(jax.tree.leaves(errs)) < 1e-4, (impl, errs)


def test_fast_model_jit_once_vmap_and_grad():
    cfg = vin.VINConfig(k=5, l_h=8, l_q=10, impl="fast")
    obs, pos, labels = model_inputs(6, b=3)
    params = random_params(cfg, obs.shape[1:], 7, 0.1)

    def loss(p, obs, pos, labels):
        logits = vin.apply(p, obs, pos, cfg).logits
        return -jnp.take_along_axis(jax.nn.log_softmax(logits), labels[:, None], 1).mean()

    @jax.jit
    @chex.assert_max_traces(n=1)
    def grad(p, obs, pos, labels):
        return jax.grad(loss)(p, obs, pos, labels)

    g1 = grad(params, obs, pos, labels)
    obs2, pos2, labels2 = model_inputs(8, b=3)
    g2 = grad(params, obs2, pos2, labels2)
    assert not np.allclose(g1["q_v"], g2["q_v"])
    # Per-example gradients with vmap (custom_vjp under vmap), averaged, equal the batch gradient.
    per_example = jax.jit(
        jax.vmap(lambda o, p, y: jax.grad(loss)(params, o[None], p[None], y[None]))
    )(obs, pos, labels)
    for a, b in zip(jax.tree.leaves(g1), jax.tree.leaves(per_example), strict=True):
        np.testing.assert_allclose(a, b.mean(0), rtol=1e-4, atol=1e-6)


def test_vmap_over_parameter_sets_equals_reference():
    # Several VINs with stacked parameters (as the four-rooms sub-controllers), vmapped.
    ref_cfg = vin.VINConfig(k=5, l_h=6, l_q=8, include_agent=False)
    fast_cfg = dataclasses.replace(ref_cfg, impl="fast")
    obs, pos, labels = model_inputs(9, b=3, channels=2)
    stacked = jax.tree.map(
        lambda *x: jnp.stack(x), *[random_params(ref_cfg, obs.shape[1:], s) for s in (1, 2)]
    )

    def loss(params, cfg):
        logits = jax.vmap(lambda p: vin.apply(p, obs, pos, cfg).policy_logits)(params)
        return jnp.sum(jnp.tanh(logits))

    value, grads = jax.jit(jax.value_and_grad(loss), static_argnums=1)(stacked, fast_cfg)
    value_ref, grads_ref = jax.jit(jax.value_and_grad(loss), static_argnums=1)(stacked, ref_cfg)
    assert rel_err(value, value_ref) < 1e-5
    errs = jax.tree.map(rel_err, grads, grads_ref)
    assert max(jax.tree.leaves(errs)) < 1e-4, errs
