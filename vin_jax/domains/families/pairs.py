"""(start, goal) pairs on the families' layouts: :class:`FamilyPairs`, :func:`generate_pairs`
and :func:`generate_map`. A bug trap places its own pairs (:func:`trap_pair`: the goal, or the
start, inside the trap and the other end behind it); every other family draws reachable pairs with
:func:`sample_component_pair`, the pairs of :func:`vin_jax.domains.gridworld.sample_pair` (the
goal uniform over free cells with a legal move, the start uniform over the cells that reach it)
found by flood fill, which compiles much faster than the packed BFS.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from vin_jax.core import checks
from vin_jax.domains import cells as sampler
from vin_jax.domains.families.bug_trap import BugTrapConfig, render_trap, sample_trap, trap_pair
from vin_jax.domains.families.mixture import (
    FamilyConfig,
    MixtureConfig,
    SingleFamilyConfig,
    check_family,
    family_index,
    generate,
)
from vin_jax.domains.gridworld import GridMap
from vin_jax.domains.prng import check_key, random_words


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class FamilyPairs:
    """One layout and P (start, goal) pairs on it.

    Attributes:
      obstacles: bool[H, W].
      start, goal: int32[P, 2], free, distinct, each start reaching its goal.
    """

    obstacles: jax.Array
    start: jax.Array
    goal: jax.Array


def _neighbours(mask: jax.Array, corner_cutting: bool) -> jax.Array:
    """bool[H, W]: the cells with a ``mask`` cell one move away (8 cells; 4 without corner
    cutting, where a diagonal move needs both cardinal cells free and so joins nothing new)."""
    p = jnp.pad(mask, 1)
    out = p[:-2, 1:-1] | p[2:, 1:-1] | p[1:-1, :-2] | p[1:-1, 2:]
    if corner_cutting:
        out = out | p[:-2, :-2] | p[:-2, 2:] | p[2:, :-2] | p[2:, 2:]
    return out


def sample_component_pair(
    key: jax.Array, obstacles: jax.Array, corner_cutting: bool = True
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """:func:`vin_jax.domains.gridworld.sample_pair` by flood fill.

    The same pair for the same key and layout (the goal uniform over free cells with a legal move,
    the start uniform over the other cells of its component), and the same fallback (no free cell
    with a legal move: the cell below, or above, the first free cell is cleared). Cheap to compile:
    no distance map.

    Args:
      key: a PRNG key.
      obstacles: bool[H, W] (one layout).
      corner_cutting: static; see :mod:`vin_jax.core.moves`.

    Returns:
      ``(obstacles bool[H, W], start int32[2], goal int32[2])``.
    """
    check_key(key)
    if not hasattr(obstacles, "dtype") or obstacles.dtype != jnp.bool_ or obstacles.ndim != 2:
        raise ValueError(
            f"obstacles: expected bool[H, W], got {getattr(obstacles, 'shape', obstacles)}"
        )
    h, w = obstacles.shape
    bits = random_words(key, 2)  # goal, start (as gridworld.sample_pair)
    movable = ~obstacles & _neighbours(~obstacles, corner_cutting)
    first = jnp.argmax(~obstacles.reshape(-1))
    fr, fc = first // w, first % w
    fixed = obstacles.at[jnp.where(fr + 1 < h, fr + 1, fr - 1), fc].set(False)
    obstacles = jnp.where(movable.any(), obstacles, fixed)
    free = ~obstacles
    movable = free & _neighbours(free, corner_cutting)
    goal = sampler.uniform_cell(bits[0], movable)
    at_goal = (jnp.arange(h)[:, None] == goal[0]) & (jnp.arange(w)[None, :] == goal[1])

    def grow(carry):
        reached, _ = carry
        new = reached | (_neighbours(reached, corner_cutting) & free)
        return new, jnp.any(new != reached)

    reached, _ = jax.lax.while_loop(lambda c: c[1], grow, (at_goal, jnp.bool_(True)))
    start = sampler.uniform_cell(bits[1], reached & ~at_goal)
    return obstacles, start, goal


def _layout(k_obs: jax.Array, k_pairs: jax.Array, config: SingleFamilyConfig, num_pairs: int):
    """(obstacles, pair keys [P], trap start [P, 2], trap goal [P, 2], is a trap) of one member:
    the trap's pairs are placed here; the other families' are drawn by the caller."""
    keys = jax.random.split(k_pairs, num_pairs)
    if isinstance(config, BugTrapConfig):
        trap = sample_trap(k_obs, config)
        start, goal = jax.vmap(lambda k: trap_pair(k, trap, config))(keys)
        return render_trap(trap, config), keys, start, goal, jnp.bool_(True)
    none = jnp.zeros((num_pairs, 2), jnp.int32)
    return generate(k_obs, config), keys, none, none, jnp.bool_(False)


def generate_pairs(key: jax.Array, config: FamilyConfig, num_pairs: int) -> FamilyPairs:
    """A layout and ``num_pairs`` pairs on it, placed as its family defines them.

    The layout is ``generate(split(key)[0], config)`` and pair ``j`` comes from
    ``split(split(key)[1], P)[j]`` (see the module docstring). Should a layout have no free cell
    with a legal move (only a very dense forest could), :func:`sample_component_pair`'s fallback
    clears a cell, which the returned layout shows.

    Args:
      key: a PRNG key.
      config: static; a single family's config or a :class:`MixtureConfig`.
      num_pairs: static int >= 1, the number of pairs P.

    Returns:
      :class:`FamilyPairs`: ``obstacles`` bool[H, W], ``start`` and ``goal`` int32[P, 2].
    """
    check_key(key)
    check_family(config)
    checks.check_int(num_pairs, "num_pairs", 1)
    k_obs, k_pairs = jax.random.split(key)
    if isinstance(config, MixtureConfig):  # as generate: the member's layout from split(k_obs)[1]
        k_member = jax.random.split(k_obs)[1]
        branches = [lambda k, f=f: _layout(k, k_pairs, f, num_pairs) for f in config.families]
        layout = jax.lax.switch(family_index(k_obs, config), branches, k_member)
        members = config.families
    else:
        layout, members = _layout(k_obs, k_pairs, config, num_pairs), (config,)
    obstacles, keys, trap_start, trap_goal, is_trap = layout
    if all(isinstance(f, BugTrapConfig) for f in members):
        return FamilyPairs(obstacles, trap_start, trap_goal)
    # One flood fill for every other member (a mixture compiles it once, not once per member).
    obs, start, goal = jax.vmap(
        lambda k: sample_component_pair(k, obstacles, config.corner_cutting)
    )(keys)
    # The fallback depends on the layout only: every pair returns the same obstacles.
    return FamilyPairs(
        jnp.where(is_trap, obstacles, obs[0]),
        jnp.where(is_trap, trap_start, start),
        jnp.where(is_trap, trap_goal, goal),
    )


def generate_map(key: jax.Array, config: FamilyConfig) -> GridMap:
    """One layout and one pair (``generate_pairs(key, config, 1)``).

    Args:
      key: a PRNG key.
      config: static; a single family's config or a :class:`MixtureConfig`.

    Returns:
      :class:`~vin_jax.domains.gridworld.GridMap`: ``obstacles`` bool[H, W], ``start`` and
      ``goal`` int32[2].
    """
    p = generate_pairs(key, config, 1)
    return GridMap(obstacles=p.obstacles, start=p.start[0], goal=p.goal[0])
