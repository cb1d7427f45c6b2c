"""One interface over the planners (VIN, the CNN baselines): init, apply and config (de)serialisation.

Training, evaluation and checkpoints dispatch on the config's type, so they treat every model alike.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable

import jax


def _registry() -> dict[str, tuple[type, object]]:
    """Config class name -> (config class, module with ``init`` and ``apply``), every planner."""
    from vin_jax.models import cnn, reactive_cnn, vin

    return {
        "VINConfig": (vin.VINConfig, vin),
        "CNNConfig": (cnn.CNNConfig, cnn),
        "ReactiveCNNConfig": (reactive_cnn.ReactiveCNNConfig, reactive_cnn),
    }


def _module(config):
    for cls, module in _registry().values():
        if isinstance(config, cls):
            return module
    raise ValueError(f"config: expected one of {list(_registry())}, got {type(config).__name__}")


def is_vin(config) -> bool:
    from vin_jax.models import vin

    return isinstance(config, vin.VINConfig)


def init(key: jax.Array, config, grid_shape: tuple[int, int]):
    """Parameters of ``config``'s model for H x W grids."""
    h, w = grid_shape
    return _module(config).init(key, config, (h, w, config.in_channels))


@functools.lru_cache(maxsize=64)
def apply_fn(config) -> Callable:
    """``f(params, obs [B, H, W, C], position [B, 2]) -> output`` (with ``.logits``), pure."""
    module = _module(config)

    def f(params, obs, position):
        return module.apply(params, obs, position, config)

    return f


def config_to_dict(config) -> dict:
    return {"type": type(config).__name__, **dataclasses.asdict(config)}


def config_from_dict(d: dict):
    d = dict(d)
    kind = d.pop("type", None)
    types = _registry()
    if kind not in types:
        raise ValueError(f"config: unknown model type {kind!r}; expected one of {list(types)}")
    return types[kind][0](**d)
