"""The planners: the VIN (and its fast VI path), the tied-weight CNN baseline (and its fast path), the
VIN paper's reactive CNN, and one registry that dispatches ``init``/``apply`` on a model config."""

from vin_jax.models.registry import (
    apply_fn,
    config_from_dict,
    config_to_dict,
    init,
    is_vin,
)

__all__ = ["apply_fn", "config_from_dict", "config_to_dict", "init", "is_vin"]
