"""What every planner shares: the model protocol's input check, SAME convolutions, the conv
initialiser, the paper's K rule, and the jit used for forward-only planning code.

The model protocol. Every model config (``VINConfig``, ``CNNConfig``, ``ReactiveCNNConfig``; their
union is :data:`vin_jax.models.ModelConfig`) is a frozen dataclass with the properties of
:class:`PlannerConfig`, and its module has ``init(key, config, obs_shape) -> params`` and
``apply(params, obs [B, H, W, C], position int32[B, 2], config) -> output`` with ``.logits``
float32[B, num_actions]. :mod:`vin_jax.models.registry` dispatches on the config's type.
"""

from __future__ import annotations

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
    """The paper's rule: one more than the floor of the grid's diagonal (20x20 -> 29)."""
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
    """ValueError unless ``obs`` is float[B, H, W, config.in_channels], ``position`` int[B, 2]
    on the map (checked when concrete; under jit a traced position is clamped to the map's edge
    by the attention read) and the map is at least ``config.effective_kernel`` cells wide or
    high."""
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


def conv_same(x: jax.Array, kernel: jax.Array, dilation: int = 1) -> jax.Array:
    """SAME zero-padded NHWC cross-correlation with an HWIO kernel: x [B, H, W, I] -> [B, H, W, O].

    A dilated kernel of effective size e is padded ``(e - 1) // 2`` before and ``e // 2`` after
    (off-grid cells contribute nothing)."""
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
    """:func:`conv_same` with a 3x3 kernel [3, 3, I, O]: x [B, H, W, I] -> [B, H, W, O]."""
    if tuple(kernel.shape[:2]) != (3, 3):
        raise ValueError(f"kernel: expected shape [3, 3, I, O], got {kernel.shape}")
    return conv_same(x, kernel)


def conv_init(key: jax.Array, shape: tuple[int, ...], dtype=jnp.float32) -> jax.Array:
    """Lecun normal for an HWIO kernel (fan in = H * W * I), as ``flax.linen.Conv`` draws it.

    Drawn as an [H * W * I, O] matrix and reshaped (the same distribution): XLA:CPU compiles
    rank-4 random draws much more slowly than rank-2 ones."""
    fan_in = math.prod(shape[:-1])
    return jax.nn.initializers.lecun_normal()(key, (fan_in, shape[-1]), dtype).reshape(shape)


def plan_compiler_options() -> dict | None:
    """XLA options for jitting forward-only (planning) code: on the CPU backend, 512-bit vectors
    for LLVM's loop vectoriser (the batch-innermost stencil loops of
    :mod:`vin_jax.models.fast_vi` fill AVX-512 registers; where 512-bit vectors do not exist LLVM
    splits them); None on other backends."""
    return {"xla_cpu_prefer_vector_width": 512} if jax.default_backend() == "cpu" else None


def plan_jit(fn: Callable, **kwargs) -> Callable:
    """``jax.jit(fn, **kwargs)`` with :func:`plan_compiler_options`, for forward-only planning
    and evaluation functions (training steps use plain ``jax.jit``)."""
    return jax.jit(fn, compiler_options=plan_compiler_options(), **kwargs)
