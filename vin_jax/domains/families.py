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

The families:

* :class:`MazeConfig`: perfect mazes, width-1 corridors on the lattice of cells at even region
  coordinates (odd grid coordinates with a wall ring), carved by a randomized depth-first search
  or randomized Prim, both a fixed-size ``lax.fori_loop`` over the static cell count. Every free
  cell reaches every other, by exactly one 4-connected path (a tree).
* :class:`BugTrapConfig`: one U-shaped wall around the goal (or the start), its opening facing
  away from the other end, which lies behind the U's base: the BFS path has to go round.
* :class:`ForestConfig`: square blocks and discs of several sizes at random centres, up to an
  obstacle fraction drawn uniformly in a configured range (met exactly).
* :class:`WallsConfig`: straight walls across the map with one or several gaps each (random,
  alternating or shifting from wall to wall).
* :class:`MixtureConfig`: a family drawn per map (:func:`family_index`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import TypeAlias

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.domains.gridworld import GridMap
from vin_jax.domains.prng import check_key, random_words

# ---------------------------------------------------------------------------------------------
# Config checks shared by the families.


def _integer(config, name: str, low: int, high: int | None = None) -> int:
    v = getattr(config, name)
    if isinstance(v, bool) or not isinstance(v, int) or v < low or (high is not None and v > high):
        bound = f">= {low}" if high is None else f"in [{low}, {high}]"
        raise ValueError(f"{name}: expected an int {bound}, got {v!r}")
    return v


def _fraction(config, name: str, low: float = 0.0, high: float = 1.0) -> float:
    v = getattr(config, name)
    if isinstance(v, bool) or not isinstance(v, int | float) or not low <= v <= high:
        raise ValueError(f"{name}: expected a number in [{low}, {high}], got {v!r}")
    return float(v)


def _flag(config, name: str) -> None:
    if not isinstance(getattr(config, name), bool):
        raise ValueError(f"{name}: expected a bool, got {getattr(config, name)!r}")


def _choice(config, name: str, options: tuple[str, ...]) -> None:
    if getattr(config, name) not in options:
        raise ValueError(f"{name}: expected one of {options}, got {getattr(config, name)!r}")


def _grid(config, min_region: int, family: str) -> tuple[int, int]:
    """Check height, width, wall_ring and corner_cutting; the region's (height, width)."""
    ring = 2 if getattr(config, "wall_ring", False) is True else 0
    for name in ("height", "width"):
        v = getattr(config, name)
        if isinstance(v, bool) or not isinstance(v, int) or v - ring < min_region:
            extra = " (wall ring included)" if ring else ""
            raise ValueError(
                f"{name}: a {family} needs an int >= {min_region + ring}{extra}, got {v!r}"
            )
    _flag(config, "wall_ring")
    _flag(config, "corner_cutting")
    return config.height - ring, config.width - ring


def _region(config) -> tuple[int, int, int]:
    """(region height, region width, offset of the region in the grid: 1 with a wall ring)."""
    ring = int(config.wall_ring)
    return config.height - 2 * ring, config.width - 2 * ring, ring


def _finish(inner: jax.Array, config) -> jax.Array:
    """The region's obstacles as the grid's: padded with the wall ring if there is one."""
    return jnp.pad(inner, 1, constant_values=True) if config.wall_ring else inner


def _randint(bits: jax.Array, low, high) -> jax.Array:
    """int32 uniform in [low, high] (bounds may be traced, high >= low) from uniform uint32
    ``bits``; the modulo bias is below (high - low + 1) / 2**32."""
    low = jnp.asarray(low, jnp.int32)
    span = (jnp.asarray(high, jnp.int32) - low + 1).astype(jnp.uint32)
    return low + (bits % jnp.maximum(span, jnp.uint32(1))).astype(jnp.int32)


def _unit(bits: jax.Array) -> jax.Array:
    """float32 uniform in [0, 1) from uint32 ``bits`` (their 24 high bits: exact)."""
    return (bits >> 8).astype(jnp.float32) * 2.0**-24


def _pick_cell(bits: jax.Array, mask: jax.Array) -> jax.Array:
    """A uniformly random True cell of ``mask`` (bool[H, W]) as int32[2]; cell 0 if none."""
    w = mask.shape[1]
    flat = mask.reshape(-1)
    k = bits % jnp.maximum(flat.sum(dtype=jnp.uint32), jnp.uint32(1))
    cell = jnp.argmax(jnp.cumsum(flat, dtype=jnp.uint32) > k)
    return jnp.stack([cell // w, cell % w]).astype(jnp.int32)


# ---------------------------------------------------------------------------------------------
# Mazes.

MAZE_ALGORITHMS: tuple[str, ...] = ("dfs", "prim")


@dataclasses.dataclass(frozen=True)
class MazeConfig:
    """Static configuration of the maze generator.

    Attributes:
      height, width: grid size (the region, the grid less its ring, needs >= 3 x 3). The maze's
        cells are the region cells at even (row, col); the corridor cells between them are
        opened as the search carves; with an even region size the last row (column) is all wall.
      algorithm: "dfs" (randomized depth-first search, the recursive backtracker: long winding
        corridors, few dead ends) or "prim" (randomized Prim, a uniformly random edge out of the
        carved tree at each step: many short dead ends).
      wall_ring: the border cells are obstacles and the maze fills the inner cells.
      corner_cutting: the moves' corner rule, for the pairs of :func:`generate_pairs`.
    """

    height: int = 20
    width: int = 20
    algorithm: str = "dfs"
    wall_ring: bool = False
    corner_cutting: bool = True

    def __post_init__(self):
        _grid(self, 3, "maze")
        _choice(self, "algorithm", MAZE_ALGORITHMS)

    @property
    def lattice(self) -> tuple[int, int]:
        """(rows, cols) of the maze's cells."""
        h, w, _ = _region(self)
        return (h + 1) // 2, (w + 1) // 2


def _lattice_neighbours(rows: int, cols: int) -> np.ndarray:
    """int32[rows * cols, 4]: the cell N, S, E, W of each lattice cell, -1 off the lattice."""
    r, c = np.divmod(np.arange(rows * cols), cols)
    out = []
    for dr, dc in ((-1, 0), (1, 0), (0, 1), (0, -1)):
        nr, nc = r + dr, c + dc
        ok = (nr >= 0) & (nr < rows) & (nc >= 0) & (nc < cols)
        out.append(np.where(ok, nr * cols + nc, -1))
    return np.stack(out, 1).astype(np.int32)


def _carve(free: jax.Array, a: jax.Array, b: jax.Array, cols: int, on: jax.Array) -> jax.Array:
    """Open the corridor cell between lattice cells ``a`` and ``b`` (flat indices) if ``on``."""
    r = a // cols + b // cols  # the midpoint of (2 ra, 2 ca) and (2 rb, 2 cb)
    c = a % cols + b % cols
    return free.at[r, c].set(free[r, c] | on)


def _maze_dfs(bits: jax.Array, rows: int, cols: int) -> jax.Array:
    n = rows * cols
    nbrs = jnp.asarray(_lattice_neighbours(rows, cols))
    start = (bits[0] % jnp.uint32(n)).astype(jnp.int32)
    free = _lattice_free(rows, cols)
    visited = jnp.zeros(n, bool).at[start].set(True)
    stack = jnp.zeros(n, jnp.int32).at[0].set(start)

    def body(t, carry):
        free, visited, stack, sp = carry
        top = stack[jnp.maximum(sp - 1, 0)]
        nb = nbrs[top]
        ok = (nb >= 0) & ~visited[jnp.maximum(nb, 0)] & (sp > 0)
        count = ok.sum(dtype=jnp.uint32)
        k = bits[t + 1] % jnp.maximum(count, jnp.uint32(1))
        nxt = nb[jnp.argmax(jnp.cumsum(ok, dtype=jnp.uint32) > k)]
        push = count > 0
        nxt = jnp.where(push, nxt, top)
        free = _carve(free, top, nxt, cols, push)
        visited = visited.at[nxt].set(True)
        stack = stack.at[jnp.minimum(sp, n - 1)].set(
            jnp.where(push, nxt, stack[jnp.minimum(sp, n - 1)])
        )
        sp = jnp.where(push, sp + 1, jnp.maximum(sp - 1, 0))
        return free, visited, stack, sp

    # n - 1 pushes and at most n - 1 pops before the last push: 2n - 2 steps carve every cell.
    carry = (free, visited, stack, jnp.int32(1))
    return jax.lax.fori_loop(0, max(2 * n - 2, 0), body, carry)[0]


def _maze_prim(bits: jax.Array, rows: int, cols: int) -> jax.Array:
    n = rows * cols
    nbrs = jnp.asarray(_lattice_neighbours(rows, cols))
    start = (bits[0] % jnp.uint32(n)).astype(jnp.int32)
    free = _lattice_free(rows, cols)
    visited = jnp.zeros(n, bool).at[start].set(True)

    def body(t, carry):
        free, visited = carry
        edge = (nbrs >= 0) & visited[:, None] & ~visited[jnp.maximum(nbrs, 0)]
        flat = edge.reshape(-1)
        k = bits[t + 1] % jnp.maximum(flat.sum(dtype=jnp.uint32), jnp.uint32(1))
        e = jnp.argmax(jnp.cumsum(flat, dtype=jnp.uint32) > k)
        a, b = (e // 4).astype(jnp.int32), nbrs[e // 4, e % 4]
        free = _carve(free, a, b, cols, jnp.bool_(True))
        return free, visited.at[b].set(True)

    return jax.lax.fori_loop(0, n - 1, body, (free, visited))[0]


def _lattice_free(rows: int, cols: int) -> jax.Array:
    """bool[2 rows, 2 cols]: the lattice cells (even, even) free, every other cell a wall."""
    r = jnp.arange(2 * rows)[:, None]
    c = jnp.arange(2 * cols)[None, :]
    return (r % 2 == 0) & (c % 2 == 0)


def generate_maze(key: jax.Array, config: MazeConfig = MazeConfig()) -> jax.Array:
    """A perfect maze: obstacles bool[H, W] (see :class:`MazeConfig`)."""
    check_key(key)
    _check_config(config, MazeConfig)
    rows, cols = config.lattice
    h, w, _ = _region(config)
    bits = random_words(key, 2 * rows * cols)
    carve = _maze_dfs if config.algorithm == "dfs" else _maze_prim
    free = carve(bits, rows, cols)[:h, :w]
    return _finish(~free, config)


# ---------------------------------------------------------------------------------------------
# Bug traps.

TRAP_ENDS: tuple[str, ...] = ("goal", "start")


@dataclasses.dataclass(frozen=True)
class BugTrapConfig:
    """Static configuration of the bug-trap generator: one U-shaped wall per map.

    The U is the outline of a box less the inner cells of one side, its opening. The trapped end
    (``around``) is drawn uniformly from the cells inside the box; the other end uniformly from
    the cells behind the U's base (beyond the side opposite the opening, within the box's span),
    so the way between them goes round an arm: the BFS path is at least two moves longer than
    the straight-line (Chebyshev) distance. The box leaves at least one free cell between it and
    the region's edge on every side, so the way round always exists.

    Attributes:
      height, width: grid size (the region needs min(H, W) >= max(min_span + 4, min_depth + 3)).
      around: "goal" (the goal inside, the start behind) or "start" (the other way round).
      min_span, max_span: the trap's inner width across the opening, in cells (uniform; None:
        as wide as fits).
      min_depth, max_depth: the inner cells from the base to the opening (uniform; None: as deep
        as fits).
      wall_ring: the border cells are obstacles and the trap lies on the inner cells.
      corner_cutting: the moves' corner rule (a U's walls are 4-connected: no diagonal leaks).
    """

    height: int = 20
    width: int = 20
    around: str = "goal"
    min_span: int = 2
    max_span: int | None = None
    min_depth: int = 2
    max_depth: int | None = None
    wall_ring: bool = False
    corner_cutting: bool = True

    def __post_init__(self):
        span, depth = _integer(self, "min_span", 1), _integer(self, "min_depth", 1)
        h, w = _grid(self, max(span + 4, depth + 3), "bug trap")
        _choice(self, "around", TRAP_ENDS)
        for name, low in (("max_span", span), ("max_depth", depth)):
            if getattr(self, name) is not None:
                _integer(self, name, low)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Trap:
    """One bug trap, in grid coordinates (int32 scalars).

    Attributes:
      top, left, bottom, right: the box whose outline is the U (inclusive).
      opening: the side left open, as a move index: 0 N (the top side), 1 S, 2 E, 3 W.
    """

    top: jax.Array
    left: jax.Array
    bottom: jax.Array
    right: jax.Array
    opening: jax.Array


def sample_trap(key: jax.Array, config: BugTrapConfig = BugTrapConfig()) -> Trap:
    """Draw one trap: its opening, size and place (see :class:`BugTrapConfig`)."""
    check_key(key)
    _check_config(config, BugTrapConfig)
    rh, rw, off = _region(config)
    words = random_words(key, 5)
    opening = (words[0] % jnp.uint32(4)).astype(jnp.int32)
    vertical = opening < 2  # N or S: the trap opens up or down; its depth runs along the rows
    along = jnp.where(vertical, rh, rw)  # the depth axis's region length
    across = jnp.where(vertical, rw, rh)
    span_hi = across - 4 if config.max_span is None else jnp.minimum(config.max_span, across - 4)
    depth_hi = along - 3 if config.max_depth is None else jnp.minimum(config.max_depth, along - 3)
    span = _randint(words[1], config.min_span, span_hi)
    depth = _randint(words[2], config.min_depth, depth_hi)
    # One free line around the box: the cells behind the base and the way round.
    a0 = _randint(words[3], 1, along - 2 - depth)
    c0 = _randint(words[4], 1, across - 3 - span)
    a1, c1 = a0 + depth, c0 + span + 1
    top, bottom = jnp.where(vertical, a0, c0) + off, jnp.where(vertical, a1, c1) + off
    left, right = jnp.where(vertical, c0, a0) + off, jnp.where(vertical, c1, a1) + off
    return Trap(top, left, bottom, right, opening)


def _by_side(side: jax.Array, n, s, e, w) -> jax.Array:
    """The image of the side (0 N, 1 S, 2 E, 3 W) ``side`` names."""
    return jnp.where(side == 0, n, jnp.where(side == 1, s, jnp.where(side == 2, e, w)))


def _trap_masks(trap: Trap, height: int, width: int) -> tuple[jax.Array, jax.Array, jax.Array]:
    """bool[H, W] (walls, inside, behind) of ``trap``."""
    r = jnp.arange(height)[:, None]
    c = jnp.arange(width)[None, :]
    rows_in = (r >= trap.top) & (r <= trap.bottom)
    cols_in = (c >= trap.left) & (c <= trap.right)
    box = rows_in & cols_in
    outline = box & ((r == trap.top) | (r == trap.bottom) | (c == trap.left) | (c == trap.right))
    rows_mid = (r > trap.top) & (r < trap.bottom)
    cols_mid = (c > trap.left) & (c < trap.right)
    o = trap.opening
    open_side = _by_side(
        o,
        (r == trap.top) & cols_mid,
        (r == trap.bottom) & cols_mid,
        (c == trap.right) & rows_mid,
        (c == trap.left) & rows_mid,
    )
    behind = _by_side(  # beyond the base, the side opposite the opening
        o,
        (r > trap.bottom) & cols_in,
        (r < trap.top) & cols_in,
        (c < trap.left) & rows_in,
        (c > trap.right) & rows_in,
    )
    walls = outline & ~open_side
    return walls, box & ~walls, behind & ~walls


def render_trap(trap: Trap, config: BugTrapConfig = BugTrapConfig()) -> jax.Array:
    """bool[H, W]: the wall ring (if any) and the trap's U."""
    walls, _, _ = _trap_masks(trap, config.height, config.width)
    ring = _finish(jnp.zeros(_region(config)[:2], bool), config)
    return ring | walls


def trap_cells(trap: Trap, config: BugTrapConfig = BugTrapConfig()) -> tuple[jax.Array, jax.Array]:
    """bool[H, W] (inside, behind): the cells inside the trap, and those behind its base (within
    the region), where :func:`trap_pair` draws the two ends."""
    _, inside, behind = _trap_masks(trap, config.height, config.width)
    ring = _finish(jnp.zeros(_region(config)[:2], bool), config)
    return inside & ~ring, behind & ~ring


def trap_pair(
    key: jax.Array, trap: Trap, config: BugTrapConfig = BugTrapConfig()
) -> tuple[jax.Array, jax.Array]:
    """(start int32[2], goal int32[2]): the ``config.around`` end uniform inside the trap, the
    other uniform behind its base."""
    check_key(key)
    _check_config(config, BugTrapConfig)
    inside, behind = trap_cells(trap, config)
    bits = random_words(key, 2)
    trapped, outer = _pick_cell(bits[0], inside), _pick_cell(bits[1], behind)
    return (outer, trapped) if config.around == "goal" else (trapped, outer)


def generate_bug_trap(key: jax.Array, config: BugTrapConfig = BugTrapConfig()) -> jax.Array:
    """A bug-trap layout: obstacles bool[H, W] (``render_trap(sample_trap(key, config))``)."""
    return render_trap(sample_trap(key, config), config)


# ---------------------------------------------------------------------------------------------
# Forests.


def _disc_area(radius: int) -> int:
    d = np.arange(-radius, radius + 1)
    return int(((d[:, None] ** 2 + d[None, :] ** 2) < radius * (radius + 1)).sum())


@dataclasses.dataclass(frozen=True)
class ForestConfig:
    """Static configuration of the forest generator: blocks and discs at random.

    Trees are drawn in order (centre uniform over the region, clipped at its edges): with
    probability ``disc_fraction`` a disc of radius uniform in [min_radius, max_radius] (the cells
    with ``dr**2 + dc**2 < r * (r + 1)``, as :mod:`vin_jax.domains.block_maps`), else a square
    block of side uniform in [min_block, max_block]. A tree is kept if the obstacle count stays
    within the map's target count, drawn uniformly over the counts whose fraction of the region
    lies in [min_density, max_density]; single-cell saplings at random free cells then make up
    any shortfall, so every map's obstacle fraction is exactly its target.

    Attributes:
      height, width: grid size (region >= 2 x 2).
      min_density, max_density: the obstacle fraction's range (of the region's cells), in [0, 0.9].
      disc_fraction: the probability that a tree is a disc.
      min_block, max_block: square blocks' side.
      min_radius, max_radius: discs' radius.
      wall_ring: the border cells are obstacles (not counted in the fraction).
      corner_cutting: the moves' corner rule, for the pairs of :func:`generate_pairs`.
    """

    height: int = 20
    width: int = 20
    min_density: float = 0.1
    max_density: float = 0.3
    disc_fraction: float = 0.5
    min_block: int = 1
    max_block: int = 3
    min_radius: int = 1
    max_radius: int = 2
    wall_ring: bool = False
    corner_cutting: bool = True

    def __post_init__(self):
        _grid(self, 2, "forest")
        lo = _fraction(self, "min_density", 0.0, 0.9)
        if _fraction(self, "max_density", 0.0, 0.9) < lo:
            raise ValueError(f"max_density: expected >= min_density ({lo}), got {self.max_density}")
        _fraction(self, "disc_fraction")
        if _integer(self, "max_block", _integer(self, "min_block", 1)) > 64:
            raise ValueError(f"max_block: expected <= 64, got {self.max_block}")
        if _integer(self, "max_radius", _integer(self, "min_radius", 1)) > 32:
            raise ValueError(f"max_radius: expected <= 32, got {self.max_radius}")
        low, high = self.count_range
        if low > high:
            raise ValueError(
                f"min_density: no obstacle count of the {self.region_cells} region cells has a "
                f"fraction in [{self.min_density}, {self.max_density}]"
            )

    @property
    def region_cells(self) -> int:
        h, w, _ = _region(self)
        return h * w

    @property
    def count_range(self) -> tuple[int, int]:
        """The obstacle counts allowed: [ceil(min_density * cells), floor(max_density * cells)]."""
        n = self.region_cells
        return math.ceil(self.min_density * n - 1e-9), math.floor(self.max_density * n + 1e-9)

    @property
    def num_slots(self) -> int:
        """Trees drawn per map: twice the maximum count over the mean tree area (at least 8)."""
        blocks = np.mean([s * s for s in range(self.min_block, self.max_block + 1)])
        discs = np.mean([_disc_area(r) for r in range(self.min_radius, self.max_radius + 1)])
        area = self.disc_fraction * discs + (1 - self.disc_fraction) * blocks
        return max(8, math.ceil(2 * self.count_range[1] / area))


def generate_forest(key: jax.Array, config: ForestConfig = ForestConfig()) -> jax.Array:
    """A forest: obstacles bool[H, W] (see :class:`ForestConfig`)."""
    check_key(key)
    _check_config(config, ForestConfig)
    h, w, _ = _region(config)
    b = config.num_slots
    words = random_words(key, 1 + 4 * b + h * w)
    low, high = config.count_range
    target = _randint(words[0], low, high)
    kind, row, col, size = words[1 : 1 + 4 * b].reshape(4, b)
    disc = _unit(kind) < config.disc_fraction
    row, col = _randint(row, 0, h - 1), _randint(col, 0, w - 1)
    radius = _randint(size, config.min_radius, config.max_radius)
    side = _randint(size, config.min_block, config.max_block)
    rr = jnp.arange(h)[:, None]
    cc = jnp.arange(w)[None, :]

    def body(i, obs):
        dr, dc = rr - row[i], cc - col[i]
        in_disc = dr**2 + dc**2 < radius[i] * (radius[i] + 1)
        lo = -((side[i] - 1) // 2)
        in_block = (dr >= lo) & (dr < lo + side[i]) & (dc >= lo) & (dc < lo + side[i])
        new = obs | jnp.where(disc[i], in_disc, in_block)
        return jnp.where(new.sum() <= target, new, obs)

    obs = jax.lax.fori_loop(0, b, body, jnp.zeros((h, w), bool))
    # Saplings: the free cells of lowest random priority make up the shortfall.
    deficit = target - obs.sum()
    priority = jnp.where(obs.reshape(-1), jnp.uint32(0xFFFFFFFF), words[1 + 4 * b :])
    order = jnp.argsort(priority, stable=True)
    rank = jnp.zeros(h * w, jnp.int32).at[order].set(jnp.arange(h * w, dtype=jnp.int32))
    obs = obs | (rank < deficit).reshape(h, w)
    return _finish(obs, config)


# ---------------------------------------------------------------------------------------------
# Walls with gaps.

WALL_ORIENTATIONS: tuple[str, ...] = ("horizontal", "vertical", "any")
GAP_LAYOUTS: tuple[str, ...] = ("random", "alternating", "shifting")


@dataclasses.dataclass(frozen=True)
class WallsConfig:
    """Static configuration of the walls-with-gaps generator.

    ``n`` walls (uniform in [min_walls, max_walls]), each a full row (or column) of the region,
    evenly spaced with a random jitter that keeps a free line between walls and at the region's
    edges; each wall has ``g`` gaps (uniform in [min_gaps, max_gaps]) of ``gap_width`` cells.
    Nothing else is blocked, so every free cell reaches every other.

    Attributes:
      height, width: grid size (the region's side across the walls >= 2 * max_walls + 1, along
        them >= gap_width).
      min_walls, max_walls: the number of walls.
      min_gaps, max_gaps: gaps per wall (they may overlap).
      gap_width: cells per gap.
      orientation: "horizontal" (walls are rows), "vertical" (columns) or "any" (drawn per map).
      gap_layout: where each wall's first gap is: "random" (uniform along the wall),
        "alternating" (at the start and the end of the walls in turn, a serpentine) or
        "shifting" (a random first place, moved by one random step from wall to wall, wrapping
        round); the other gaps are uniform along the wall.
      wall_ring: the border cells are obstacles and the walls span the inner cells.
      corner_cutting: the moves' corner rule, for the pairs of :func:`generate_pairs`.
    """

    height: int = 20
    width: int = 20
    min_walls: int = 1
    max_walls: int = 3
    min_gaps: int = 1
    max_gaps: int = 2
    gap_width: int = 1
    orientation: str = "any"
    gap_layout: str = "random"
    wall_ring: bool = False
    corner_cutting: bool = True

    def __post_init__(self):
        _integer(self, "max_walls", _integer(self, "min_walls", 1))
        _integer(self, "max_gaps", _integer(self, "min_gaps", 1))
        _integer(self, "gap_width", 1)
        _choice(self, "orientation", WALL_ORIENTATIONS)
        _choice(self, "gap_layout", GAP_LAYOUTS)
        _grid(self, max(2, self.gap_width), "walls map")
        h, w, _ = _region(self)
        need = 2 * self.max_walls + 1
        checks = {"horizontal": [(h, w, "height")], "vertical": [(w, h, "width")]}
        checks["any"] = checks["horizontal"] + checks["vertical"]
        for across, along, name in checks[self.orientation]:
            if across < need:
                raise ValueError(
                    f"max_walls: {self.max_walls} walls need a region of >= {need} cells across "
                    f"them, the {name} gives {across}"
                )
            if along < self.gap_width:
                raise ValueError(f"gap_width: {self.gap_width} exceeds the walls' length {along}")


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Walls:
    """The walls of one map, ``M = max_walls`` slots, in grid coordinates.

    Attributes:
      vertical: bool[], the walls are columns (else rows).
      active: bool[M], the slot is a wall of the map (a prefix).
      position: int32[M], each wall's row (or column).
      gap: bool[M, max(H, W)], the cells along each wall (its columns, or rows) left open.
    """

    vertical: jax.Array
    active: jax.Array
    position: jax.Array
    gap: jax.Array


def sample_walls(key: jax.Array, config: WallsConfig = WallsConfig()) -> Walls:
    """Draw one map's walls and gaps (see :class:`WallsConfig`)."""
    check_key(key)
    _check_config(config, WallsConfig)
    rh, rw, off = _region(config)
    m, g, gw = config.max_walls, config.max_gaps, config.gap_width
    length = max(config.height, config.width)
    words = random_words(key, 5 + m + m * (g + 1))
    if config.orientation == "any":
        vertical = (words[0] & jnp.uint32(1)) == 1
    else:
        vertical = jnp.bool_(config.orientation == "vertical")
    across = jnp.where(vertical, rw, rh)
    along = jnp.where(vertical, rh, rw)
    n = _randint(words[1], config.min_walls, config.max_walls)
    i = jnp.arange(m, dtype=jnp.int32)
    base = (i + 1) * (across + 1) // (n + 1) - 1
    jitter = jnp.maximum(((across + 1) // (n + 1) - 2) // 2, 0)
    position = base + _randint(words[5 : 5 + m], -jitter, jitter) + off
    # Gaps: slot 0 follows the layout, the others are uniform; slots past a wall's count unused.
    places = _randint(words[5 + m : 5 + m + m * g].reshape(m, g), 0, along - gw)
    count = _randint(words[5 + m + m * g :], config.min_gaps, config.max_gaps)
    if config.gap_layout == "alternating":
        at_end = ((i + (words[2] & jnp.uint32(1)).astype(jnp.int32)) % 2) == 1
        places = places.at[:, 0].set(jnp.where(at_end, along - gw, 0))
    elif config.gap_layout == "shifting":
        first = _randint(words[3], 0, along - gw)
        step = _randint(words[4], 1, jnp.maximum(along - gw, 1))
        places = places.at[:, 0].set((first + i * step) % (along - gw + 1))
    x = jnp.arange(length)[None, None, :] - off  # along-wall region coordinate
    used = jnp.arange(g)[None, :, None] < count[:, None, None]
    lo = places[:, :, None]
    gap = (used & (x >= lo) & (x < lo + gw)).any(1)
    return Walls(vertical, i < n, position.astype(jnp.int32), gap)


def render_walls(walls: Walls, config: WallsConfig = WallsConfig()) -> jax.Array:
    """bool[H, W]: the wall ring (if any) and the walls less their gaps."""
    h, w = config.height, config.width
    r = jnp.arange(h)[None, :, None]
    c = jnp.arange(w)[None, None, :]
    on = walls.active[:, None, None]
    pos = walls.position[:, None, None]
    rows = on & (r == pos) & ~walls.gap[:, None, :w]
    cols = on & (c == pos) & ~walls.gap[:, :h, None]
    blocked = jnp.where(walls.vertical, cols.any(0), rows.any(0))
    return _finish(jnp.zeros(_region(config)[:2], bool), config) | blocked


def generate_walls(key: jax.Array, config: WallsConfig = WallsConfig()) -> jax.Array:
    """A walls-with-gaps layout: obstacles bool[H, W] (``render_walls(sample_walls(...))``)."""
    return render_walls(sample_walls(key, config), config)


# ---------------------------------------------------------------------------------------------
# Mixtures.

SingleFamilyConfig: TypeAlias = MazeConfig | BugTrapConfig | ForestConfig | WallsConfig


@dataclasses.dataclass(frozen=True)
class MixtureConfig:
    """A family drawn per map.

    Attributes:
      families: the member configs (one grid size, wall ring and corner rule; no mixtures);
        default: the four families' defaults (20 x 20).
      weights: the probability of each member (normalised; None: uniform).
    """

    families: tuple[SingleFamilyConfig, ...] = dataclasses.field(
        default_factory=lambda: (MazeConfig(), BugTrapConfig(), ForestConfig(), WallsConfig())
    )
    weights: tuple[float, ...] | None = None

    def __post_init__(self):
        if not isinstance(self.families, tuple) or not self.families:
            raise ValueError(
                f"families: expected a non-empty tuple of configs, got {self.families!r}"
            )
        for f in self.families:
            if not isinstance(f, SINGLE_FAMILIES):
                raise ValueError(
                    f"families: expected configs of {[c.__name__ for c in SINGLE_FAMILIES]}, "
                    f"got {type(f).__name__}"
                )
        first = self.families[0]
        for f in self.families[1:]:
            for name in ("height", "width", "wall_ring", "corner_cutting"):
                if getattr(f, name) != getattr(first, name):
                    raise ValueError(
                        f"families: every member needs the same {name}, got "
                        f"{getattr(first, name)!r} and {getattr(f, name)!r}"
                    )
        if self.weights is not None:
            ws = self.weights
            ok = isinstance(ws, tuple) and len(ws) == len(self.families)
            ok = ok and all(isinstance(x, int | float) and not isinstance(x, bool) for x in ws)
            if not ok or min(ws) < 0 or sum(ws) <= 0:
                raise ValueError(
                    f"weights: expected None or {len(self.families)} non-negative numbers with a "
                    f"positive sum, got {ws!r}"
                )

    @classmethod
    def of_size(
        cls, height: int, width: int, wall_ring: bool = False, corner_cutting: bool = True
    ) -> MixtureConfig:
        """The four families with their default settings, uniformly, at one grid size."""
        kw = dict(height=height, width=width, wall_ring=wall_ring, corner_cutting=corner_cutting)
        return cls(tuple(c(**kw) for c in SINGLE_FAMILIES))

    @property
    def height(self) -> int:
        return self.families[0].height

    @property
    def width(self) -> int:
        return self.families[0].width

    @property
    def wall_ring(self) -> bool:
        return self.families[0].wall_ring

    @property
    def corner_cutting(self) -> bool:
        return self.families[0].corner_cutting

    @property
    def probabilities(self) -> tuple[float, ...]:
        ws = self.weights or (1.0,) * len(self.families)
        return tuple(float(x) / float(sum(ws)) for x in ws)


SINGLE_FAMILIES: tuple[type, ...] = (MazeConfig, BugTrapConfig, ForestConfig, WallsConfig)
FamilyConfig: TypeAlias = SingleFamilyConfig | MixtureConfig
# Family name -> config class.
FAMILIES: dict[str, type] = {
    "maze": MazeConfig,
    "bug_trap": BugTrapConfig,
    "forest": ForestConfig,
    "walls": WallsConfig,
    "mixture": MixtureConfig,
}


def family_index(key: jax.Array, config: MixtureConfig) -> jax.Array:
    """int32[]: the member of ``config.families`` that :func:`generate` draws for ``key``."""
    check_key(key)
    _check_config(config, MixtureConfig)
    u = _unit(random_words(jax.random.split(key)[0], 1)[0])
    cum = jnp.asarray(np.cumsum(config.probabilities)[:-1], jnp.float32)
    return jnp.searchsorted(cum, u, side="right").astype(jnp.int32)


def _check_config(config, cls) -> None:
    if not isinstance(config, cls):
        raise ValueError(f"config: expected a {cls.__name__}, got {type(config).__name__}")


_GENERATORS = {
    MazeConfig: generate_maze,
    BugTrapConfig: generate_bug_trap,
    ForestConfig: generate_forest,
    WallsConfig: generate_walls,
}


def _check_family(config) -> None:
    if not isinstance(config, tuple(FAMILIES.values())):
        raise ValueError(
            f"config: expected one of {[c.__name__ for c in FAMILIES.values()]}, "
            f"got {type(config).__name__}"
        )


def generate(key: jax.Array, config: FamilyConfig) -> jax.Array:
    """One map of ``config``'s family: obstacles bool[H, W].

    A mixture draws its member with :func:`family_index` and the member's map from
    ``jax.random.split(key)[1]``."""
    check_key(key)
    _check_family(config)
    if isinstance(config, MixtureConfig):
        k_map = jax.random.split(key)[1]
        branches = [lambda k, f=f: generate(k, f) for f in config.families]
        return jax.lax.switch(family_index(key, config), branches, k_map)
    return _GENERATORS[type(config)](key, config)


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
    """:func:`vin_jax.domains.gridworld.sample_pair` by flood fill: the same pair for the same key
    and layout (the goal uniform over free cells with a legal move, the start uniform over the
    other cells of its component), and the same fallback (no free cell with a legal move: the cell
    below, or above, the first free cell is cleared). Cheap to compile: no distance map.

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
    goal = _pick_cell(bits[0], movable)
    at_goal = (jnp.arange(h)[:, None] == goal[0]) & (jnp.arange(w)[None, :] == goal[1])

    def grow(carry):
        reached, _ = carry
        new = reached | (_neighbours(reached, corner_cutting) & free)
        return new, jnp.any(new != reached)

    reached, _ = jax.lax.while_loop(lambda c: c[1], grow, (at_goal, jnp.bool_(True)))
    start = _pick_cell(bits[1], reached & ~at_goal)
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
    """A layout, ``generate(split(key)[0], config)``, and ``num_pairs`` pairs on it placed as its
    family defines them (see the module docstring), pair ``j`` from ``split(split(key)[1], P)[j]``.

    Should a layout have no free cell with a legal move (only a very dense forest could),
    :func:`sample_component_pair`'s fallback clears a cell, which the returned layout shows."""
    check_key(key)
    _check_family(config)
    if isinstance(num_pairs, bool) or not isinstance(num_pairs, int) or num_pairs < 1:
        raise ValueError(f"num_pairs: expected an int >= 1, got {num_pairs!r}")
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
    """One layout and one pair, as the grid world's :class:`~vin_jax.domains.gridworld.GridMap`
    (``generate_pairs(key, config, 1)``)."""
    p = generate_pairs(key, config, 1)
    return GridMap(obstacles=p.obstacles, start=p.start[0], goal=p.goal[0])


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
