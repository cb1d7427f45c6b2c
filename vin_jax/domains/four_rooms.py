"""The four-rooms domain of the paper (section 2.5.2): generator and room/gap bookkeeping.

Layout of a ``size x size`` grid (``size`` odd, ``m = size // 2``; here size 9, m 4)::

    # # # # # # # # #        row 0 and row size-1, col 0 and col size-1: the outer wall
    # 1 1 1 # 2 2 2 #        col m, rows 1..m-1:        segment 1, between rooms 1 and 2
    # 1 1 1 . 2 2 2 #        row m, cols m+1..size-2:   segment 2, between rooms 2 and 3
    # 1 1 1 # 2 2 2 #        col m, rows m+1..size-2:   segment 3, between rooms 3 and 4
    # # . # # . # # #        row m, cols 1..m-1:        segment 4, between rooms 4 and 1
    # 4 4 4 # 3 3 3 #        (m, m) is the wall crossing: never a gap
    # 4 4 4 . 3 3 3 #
    # 4 4 4 # 3 3 3 #        rooms are numbered 1..4 clockwise from the top-left;
    # # # # # # # # #        '.' are gaps (one in each segment here)

Each segment has ``L = m - 1 = (size - 3) // 2`` cells, indexed 0..L-1 in increasing row (vertical
segments) or column (horizontal segments) order; :func:`segment_cells` gives their (row, col).
Each segment gets a number of gaps uniform in [0, max_gaps], at distinct positions (the first ``n``
ranks of a random permutation of its L cells). A segment without a gap seals its two rooms off from
each other; start and goal are sampled so that they are always connected.

Rooms and gaps. ``FourRoomsMap.room`` is 0 on walls *and* on gap cells, 1..4 on room cells. A gap
cell belongs to both rooms its segment joins (``SEGMENT_ROOMS``): :func:`room_masks` and
:func:`rooms_at` expose that membership (a room cell is in one room, a gap cell in two, a wall
cell in none); :func:`gap_rooms` gives the two rooms of each gap cell.

Start and goal are always room cells (never on a gap): the goal is uniform over room cells, the
start uniform over the room cells reachable from it (other than the goal).

Every function is pure and jittable; :func:`generate` is vmappable over keys (same key -> same map).
The paper's observation is ``vin_jax.domains.gridworld.observation(map.obstacles, position, map.goal)``.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.domains import bfs
from vin_jax.domains import cells as sampler
from vin_jax.domains.prng import check_key

NUM_ROOMS: int = 4
NUM_SEGMENTS: int = 4
# int32[4, 2]: row s - 1 holds the two rooms joined by segment s (1|2, 2|3, 3|4, 4|1).
SEGMENT_ROOMS: np.ndarray = np.array([[1, 2], [2, 3], [3, 4], [4, 1]], dtype=np.int32)
# int32[4, 2]: row r - 1 holds the segments of room r: [to its clockwise neighbour, to its
# counter-clockwise neighbour] (room 1: [1, 4], room 2: [2, 1], room 3: [3, 2], room 4: [4, 3]).
ROOM_SEGMENTS: np.ndarray = np.array([[1, 4], [2, 1], [3, 2], [4, 3]], dtype=np.int32)
for _a in (SEGMENT_ROOMS, ROOM_SEGMENTS):
    _a.setflags(write=False)


@dataclasses.dataclass(frozen=True)
class FourRoomsConfig:
    """Static configuration of the four-rooms generator.

    Attributes:
      size: the grid is size x size (paper: 33); odd and >= 7 (so each room is at least 2 x 2).
      max_gaps: each of the 4 wall segments gets a number of gaps uniform in [0, max_gaps]
        (paper: 5); at most the segment length ``(size - 3) // 2``.
      corner_cutting: allow diagonal moves past a blocked corner (see :mod:`vin_jax.core.moves`).
    """

    size: int = 33
    max_gaps: int = 5
    corner_cutting: bool = True

    def __post_init__(self):
        if not isinstance(self.size, int) or self.size < 7 or self.size % 2 == 0:
            raise ValueError(f"size: expected an odd int >= 7, got {self.size!r}")
        seg = (self.size - 3) // 2
        if not isinstance(self.max_gaps, int) or not 0 <= self.max_gaps <= seg:
            raise ValueError(
                f"max_gaps: expected an int in [0, {seg}] (the segment length of a "
                f"{self.size}x{self.size} grid), got {self.max_gaps!r}"
            )
        if not isinstance(self.corner_cutting, bool):
            raise ValueError(f"corner_cutting: expected a bool, got {self.corner_cutting!r}")

    @property
    def segment_length(self) -> int:
        """L, the number of cells of each wall segment (candidate gap positions)."""
        return (self.size - 3) // 2


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class FourRoomsMap:
    """One four-rooms instance (H = W = size, L = segment length).

    Attributes:
      obstacles: bool[H, W], True on walls (gaps are free).
      start: int32[2], the agent's (row, col): a room cell, reachable from ``goal``.
      goal: int32[2], the goal's (row, col): a room cell, distinct from ``start``.
      room: int32[H, W], 1..4 on room cells, 0 on walls and on gap cells.
      gap_segment: int32[H, W], the segment id (1..4) on gap cells, 0 elsewhere.
      num_gaps: int32[4], the number of gaps of segment s at index s - 1 (each in [0, max_gaps]).
    """

    obstacles: jax.Array
    start: jax.Array
    goal: jax.Array
    room: jax.Array
    gap_segment: jax.Array
    num_gaps: jax.Array

    @property
    def size(self) -> int:
        return int(self.obstacles.shape[-1])


@functools.cache
def _layout(size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Static (walls bool[H, W] with no gaps, room int32[H, W], segment cells int32[4, L, 2])."""
    m = size // 2
    walls = np.zeros((size, size), bool)
    walls[[0, -1], :] = walls[:, [0, -1]] = True
    walls[m, :] = walls[:, m] = True
    room = np.zeros((size, size), np.int32)
    room[1:m, 1:m], room[1:m, m + 1 : -1] = 1, 2
    room[m + 1 : -1, m + 1 : -1], room[m + 1 : -1, 1:m] = 3, 4
    t = np.arange(1, m)
    fixed = np.full(m - 1, m)
    cells = np.stack(
        [
            np.stack([t, fixed], -1),  # segment 1: col m, rows 1..m-1
            np.stack([fixed, m + t], -1),  # segment 2: row m, cols m+1..size-2
            np.stack([m + t, fixed], -1),  # segment 3: col m, rows m+1..size-2
            np.stack([fixed, t], -1),  # segment 4: row m, cols 1..m-1
        ]
    ).astype(np.int32)
    for a in (walls, room, cells):
        a.setflags(write=False)
    return walls, room, cells


def segment_cells(size: int) -> np.ndarray:
    """The (row, col) of each candidate gap cell; row s - 1 is segment s.

    Args:
      size: the grid's size (odd, >= 7).

    Returns:
      int32[4, L, 2] (read-only NumPy), ``L = (size - 3) // 2``.
    """
    FourRoomsConfig(size=size, max_gaps=0)
    return _layout(size)[2]


def _check_gaps(gaps) -> int:
    if not hasattr(gaps, "shape") or gaps.ndim != 2 or gaps.shape[0] != NUM_SEGMENTS:
        raise ValueError(f"gaps: expected bool[4, L], got shape {getattr(gaps, 'shape', None)}")
    if gaps.dtype != jnp.bool_:
        raise ValueError(f"gaps: expected dtype bool, got {gaps.dtype}")
    size = 2 * gaps.shape[1] + 3
    FourRoomsConfig(size=size, max_gaps=0)
    return size


def check_map(fmap, name: str = "fmap") -> None:
    """Raise ValueError unless ``fmap`` is one (unbatched) FourRoomsMap.

    Args:
      fmap: the value to check.
      name: the argument's name in the error message.

    Raises:
      ValueError: not a :class:`FourRoomsMap`, or a batched or non-square one.
    """
    if not isinstance(fmap, FourRoomsMap):
        raise ValueError(f"{name}: expected a FourRoomsMap, got {type(fmap).__name__}")
    if fmap.obstacles.ndim != 2 or fmap.obstacles.shape[0] != fmap.obstacles.shape[1]:
        raise ValueError(
            f"{name}: expected obstacles of shape [size, size], got {fmap.obstacles.shape} "
            "(vmap to batch)"
        )


def sample_gaps(key: jax.Array, config: FourRoomsConfig) -> jax.Array:
    """Which cells of each segment are gaps (uniform count, distinct positions).

    Args:
      key: a PRNG key.
      config: static :class:`FourRoomsConfig`.

    Returns:
      bool[4, L], row s - 1 the gaps of segment s (``L = config.segment_length``).
    """
    check_key(key)
    seg = config.segment_length
    k_count, k_perm = jax.random.split(key)
    count = jax.random.randint(k_count, (NUM_SEGMENTS,), 0, config.max_gaps + 1)
    ranks = jax.vmap(lambda k: jax.random.permutation(k, seg))(
        jax.random.split(k_perm, NUM_SEGMENTS)
    )
    return ranks < count[:, None]


def wall_layout(gaps: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """The walls with the given gaps.

    Args:
      gaps: bool[4, L], the gaps of each segment (size = 2L + 3).

    Returns:
      ``(obstacles bool[H, W], room int32[H, W], gap_segment int32[H, W], num_gaps int32[4])``.
    """
    size = _check_gaps(gaps)
    walls, room, cells = _layout(size)
    seg_id = jnp.arange(1, NUM_SEGMENTS + 1, dtype=jnp.int32)[:, None]
    gap_segment = (
        jnp.zeros((size, size), jnp.int32)
        .at[cells[..., 0], cells[..., 1]]
        .set(jnp.where(gaps, seg_id, 0))
    )
    obstacles = jnp.asarray(walls) & (gap_segment == 0)
    return obstacles, jnp.asarray(room), gap_segment, gaps.sum(-1).astype(jnp.int32)


def sample_pair(
    key: jax.Array, obstacles: jax.Array, room: jax.Array, corner_cutting: bool = True
) -> tuple[jax.Array, jax.Array]:
    """Sample a connected (start, goal) pair of distinct room cells.

    The goal is uniform over room cells (``room > 0``), the start uniform over the other room
    cells reachable from it (every room has at least 4 cells, so one always exists).

    Args:
      key: a PRNG key.
      obstacles: bool[H, W].
      room: int32[H, W], 1..4 on room cells, 0 elsewhere (:func:`wall_layout`).
      corner_cutting: static; see :mod:`vin_jax.core.moves`.

    Returns:
      ``(start, goal)``, int32[2] each.
    """
    check_key(key)
    if obstacles.ndim != 2 or room.shape != obstacles.shape:
        raise ValueError(
            f"obstacles, room: expected equal [H, W] shapes, got {obstacles.shape}, {room.shape}"
        )
    k_goal, k_start = jax.random.split(key)
    in_room = room > 0
    goal = sampler.uniform_cell_from_key(k_goal, in_room)
    dist = bfs.distance_map(obstacles, goal, corner_cutting)
    start = sampler.uniform_cell_from_key(k_start, in_room & (dist > 0) & (dist < bfs.UNREACHABLE))
    return start, goal


def make_map(gaps: jax.Array, start: jax.Array, goal: jax.Array) -> FourRoomsMap:
    """Build a map from explicit gaps and a (start, goal) pair.

    For hand-made maps (tests, figures). Start and goal should be room cells; when they are
    concrete this is checked (not their connectivity: see :func:`sample_pair`).

    Args:
      gaps: bool[4, L], the gaps of each segment (size = 2L + 3).
      start: int[2], (row, col) of the start.
      goal: int[2], (row, col) of the goal.

    Returns:
      :class:`FourRoomsMap` of size ``2L + 3``.
    """
    obstacles, room, gap_segment, num_gaps = wall_layout(gaps)
    start, goal = jnp.asarray(start, jnp.int32), jnp.asarray(goal, jnp.int32)
    size = obstacles.shape[0]
    for name, cell in (("start", start), ("goal", goal)):
        if cell.shape != (2,):
            raise ValueError(f"{name}: expected shape (2,) (row, col), got {cell.shape}")
        if not isinstance(cell, jax.core.Tracer):
            r, c = int(cell[0]), int(cell[1])
            if not (0 <= r < size and 0 <= c < size) or int(room[r, c]) == 0:
                raise ValueError(f"{name}: expected a room cell, got {(r, c)}")
    return FourRoomsMap(obstacles, start, goal, room, gap_segment, num_gaps)


def generate(key: jax.Array, config: FourRoomsConfig = FourRoomsConfig()) -> FourRoomsMap:
    """Sample one four-rooms map: gaps, then a connected (start, goal) pair of room cells.

    Args:
      key: a PRNG key.
      config: static :class:`FourRoomsConfig`.

    Returns:
      :class:`FourRoomsMap` (``obstacles`` bool[H, W], ``start``/``goal`` int32[2], ``room``,
      ``gap_segment`` int32[H, W], ``num_gaps`` int32[4]), H = W = ``config.size``.
    """
    check_key(key)
    if not isinstance(config, FourRoomsConfig):
        raise ValueError(f"config: expected a FourRoomsConfig, got {type(config).__name__}")
    k_gaps, k_pair = jax.random.split(key)
    obstacles, room, gap_segment, num_gaps = wall_layout(sample_gaps(k_gaps, config))
    start, goal = sample_pair(k_pair, obstacles, room, config.corner_cutting)
    return FourRoomsMap(obstacles, start, goal, room, gap_segment, num_gaps)


def resample_pair(key: jax.Array, fmap: FourRoomsMap, corner_cutting: bool = True) -> FourRoomsMap:
    """The same walls with a new (start, goal) pair (the paper's several pairs per map).

    Args:
      key: a PRNG key.
      fmap: one (unbatched) :class:`FourRoomsMap`.
      corner_cutting: static; see :mod:`vin_jax.core.moves`.

    Returns:
      :class:`FourRoomsMap`, ``fmap`` with a new ``start`` and ``goal``.
    """
    check_map(fmap)
    start, goal = sample_pair(key, fmap.obstacles, fmap.room, corner_cutting)
    return dataclasses.replace(fmap, start=start, goal=goal)


def room_masks(fmap: FourRoomsMap) -> jax.Array:
    """Each room's cells: its room cells plus the gaps of its segments.

    Args:
      fmap: one (unbatched) :class:`FourRoomsMap`.

    Returns:
      bool[4, H, W], row r - 1 room r's cells.
    """
    check_map(fmap)
    return jnp.stack(
        [
            (fmap.room == r)
            | (fmap.gap_segment == ROOM_SEGMENTS[r - 1, 0])
            | (fmap.gap_segment == ROOM_SEGMENTS[r - 1, 1])
            for r in range(1, NUM_ROOMS + 1)
        ]
    )


def rooms_at(fmap: FourRoomsMap, position: jax.Array) -> jax.Array:
    """The rooms ``position`` belongs to (one for a room cell, two for a gap, none for a wall).

    Args:
      fmap: one (unbatched) :class:`FourRoomsMap`.
      position: int[2], (row, col).

    Returns:
      bool[4], index r - 1 True if ``position`` is in room r.
    """
    position = jnp.asarray(position, jnp.int32)
    if position.shape != (2,):
        raise ValueError(f"position: expected shape (2,) (row, col), got {position.shape}")
    return room_masks(fmap)[:, position[0], position[1]]


def gap_rooms(fmap: FourRoomsMap) -> jax.Array:
    """The two rooms (ascending) each gap cell joins; 0 on non-gap cells.

    Args:
      fmap: one (unbatched) :class:`FourRoomsMap`.

    Returns:
      int32[H, W, 2].
    """
    check_map(fmap)
    table = np.concatenate([np.zeros((1, 2), np.int32), np.sort(SEGMENT_ROOMS, axis=1)])
    return jnp.asarray(table)[fmap.gap_segment]
