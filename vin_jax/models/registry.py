"""One interface over the planners (VIN, the CNN baselines): init, apply and config (de)serialisation.

Training, evaluation and checkpoints dispatch on the config's type (:data:`ModelConfig`), so they
treat every model alike; each config has the properties of
:class:`vin_jax.models.common.PlannerConfig` (``num_actions``, ``include_agent``, ``in_channels``,
``effective_kernel``).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from types import ModuleType
from typing import Any, TypeAlias

import jax
import numpy as np

from vin_jax.models import cnn, gated_prop, mvprop, reactive_cnn, vin
from vin_jax.models.cnn import CNNConfig, CNNOutput
from vin_jax.models.gated_prop import GatedPropConfig
from vin_jax.models.mvprop import MVPropConfig
from vin_jax.models.reactive_cnn import ReactiveCNNConfig, ReactiveCNNOutput
from vin_jax.models.vin import VINConfig, VINOutput

ModelConfig: TypeAlias = VINConfig | CNNConfig | ReactiveCNNConfig | MVPropConfig | GatedPropConfig
ModelOutput: TypeAlias = VINOutput | CNNOutput | ReactiveCNNOutput
Params: TypeAlias = dict[str, Any]

# Config class name (the "type" of a serialised config) -> (config class, module with init, apply).
MODELS: dict[str, tuple[type, ModuleType]] = {
    "VINConfig": (VINConfig, vin),
    "CNNConfig": (CNNConfig, cnn),
    "ReactiveCNNConfig": (ReactiveCNNConfig, reactive_cnn),
    "MVPropConfig": (MVPropConfig, mvprop),
    "GatedPropConfig": (GatedPropConfig, gated_prop),
}


def model_module(config: ModelConfig) -> ModuleType:
    """The module (``init``, ``apply``) of ``config``'s model; ValueError for an unregistered type.

    Args:
      config: a model config of :data:`MODELS`.

    Returns:
      The model's module (e.g. :mod:`vin_jax.models.vin`).
    """
    for cls, module in MODELS.values():
        if isinstance(config, cls):
            return module
    raise ValueError(f"config: expected one of {list(MODELS)}, got {type(config).__name__}")


def is_vin(config: ModelConfig) -> bool:
    """Whether ``config`` is a VIN-like planner's.

    VIN-like: a Q image at every cell, read out at the agent's cell (the VIN and the
    max-propagation planners).

    Args:
      config: a model config.

    Returns:
      bool.
    """
    return isinstance(config, (VINConfig, MVPropConfig, GatedPropConfig))


def init(key: jax.Array, config: ModelConfig, grid_shape: tuple[int, int]) -> Params:
    """Parameters of ``config``'s model for H x W grids (observations of ``config.in_channels``).

    A ValueError names the argument that is wrong.

    Args:
      key: a JAX PRNG key (``jax.random.key`` or ``jax.random.PRNGKey``).
      config: a model config of :data:`MODELS`.
      grid_shape: (H, W), two ints >= 1.

    Returns:
      The model's parameter pytree (:data:`Params`).
    """
    check_init_args(key, grid_shape)
    h, w = grid_shape
    return model_module(config).init(key, config, (h, w, config.in_channels))


def check_init_args(key: Any, grid_shape: Any) -> None:
    """ValueError naming the argument unless ``key`` and ``grid_shape`` are valid.

    Args:
      key: expected a JAX PRNG key (a typed key array, or a raw uint32[2] one).
      grid_shape: expected (H, W), two ints >= 1.
    """
    dtype = getattr(key, "dtype", None)
    typed = dtype is not None and jax.dtypes.issubdtype(dtype, jax.dtypes.prng_key)
    raw = dtype == np.uint32 and tuple(getattr(key, "shape", ()))[-1:] == (2,)
    if not (typed or raw):
        got = f"{type(key).__name__} {key!r}" if dtype is None else f"{dtype}{tuple(key.shape)}"
        raise ValueError(f"key: expected a JAX PRNG key (jax.random.key(seed)), got {got[:80]}")
    try:
        h, w = grid_shape
    except (TypeError, ValueError):
        raise ValueError(
            f"grid_shape: expected (H, W), two ints >= 1, got {grid_shape!r}"
        ) from None
    ok = all(isinstance(n, int | np.integer) and not isinstance(n, bool) and n >= 1 for n in (h, w))
    if not ok:
        raise ValueError(f"grid_shape: expected (H, W), two ints >= 1, got {grid_shape!r}")


@functools.lru_cache(maxsize=64)
def apply_fn(config: ModelConfig) -> Callable[[Params, jax.Array, jax.Array], ModelOutput]:
    """The pure forward function of ``config``'s model; the same function object for equal configs.

    Args:
      config: a model config of :data:`MODELS` (hashable: the cache key).

    Returns:
      ``f(params, obs float32[B, H, W, C], position int32[B, 2]) -> output``, the output a
      :data:`ModelOutput` with ``.logits`` float32[B, num_actions].
    """
    module = model_module(config)

    def f(params: Params, obs: jax.Array, position: jax.Array) -> ModelOutput:
        try:
            return module.apply(params, obs, position, config)
        except TypeError as e:
            if "jvp" in str(e) and "custom_vjp" in str(e):
                raise TypeError(
                    f"{type(config).__name__}: forward-mode autodiff (jax.jvp, jax.jacfwd) "
                    f"cannot go through this model's custom VJP; {_forward_mode_hint(config)}"
                ) from e
            raise

    return f


def _forward_mode_hint(config: ModelConfig) -> str:
    if hasattr(config, "impl"):
        return (
            "use dataclasses.replace(config, impl='reference') (the same function and parameters, "
            "differentiated by plain autodiff in both modes)"
        )
    return "use reverse mode (jax.grad, jax.vjp, jax.jacrev): its fixed point has a custom VJP only"


def config_to_dict(config: ModelConfig) -> dict:
    """JSON-serialisable: the config's fields and its ``type`` (class name).

    Args:
      config: a model config of :data:`MODELS`.

    Returns:
      dict, ``{"type": class name, **fields}``.
    """
    model_module(config)
    return {"type": type(config).__name__, **dataclasses.asdict(config)}


def config_from_dict(d: dict) -> ModelConfig:
    """Inverse of :func:`config_to_dict`; ValueError on an unknown type.

    Dicts written when the CNN configs had an ``include_agent`` field (always True) still load.

    Args:
      d: a dict of :func:`config_to_dict` (``type`` and the fields).

    Returns:
      The model config (:data:`ModelConfig`).
    """
    d = dict(d)
    kind = d.pop("type", None)
    if kind not in MODELS:
        raise ValueError(f"config: unknown model type {kind!r}; expected one of {list(MODELS)}")
    cls = MODELS[kind][0]
    fields = {f.name for f in dataclasses.fields(cls)}
    if "include_agent" in d and "include_agent" not in fields:
        if d.pop("include_agent") is not True:
            raise ValueError(f"include_agent: a {kind} always reads the agent channel")
    return cls(**d)
