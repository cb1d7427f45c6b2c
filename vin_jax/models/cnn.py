"""The tied-weight recurrent CNN baseline (paper section 2.7).

The paper: "a two-layer CNN (first layer with 3x3 kernels and 250 filters, second layer with a
single 3x3 kernel) with tied weights and the same K recurrence is used followed by a flattening
and MLP to the (8) primitive actions". Our reading, for observations ``obs`` float32[B, H, W, C]:

    s_0 = 0                                             float32[B, H, W, 1], the state image
    h_k = relu(conv_{3x3, 250}([obs, s_{k-1}]) + b1)    k = 1..K (obs is fed at every step)
    s_k = conv_{3x3, 1}(h_k) + b2
    logits = mlp(flatten(s_K))                          one hidden ReLU layer, then num_actions

The K steps share (W1, b1, W2, b2) and run in ``lax.scan``; convolutions are SAME-padded with
zeros, as in the VIN. K defaults to the VIN's ``default_k`` so both models get the same
recurrence. Feeding ``obs`` at every step (not only at k = 1) is what makes it "the same K
recurrence" as the VIN, whose reward image enters every iteration. The MLP reads only the
flattened final state image, as the paper says; ``concat_obs=True`` also feeds it the flattened
observation (an option, not the paper's baseline).

The CNN has no attention readout: it knows the agent only through the observation's agent
channel, so its input always has it (``CNNConfig.include_agent`` is True, 3 channels).
``position`` is accepted for API symmetry with :mod:`vin_jax.models.vin` and only validated.

Functional API: ``params = init(key, config, obs_shape)``; ``out = apply(params, obs, position,
config)`` is pure and can be jitted, vmapped and differentiated. ``impl="fast"`` computes the same
function with im2col matmuls and a hand-written backward (:mod:`vin_jax.models.cnn_fast`), written
for XLA:CPU, whose lax.conv gradients are slow (``python -m benchmarks.cnn_speed`` compares them).
"auto" picks it on the CPU backend and the lax.conv reference elsewhere.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp

from vin_jax.core import checks
from vin_jax.models import cnn_fast
from vin_jax.models.common import (
    AgentChannelInput,
    check_inputs,
    check_params,
    conv3x3,
    conv_init,
    default_k,
)

IMPLS = ("reference", "fast", "auto")


@dataclasses.dataclass(frozen=True)
class CNNConfig(AgentChannelInput):
    """Static configuration of the recurrent CNN.

    Attributes:
      k: number of recurrence steps; None -> ``default_k`` of the input's grid size.
      channels: filters of the first 3x3 conv layer (paper: 250).
      num_actions: actions read out (8 primitive moves).
      mlp_hidden: hidden width of the MLP head (the paper does not give it).
      concat_obs: also feed the flattened observation to the MLP (not in the paper).
      impl: "reference" (lax.conv, autodiff), "fast" (im2col matmuls, custom backward), "auto"
        (fast on the CPU backend, reference elsewhere).
      remat: rematerialise the scan body in the reference (the fast path always recomputes the
        hidden layer in its backward and stores only the state images).
      chunk: maps per chunk in the fast path (cache blocking; see :mod:`vin_jax.models.cnn_fast`).
    """

    k: int | None = None
    channels: int = 250
    num_actions: int = 8
    mlp_hidden: int = 1024
    concat_obs: bool = False
    impl: str = "reference"
    remat: bool = False
    chunk: int = 2

    def __post_init__(self):
        if self.k is not None and (not checks.is_int(self.k) or self.k < 1):
            raise ValueError(f"k: expected an int >= 1 or None, got {self.k!r}")
        for name in ("channels", "num_actions", "mlp_hidden", "chunk"):
            v = getattr(self, name)
            if not checks.is_int(v) or v < 1:
                raise ValueError(f"{name}: expected an int >= 1, got {v!r}")
        for name in ("concat_obs", "remat"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name}: expected a bool, got {getattr(self, name)!r}")
        if self.impl not in IMPLS:
            raise ValueError(f"impl: expected one of {IMPLS}, got {self.impl!r}")

    def resolved_k(self, height: int, width: int) -> int:
        """Recurrence steps for an H x W grid: ``k``, or ``default_k`` where it is None.

        Args:
          height, width: ints, the grid's size in cells.

        Returns:
          int >= 1.
        """
        return self.k if self.k is not None else default_k(height, width)

    @property
    def resolved_impl(self) -> str:
        if self.impl != "auto":
            return self.impl
        return "fast" if jax.default_backend() == "cpu" else "reference"


class CNNOutput(NamedTuple):
    """What the CNN computes for a batch of B observations of H x W grids.

    Attributes:
      logits: float32[B, num_actions].
      state: float32[B, H, W], the final state image s_K (what the MLP reads).
    """

    logits: jax.Array
    state: jax.Array


def recurrence_reference(
    obs: jax.Array,
    kernel1: jax.Array,
    bias1: jax.Array,
    kernel2: jax.Array,
    bias2: jax.Array,
    k: int,
    remat: bool = False,
) -> jax.Array:
    """K tied steps with plain lax.conv (the reference formulation).

    Args:
      obs: float32[B, H, W, C].
      kernel1: float32[3, 3, C + 1, L]; bias1: float32[L].
      kernel2: float32[3, 3, L, 1]; bias2: float32[1].
      k: static, number of steps (>= 1).

    Returns:
      float32[B, H, W], the state image s_K.
    """

    def body(s, _):
        x = jnp.concatenate([obs, s], axis=-1)
        h = jax.nn.relu(conv3x3(x, kernel1) + bias1)
        return conv3x3(h, kernel2) + bias2, None

    if remat:
        body = jax.checkpoint(body)
    s = jnp.zeros(obs.shape[:3] + (1,), obs.dtype)
    s, _ = jax.lax.scan(body, s, None, length=k)
    return s[..., 0]


def _recurrence(config: CNNConfig, obs, kernel1, bias1, kernel2, bias2, k):
    if config.resolved_impl == "fast":
        return cnn_fast.recurrence(obs, kernel1, bias1, kernel2, bias2, k, config.chunk)
    return recurrence_reference(obs, kernel1, bias1, kernel2, bias2, k, config.remat)


class CNNModule(nn.Module):
    """The Flax module behind :func:`init` and :func:`apply`."""

    config: CNNConfig

    @nn.compact
    def __call__(self, obs: jax.Array) -> CNNOutput:
        cfg = self.config
        b, h, w, c = obs.shape
        # nn.Conv's initialisers (lecun normal kernels, zero biases), see conv_init.
        kinit, binit = conv_init, nn.initializers.zeros_init()
        kernel1 = self.param("conv1_kernel", kinit, (3, 3, c + 1, cfg.channels))
        bias1 = self.param("conv1_bias", binit, (cfg.channels,))
        kernel2 = self.param("conv2_kernel", kinit, (3, 3, cfg.channels, 1))
        bias2 = self.param("conv2_bias", binit, (1,))
        state = _recurrence(cfg, obs, kernel1, bias1, kernel2, bias2, cfg.resolved_k(h, w))

        x = state.reshape(b, h * w)
        if cfg.concat_obs:
            x = jnp.concatenate([x, obs.reshape(b, h * w * c)], axis=-1)
        x = nn.relu(nn.Dense(cfg.mlp_hidden, name="head_hidden")(x))
        logits = nn.Dense(cfg.num_actions, name="head")(x)
        return CNNOutput(logits, state)


def init(key: jax.Array, config: CNNConfig, obs_shape: tuple[int, int, int]) -> dict:
    """Initialise parameters for observations of shape ``obs_shape`` = (H, W, C).

    The MLP's input size is H * W (the flattened state image), so the parameters are tied to the
    grid size.

    Args:
      key: a JAX PRNG key.
      config: the :class:`CNNConfig`.
      obs_shape: (H, W, C), the observation's shape without the batch axis (C = 3).

    Returns:
      The parameter dict (``conv1_*``, ``conv2_*``, ``head_hidden``, ``head``).
    """
    h, w, c = obs_shape
    obs = jnp.zeros((1, h, w, c), jnp.float32)
    check_inputs(config, obs, jnp.zeros((1, 2), jnp.int32))
    return CNNModule(config).init(key, obs)["params"]


def apply(params: dict, obs: jax.Array, position: jax.Array, config: CNNConfig) -> CNNOutput:
    """Run the CNN on a batch of observations.

    Args:
      params: the parameters of :func:`init` for this config and grid size.
      obs: float32[B, H, W, C], the observations (channels agent, goal, obstacles).
      position: int32[B, 2], the agents' cells; only validated (the CNN reads the agent channel).
      config: the :class:`CNNConfig` the parameters were made for.

    Returns:
      A :class:`CNNOutput`: ``logits`` float32[B, num_actions], ``state`` float32[B, H, W].
    """
    check_inputs(config, obs, position)
    _, h, w, c = obs.shape
    expected = h * w * (1 + c * config.concat_obs)
    got = params["head_hidden"]["kernel"].shape[0]
    if got != expected:
        raise ValueError(
            f"obs: the parameters were initialised for a grid of {got} MLP inputs, but a "
            f"{h}x{w} grid gives {expected}"
        )
    check_params(params, config, obs.shape[1:], init)
    return CNNModule(config).apply({"params": params}, obs)
