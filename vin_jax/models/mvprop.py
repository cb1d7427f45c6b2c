"""A max-propagation planner in the spirit of MVProp (Nardelli et al., ICLR 2019), in log space.

MVProp propagates a value ``v`` from the goal with a learned per-cell propagation gate
``p in (0, 1]``: ``v(s) <- max(v(s), p(s) * max_{s' ~ s} v(s'))``. Written for ``u = log v`` with
a learned cost ``c = -log p > 0`` this is value iteration on a learned cost image,

    u_0 = 0 at the goal, -BIG elsewhere
    u_{t+1}(s) = max(u_0(s), -c(s) + max_{a in 8 moves} u_t(s + a))

run **to its fixed point** (``u(s)`` is minus the cheapest path cost from ``s`` to the goal), not
for a fixed K: the planner has no horizon, on any map size. The policy reads the values of the
8 neighbours, ``logits_a(s) = beta * u(s + a)``: a constant cost per free cell gives margins
that do not shrink with the distance (a VIN's geometric value decay does).

What is learned: the cost image ``c`` (a 3x3 conv with ``l_h`` channels and ReLU, then a 1x1
conv and softplus, read from the goal and obstacle channels) and the temperature ``beta``.
Nothing forbids stepping on an obstacle but its learned cost. The gradient through the fixed
point is exact (a custom VJP): ``u(s)`` is minus the sum of ``c`` along the greedy chain from
``s`` to the goal, so the cost cotangent of a cell is minus the summed cotangents of every cell
whose chain passes through it, accumulated down the chain tree by a second fixed-point loop.

Moves follow the grid world's corner-cutting rule (a diagonal step past a blocked corner is
allowed): train and plan with ``corner_cutting=True``.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.core import checks
from vin_jax.core.moves import MOVES, NUM_MOVES
from vin_jax.models.common import check_inputs, check_params, conv3x3, conv_init
from vin_jax.models.vin import VINOutput

# The cost head's output gain: obstacle costs must grow to tens of free-cell costs, which at
# Adam's step sizes takes thousands of steps without it.
COST_GAIN = 10.0
BIG = 1e9  # minus the value of a cell the goal's value never reached (off-grid, walled off)


@dataclasses.dataclass(frozen=True)
class MVPropConfig:
    """Static configuration of the max-propagation planner.

    Attributes:
      l_h: hidden channels of the cost network.
      max_iterations: cap on the propagation's iterations (None: H * W, enough for any map);
        it stops earlier, when no value changes.
      min_cost: the least cost of a cell (> 0, so the propagation converges).
    """

    l_h: int = 16
    max_iterations: int | None = None
    min_cost: float = 1e-2

    def __post_init__(self):
        for name in ("l_h",):
            v = getattr(self, name)
            checks.check_int(v, name, 1)
        m = self.max_iterations
        if m is not None and (isinstance(m, bool) or not isinstance(m, int) or m < 1):
            raise ValueError(f"max_iterations: expected None or an int >= 1, got {m!r}")
        if not (isinstance(self.min_cost, (int, float)) and self.min_cost > 0):
            raise ValueError(f"min_cost: expected a number > 0, got {self.min_cost!r}")

    @property
    def num_actions(self) -> int:
        return NUM_MOVES

    @property
    def include_agent(self) -> bool:
        return False

    @property
    def in_channels(self) -> int:
        return 2

    @property
    def effective_kernel(self) -> int:
        return 3

    def resolved_k(self, height: int, width: int) -> int:
        """The iteration cap on an H x W map (the propagation stops at its fixed point).

        Args:
          height, width: ints, the map's size in cells.

        Returns:
          int, ``max_iterations``, or ``height * width`` where it is None.
        """
        return self.max_iterations or height * width


def _shift(x: jax.Array, d: tuple[int, int], fill: float) -> jax.Array:
    """``out[..., i, j] = x[..., i + dr, j + dc]`` (``fill`` off the grid); x [..., H, W]."""
    dr, dc = d
    h, w = x.shape[-2:]
    pad = [(0, 0)] * (x.ndim - 2) + [(max(-dr, 0), max(dr, 0)), (max(-dc, 0), max(dc, 0))]
    xp = jnp.pad(x, pad, constant_values=fill)
    r0, c0 = max(dr, 0), max(dc, 0)
    return xp[..., r0 : r0 + h, c0 : c0 + w]


def neighbour_values(u: jax.Array) -> jax.Array:
    """``u`` at the cell each move leads to (-BIG off the grid).

    Args:
      u: float32[..., H, W], a value image.

    Returns:
      float32[..., H, W, 8], move ``a`` of :data:`vin_jax.core.moves.MOVES` on the last axis.
    """
    return jnp.stack([_shift(u, tuple(m), -BIG) for m in MOVES.tolist()], axis=-1)


def _step(u0, cost, u):
    return jnp.maximum(u0, jnp.max(neighbour_values(u), axis=-1) - cost)


def _fixed_point(
    u0: jax.Array, cost: jax.Array, max_iterations: int
) -> tuple[jax.Array, jax.Array]:
    """(u*, iterations): the propagation from ``u0`` [B, H, W] to its fixed point (or the cap)."""

    def cond(carry):
        u, prev, t = carry
        return (t < max_iterations) & jnp.any(u != prev)

    def body(carry):
        u, _, t = carry
        return _step(u0, cost, u), u, t + 1

    u1 = _step(u0, cost, u0)
    u, _, t = jax.lax.while_loop(cond, body, (u1, u0, jnp.int32(1)))
    return u, t


@functools.partial(jax.custom_vjp, nondiff_argnums=(2,))
def propagate(u0: jax.Array, cost: jax.Array, max_iterations: int) -> jax.Array:
    """The fixed point of ``u <- max(u0, -cost + max over 8 moves of u)``.

    Differentiable in ``cost`` (exactly, through the greedy chains), not in ``u0``.

    Args:
      u0: float32[B, H, W], 0 at the goal, -BIG elsewhere.
      cost: float32[B, H, W] > 0, each cell's cost.
      max_iterations: static int, the cap on the iterations.

    Returns:
      float32[B, H, W], u*: minus the cheapest path cost from each cell to the goal (-BIG-ish
      where the goal's value never reached).
    """
    return _fixed_point(u0, cost, max_iterations)[0]


def _propagate_fwd(u0, cost, max_iterations):
    u = _fixed_point(u0, cost, max_iterations)[0]
    q = neighbour_values(u)
    best = jnp.argmax(q, axis=-1)
    # A cell's value came through its best neighbour (its parent on the greedy chain) unless it
    # kept u0 (the goal, or a cell the goal's value never reached).
    has_parent = jnp.max(q, axis=-1) - cost > u0
    parent = jnp.where(has_parent, best, -1)
    return u, (parent, jnp.zeros_like(u0))


def propagate_bwd(max_iterations, res, g):
    """The VJP of :func:`propagate` (reused by :mod:`vin_jax.models.gated_prop`).

    Args:
      max_iterations: static int, the cap on the backward loop's iterations.
      res: the forward residuals ``(parent int[B, H, W], zeros float32[B, H, W])``: each cell's
        move to its parent on the greedy chain (-1 for none) and a zero cotangent for ``u0``.
      g: float32[B, H, W], the cotangent of u*.

    Returns:
      ``(g_u0, g_cost)``, both float32[B, H, W] (``g_u0`` is zero).
    """
    return _propagate_bwd(max_iterations, res, g)


def _propagate_bwd(max_iterations, res, g):
    parent, zeros = res
    moves = MOVES.tolist()

    def push(acc):
        # The cotangent of each cell flows to its parent, s + move[parent(s)].
        out = g
        for a, (dr, dc) in enumerate(moves):
            out = out + _shift(jnp.where(parent == a, acc, 0.0), (-dr, -dc), 0.0)
        return out

    def cond(carry):
        acc, prev, t = carry
        return (t < max_iterations) & jnp.any(acc != prev)

    def body(carry):
        acc, _, t = carry
        return push(acc), acc, t + 1

    acc, _, _ = jax.lax.while_loop(cond, body, (push(g), g, jnp.int32(1)))
    return zeros, -jnp.where(parent >= 0, acc, 0.0)


propagate.defvjp(_propagate_fwd, _propagate_bwd)


def init(key: jax.Array, config: MVPropConfig, obs_shape: tuple[int, int, int]) -> dict:
    """Parameters for observations of shape ``obs_shape``.

    Args:
      key: a JAX PRNG key.
      config: the :class:`MVPropConfig`.
      obs_shape: (H, W, 2), the observation's shape without the batch axis (goal, obstacles).

    Returns:
      The parameter dict: ``h`` and ``cost`` (``kernel``, ``bias``) and ``beta`` (float32[]).
    """
    h, w, c = obs_shape
    check_inputs(config, jnp.zeros((1, h, w, c), jnp.float32), jnp.zeros((1, 2), jnp.int32))
    k1, k2 = jax.random.split(key)
    return {
        "h": {"kernel": conv_init(k1, (3, 3, c, config.l_h)), "bias": jnp.zeros(config.l_h)},
        "cost": {
            "kernel": conv_init(k2, (1, 1, config.l_h, 1)) * (0.1 / COST_GAIN),
            # softplus(0.5413) = 1: every cell costs about 1 at first.
            "bias": jnp.full((1,), 0.5413, jnp.float32),
        },
        "beta": jnp.zeros((), jnp.float32) + 0.5413,
    }


def cost_image(params: dict, obs: jax.Array, config: MVPropConfig) -> jax.Array:
    """The learned cost of each cell.

    Args:
      params: the parameters of :func:`init`.
      obs: float32[B, H, W, 2], the observations (goal, obstacles).
      config: the :class:`MVPropConfig`.

    Returns:
      float32[B, H, W], each >= ``config.min_cost`` > 0.
    """
    hid = jax.nn.relu(conv3x3(obs, params["h"]["kernel"]) + params["h"]["bias"])
    z = COST_GAIN * jnp.einsum("bhwc,co->bhwo", hid, params["cost"]["kernel"][0, 0])
    z = z + params["cost"]["bias"]
    return jax.nn.softplus(z[..., 0]) + config.min_cost


def _initial_values(obs: jax.Array) -> jax.Array:
    """u_0 float32[B, H, W]: 0 at the goal (the observation's goal channel), -BIG elsewhere."""
    return jnp.where(obs[..., 0] > 0, 0.0, -BIG)


def apply(params: dict, obs: jax.Array, position: jax.Array, config: MVPropConfig) -> VINOutput:
    """Plan on a batch of observations.

    Args:
      params: the parameters of :func:`init`.
      obs: float32[B, H, W, 2], the observations (goal, obstacles).
      position: int32[B, 2], the agents' cells (clamped to the map under jit).
      config: the :class:`MVPropConfig` the parameters were made for.

    Returns:
      A :class:`~vin_jax.models.vin.VINOutput`: ``value`` float32[B, H, W] = u* (minus the
      learned path cost to the goal), ``q`` float32[B, H, W, 8] = the 8 neighbour values,
      ``policy_logits`` = beta * q at every cell, ``logits`` float32[B, 8] at the agent's cell,
      ``reward`` float32[B, H, W] = minus the cost image.
    """
    check_inputs(config, obs, position)
    check_params(params, config, obs.shape[1:], init)
    b, h, w, _ = obs.shape
    cost = cost_image(params, obs, config)
    u = propagate(_initial_values(obs), cost, config.resolved_k(h, w))
    q = neighbour_values(u)
    policy = jax.nn.softplus(params["beta"]) * q
    r = jnp.clip(position[:, 0], 0, h - 1)
    c = jnp.clip(position[:, 1], 0, w - 1)
    logits = policy[jnp.arange(b), r, c]
    return VINOutput(logits=logits, policy_logits=policy, q=q, value=u, reward=-cost)


def iterations(params: dict, obs: jax.Array, config: MVPropConfig) -> np.ndarray:
    """The iterations the propagation took to its fixed point on ``obs`` (a diagnostic).

    Args:
      params: the parameters of :func:`init`.
      obs: float32[B, H, W, 2], the observations (goal, obstacles).
      config: the :class:`MVPropConfig`.

    Returns:
      int32[] (NumPy), the iterations for the whole batch (the loop runs until no row changes).
    """
    h, w = obs.shape[1:3]
    cost = cost_image(params, obs, config)
    return np.asarray(_fixed_point(_initial_values(obs), cost, config.resolved_k(h, w))[1])


__all__ = [
    "BIG",
    "MVPropConfig",
    "apply",
    "cost_image",
    "init",
    "iterations",
    "neighbour_values",
    "propagate",
]
