"""The Value Iteration Network (paper sections 2.3-2.4, 2.7).

    h = conv_{3x3, l_h}(obs) + b          (no nonlinearity, as in the paper)
    r = conv_{r_kernel, 1}(h)             the reward image R
    v_0 = 0
    q_k = conv(r, W_r) + conv(v_{k-1}, W_v)   k = 1..K, l_q channels (the Q image, one per abstract action)
    v_k = max_a q_k                        the value image V
    logits = head(q_K[agent cell])          attention: Q at the agent's cell

The K iterations share W_r, W_v and run in ``lax.scan``. The transition kernel size and dilation are
static config. ``head``: "direct" reads Q as the logits (needs l_q == num_actions), "linear" is the
original VIN's bias-free linear layer, "mlp" a one-hidden-layer MLP.

Functional API: ``params = init(key, config, obs_shape)``; ``out = apply(params, obs, position, config)``
is pure and can be jitted, vmapped and differentiated from other JAX code.

``VINConfig.impl``: "reference" computes the equations above literally (lax.conv, autodiff);
"auto" (the default) and "fast" compute the same function with :mod:`vin_jax.models.fast_vi` (h and r
folded, value iteration as stencils with a hand-written VJP, FFTs for large kernels), with the same
parameters.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp

from vin_jax.models import fast_vi
from vin_jax.models.common import check_inputs, check_params, conv_same, default_k

HEADS = ("direct", "linear", "mlp")
IMPLS = ("reference", "fast", "auto")


@dataclasses.dataclass(frozen=True)
class VINConfig:
    """Static configuration of a VIN.

    Attributes:
      k: number of value-iteration steps; None -> ``default_k`` of the input's grid size.
      l_h: channels of the first (hidden) conv layer (paper: 150).
      l_q: channels of the Q layer, the abstract actions A_bar (paper: 8, or more).
      num_actions: actions read out (8 primitive moves; 24 with grid options, 9 for four rooms).
      kernel_size: transition kernel size (3; 5, 20 for options).
      dilation: transition kernel dilation (2 for the dilated 3x3 variant).
      r_kernel: kernel size of the reward layer (paper: 3; the original VIN: 1).
      include_agent: True: 3-channel input (agent, goal, obstacles); False: 2 channels (goal,
        obstacles), where one forward pass gives the policy at every cell.
      head: "direct" | "linear" | "mlp"; None -> "direct" if l_q == num_actions else "linear".
      mlp_hidden: hidden width of the "mlp" head.
      impl: "fast": :mod:`vin_jax.models.fast_vi` (folded reward layers; stencil value iteration
        with a hand-written VJP up to 7x7 kernels, FFT convolutions above), for every kernel
        size and dilation; "reference": lax.conv and autodiff, as written; "auto" (default):
        the library's choice, which is "fast" for every config (see :attr:`resolved_impl`).
        All give the same values and gradients (up to float rounding; at exact ties of the max
        over Q channels the fast VJP gives the cotangent to the lowest channel, ``jnp.max``
        splits it) and the same parameters from ``init``.
      remat: keep fewer iterations' values for the backward pass and recompute the rest (less
        memory on large maps and K, a little more time).
    """

    k: int | None = None
    l_h: int = 150
    l_q: int = 8
    num_actions: int = 8
    kernel_size: int = 3
    dilation: int = 1
    r_kernel: int = 3
    include_agent: bool = True
    head: str | None = None
    mlp_hidden: int = 64
    impl: str = "auto"
    remat: bool = False

    def __post_init__(self):
        def positive(name):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ValueError(f"{name}: expected an int >= 1, got {v!r}")

        if self.k is not None:
            positive("k")
        for name in (
            "l_h",
            "l_q",
            "num_actions",
            "kernel_size",
            "dilation",
            "r_kernel",
            "mlp_hidden",
        ):
            positive(name)
        if self.head is not None and self.head not in HEADS:
            raise ValueError(f"head: expected one of {HEADS} or None, got {self.head!r}")
        if self.resolved_head == "direct" and self.l_q != self.num_actions:
            raise ValueError(
                f"head: 'direct' reads Q as the logits and needs l_q == num_actions, "
                f"got l_q={self.l_q}, num_actions={self.num_actions}"
            )
        if self.impl not in IMPLS:
            raise ValueError(f"impl: expected one of {IMPLS}, got {self.impl!r}")

    @property
    def resolved_head(self) -> str:
        if self.head is not None:
            return self.head
        return "direct" if self.l_q == self.num_actions else "linear"

    @property
    def resolved_impl(self) -> str:
        """What ``impl`` runs: "fast" or "reference" ("auto" is "fast")."""
        return "reference" if self.impl == "reference" else "fast"

    @property
    def in_channels(self) -> int:
        return 3 if self.include_agent else 2

    @property
    def effective_kernel(self) -> int:
        """The dilated transition kernel's size in cells: ``dilation * (kernel_size - 1) + 1``."""
        return self.dilation * (self.kernel_size - 1) + 1

    def resolved_k(self, height: int, width: int) -> int:
        """Value-iteration steps for an H x W grid: ``k``, or ``default_k`` where it is None.

        Args:
          height, width: ints, the grid's size in cells.

        Returns:
          int >= 1.
        """
        return self.k if self.k is not None else default_k(height, width)


class VINOutput(NamedTuple):
    """What a VIN computes for a batch of B observations of H x W grids.

    Attributes:
      logits: float32[B, num_actions], the policy logits at the agent's cell.
      policy_logits: float32[B, H, W, num_actions], the head applied at every cell (the policy at
        every cell when the input has no agent channel).
      q: float32[B, H, W, l_q], the final Q image.
      value: float32[B, H, W], the final value image V_K.
      reward: float32[B, H, W], the reward image R.
    """

    logits: jax.Array
    policy_logits: jax.Array
    q: jax.Array
    value: jax.Array
    reward: jax.Array


def value_iteration_reference(
    reward: jax.Array,
    kernel_r: jax.Array,
    kernel_v: jax.Array,
    k: int,
    dilation: int = 1,
    remat: bool = False,
) -> tuple[jax.Array, jax.Array]:
    """K steps of the VI module with plain convolutions (the reference formulation).

    Args:
      reward: float32[B, H, W].
      kernel_r, kernel_v: float32[kh, kw, 1, l_q], the transition kernels applied to R and V.
      k: static, number of iterations (>= 1).

    Returns:
      ``(q float32[B, H, W, l_q], v float32[B, H, W])`` after K iterations.
    """
    q_r = conv_same(reward[..., None], kernel_r, dilation)

    def body(v, _):
        q = q_r + conv_same(v[..., None], kernel_v, dilation)
        return jnp.max(q, axis=-1), None

    if remat:
        body = jax.checkpoint(body)
    v = jnp.zeros(reward.shape, reward.dtype)
    v, _ = jax.lax.scan(body, v, None, length=k - 1)
    q = q_r + conv_same(v[..., None], kernel_v, dilation)
    return q, jnp.max(q, axis=-1)


def _value_iteration(config: VINConfig, reward, kernel_r, kernel_v, k):
    if config.resolved_impl == "fast":
        return fast_vi.value_iteration(reward, kernel_r, kernel_v, k, config.dilation, config.remat)
    return value_iteration_reference(reward, kernel_r, kernel_v, k, config.dilation, config.remat)


class _ConvParams(nn.Module):
    """The parameters of an ``nn.Conv`` (same names, shapes, initialisers), without applying it."""

    features: int
    kernel_size: int
    use_bias: bool = True

    @nn.compact
    def __call__(self, in_features: int):
        shape = (self.kernel_size, self.kernel_size, in_features, self.features)
        kernel = self.param("kernel", nn.initializers.lecun_normal(), shape, jnp.float32)
        if not self.use_bias:
            return kernel, None
        return kernel, self.param(
            "bias", nn.initializers.zeros_init(), (self.features,), jnp.float32
        )


def _fold_reward(config: VINConfig) -> bool:
    # h and r are both linear (no nonlinearity between them): fold them (see fast_vi.reward_image).
    return config.resolved_impl == "fast"


class VINModule(nn.Module):
    """The Flax module behind :func:`init` and :func:`apply`."""

    config: VINConfig

    @nn.compact
    def __call__(self, obs: jax.Array, position: jax.Array) -> VINOutput:
        cfg = self.config
        _, h, w, c = obs.shape
        k = cfg.resolved_k(h, w)
        if _fold_reward(cfg):
            h_kernel, h_bias = _ConvParams(cfg.l_h, 3, name="h")(c)
            r_kernel, _ = _ConvParams(1, cfg.r_kernel, use_bias=False, name="r")(cfg.l_h)
            reward = fast_vi.reward_image(obs, h_kernel, h_bias, r_kernel)
        else:
            hidden = nn.Conv(cfg.l_h, (3, 3), padding="SAME", name="h")(obs)
            reward = nn.Conv(
                1, (cfg.r_kernel, cfg.r_kernel), padding="SAME", use_bias=False, name="r"
            )(hidden)[..., 0]
        shape = (cfg.kernel_size, cfg.kernel_size, 1, cfg.l_q)
        init = nn.initializers.normal(0.01)
        kernel_r = self.param("q_r", init, shape, jnp.float32)
        kernel_v = self.param("q_v", init, shape, jnp.float32)
        q, value = _value_iteration(cfg, reward, kernel_r, kernel_v, k)

        head = cfg.resolved_head
        if head == "direct":
            policy_logits = q
            logits = read_at(q, position)
        else:
            if head == "linear":
                dense = nn.Dense(cfg.num_actions, use_bias=False, name="head")

                def apply_head(x):
                    return dense(x)
            else:
                hidden_layer = nn.Dense(cfg.mlp_hidden, name="head_hidden")
                dense = nn.Dense(cfg.num_actions, name="head")

                def apply_head(x):
                    return dense(nn.relu(hidden_layer(x)))

            # The head acts cell by cell: at the agent's cell it needs only Q there (and the
            # all-cells policy_logits is dead code under jit when only logits are used).
            logits = apply_head(read_at(q, position))
            policy_logits = apply_head(q)
        return VINOutput(logits, policy_logits, q, value, reward)


def read_at(image: jax.Array, position: jax.Array) -> jax.Array:
    """Attention: ``image[b, position[b, 0], position[b, 1]]``, each row's image at its cell.

    Args:
      image: [B, H, W, C].
      position: int32[B, 2], (row, col) of each row's cell.

    Returns:
      [B, C], of ``image``'s dtype.
    """
    b = jnp.arange(image.shape[0])
    return image[b, position[:, 0], position[:, 1]]


def init(key: jax.Array, config: VINConfig, obs_shape: tuple[int, int, int]) -> dict:
    """Initialise parameters for observations of shape ``obs_shape`` = (H, W, C).

    Args:
      key: a JAX PRNG key.
      config: the :class:`VINConfig`.
      obs_shape: (H, W, C), the observation's shape without the batch axis (C =
        ``config.in_channels``).

    Returns:
      The parameter dict (``h``, ``r``, ``q_r``, ``q_v``, and ``head``/``head_hidden`` as the
      head needs); the same tree for every ``impl``.
    """
    h, w, c = obs_shape
    obs = jnp.zeros((1, h, w, c), jnp.float32)
    pos = jnp.zeros((1, 2), jnp.int32)
    check_inputs(config, obs, pos)
    return _init(key, config, tuple(obs_shape))


@functools.partial(jax.jit, static_argnums=(1, 2))
def _init(key: jax.Array, config: VINConfig, obs_shape: tuple[int, int, int]) -> dict:
    # Jitted: flax's init run op by op costs seconds of dispatch and tiny compiles.
    obs = jnp.zeros((1, *obs_shape), jnp.float32)
    pos = jnp.zeros((1, 2), jnp.int32)
    return VINModule(config).init(key, obs, pos)["params"]


def apply(params: dict, obs: jax.Array, position: jax.Array, config: VINConfig) -> VINOutput:
    """Run the VIN on a batch of observations.

    Args:
      params: the parameters of :func:`init` for this config.
      obs: float32[B, H, W, C], the observations (C = ``config.in_channels``).
      position: int32[B, 2], the agents' cells, where the attention reads Q.
      config: the :class:`VINConfig` the parameters were made for.

    Returns:
      A :class:`VINOutput`: ``logits`` float32[B, num_actions], ``policy_logits``
      float32[B, H, W, num_actions], ``q`` float32[B, H, W, l_q], ``value`` and ``reward``
      float32[B, H, W].
    """
    check_inputs(config, obs, position)
    check_params(params, config, obs.shape[1:], init)
    return VINModule(config).apply({"params": params}, obs, position)
