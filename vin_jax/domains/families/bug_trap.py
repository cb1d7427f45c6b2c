"""Bug traps: :class:`BugTrapConfig`, the :class:`Trap` pytree and its sampling
(:func:`sample_trap`), rendering (:func:`render_trap`), cells (:func:`trap_cells`) and pairs
(:func:`trap_pair`). One U-shaped wall per map around the goal (or the start), its opening facing
away from the other end, which lies behind the U's base, so the BFS path has to go round;
:func:`generate_bug_trap` is the layout alone.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from vin_jax.domains import cells as sampler
from vin_jax.domains.families import common
from vin_jax.domains.prng import check_key, random_words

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
        span, depth = common.integer(self, "min_span", 1), common.integer(self, "min_depth", 1)
        h, w = common.grid(self, max(span + 4, depth + 3), "bug trap")
        common.choice(self, "around", TRAP_ENDS)
        for name, low in (("max_span", span), ("max_depth", depth)):
            if getattr(self, name) is not None:
                common.integer(self, name, low)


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
    """Draw one trap: its opening, size and place (see :class:`BugTrapConfig`).

    Args:
      key: a PRNG key.
      config: static :class:`BugTrapConfig`.

    Returns:
      :class:`Trap` of int32 scalars (the box ``top``, ``left``, ``bottom``, ``right`` and the
      ``opening`` side), in grid coordinates.
    """
    check_key(key)
    common.check_config(config, BugTrapConfig)
    rh, rw, off = common.region(config)
    words = random_words(key, 5)
    opening = (words[0] % jnp.uint32(4)).astype(jnp.int32)
    vertical = opening < 2  # N or S: the trap opens up or down; its depth runs along the rows
    along = jnp.where(vertical, rh, rw)  # the depth axis's region length
    across = jnp.where(vertical, rw, rh)
    span_hi = across - 4 if config.max_span is None else jnp.minimum(config.max_span, across - 4)
    depth_hi = along - 3 if config.max_depth is None else jnp.minimum(config.max_depth, along - 3)
    span = common.randint(words[1], config.min_span, span_hi)
    depth = common.randint(words[2], config.min_depth, depth_hi)
    # One free line around the box: the cells behind the base and the way round.
    a0 = common.randint(words[3], 1, along - 2 - depth)
    c0 = common.randint(words[4], 1, across - 3 - span)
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
    """The wall ring (if any) and the trap's U.

    Args:
      trap: :class:`Trap`, from :func:`sample_trap`.
      config: static :class:`BugTrapConfig` the trap was drawn with.

    Returns:
      bool[H, W], True where blocked.
    """
    walls, _, _ = _trap_masks(trap, config.height, config.width)
    ring = common.finish(jnp.zeros(common.region(config)[:2], bool), config)
    return ring | walls


def trap_cells(trap: Trap, config: BugTrapConfig = BugTrapConfig()) -> tuple[jax.Array, jax.Array]:
    """The cells inside the trap, and those behind its base (within the region).

    These are where :func:`trap_pair` draws the two ends.

    Args:
      trap: :class:`Trap`, from :func:`sample_trap`.
      config: static :class:`BugTrapConfig` the trap was drawn with.

    Returns:
      ``(inside, behind)``, bool[H, W] each.
    """
    _, inside, behind = _trap_masks(trap, config.height, config.width)
    ring = common.finish(jnp.zeros(common.region(config)[:2], bool), config)
    return inside & ~ring, behind & ~ring


def trap_pair(
    key: jax.Array, trap: Trap, config: BugTrapConfig = BugTrapConfig()
) -> tuple[jax.Array, jax.Array]:
    """A (start, goal) pair: the ``config.around`` end inside the trap, the other behind its base.

    Each end is uniform over its cells.

    Args:
      key: a PRNG key.
      trap: :class:`Trap`, from :func:`sample_trap`.
      config: static :class:`BugTrapConfig` the trap was drawn with.

    Returns:
      ``(start, goal)``, int32[2] each.
    """
    check_key(key)
    common.check_config(config, BugTrapConfig)
    inside, behind = trap_cells(trap, config)
    bits = random_words(key, 2)
    trapped, outer = sampler.uniform_cell(bits[0], inside), sampler.uniform_cell(bits[1], behind)
    return (outer, trapped) if config.around == "goal" else (trapped, outer)


def generate_bug_trap(key: jax.Array, config: BugTrapConfig = BugTrapConfig()) -> jax.Array:
    """A bug-trap layout (``render_trap(sample_trap(key, config))``).

    Args:
      key: a PRNG key.
      config: static :class:`BugTrapConfig`.

    Returns:
      bool[H, W], the obstacles.
    """
    return render_trap(sample_trap(key, config), config)
