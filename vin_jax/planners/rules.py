"""Which moves' rules a planner plans under: its (corner rule, move cost) pairs, checked at plan
time by :func:`vin_jax.plan` and :func:`vin_jax.plan_fn` (:func:`check_rules`).

A rule is a pair ``(corner_cutting, move_cost)``: ``corner_cutting`` a bool (a diagonal move past
a blocked corner allowed or not, :mod:`vin_jax.core.moves`), ``move_cost`` ``"unit"`` (every
move 1) or ``"octile"`` (a diagonal sqrt 2, the grid benchmarks' cost,
:mod:`vin_jax.domains.shortest_path`). A learned planner plans well only under the rule it was
trained for (``gated32``, trained with corner cutting, reaches 3.6% of pairs without it), so any
other rule is refused with a ValueError that names the rules it was trained for, never a silent
failure.

A planner's rules: its ``supported_rules()`` method where it has one (the expert,
:class:`vin_jax.BFSPlanner`, supports all four); else its ``metadata``: ``metadata["rules"]`` (a
list of ``[corner_cutting, move_cost]`` pairs), else its model config's ``rule`` where that is
not the default (:class:`vin_jax.models.gated_prop.GatedPropConfig`), else the ``corner_cutting``
its training data's
config records (``metadata["train_data"]``, any depth) and ``metadata.get("move_cost",
"unit")``; a planner whose metadata says nothing was trained as every shipped planner: with corner
cutting and unit costs.
"""

from __future__ import annotations

from typing import Any

from vin_jax.domains.shortest_path import MOVE_COSTS, check_corner_cutting, check_move_cost

Rule = tuple[bool, str]
DEFAULT_RULE: Rule = (True, "unit")  # the shipped planners' training rule


def _find(tree: Any, key: str) -> list:
    if isinstance(tree, dict):
        out = [tree[key]] if key in tree else []
        for k, v in tree.items():
            if k != key:
                out += _find(v, key)
        return out
    if isinstance(tree, list | tuple):
        return [x for v in tree for x in _find(v, key)]
    return []


def supported_rules(planner: Any) -> tuple[Rule, ...]:
    """The (corner_cutting, move_cost) pairs ``planner`` plans under (see the module docstring).

    Args:
      planner: any planner of the protocol.

    Returns:
      The pairs, in a fixed order (corner cutting first, unit before octile).
    """
    own = getattr(planner, "supported_rules", None)
    if callable(own):
        return tuple(own())
    metadata = getattr(planner, "metadata", None) or {}
    if "rules" in metadata:
        rules = tuple(
            (check_corner_cutting(cc), check_move_cost(mc)) for cc, mc in metadata["rules"]
        )
        return tuple(sorted(set(rules), key=lambda r: (not r[0], MOVE_COSTS.index(r[1]))))
    rule = getattr(getattr(planner, "model_config", None), "rule", None)
    if rule is not None and tuple(rule) != DEFAULT_RULE:  # a model built for another rule
        return ((check_corner_cutting(rule[0]), check_move_cost(rule[1])),)
    found = {v for v in _find(metadata.get("train_data"), "corner_cutting") if isinstance(v, bool)}
    corner = found.pop() if len(found) == 1 else DEFAULT_RULE[0]
    return ((corner, check_move_cost(metadata.get("move_cost", DEFAULT_RULE[1]))),)


def _show(rule: Rule) -> str:
    return f"(corner_cutting={rule[0]}, move_cost={rule[1]!r})"


def check_rules(planner: Any, corner_cutting: Any, move_cost: Any) -> Any:
    """Check the rule asked of ``planner``; returns the planner set up for it.

    Args:
      planner: any planner of the protocol.
      corner_cutting: must be a real bool (``"no"``, None, 0 and 1 are refused).
      move_cost: ``"unit"`` or ``"octile"``.

    Returns:
      ``planner``, or, for a planner with a ``for_move_cost(move_cost)`` method (the expert),
      what it returns: the planner for that cost.

    Raises:
      ValueError: a bad ``corner_cutting`` or ``move_cost``, or a rule the planner was not
        trained for (the message names the rules it was).
    """
    rule = (check_corner_cutting(corner_cutting), check_move_cost(move_cost))
    rules = supported_rules(planner)
    if rule not in rules:
        meta = getattr(planner, "metadata", None) or {}
        name = repr(meta["pretrained"]) if "pretrained" in meta else type(planner).__name__
        raise ValueError(
            f"planner: {name} was trained for {', '.join(_show(r) for r in rules)} and cannot "
            f"plan under {_show(rule)} (a learned planner fails under a rule it was not trained "
            f"for); plan with the rule it was trained for, or use the expert vin_jax.BFSPlanner()"
        )
    for_cost = getattr(planner, "for_move_cost", None)
    return for_cost(rule[1]) if callable(for_cost) else planner


__all__ = ["DEFAULT_RULE", "Rule", "check_rules", "supported_rules"]
