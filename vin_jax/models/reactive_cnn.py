"""The VIN paper's reactive CNN baseline (Tamar et al. 2016, its Table 1 "CNN" column).

Not the report's tied-weight recurrent CNN (:mod:`vin_jax.models.cnn`): a feed-forward network "inspired
by DQN" that outputs a distribution over the 8 moves. As the VIN paper and its original code
(``CNN.py``) describe it, for observations ``obs`` float32[B, H, W, 3] (agent, goal, obstacles;
the original stacks obstacle map, goal map and a one-hot state map, the same three images):

    x_1 = relu(conv_3x3(obs, 50));   x_1 = maxpool_2x2(x_1)
    x_2 = relu(conv_3x3(x_1, 50))
    x_3 = relu(conv_3x3(x_2, 100));  x_3 = maxpool_2x2(x_3)
    x_4 = relu(conv_3x3(x_3, 100))
    x_5 = relu(conv_3x3(x_4, 100))
    logits = dense(flatten(x_5), num_actions)

Our reading where the paper is silent: SAME zero-padded convolutions with biases and ReLUs, 2x2
stride-2 max pooling that keeps a ragged last row/column (ceil: 28 -> 14 -> 7, 16 -> 8 -> 4), a
dense output layer with a bias. The filters and the layers followed by pooling are configurable.

Functional API as the other planners: ``params = init(key, config, obs_shape)``; ``out =
apply(params, obs, position, config)`` is pure, jittable, vmappable and differentiable; the
agent is known only from the observation's agent channel (``position`` is only validated).
It runs on plain lax.conv (five layers, no recurrence: no fast formulation of its own).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp

from vin_jax.core import checks
from vin_jax.models.common import (
    AgentChannelInput,
    check_inputs,
    check_params,
    conv3x3,
    conv_init,
)


@dataclasses.dataclass(frozen=True)
class ReactiveCNNConfig(AgentChannelInput):
    """Static configuration of the reactive CNN.

    Attributes:
      filters: output channels of each 3x3 conv layer (the VIN paper: 50, 50, 100, 100, 100).
      pool_after: 0-based indices of the layers followed by 2x2 max pooling (paper: 1st, 3rd).
      num_actions: actions read out (8 primitive moves).
    """

    filters: tuple[int, ...] = (50, 50, 100, 100, 100)
    pool_after: tuple[int, ...] = (0, 2)
    num_actions: int = 8

    def __post_init__(self):
        for name in ("filters", "pool_after"):
            if not isinstance(getattr(self, name), (tuple, list)):
                raise ValueError(f"{name}: expected a tuple of ints, got {getattr(self, name)!r}")
            # JSON round trips (checkpoints' config.json) give lists.
            object.__setattr__(self, name, tuple(getattr(self, name)))
        if not self.filters or not all(checks.is_int(f) and f >= 1 for f in self.filters):
            raise ValueError(
                f"filters: expected a non-empty tuple of ints >= 1, got {self.filters}"
            )
        n = len(self.filters)
        if not all(checks.is_int(i) and 0 <= i < n for i in self.pool_after) or len(
            set(self.pool_after)
        ) != len(self.pool_after):
            raise ValueError(
                f"pool_after: expected distinct layer indices in [0, {n}), got {self.pool_after}"
            )
        if not checks.is_int(self.num_actions) or self.num_actions < 1:
            raise ValueError(f"num_actions: expected an int >= 1, got {self.num_actions!r}")

    def feature_shape(self, height: int, width: int) -> tuple[int, int, int]:
        """(h, w, c) of the last conv layer's output for H x W inputs (what the dense layer reads).

        Args:
          height, width: ints, the input grid's size in cells.

        Returns:
          ``(h, w, filters[-1])``: H and W halved (rounded up) at each pooled layer.
        """
        for i in range(len(self.filters)):
            if i in self.pool_after:
                height, width = -(-height // 2), -(-width // 2)
        return height, width, self.filters[-1]


class ReactiveCNNOutput(NamedTuple):
    """What the reactive CNN computes for a batch of B observations.

    Attributes:
      logits: float32[B, num_actions].
      features: float32[B, h, w, filters[-1]], the last conv layer's activations (h, w from
        :meth:`ReactiveCNNConfig.feature_shape`).
    """

    logits: jax.Array
    features: jax.Array


def max_pool_2x2(x: jax.Array) -> jax.Array:
    """2x2 stride-2 max pooling; an odd last row/column is pooled on its own.

    Args:
      x: float[B, H, W, C].

    Returns:
      float[B, ceil(H / 2), ceil(W / 2), C].
    """
    b, h, w, c = x.shape
    ph, pw = h % 2, w % 2
    if ph or pw:
        x = jnp.pad(x, ((0, 0), (0, ph), (0, pw), (0, 0)), constant_values=-jnp.inf)
    return x.reshape(b, (h + ph) // 2, 2, (w + pw) // 2, 2, c).max(axis=(2, 4))


class ReactiveCNNModule(nn.Module):
    """The Flax module behind :func:`init` and :func:`apply`."""

    config: ReactiveCNNConfig

    @nn.compact
    def __call__(self, obs: jax.Array) -> ReactiveCNNOutput:
        cfg = self.config
        x = obs
        for i, f in enumerate(cfg.filters):
            kernel = self.param(f"conv{i}_kernel", conv_init, (3, 3, x.shape[-1], f))
            bias = self.param(f"conv{i}_bias", nn.initializers.zeros_init(), (f,))
            x = jax.nn.relu(conv3x3(x, kernel) + bias)
            if i in cfg.pool_after:
                x = max_pool_2x2(x)
        logits = nn.Dense(cfg.num_actions, name="head")(x.reshape(x.shape[0], -1))
        return ReactiveCNNOutput(logits, x)


def init(key: jax.Array, config: ReactiveCNNConfig, obs_shape: tuple[int, int, int]) -> dict:
    """Initialise parameters for observations of shape ``obs_shape``.

    The dense layer's input size ties them to the grid size.

    Args:
      key: a JAX PRNG key.
      config: the :class:`ReactiveCNNConfig`.
      obs_shape: (H, W, C), the observation's shape without the batch axis (C = 3).

    Returns:
      The parameter dict (``conv{i}_kernel``, ``conv{i}_bias`` per layer, ``head``).
    """
    h, w, c = obs_shape
    obs = jnp.zeros((1, h, w, c), jnp.float32)
    check_inputs(config, obs, jnp.zeros((1, 2), jnp.int32))
    return _init(key, config, tuple(obs_shape))


@functools.partial(jax.jit, static_argnums=(1, 2))
def _init(key: jax.Array, config: ReactiveCNNConfig, obs_shape: tuple[int, int, int]) -> dict:
    # Jitted: flax's init run op by op costs seconds of dispatch and small compiles.
    obs = jnp.zeros((1, *obs_shape), jnp.float32)
    return ReactiveCNNModule(config).init(key, obs)["params"]


def apply(
    params: dict, obs: jax.Array, position: jax.Array, config: ReactiveCNNConfig
) -> ReactiveCNNOutput:
    """Run the reactive CNN on a batch of observations.

    Args:
      params: the parameters of :func:`init` for this config and grid size.
      obs: float32[B, H, W, 3], the observations (agent, goal, obstacles).
      position: int32[B, 2], the agents' cells; only validated (the agent channel says where).
      config: the :class:`ReactiveCNNConfig` the parameters were made for.

    Returns:
      A :class:`ReactiveCNNOutput`: ``logits`` float32[B, num_actions], ``features``
      float32[B, h, w, filters[-1]].
    """
    check_inputs(config, obs, position)
    _, h, w, _ = obs.shape
    expected = math.prod(config.feature_shape(h, w))
    got = params["head"]["kernel"].shape[0]
    if got != expected:
        raise ValueError(
            f"obs: the parameters were initialised for {got} dense-layer inputs, but a {h}x{w} "
            f"grid gives {expected}"
        )
    check_params(params, config, obs.shape[1:], init)
    return ReactiveCNNModule(config).apply({"params": params}, obs)
