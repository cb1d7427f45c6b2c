"""What every planner shares: the model protocol's input check, SAME convolutions, the conv
initialiser, the paper's K rule, and the jit used for forward-only planning code.

The model protocol. Every model config (``VINConfig``, ``CNNConfig``, ``ReactiveCNNConfig``; their
union is :data:`vin_jax.models.ModelConfig`) is a frozen dataclass with the properties of
:class:`PlannerConfig`, and its module has ``init(key, config, obs_shape) -> params`` and
``apply(params, obs [B, H, W, C], position int32[B, 2], config) -> output`` with ``.logits``
float32[B, num_actions]. :mod:`vin_jax.models.registry` dispatches on the config's type.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Protocol

import jax
import jax.numpy as jnp
import numpy as np


class PlannerConfig(Protocol):
    """The properties every model config has (read by the input check, training and evaluation).

    Attributes:
      num_actions: logits read out per observation.
      include_agent: whether the observation has the agent channel (channels agent, goal,
        obstacles) or not (goal, obstacles: one forward pass gives the policy at every cell).
      in_channels: channels of the observation the model reads (3 with the agent channel, else 2).
      effective_kernel: the widest spatial extent (cells) a single convolution of the model
        covers; the map must be at least this large.
    """

    @property
    def num_actions(self) -> int: ...

    @property
    def include_agent(self) -> bool: ...

    @property
    def in_channels(self) -> int: ...

    @property
    def effective_kernel(self) -> int: ...


def default_k(height: int, width: int) -> int:
    """The paper's rule: one more than the floor of the grid's diagonal (20x20 -> 29).

    Args:
      height, width: ints, the grid's size in cells.

    Returns:
      int, ``floor(hypot(height, width)) + 1``.
    """
    return int(math.floor(math.hypot(height, width))) + 1


class AgentChannelInput:
    """The protocol's properties of a planner that knows the agent only from the observation's
    agent channel: 3 input channels (agent, goal, obstacles), 3x3 kernels."""

    @property
    def include_agent(self) -> bool:
        return True

    @property
    def in_channels(self) -> int:
        return 3

    @property
    def effective_kernel(self) -> int:
        return 3


def check_inputs(config: PlannerConfig, obs: jax.Array, position: jax.Array) -> None:
    """ValueError unless ``obs`` and ``position`` are inputs the model of ``config`` can read.

    Args:
      config: a model config (:class:`PlannerConfig`).
      obs: float[B, H, W, config.in_channels]; the map must be at least
        ``config.effective_kernel`` cells wide or high.
      position: int[B, 2], (row, col) on the map (checked when concrete; under jit a traced
        position is clamped to the map's edge by the attention read).
    """
    if not hasattr(obs, "shape") or len(obs.shape) != 4:
        raise ValueError(f"obs: expected shape [B, H, W, C], got {getattr(obs, 'shape', obs)}")
    if not jnp.issubdtype(obs.dtype, jnp.floating):
        raise ValueError(f"obs: expected a float dtype, got {obs.dtype}")
    b, h, w, c = obs.shape
    if c != config.in_channels:
        raise ValueError(
            f"obs: expected {config.in_channels} channels (include_agent={config.include_agent}), "
            f"got {c}"
        )
    if (
        not hasattr(position, "shape")
        or tuple(position.shape) != (b, 2)
        or not jnp.issubdtype(position.dtype, jnp.integer)
    ):
        got = f"{position.dtype}{tuple(position.shape)}" if hasattr(position, "shape") else position
        raise ValueError(f"position: expected int[{b}, 2] (row, col), got {got}")
    if not isinstance(position, jax.core.Tracer):
        rows = np.asarray(position)
        off = ~((rows[:, 0] >= 0) & (rows[:, 0] < h) & (rows[:, 1] >= 0) & (rows[:, 1] < w))
        if off.any():
            i = int(np.argmax(off))
            raise ValueError(
                f"position: row {i} is {tuple(rows[i].tolist())}, off the {h}x{w} map "
                "(under jit a traced position is not checked and is clamped to the map's edge)"
            )
    eff = config.effective_kernel
    if eff > max(h, w):
        raise ValueError(
            f"obs: the {h}x{w} map is smaller than the model's {eff}x{eff} kernel "
            "(config.effective_kernel)"
        )


@functools.lru_cache(maxsize=256)
def _expected_params(init: Callable, config, obs_shape: tuple[int, int, int]) -> dict:
    """``{keystr(path): shape}`` of ``init(key, config, obs_shape)``'s parameters (traced once
    by ``jax.eval_shape``, nothing computed)."""
    abstract = jax.eval_shape(lambda: init(jax.random.key(0), config, obs_shape))
    flat = jax.tree_util.tree_flatten_with_path(abstract)[0]
    return {jax.tree_util.keystr(p): tuple(leaf.shape) for p, leaf in flat}


def check_params(params, config, obs_shape: tuple[int, int, int], init: Callable) -> None:
    """ValueError unless ``params`` has the tree and leaf shapes that ``init`` gives.

    Checked against ``jax.eval_shape`` of ``init(key, config, obs_shape)``, at trace time under
    jit, naming the first leaf that differs: parameters of another config (e.g. another ``l_h``)
    fail here instead of deep inside Flax.

    Args:
      params: the parameter pytree to check.
      config: the model config (hashable; the cache key with ``obs_shape``).
      obs_shape: (H, W, C), the observation shape the parameters are for.
      init: the model module's ``init(key, config, obs_shape) -> params``.
    """
    try:
        flat = jax.tree_util.tree_flatten_with_path(params)[0]
        got = {jax.tree_util.keystr(p): tuple(np.shape(leaf)) for p, leaf in flat}
    except Exception as e:  # not a pytree of arrays
        raise ValueError(f"params: expected the parameter tree of {config}, got {e}") from None
    want = _expected_params(init, config, tuple(obs_shape))
    if got == want:
        return
    name = type(config).__name__
    missing, extra = sorted(want.keys() - got.keys()), sorted(got.keys() - want.keys())
    if missing or extra:
        raise ValueError(
            f"params: not the parameters of this {name} (missing {missing[:3]}, unexpected "
            f"{extra[:3]}); were they made for another model config? config: {config}"
        )
    leaf = next(k for k in want if got[k] != want[k])
    raise ValueError(
        f"params: {leaf} has shape {got[leaf]} but this {name} expects {want[leaf]}; the "
        f"parameters were made for another config (e.g. another l_h or kernel size). "
        f"config: {config}"
    )


def conv_same(x: jax.Array, kernel: jax.Array, dilation: int = 1) -> jax.Array:
    """SAME zero-padded NHWC cross-correlation with an HWIO kernel.

    A dilated kernel of effective size e is padded ``(e - 1) // 2`` before and ``e // 2`` after
    (off-grid cells contribute nothing).

    Args:
      x: float[B, H, W, I].
      kernel: float[kh, kw, I, O].
      dilation: int >= 1, the kernel's dilation in both spatial axes.

    Returns:
      float[B, H, W, O].
    """
    kh, kw = kernel.shape[:2]
    eh, ew = dilation * (kh - 1) + 1, dilation * (kw - 1) + 1
    padding = (((eh - 1) // 2, eh // 2), ((ew - 1) // 2, ew // 2))
    return jax.lax.conv_general_dilated(
        x,
        kernel,
        window_strides=(1, 1),
        padding=padding,
        rhs_dilation=(dilation, dilation),
        dimension_numbers=("NHWC", "HWIO", "NHWC"),
    )


def conv3x3(x: jax.Array, kernel: jax.Array) -> jax.Array:
    """:func:`conv_same` with a 3x3 kernel.

    Args:
      x: float[B, H, W, I].
      kernel: float[3, 3, I, O] (another size is a ValueError).

    Returns:
      float[B, H, W, O].
    """
    if tuple(kernel.shape[:2]) != (3, 3):
        raise ValueError(f"kernel: expected shape [3, 3, I, O], got {kernel.shape}")
    return conv_same(x, kernel)


def conv_init(key: jax.Array, shape: tuple[int, ...], dtype=jnp.float32) -> jax.Array:
    """Lecun normal for an HWIO kernel (fan in = H * W * I), as ``flax.linen.Conv`` draws it.

    Drawn as an [H * W * I, O] matrix and reshaped (the same distribution): XLA:CPU compiles
    rank-4 random draws much more slowly than rank-2 ones.

    Args:
      key: a JAX PRNG key.
      shape: the kernel's shape (H, W, I, O) (any rank: the last axis is the fan out).
      dtype: the kernel's dtype.

    Returns:
      ``dtype[*shape]``, the kernel.
    """
    fan_in = math.prod(shape[:-1])
    return jax.nn.initializers.lecun_normal()(key, (fan_in, shape[-1]), dtype).reshape(shape)


def plan_compiler_options() -> dict | None:
    """XLA options for jitting forward-only (planning) code.

    On the CPU backend, 512-bit vectors for LLVM's loop vectoriser (the batch-innermost stencil
    loops of :mod:`vin_jax.models.fast_vi` fill AVX-512 registers; where 512-bit vectors do not
    exist LLVM splits them). Reads the backend (initialising JAX's runtime): call it at run time,
    never at import time.

    Returns:
      ``{"xla_cpu_prefer_vector_width": 512}`` on the CPU backend; None on other backends.
    """
    return {"xla_cpu_prefer_vector_width": 512} if jax.default_backend() == "cpu" else None


class _LazyPlanJit:
    """``jax.jit(fn, compiler_options=plan_compiler_options(), **kwargs)``, built at its first
    use: the backend is read then, not when the decorated module is imported, so importing
    vin_jax never initialises JAX's runtime (``jax.distributed.initialize`` must come first).
    Calls and attributes (``lower``, ``trace``, ``eval_shape``, ...) go to the jitted function."""

    def __init__(self, fn: Callable, kwargs: dict):
        self._fn, self._kwargs, self._jitted = fn, kwargs, None
        functools.update_wrapper(self, fn)

    def _get(self) -> Callable:
        if self._jitted is None:
            self._jitted = jax.jit(
                self._fn, compiler_options=plan_compiler_options(), **self._kwargs
            )
        return self._jitted

    def __call__(self, *args, **kwargs):
        return self._get()(*args, **kwargs)

    def __getattr__(self, name: str):
        if name.startswith("__") or name in ("_fn", "_kwargs", "_jitted"):
            raise AttributeError(name)
        return getattr(self._get(), name)

    def __get__(self, obj, objtype=None):  # as a method: bind like a function
        return self if obj is None else functools.partial(self, obj)


def plan_jit(fn: Callable, **kwargs) -> Callable:
    """``jax.jit(fn, **kwargs)`` with :func:`plan_compiler_options`.

    For forward-only planning and evaluation functions (training steps use plain ``jax.jit``).
    The jit is built at the first call (so the backend is not read at import time).

    Args:
      fn: the function to jit.
      **kwargs: passed to ``jax.jit`` (``static_argnames``, ``donate_argnums``, ...).

    Returns:
      A callable that jits ``fn`` on its first use; its attributes (``lower``, ``trace``,
      ``eval_shape``, ...) are the jitted function's.
    """
    return _LazyPlanJit(fn, kwargs)
