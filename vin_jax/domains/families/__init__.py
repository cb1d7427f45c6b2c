"""Structured map families: mazes, bug traps, forests, walls with gaps, and mixtures of them.

Each family is a frozen config dataclass (static: pass it as a static argument under ``jit``) and
a pure generator, ``generate(key, config) -> obstacles bool[H, W]``, jittable and vmappable over
keys; the same key gives the same map. :func:`generate_pairs` adds (start, goal) pairs placed as
the family defines them: a bug trap puts the goal (or the start) inside the trap and the other
end behind it; every other family draws reachable pairs with :func:`sample_component_pair`, the
pairs of :func:`vin_jax.domains.gridworld.sample_pair` (the goal uniform over free cells with a
legal move, the start uniform over the cells that reach it, so both lie in one connected
component) found by flood fill, which compiles much faster than the packed BFS.

Borders as in the grid world: ``wall_ring=True`` makes the border cells obstacles and draws the
family on the (H - 2) x (W - 2) inner cells (its "region"); False draws it on the whole grid.

The families, one module each:

* :class:`MazeConfig` (:mod:`.maze`): perfect mazes, width-1 corridors on the lattice of cells at
  even region coordinates (odd grid coordinates with a wall ring), carved by a randomized
  depth-first search or randomized Prim, both a fixed-size ``lax.fori_loop`` over the static cell
  count. Every free cell reaches every other, by exactly one 4-connected path (a tree).
* :class:`BugTrapConfig` (:mod:`.bug_trap`): one U-shaped wall around the goal (or the start), its
  opening facing away from the other end, which lies behind the U's base: the BFS path has to go
  round.
* :class:`ForestConfig` (:mod:`.forest`): square blocks and discs of several sizes at random
  centres, up to an obstacle fraction drawn uniformly in a configured range (met exactly).
* :class:`WallsConfig` (:mod:`.walls`): straight walls across the map with one or several gaps
  each (random, alternating or shifting from wall to wall).
* :class:`MixtureConfig` (:mod:`.mixture`): a family drawn per map (:func:`family_index`); the
  module also holds the registry (``SINGLE_FAMILIES``, ``FAMILIES``, the ``FamilyConfig`` alias)
  and :func:`generate`, one map of any family.

:mod:`.pairs` places the (start, goal) pairs (:func:`generate_pairs`, :func:`generate_map`,
:func:`sample_component_pair`); :mod:`.common` holds the config checks and uniform draws the
families share. Every public name is re-exported here: import the package, not its modules.
"""

from vin_jax.domains.families.bug_trap import (
    TRAP_ENDS,
    BugTrapConfig,
    Trap,
    generate_bug_trap,
    render_trap,
    sample_trap,
    trap_cells,
    trap_pair,
)
from vin_jax.domains.families.forest import ForestConfig, generate_forest
from vin_jax.domains.families.maze import MAZE_ALGORITHMS, MazeConfig, generate_maze
from vin_jax.domains.families.mixture import (
    FAMILIES,
    SINGLE_FAMILIES,
    FamilyConfig,
    MixtureConfig,
    SingleFamilyConfig,
    family_index,
    generate,
)
from vin_jax.domains.families.pairs import (
    FamilyPairs,
    generate_map,
    generate_pairs,
    sample_component_pair,
)
from vin_jax.domains.families.walls import (
    GAP_LAYOUTS,
    WALL_ORIENTATIONS,
    Walls,
    WallsConfig,
    generate_walls,
    render_walls,
    sample_walls,
)

__all__ = [
    "FAMILIES",
    "GAP_LAYOUTS",
    "MAZE_ALGORITHMS",
    "SINGLE_FAMILIES",
    "TRAP_ENDS",
    "WALL_ORIENTATIONS",
    "BugTrapConfig",
    "FamilyConfig",
    "FamilyPairs",
    "ForestConfig",
    "MazeConfig",
    "MixtureConfig",
    "SingleFamilyConfig",
    "Trap",
    "Walls",
    "WallsConfig",
    "family_index",
    "generate",
    "generate_bug_trap",
    "generate_forest",
    "generate_map",
    "generate_maze",
    "generate_pairs",
    "generate_walls",
    "render_trap",
    "render_walls",
    "sample_component_pair",
    "sample_trap",
    "sample_walls",
    "trap_cells",
    "trap_pair",
]
