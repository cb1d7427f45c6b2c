"""The planners: the VIN (and its fast VI path), the tied-weight CNN baseline (and its fast path),
the VIN paper's reactive CNN, their shared helpers (:mod:`vin_jax.models.common`), and one registry
that dispatches on a model config (:data:`ModelConfig`). One way to call a model:
``model = make(config)``, ``model.init(key, (H, W))``, ``model.apply(params, obs, position)``."""

from vin_jax.models.common import (
    PlannerConfig,
    check_inputs,
    check_params,
    default_k,
    plan_jit,
)
from vin_jax.models.model import Model, make
from vin_jax.models.registry import (
    MODELS,
    ModelConfig,
    ModelOutput,
    Params,
    config_from_dict,
    config_to_dict,
    is_vin,
)

__all__ = [
    "MODELS",
    "Model",
    "ModelConfig",
    "ModelOutput",
    "Params",
    "PlannerConfig",
    "check_inputs",
    "check_params",
    "config_from_dict",
    "config_to_dict",
    "default_k",
    "is_vin",
    "make",
    "plan_jit",
]
