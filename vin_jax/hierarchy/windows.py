"""The sub-controllers' windows in the four-rooms domain (paper section 2.7).

Option o plans inside its room (``four_rooms_options``: its region is the room's cells plus the
gaps of the room's two segments). Its VIN sees a ``w x w`` window, ``w = m + 3`` (``m = size // 2``;
19 for size 33): the room's bounding box with its walls, and one more ring. Two input channels
(goal first, as in ``gridworld.observation`` without the agent):

    goal channel      the option's target cells (its segment's gaps; the goal option: the goal)
    obstacle channel  every window cell outside the option's region (walls, the other rooms, the
                      grid's outside): the sub-controller plans inside its room only

A translation-equivariant conv cannot tell one wall segment from another from the obstacles
alone, so the targets are marked; the sub-controller still has to find the nearest one and the
path to it. The window of room r has the same origin on every map (:func:`window_origins`); the
goal option's window is the goal's room. Cropping makes a sub-controller ~3x cheaper than a
full-grid input and hides nothing it could use: every cell outside would be an obstacle.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.domains import four_rooms as fr
from vin_jax.hierarchy import options as fo


def window_size(size: int) -> int:
    """w = size // 2 + 3: a room's bounding box (walls included) plus one ring.

    Args:
      size: int, the grid's size (H = W).

    Returns:
      int, the window size w.
    """
    return size // 2 + 3


def window_origins(size: int) -> np.ndarray:
    """Full-grid (row, col) of window cell (0, 0) for each room.

    Args:
      size: int, the grid's size (H = W).

    Returns:
      int32[5, 2] (NumPy): room r's origin at row r (row 0 unused).
    """
    m = size // 2
    return np.array([[-1, -1], [-1, -1], [-1, m - 1], [m - 1, m - 1], [m - 1, -1]], np.int32)


def option_rooms(fmap: fr.FourRoomsMap) -> jax.Array:
    """The room each option plans in (the goal option: the goal's room).

    Args:
      fmap: a :class:`~vin_jax.domains.four_rooms.FourRoomsMap` (one map).

    Returns:
      int32[9], rooms 1..4 in option order.
    """
    goal_room = jnp.maximum(fmap.room[fmap.goal[0], fmap.goal[1]], 1)
    return jnp.append(jnp.asarray(fo.OPTION_ROOM[:-1]), goal_room).astype(jnp.int32)


def crop(image: jax.Array, origin: jax.Array, w: int, fill) -> jax.Array:
    """``image[origin + (i, j)]`` for i, j < w; ``fill`` one cell off the grid.

    Args:
      image: [H, W, ...], any dtype.
      origin: int32[2], the full-grid (row, col) of the window's cell (0, 0) (at least -1).
      w: static int, the window size.
      fill: the value of the ring of cells just off the grid.

    Returns:
      [w, w, ...], the window, of ``image``'s dtype.
    """
    pad = [(1, 1), (1, 1)] + [(0, 0)] * (image.ndim - 2)
    padded = jnp.pad(image, pad, constant_values=fill)
    start = (origin[0] + 1, origin[1] + 1) + (0,) * (image.ndim - 2)
    return jax.lax.dynamic_slice(padded, start, (w, w) + image.shape[2:])


def paste(window: jax.Array, origin: jax.Array, size: int, fill) -> jax.Array:
    """The inverse of :func:`crop`: an image holding ``window`` at ``origin``.

    Args:
      window: [w, w, ...], any dtype.
      origin: int32[2], the full-grid (row, col) of the window's cell (0, 0) (at least -1).
      size: static int, the grid's size.
      fill: the value of the cells outside the window.

    Returns:
      [size, size, ...] of ``window``'s dtype.
    """
    canvas = jnp.full((size + 2, size + 2) + window.shape[2:], fill, window.dtype)
    start = (origin[0] + 1, origin[1] + 1) + (0,) * (window.ndim - 2)
    return jax.lax.dynamic_update_slice(canvas, window, start)[1:-1, 1:-1]


class OptionWindows(NamedTuple):
    """The 9 sub-controllers' inputs on one map (w = window size).

    Attributes:
      obstacles: bool[9, w, w], True outside the option's region.
      targets: bool[9, w, w], the option's target cells.
      origin: int32[9, 2], full-grid (row, col) of each window's cell (0, 0).
    """

    obstacles: jax.Array
    targets: jax.Array
    origin: jax.Array


def option_windows(fmap: fr.FourRoomsMap, model: fo.OptionModel | None = None) -> OptionWindows:
    """The sub-controllers' windows on ``fmap``.

    Args:
      fmap: a :class:`~vin_jax.domains.four_rooms.FourRoomsMap` (one map).
      model: a precomputed ``option_model`` of ``fmap`` (its regions and targets are read);
        None (default): computed here.

    Returns:
      An :class:`OptionWindows`: ``obstacles`` and ``targets`` bool[9, w, w], ``origin``
      int32[9, 2].
    """
    fr.check_map(fmap)
    size = fmap.size
    regions = fo.option_regions(fmap) if model is None else model.regions
    targets = fo.option_targets(fmap) if model is None else model.targets
    origin = jnp.asarray(window_origins(size))[option_rooms(fmap)]
    w = window_size(size)
    win = jax.vmap(lambda img, o, f: crop(img, o, w, f), in_axes=(0, 0, None))
    return OptionWindows(win(~regions, origin, True), win(targets, origin, False), origin)


def sub_observation(obstacles: jax.Array, targets: jax.Array) -> jax.Array:
    """The sub-controller's input: (goal channel = targets, obstacle channel).

    Args:
      obstacles: bool[..., w, w], True outside the option's region.
      targets: bool[..., w, w], the option's target cells.

    Returns:
      float32[..., w, w, 2].
    """
    return jnp.stack([targets, obstacles], axis=-1).astype(jnp.float32)


def maps_from_obstacles(obstacles: jax.Array, start: jax.Array, goal: jax.Array) -> fr.FourRoomsMap:
    """The FourRoomsMap of a four-rooms obstacle image (gaps are its free wall cells).

    Args:
      obstacles: bool[H, W], a four-rooms layout (H = W = size).
      start: int[2], (row, col) of the start.
      goal: int[2], (row, col) of the goal.

    Returns:
      A :class:`~vin_jax.domains.four_rooms.FourRoomsMap` (from
      :func:`~vin_jax.domains.four_rooms.make_map`).
    """
    cells = fr.segment_cells(obstacles.shape[-1])
    gaps = ~obstacles[cells[..., 0], cells[..., 1]]
    return fr.make_map(gaps, start, goal)
