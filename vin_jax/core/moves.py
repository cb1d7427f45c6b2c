"""The 8 primitive moves of the grid domains and the pure transition function.

Coordinates are ``(row, col)`` with row 0 at the top. The move order is fixed and is the one the
original VIN data uses, so its labels need no remapping:

    index: 0   1   2   3   4    5    6    7
    move:  N   S   E   W   NE   NW   SE   SW

A move into an obstacle or off the grid is *blocked* (the agent stays where it is). A diagonal move
past a blocked corner (one of the two cardinal cells it passes is an obstacle or off the grid) is
allowed when ``corner_cutting=True`` (the default, as in the original VIN data) and blocked when it
is False. ``step``, the BFS expert and the options all use :func:`legal_moves`, so the rule is the
same everywhere.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

MOVE_NAMES: tuple[str, ...] = ("N", "S", "E", "W", "NE", "NW", "SE", "SW")
NUM_MOVES: int = 8
# int32[8, 2]: (d_row, d_col) of each move. A NumPy constant: usable as a static in jitted code.
MOVES: np.ndarray = np.array(
    [[-1, 0], [1, 0], [0, 1], [0, -1], [-1, 1], [-1, -1], [1, 1], [1, -1]], dtype=np.int32
)
# The move that undoes each move (N <-> S, E <-> W, NE <-> SW, NW <-> SE).
OPPOSITE: np.ndarray = np.array([1, 0, 3, 2, 7, 6, 5, 4], dtype=np.int32)


def check_obstacles(obstacles: jax.Array, name: str = "obstacles", min_size: int = 2) -> None:
    """Raise ValueError unless ``obstacles`` is bool[..., H, W] with H, W >= min_size.

    Args:
      obstacles: the map to check, expected bool[..., H, W].
      name: the argument's name, the start of the error message.
      min_size: int, the least H and W allowed.
    """
    if not hasattr(obstacles, "shape") or not hasattr(obstacles, "dtype"):
        raise ValueError(f"{name}: expected a bool array of shape [H, W], got {type(obstacles)}")
    if obstacles.ndim < 2:
        raise ValueError(f"{name}: expected shape [..., H, W], got shape {obstacles.shape}")
    if obstacles.dtype != jnp.bool_:
        raise ValueError(f"{name}: expected dtype bool, got {obstacles.dtype}")
    if min(obstacles.shape[-2:]) < min_size:
        raise ValueError(
            f"{name}: grid must be at least {min_size}x{min_size}, got {obstacles.shape[-2:]}"
        )


def as_bool_map(obstacles: Any, name: str = "obstacles") -> jax.Array:
    """``obstacles`` as a bool array: bool, or 0/1 numbers (integers or floats; 1: an obstacle).

    At trace time (under ``jit``/``vmap``) only the dtype is checked (bool, an integer or a float;
    a traced number map is read as ``!= 0``, a NaN cell as an obstacle); a concrete map's values
    are checked too: a NaN cell or a value other than 0 and 1 is a ValueError naming ``name``.

    Args:
      obstacles: bool[..., H, W], or integer/float 0/1 numbers of that shape (array-like).
      name: the argument's name, the start of the error message.

    Returns:
      bool[..., H, W], True where blocked.
    """
    if not hasattr(obstacles, "dtype"):
        obstacles = np.asarray(obstacles)
    dtype = np.dtype(obstacles.dtype)
    if dtype == np.bool_:
        return jnp.asarray(obstacles)
    if not (np.issubdtype(dtype, np.integer) or np.issubdtype(dtype, np.floating)):
        raise ValueError(f"{name}: expected bool (or 0/1 numbers), got dtype {dtype}")
    if not isinstance(obstacles, jax.core.Tracer):
        check_zero_one(np.asarray(obstacles), name)
    return jnp.asarray(obstacles) != 0


def check_zero_one(values: np.ndarray, name: str = "obstacles") -> None:
    """ValueError naming ``name`` and the first cell that is NaN or not 0 or 1 (NumPy).

    Args:
      values: a NumPy array of numbers, any shape.
      name: the argument's name, the start of the error message.
    """
    bad = ~np.isin(values, (0, 1))
    if bad.any():
        cell = tuple(int(i) for i in np.unravel_index(int(np.argmax(bad)), values.shape))
        what = "NaN" if np.isnan(values[cell]) else f"{values[cell].item()!r}"
        raise ValueError(
            f"{name}: expected bool (or 0/1 numbers), got {values.dtype}{values.shape} with "
            f"{what} at {cell}"
        )


def shift(x: jax.Array, dr: int, dc: int, fill) -> jax.Array:
    """The edge-safe shift of [..., H, W] images: ``out[..., r, c] = x[..., r + dr, c + dc]``.

    It never wraps around the edges, unlike ``jnp.roll``.

    Args:
      x: [..., H, W], any dtype.
      dr, dc: static ints, ``|dr|, |dc| <= 1``: the row and column offset of each cell's source.
      fill: the value of cells whose source is off the grid.

    Returns:
      [..., H, W], the shifted image, of ``x``'s dtype.
    """
    if abs(dr) > 1 or abs(dc) > 1:
        raise ValueError(f"shift: expected |dr|, |dc| <= 1, got ({dr}, {dc})")
    h, w = x.shape[-2:]
    pad = [(0, 0)] * (x.ndim - 2) + [(1, 1), (1, 1)]
    xp = jnp.pad(x, pad, constant_values=fill)
    return xp[..., 1 + dr : 1 + dr + h, 1 + dc : 1 + dc + w]


def legal_moves(obstacles: jax.Array, corner_cutting: bool = True) -> jax.Array:
    """Where each move is allowed: bool[..., H, W, 8] (False on obstacle cells too).

    Args:
      obstacles: bool[..., H, W], True where blocked.
      corner_cutting: static; allow diagonal moves past a blocked corner.

    Returns:
      bool[..., H, W, 8], True where move ``a`` (of :data:`MOVES`) is allowed from the cell.
    """
    check_obstacles(obstacles, min_size=1)
    free = ~obstacles
    out = []
    for dr, dc in MOVES.tolist():
        ok = free & shift(free, dr, dc, False)
        if not corner_cutting and dr != 0 and dc != 0:
            ok = ok & shift(free, dr, 0, False) & shift(free, 0, dc, False)
        out.append(ok)
    return jnp.stack(out, axis=-1)


def step(
    obstacles: jax.Array, position: jax.Array, action: jax.Array, corner_cutting: bool = True
) -> tuple[jax.Array, jax.Array]:
    """Apply one primitive move.

    Args:
      obstacles: bool[H, W].
      position: int32[2], (row, col) of the agent.
      action: int32[], a move index in [0, 8).
      corner_cutting: static; see the module docstring.

    Returns:
      ``(new_position int32[2], blocked bool[])``: a blocked move leaves the position unchanged.
    """
    check_obstacles(obstacles, min_size=1)
    if obstacles.ndim != 2:
        raise ValueError(f"obstacles: expected shape [H, W], got {obstacles.shape} (vmap to batch)")
    position = jnp.asarray(position)
    if position.shape != (2,):
        raise ValueError(f"position: expected shape (2,), got {position.shape}")
    h, w = obstacles.shape
    position = position.astype(jnp.int32)
    action = jnp.asarray(action, jnp.int32)
    delta = jnp.asarray(MOVES)[action]
    target = position + delta

    def free(p):
        inside = (p[0] >= 0) & (p[0] < h) & (p[1] >= 0) & (p[1] < w)
        return inside & ~obstacles[jnp.clip(p[0], 0, h - 1), jnp.clip(p[1], 0, w - 1)]

    ok = free(position) & free(target) & (action >= 0) & (action < NUM_MOVES)
    if not corner_cutting:
        diagonal = (delta[0] != 0) & (delta[1] != 0)
        corners = free(position + delta * jnp.array([1, 0])) & free(
            position + delta * jnp.array([0, 1])
        )
        ok = ok & (~diagonal | corners)
    return jnp.where(ok, target, position), ~ok
