"""Tests of the tied-weight recurrent CNN (vin_jax.models.cnn) and its fast path (vin_jax.models.cnn_fast).

Data and random parameters come from numpy (XLA:CPU compiles rank-4 jax.random draws slowly).
"""

import dataclasses

import chex
import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from vin_jax import models
from vin_jax.models import cnn, cnn_fast, vin
from vin_jax.models.cnn import CNNConfig

# Compile-bound (small maps, many programs): 64 s optimised, 38 s without most optimisations.
pytestmark = pytest.mark.usefixtures("fast_compiles")

H, W, C = 5, 6, 3
IMPLS = ["reference", "fast"]
SMALL = CNNConfig(k=3, channels=6, mlp_hidden=9)
PAPER = CNNConfig(k=4, mlp_hidden=16)


def _obs(seed, b=2, h=H, w=W):
    """Random 0/1 observations float32[b, h, w, 3]."""
    return jnp.asarray(np.random.default_rng(seed).random((b, h, w, C)) < 0.3, jnp.float32)


def _pos(b=2):
    return jnp.zeros((b, 2), jnp.int32)


def _randomise(seed, params, scale=0.3):
    """Non-zero biases and O(1) activations, so that every term of the model is exercised."""
    rng = np.random.default_rng(seed)
    return jax.tree.map(
        lambda x: jnp.asarray(scale * rng.standard_normal(x.shape), x.dtype), params
    )


@pytest.fixture(scope="module")
def small_params():
    """Random parameters in init's tree (init itself is tested on paper_params)."""
    return _randomise(2, jax.eval_shape(lambda: cnn.init(jax.random.key(0), SMALL, (H, W, C))))


@pytest.fixture(scope="module")
def paper_params():
    """Initialised (not randomised) parameters with the paper's 250 channels."""
    return cnn.init(jax.random.key(3), PAPER, (H, W, C))


def _np_conv3x3(x, kernel):
    """SAME zero-padded cross-correlation by explicit shifts: x [B,H,W,I], kernel [3,3,I,O]."""
    b, h, w, _ = x.shape
    xp = np.pad(x, ((0, 0), (1, 1), (1, 1), (0, 0)))
    out = np.zeros((b, h, w, kernel.shape[-1]), np.float64)
    for di in range(3):
        for dj in range(3):
            out += xp[:, di : di + h, dj : dj + w, :] @ kernel[di, dj]
    return out


def _np_forward(params, obs, k):
    """The model as the module docstring writes it, in float64 numpy."""
    p = jax.tree.map(lambda a: np.asarray(a, np.float64), params)
    obs = np.asarray(obs, np.float64)
    s = np.zeros(obs.shape[:3] + (1,))
    for _ in range(k):
        x = np.concatenate([obs, s], -1)
        hid = np.maximum(_np_conv3x3(x, p["conv1_kernel"]) + p["conv1_bias"], 0)
        s = _np_conv3x3(hid, p["conv2_kernel"]) + p["conv2_bias"]
    x = s.reshape(s.shape[0], -1)
    x = np.maximum(x @ p["head_hidden"]["kernel"] + p["head_hidden"]["bias"], 0)
    return x @ p["head"]["kernel"] + p["head"]["bias"], s[..., 0]


def _ce_loss(params, obs, labels, cfg):
    logits = cnn.apply(params, obs, _pos(obs.shape[0]), cfg).logits
    return optax.softmax_cross_entropy_with_integer_labels(logits, labels).mean()


# Shared by several tests, so that each (config, shape) compiles once per session.
_loss_and_grad = jax.jit(jax.value_and_grad(_ce_loss), static_argnames="cfg")


def _rel_err(a, b):
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-30))


def test_shapes_and_params(small_params):
    p = small_params
    assert p["conv1_kernel"].shape == (3, 3, C + 1, 6)
    assert p["conv1_bias"].shape == (6,)
    assert p["conv2_kernel"].shape == (3, 3, 6, 1)
    assert p["conv2_bias"].shape == (1,)
    assert p["head_hidden"]["kernel"].shape == (H * W, 9)
    assert p["head"]["kernel"].shape == (9, 8)
    out = cnn.apply(p, _obs(1, b=4), _pos(4), SMALL)
    assert out.logits.shape == (4, 8) and out.logits.dtype == jnp.float32
    assert out.state.shape == (4, H, W) and out.state.dtype == jnp.float32


def test_init_matches_nn_conv_scale(paper_params):
    """Kernels are lecun normal with fan in 3 * 3 * in_channels (as nn.Conv); biases zero."""
    p = paper_params
    np.testing.assert_allclose(np.std(p["conv1_kernel"]), np.sqrt(1 / 36), rtol=0.1)
    np.testing.assert_allclose(np.std(p["conv2_kernel"]), np.sqrt(1 / 2250), rtol=0.1)
    assert not np.any(p["conv1_bias"]) and not np.any(p["conv2_bias"])


def test_concat_obs_widens_mlp_input(small_params):
    cfg = CNNConfig(k=3, channels=6, mlp_hidden=9, concat_obs=True)
    shapes = jax.eval_shape(lambda: cnn.init(jax.random.key(0), cfg, (H, W, C)))
    assert shapes["head_hidden"]["kernel"].shape == (H * W * (1 + C), 9)
    params = dict(small_params, head_hidden=_randomise(4, shapes["head_hidden"]))
    obs = _obs(1)
    out = cnn.apply(params, obs, _pos(), cfg)
    p = jax.tree.map(lambda a: np.asarray(a, np.float64), params)
    _, s = _np_forward(small_params, obs, 3)
    x = np.concatenate([s.reshape(2, -1), np.asarray(obs).reshape(2, -1)], -1)
    x = np.maximum(x @ p["head_hidden"]["kernel"] + p["head_hidden"]["bias"], 0)
    np.testing.assert_allclose(out.logits, x @ p["head"]["kernel"] + p["head"]["bias"], rtol=1e-5)


@pytest.mark.parametrize("impl", IMPLS)
def test_matches_numpy(small_params, impl):
    cfg = CNNConfig(k=3, channels=6, mlp_hidden=9, impl=impl)
    obs = _obs(1, b=3)
    out = cnn.apply(small_params, obs, _pos(3), cfg)
    logits, state = _np_forward(small_params, obs, 3)
    assert np.abs(state).max() > 0.1  # a non-trivial comparison
    np.testing.assert_allclose(out.state, state, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(out.logits, logits, rtol=1e-5, atol=1e-5)


def test_default_k_is_the_vins(small_params):
    assert CNNConfig().resolved_k(20, 20) == vin.default_k(20, 20) == 29
    assert CNNConfig(k=7).resolved_k(20, 20) == 7
    cfg = CNNConfig(channels=6, mlp_hidden=9, impl="fast")  # k=None: default_k(5, 6) = 8
    obs = _obs(1)
    _, s_np = _np_forward(small_params, obs, vin.default_k(H, W))
    np.testing.assert_allclose(cnn.apply(small_params, obs, _pos(), cfg).state, s_np, rtol=1e-4)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"k": 0}, "k"),
        ({"k": 2.0}, "k"),
        ({"channels": 0}, "channels"),
        ({"num_actions": True}, "num_actions"),
        ({"mlp_hidden": -1}, "mlp_hidden"),
        ({"concat_obs": 1}, "concat_obs"),
        ({"remat": None}, "remat"),
        ({"impl": "cudnn"}, "impl"),
        ({"chunk": 0}, "chunk"),
    ],
)
def test_config_validation_names_the_field(kwargs, field):
    with pytest.raises(ValueError, match=f"^{field}:"):
        CNNConfig(**kwargs)


def test_the_cnn_always_reads_the_agent_channel():
    """include_agent / in_channels are properties of the protocol, not fields; configs saved
    when they were fields (always True) still load."""
    assert SMALL.include_agent is True and SMALL.in_channels == 3
    assert "include_agent" not in {f.name for f in dataclasses.fields(CNNConfig)}
    with pytest.raises(TypeError):
        CNNConfig(include_agent=True)
    old = dict(models.config_to_dict(SMALL), include_agent=True)
    assert models.config_from_dict(old) == SMALL
    with pytest.raises(ValueError, match="^include_agent:"):
        models.config_from_dict(dict(old, include_agent=False))


def test_apply_validation_names_the_argument(small_params):
    p, cfg = small_params, SMALL
    obs = _obs(1)
    with pytest.raises(ValueError, match="^obs:"):
        cnn.apply(p, obs[0], _pos(), cfg)
    with pytest.raises(ValueError, match="^obs:"):
        cnn.apply(p, obs[..., :2], _pos(), cfg)
    with pytest.raises(ValueError, match="^obs:"):
        cnn.apply(p, obs.astype(jnp.int32), _pos(), cfg)
    with pytest.raises(ValueError, match="^obs:.*grid"):
        cnn.apply(p, _obs(1, h=H + 1), _pos(), cfg)
    with pytest.raises(ValueError, match="^position:"):
        cnn.apply(p, obs, _pos(3), cfg)
    with pytest.raises(ValueError, match="^position:"):
        cnn.apply(p, obs, _pos().astype(jnp.float32), cfg)
    with pytest.raises(ValueError, match="^obs:"):
        cnn.init(jax.random.key(0), cfg, (H, W, 2))


def test_remat_same_values_and_grads(small_params):
    obs, labels = _obs(1), jnp.array([1, 6])
    cfgs = [dataclasses.replace(SMALL, remat=r) for r in (False, True)]
    (l0, g0), (l1, g1) = (_loss_and_grad(small_params, obs, labels, cfg=c) for c in cfgs)
    np.testing.assert_allclose(l0, l1, rtol=1e-6)
    chex.assert_trees_all_close(g0, g1, rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("impl", IMPLS)
def test_jit_compiles_once_and_batches(small_params, impl):
    # (chex refuses to wrap a function whose qualified name contains "vmap.")
    cfg = dataclasses.replace(SMALL, impl=impl)
    chex.clear_trace_counter()

    @jax.jit
    @chex.assert_max_traces(n=1)
    def f(p, obs, pos):
        return cnn.apply(p, obs, pos, cfg).logits

    obs = _obs(1, b=6)
    out = f(small_params, obs, _pos(6))
    f(small_params, _obs(2, b=6), _pos(6))  # new values, no retrace
    g = jax.jit(jax.vmap(lambda o, q: cnn.apply(small_params, o, q, cfg).logits))
    batched = g(obs.reshape(3, 2, H, W, C), _pos(6).reshape(3, 2, 2))
    np.testing.assert_allclose(batched.reshape(6, 8), out, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("impl", IMPLS)
def test_one_adam_step_lowers_the_loss(paper_params, impl):
    cfg = dataclasses.replace(PAPER, impl=impl)
    obs, labels = _obs(1, b=8), jnp.arange(8) % 8
    opt = optax.adam(1e-2)
    l0, grads = _loss_and_grad(paper_params, obs, labels, cfg=cfg)
    assert jnp.isfinite(l0)
    # The gradient reaches the tied conv weights through the recurrence.
    assert float(jnp.abs(grads["conv1_kernel"]).max()) > 0
    assert float(jnp.abs(grads["conv2_kernel"]).max()) > 0

    @jax.jit
    def update(p, g):
        updates, _ = opt.update(g, opt.init(p), p)
        return optax.apply_updates(p, updates)

    l1, _ = _loss_and_grad(update(paper_params, grads), obs, labels, cfg=cfg)
    assert float(l1) < float(l0)


@pytest.mark.parametrize("k, b, chunk", [(1, 1, 2), (5, 5, 2)])
def test_fast_recurrence_matches_reference(k, b, chunk):
    """Values and every gradient (obs included); K = 1 and K >= 3 (the backward's software
    pipeline reads padding entries for its last two steps); chunk > b, and batch padding."""
    rng = np.random.default_rng(k)
    ch = 6
    obs = _obs(k, b=b)
    args = (obs,) + tuple(
        jnp.asarray(sc * rng.standard_normal(shape), jnp.float32)
        for sc, shape in [(0.4, (3, 3, C + 1, ch)), (0.3, (ch,)), (0.4, (3, 3, ch, 1)), (0.3, (1,))]
    )
    cot = jnp.asarray(rng.standard_normal((b, H, W)), jnp.float32)

    @jax.jit
    def value_and_vjp(args):
        ref, ref_vjp = jax.vjp(lambda *a: cnn.recurrence_reference(*a, k), *args)
        fast, fast_vjp = jax.vjp(lambda *a: cnn_fast.recurrence(*a, k, chunk=chunk), *args)
        return ref, fast, ref_vjp(cot), fast_vjp(cot)

    ref, fast, g_ref, g_fast = value_and_vjp(args)
    assert float(jnp.abs(ref).max()) > 0.1  # a non-trivial comparison
    assert _rel_err(fast, ref) < 1e-5
    names = ("obs", "kernel1", "bias1", "kernel2", "bias2")
    for name, gr, gf in zip(names, g_ref, g_fast, strict=True):
        assert gf.shape == gr.shape, name
        assert _rel_err(gf, gr) < 1e-5, name


def test_fast_apply_matches_reference_with_paper_channels(paper_params):
    """The full model at 250 channels: loss and every parameter gradient, compared in float64.

    In float32 the comparison is not meaningful at initialised parameters: with 250 x 8 x 30
    hidden units per step, some pre-activation lies within float32 rounding of the ReLU's kink
    (here one at 3e-8), and the two formulations' different summation orders may put it on
    different sides; the gradient is discontinuous there (a 5e-3 jump in conv1_bias's). In
    float64 both formulations are exact to ~1e-15, so any real difference in the fast backward
    shows up far above the tolerance."""
    cfgs = [dataclasses.replace(PAPER, impl=impl) for impl in ("reference", "fast")]
    obs, labels = _obs(1, b=8), jnp.arange(8) % 8  # as in test_one_adam_step_lowers_the_loss
    (l32_ref, _), (l32_fast, _) = (_loss_and_grad(paper_params, obs, labels, cfg=c) for c in cfgs)
    assert abs(float(l32_ref) - float(l32_fast)) < 1e-5 * abs(float(l32_ref))
    with jax.enable_x64(True):
        params = jax.tree.map(lambda a: jnp.asarray(np.asarray(a), jnp.float64), paper_params)
        obs64 = jnp.asarray(np.asarray(obs), jnp.float64)
        (l_ref, g_ref), (l_fast, g_fast) = (
            jax.value_and_grad(_ce_loss)(params, obs64, labels, c) for c in cfgs
        )
        assert g_fast["conv1_bias"].dtype == jnp.float64
    assert abs(float(l_ref) - float(l_fast)) < 1e-12 * abs(float(l_ref))
    fast = dict(jax.tree_util.tree_leaves_with_path(g_fast))
    for path, gr in jax.tree_util.tree_leaves_with_path(g_ref):
        assert _rel_err(fast[path], gr) < 1e-10, path


def test_auto_impl_is_fast_on_cpu():
    expected = "fast" if jax.default_backend() == "cpu" else "reference"
    assert CNNConfig(impl="auto").resolved_impl == expected
    assert CNNConfig(impl="reference").resolved_impl == "reference"


def test_every_model_config_has_the_protocol_properties():
    """The registry's configs: the properties training and evaluation read, init/apply through
    the registry, (de)serialisation, and the shared input check."""
    from vin_jax.models.gated_prop import GatedPropConfig
    from vin_jax.models.mvprop import MVPropConfig
    from vin_jax.models.reactive_cnn import ReactiveCNNConfig

    configs = [
        vin.VINConfig(k=2, l_h=4, include_agent=False),
        CNNConfig(k=2, channels=4, mlp_hidden=5),
        ReactiveCNNConfig(filters=(4, 4), pool_after=(0,)),
        MVPropConfig(l_h=4),
        GatedPropConfig(l_h=4),
    ]
    assert {type(c).__name__ for c in configs} == set(models.MODELS)
    for i, c in enumerate(configs):
        assert isinstance(c.include_agent, bool)
        assert c.in_channels == (3 if c.include_agent else 2)
        assert c.effective_kernel == 3
        params = models.make(c).init(jax.random.key(i), (6, 6))
        obs = jnp.zeros((2, 6, 6, c.in_channels), jnp.float32)
        out = models.make(c).apply(params, obs, _pos(2))
        chex.assert_shape(out.logits, (2, c.num_actions))
        assert models.config_from_dict(models.config_to_dict(c)) == c
        assert models.is_vin(c) == isinstance(c, vin.VINConfig | MVPropConfig | GatedPropConfig)
        with pytest.raises(ValueError, match="^obs: the 2x2 map is smaller"):
            models.check_inputs(c, jnp.zeros((1, 2, 2, c.in_channels)), _pos(1))
        with pytest.raises(ValueError, match=f"^obs: expected {c.in_channels} channels"):
            models.check_inputs(c, jnp.zeros((1, 6, 6, 4)), _pos(1))
    with pytest.raises(ValueError, match="^config:"):
        models.make(object()).init(jax.random.key(0), (6, 6))
