"""The package's curated public API: every exported name resolves; subpackages are real modules."""

import importlib
import types

import vin_jax

SUBPACKAGES = (
    "core", "data", "domains", "evaluation", "hierarchy", "models", "options", "planners",
    "pretrained", "testing", "training",
)  # fmt: skip


def test_every_exported_name_resolves():
    missing = [name for name in vin_jax.__all__ if getattr(vin_jax, name, None) is None]
    assert missing == []


def test_subpackages_are_reachable_from_import_vin_jax_and_are_the_real_packages():
    for name in SUBPACKAGES:
        module = getattr(vin_jax, name)
        assert isinstance(module, types.ModuleType)
        assert module is importlib.import_module(f"vin_jax.{name}")


def test_all_has_no_duplicates():
    assert len(set(vin_jax.__all__)) == len(vin_jax.__all__)


def test_one_level_of_about_fifteen_names():
    """Issue 37: a small curated surface (mctx: 18 names), no module below the package root's
    own subpackages, nothing superseded (the old rollouts, the BFS helpers, expert_plan)."""
    assert len(vin_jax.__all__) <= 20, vin_jax.__all__
    for gone in ("rollout", "Rollout", "expert_plan", "distance_map", "observation", "MOVES"):
        assert gone not in vin_jax.__all__ and not hasattr(vin_jax, gone), gone
    assert vin_jax.testing.check_planner is importlib.import_module("vin_jax.testing").check_planner


def _public_functions():
    """Every public function and method of vin_jax's packages (name, callable)."""
    import inspect
    import pkgutil

    seen = {}
    for info in pkgutil.walk_packages(vin_jax.__path__, "vin_jax."):
        module = importlib.import_module(info.name)
        for name, obj in vars(module).items():
            if name.startswith("_") or getattr(obj, "__module__", None) != info.name:
                continue
            if inspect.isfunction(obj):
                seen[f"{info.name}.{name}"] = obj
            elif inspect.isclass(obj):
                for m, f in vars(obj).items():
                    if inspect.isfunction(f) and not m.startswith("_"):
                        seen[f"{info.name}.{name}.{m}"] = f
    return seen


def test_start_comes_before_goal_in_every_public_signature():
    """Issue 37: one argument order. Where a function takes both, ``start`` precedes ``goal``."""
    import inspect

    bad = []
    for name, f in _public_functions().items():
        params = list(inspect.signature(f).parameters)
        if "start" in params and "goal" in params and params.index("start") > params.index("goal"):
            bad.append(name)
    assert bad == []


def test_a_swapped_start_and_goal_cannot_be_passed_to_the_planning_entry_points():
    """Positionally, a swap would plan silently (moves are symmetric): start and goal are
    keyword-only in plan, plan_fn's function and the conformance kit."""
    import inspect

    import numpy as np
    import pytest

    obstacles = np.zeros((6, 6), bool)
    with pytest.raises(TypeError):
        vin_jax.plan(vin_jax.BFSPlanner(), obstacles, [0, 0], [5, 5])
    f = vin_jax.plan_fn(vin_jax.BFSPlanner(), max_steps=8)
    with pytest.raises(TypeError):
        f(obstacles[None], np.zeros((1, 2), np.int32), np.ones((1, 2), np.int32))
    for fn in (vin_jax.plan, f, vin_jax.testing.check_paths):
        kinds = inspect.signature(fn).parameters
        assert kinds["start"].kind is inspect.Parameter.KEYWORD_ONLY, fn
        assert kinds["goal"].kind is inspect.Parameter.KEYWORD_ONLY, fn
    r = vin_jax.plan(vin_jax.BFSPlanner(), obstacles, start=[0, 0], goal=[5, 3])
    assert tuple(r.path[0, 0]) == (0, 0) and tuple(r.path[0, r.steps[0]]) == (5, 3)
