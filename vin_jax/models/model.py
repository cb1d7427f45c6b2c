"""Models as values: ``model = make(config)`` holds a model config and exposes a pure ``init`` and
``apply`` that other JAX code can ``jit``, ``vmap`` and differentiate with no static arguments.

    model = vin_jax.models.make(VINConfig(k=20, include_agent=False))
    params = model.init(key, (H, W))
    out = jax.jit(model.apply)(params, obs, position)      # out.logits, out.value, out.reward, ...
    grads = jax.grad(lambda p: loss(model.apply(p, obs, position)))(params)

The batching convention (the same for every model, :func:`vin_jax.domains.gridworld.observation` and the
generators): a function of one example takes unbatched arrays and is vmapped to batch (the
generators and the BFS expert, as in gymnax); :func:`vin_jax.domains.gridworld.observation` and :meth:`Model.apply`
also take a leading batch axis: ``observation`` obstacles bool[B, H, W] with cells int[B, 2] gives
float32[B, H, W, C], and ``apply`` on obs [B, H, W, C] with positions int32[B, 2] gives outputs
with a leading B; on one observation [H, W, C] with a position [2] it gives them without it. Maps
may be bool or 0/1 numbers wherever they go in; observations may be bool or float.

Forward-mode autodiff (``jax.jvp``, ``jax.jacfwd``): the fast paths of the VIN and the
max-propagation planner have hand-written reverse-mode rules (``jax.custom_vjp``), which JAX cannot
differentiate forward; :meth:`Model.apply` then raises an error that says what to use instead
(``VINConfig(impl="reference")``, the same function and parameters, plain autodiff).
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp

from vin_jax.models import registry


@dataclasses.dataclass(frozen=True)
class Model:
    """A model config's pure functions (see the module docstring). Hashable by its config."""

    config: registry.ModelConfig

    def __post_init__(self):
        registry.model_module(self.config)  # a registered config, else a ValueError

    def init(self, key: jax.Array, grid_shape: tuple[int, int]) -> registry.Params:
        """Parameters for H x W maps; a ValueError names the argument that is wrong.

        Args:
          key: a JAX PRNG key.
          grid_shape: (H, W), two ints >= 1.

        Returns:
          The model's parameter pytree (:func:`vin_jax.models.registry.init`).
        """
        registry.check_init_args(key, grid_shape)
        return registry.init(key, self.config, tuple(grid_shape))

    def apply(self, params: registry.Params, obs: jax.Array, position: jax.Array):
        """The model's output on a batch of observations, or on one.

        Args:
          params: the parameters of :meth:`init`.
          obs: [B, H, W, C] (bool or float), or one observation [H, W, C].
          position: int[B, 2], the agents' cells (row, col); int[2] with one observation.

        Returns:
          The model's output NamedTuple (e.g. :class:`vin_jax.models.vin.VINOutput`): ``logits``
          float32[B, A] at the agents' cells, and its intermediates (a VIN's ``reward``, ``value``,
          ``q``, ``policy_logits`` images); without the batch axis for one observation.
        """
        obs, position = jnp.asarray(obs), jnp.asarray(position)
        single = obs.ndim == 3
        if single:
            if position.shape != (2,):
                raise ValueError(
                    f"position: expected int[2] with one observation [H, W, C], got shape "
                    f"{position.shape}"
                )
            obs, position = obs[None], position[None]
        if not jnp.issubdtype(obs.dtype, jnp.floating):
            obs = obs.astype(jnp.float32)  # bool (or 0/1 int) observations
        out = registry.apply_fn(self.config)(params, obs, position)
        return jax.tree.map(lambda x: x[0], out) if single else out


def make(config: registry.ModelConfig) -> Model:
    """The :class:`Model` of ``config``.

    Equal configs give the same :class:`Model` object, so ``make(config).apply`` is one stable
    callable: passed to ``jax.jit`` as a static argument, it compiles once per config.

    Args:
      config: any registered model config (:data:`vin_jax.models.MODELS`).

    Returns:
      The :class:`Model`.
    """
    try:
        return _make_cached(config)
    except TypeError:  # an unhashable argument: Model's own check names it
        return Model(config)


@functools.lru_cache(maxsize=256)
def _make_cached(config: registry.ModelConfig) -> Model:
    return Model(config)


__all__ = ["Model", "make"]
