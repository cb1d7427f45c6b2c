"""The option-set protocol: O options (temporally extended actions) as pure, jittable functions of a
per-map context ``ctx`` (any pytree), executed by the one rollout engine
(:mod:`vin_jax.core.engine`). The grid world's 16 two-step options
(:mod:`vin_jax.options.grid_options`, no context) and the four-rooms options (the sub-controllers'
action maps as :class:`TabularOptions`) are option sets.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, NamedTuple

import jax


@dataclasses.dataclass(frozen=True)
class OptionSet:
    """O options as pure, jittable functions of a per-map context ``ctx`` (any pytree).

    Hashable (use module-level functions), so it can be a static argument or closed over.

    Attributes:
      num_options: O.
      max_steps: the rollout ends an option after this many primitive steps whatever its
        termination says (a cap for learned sub-controllers that may loop); None: no cap.
      initiation: ``(ctx, position int32[2]) -> bool[O]``: which options may be started there.
        Choosing an option outside its initiation set is a hit (the agent does not move).
      policy: ``(ctx, option int32[], position int32[2], t int32[]) -> move int32[]``: the
        primitive move taken at ``position`` after ``t`` steps of the option (a move outside
        [0, 8), or a blocked one, is a hit).
      termination: ``(ctx, option, position, t) -> bool[]``: whether the option ends at
        ``position`` after ``t >= 1`` steps.
      names: one name per option.
    """

    num_options: int
    max_steps: int | None
    initiation: Callable[[Any, jax.Array], jax.Array]
    policy: Callable[[Any, jax.Array, jax.Array, jax.Array], jax.Array]
    termination: Callable[[Any, jax.Array, jax.Array, jax.Array], jax.Array]
    names: tuple[str, ...] = ()

    def __post_init__(self):
        if not isinstance(self.num_options, int) or self.num_options < 1:
            raise ValueError(f"num_options: expected an int >= 1, got {self.num_options!r}")
        if self.max_steps is not None and (
            not isinstance(self.max_steps, int) or self.max_steps < 1
        ):
            raise ValueError(f"max_steps: expected None or an int >= 1, got {self.max_steps!r}")
        for name in ("initiation", "policy", "termination"):
            if not callable(getattr(self, name)):
                raise ValueError(f"{name}: expected a callable, got {getattr(self, name)!r}")
        if self.names and len(self.names) != self.num_options:
            raise ValueError(f"names: expected {self.num_options} names, got {len(self.names)}")


class TabularOptions(NamedTuple):
    """The context of :data:`TABULAR_OPTIONS`: state-based options on one H x W map.

    Attributes:
      initiation: bool[O, H, W], where each option may start.
      policy: int32[O, H, W], its primitive move at each cell (e.g. a sub-controller's greedy map).
      termination: bool[O, H, W], the cells where it ends (e.g. its targets).
    """

    initiation: jax.Array
    policy: jax.Array
    termination: jax.Array


def _tab_initiation(ctx: TabularOptions, position):
    return ctx.initiation[:, position[0], position[1]]


def _tab_policy(ctx: TabularOptions, option, position, t):
    return ctx.policy[option, position[0], position[1]]


def _tab_termination(ctx: TabularOptions, option, position, t):
    return ctx.termination[option, position[0], position[1]]


def tabular_options(num_options: int, names: tuple[str, ...] = ()) -> OptionSet:
    """Options read from :class:`TabularOptions` arrays (e.g. the four-rooms sub-controllers).

    Args:
      num_options: int >= 1, O (the leading axis of the :class:`TabularOptions` arrays).
      names: one name per option; () (default): none.

    Returns:
      An :class:`OptionSet` with no step cap, whose context is a :class:`TabularOptions`.
    """
    return OptionSet(num_options, None, _tab_initiation, _tab_policy, _tab_termination, names)


__all__ = ["OptionSet", "TabularOptions", "tabular_options"]
