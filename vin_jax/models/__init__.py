"""The planners: the VIN (and its fast VI path), the tied-weight CNN baseline (and its fast path),
the VIN paper's reactive CNN, their shared helpers (:mod:`vin_jax.models.common`), and one registry
that dispatches ``init``/``apply`` on a model config (:data:`ModelConfig`), and models as values
(:func:`make`: ``model.init(key, (H, W))``, ``model.apply(params, obs, position)``)."""

from vin_jax.models.common import PlannerConfig, check_inputs, default_k, plan_jit
from vin_jax.models.model import Model, make
from vin_jax.models.registry import (
    MODELS,
    ModelConfig,
    ModelOutput,
    Params,
    apply_fn,
    config_from_dict,
    config_to_dict,
    init,
    is_vin,
)

__all__ = [
    "MODELS",
    "Model",
    "ModelConfig",
    "ModelOutput",
    "Params",
    "PlannerConfig",
    "apply_fn",
    "check_inputs",
    "config_from_dict",
    "config_to_dict",
    "default_k",
    "init",
    "is_vin",
    "make",
    "plan_jit",
]
