"""The package's curated public API: every exported name resolves; subpackages are real modules."""

import importlib
import types

import vin_jax

SUBPACKAGES = ("data", "domains", "evaluation", "hierarchy", "models", "options", "training")


def test_every_exported_name_resolves():
    missing = [name for name in vin_jax.__all__ if getattr(vin_jax, name, None) is None]
    assert missing == []


def test_subpackages_are_exported_and_are_the_real_packages():
    for name in SUBPACKAGES:
        assert name in vin_jax.__all__
        module = getattr(vin_jax, name)
        assert isinstance(module, types.ModuleType)
        assert module is importlib.import_module(f"vin_jax.{name}")


def test_all_has_no_duplicates():
    assert len(set(vin_jax.__all__)) == len(vin_jax.__all__)
