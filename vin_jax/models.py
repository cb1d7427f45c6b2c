"""One interface over the planners (VIN, the CNN baselines): init, apply and config (de)serialisation.

Training, evaluation and checkpoints dispatch on the config's type, so they treat every model alike.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable

import jax


def _module(config):
    from vin_jax import vin

    if isinstance(config, vin.VINConfig):
        return vin
    from vin_jax import cnn

    if isinstance(config, cnn.CNNConfig):
        return cnn
    from vin_jax import reactive_cnn

    if isinstance(config, reactive_cnn.ReactiveCNNConfig):
        return reactive_cnn
    raise ValueError(
        f"config: expected a VINConfig, CNNConfig or ReactiveCNNConfig, got {type(config).__name__}"
    )


def is_vin(config) -> bool:
    from vin_jax import vin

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
    from vin_jax import cnn, reactive_cnn, vin

    d = dict(d)
    kind = d.pop("type", None)
    types = {
        "VINConfig": vin.VINConfig,
        "CNNConfig": cnn.CNNConfig,
        "ReactiveCNNConfig": reactive_cnn.ReactiveCNNConfig,
    }
    if kind not in types:
        raise ValueError(f"config: unknown model type {kind!r}; expected one of {list(types)}")
    return types[kind](**d)
