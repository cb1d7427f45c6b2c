"""Rooms worlds of any size: R x C square rooms inside one-cell walls, one-cell doorways.

Layout of ``rows x cols`` rooms of ``n x n`` cells (``n = room_size``, 15 by default; the grid is
``(n + 1) R + 1`` by ``(n + 1) C + 1`` cells, so 33 x 33 for 2 x 2 rooms, 129 x 129 for 8 x 8)::

    # # # # # # # # # # # # #      n = 3, R = 2, C = 3: 9 x 13 cells
    # 1 1 1 # 2 2 2 # 3 3 3 #      rooms are numbered 1..R*C row-major (room (i, j) is
    # 1 1 1 . 2 2 2 # 3 3 3 #      i * C + j + 1); the wall lines are rows and columns
    # 1 1 1 # 2 2 2 . 3 3 3 #      0 (mod n + 1); a wall crossing is never a door
    # . # # # # . # # . # # #
    # 4 4 4 . 5 5 5 # 6 6 6 #      '.' are doorways
    # 4 4 4 # 5 5 5 # 6 6 6 #
    # 4 4 4 # 5 5 5 . 6 6 6 #
    # # # # # # # # # # # # #

Segments: the ``n`` wall cells between two neighbouring rooms. The ``R (C - 1)`` vertical ones
(between room (i, j) and (i, j + 1)) come first, row-major, then the ``(R - 1) C`` horizontal ones
(between (i, j) and (i + 1, j)); segment s (1-based) has the cells :func:`segment_cells` lists,
in increasing row or column order. Each segment gets a number of doors uniform in
``[0, max_doors]`` at distinct cells, except that a random spanning tree of the room graph
(Prim's algorithm on i.i.d. uniform edge weights) keeps every room reachable: a tree segment's
count is uniform in ``[1, max_doors]``. So every pair of room cells is connected, and (start,
goal) is uniform over distinct room cells.

R = C = 2 with ``n = 15`` is the four-rooms layout of :mod:`vin_jax.domains.four_rooms` (the same
walls; :func:`four_rooms_segments` maps its segments to these; its generator differs: it allows
0-5 gaps and sealed rooms).

Every function is pure and jittable with the config static; :func:`generate` is vmappable over
keys. :func:`parse` reads the room and door images back from an obstacle image and
:func:`check_rooms_world` says, host-side, whether an obstacle image is a rooms world.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.core import checks
from vin_jax.domains import bfs
from vin_jax.domains import cells as sampler
from vin_jax.domains.prng import check_key

ROOM_SIZE: int = 15


@dataclasses.dataclass(frozen=True)
class RoomsConfig:
    """Static configuration of the rooms-world generator.

    Attributes:
      rows, cols: rooms per column and per row (R, C >= 1).
      room_size: n, the side of each square room (>= 2; the report's rooms: 15).
      max_doors: each segment gets 0..max_doors doors (1..max_doors on the spanning tree);
        at most ``room_size``.
      corner_cutting: allow diagonal moves past a blocked corner (see :mod:`vin_jax.core.moves`).
    """

    rows: int = 2
    cols: int = 2
    room_size: int = ROOM_SIZE
    max_doors: int = 3
    corner_cutting: bool = True

    def __post_init__(self):
        for name, least in (("rows", 1), ("cols", 1), ("room_size", 2), ("max_doors", 1)):
            v = getattr(self, name)
            checks.check_int(v, name, least)
        if self.max_doors > self.room_size:
            raise ValueError(
                f"max_doors: expected at most room_size = {self.room_size}, got {self.max_doors}"
            )
        if not isinstance(self.corner_cutting, bool):
            raise ValueError(f"corner_cutting: expected a bool, got {self.corner_cutting!r}")

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) of the grid."""
        return grid_shape(self.rows, self.cols, self.room_size)

    @property
    def num_rooms(self) -> int:
        return self.rows * self.cols

    @property
    def num_segments(self) -> int:
        return self.rows * (self.cols - 1) + (self.rows - 1) * self.cols


def grid_shape(rows: int, cols: int, room_size: int = ROOM_SIZE) -> tuple[int, int]:
    """The grid's size: (H, W) = ((n + 1) R + 1, (n + 1) C + 1).

    Args:
      rows: R, the rooms per column.
      cols: C, the rooms per row.
      room_size: n, the side of each square room.

    Returns:
      ``(H, W)``, a tuple of ints.
    """
    return (room_size + 1) * rows + 1, (room_size + 1) * cols + 1


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class RoomsMap:
    """One rooms world (S segments).

    Attributes:
      obstacles: bool[H, W], True on walls (doors are free).
      start, goal: int32[2], distinct room cells (never a door).
      room: int32[H, W], 1..R*C on room cells, 0 on walls and doors.
      door: int32[H, W], the segment (1..S) of each door cell, 0 elsewhere.
      num_doors: int32[S], the doors of each segment.
    """

    obstacles: jax.Array
    start: jax.Array
    goal: jax.Array
    room: jax.Array
    door: jax.Array
    num_doors: jax.Array


@functools.cache
def base_layout(rows: int, cols: int, n: int):
    """The static layout of ``rows x cols`` rooms of ``n x n`` cells, with no doors (cached).

    Args:
      rows: R, the rooms per column.
      cols: C, the rooms per row.
      n: the side of each square room.

    Returns:
      Read-only NumPy arrays ``(walls bool[H, W], room int32[H, W], cells int32[S, n, 2],
      ends int32[S, 2])``: the walls, the room (1..R*C) of each room cell, each segment's cells
      and the two rooms (1-based) each segment joins.
    """
    h, w = grid_shape(rows, cols, n)
    walls = np.zeros((h, w), bool)
    walls[:: n + 1, :] = True
    walls[:, :: n + 1] = True
    room = np.zeros((h, w), np.int32)
    for i in range(rows):
        for j in range(cols):
            r0, c0 = i * (n + 1) + 1, j * (n + 1) + 1
            room[r0 : r0 + n, c0 : c0 + n] = i * cols + j + 1
    t = np.arange(n)
    cells, ends = [], []
    for i in range(rows):
        for j in range(cols - 1):
            col = np.full(n, (j + 1) * (n + 1))
            cells.append(np.stack([i * (n + 1) + 1 + t, col], -1))
            ends.append([i * cols + j + 1, i * cols + j + 2])
    for i in range(rows - 1):
        for j in range(cols):
            row = np.full(n, (i + 1) * (n + 1))
            cells.append(np.stack([row, j * (n + 1) + 1 + t], -1))
            ends.append([i * cols + j + 1, (i + 1) * cols + j + 1])
    cells = np.asarray(cells, np.int32).reshape(-1, n, 2)
    ends = np.asarray(ends, np.int32).reshape(-1, 2)
    for a in (walls, room, cells, ends):
        a.setflags(write=False)
    return walls, room, cells, ends


def segment_cells(config: RoomsConfig) -> np.ndarray:
    """The (row, col) of each candidate door cell; row s - 1 is segment s.

    Args:
      config: :class:`RoomsConfig`.

    Returns:
      int32[S, n, 2] (read-only NumPy), n = ``config.room_size``.
    """
    return base_layout(config.rows, config.cols, config.room_size)[2]


def segment_rooms(config: RoomsConfig) -> np.ndarray:
    """The two rooms (1-based, ascending) each segment joins.

    Args:
      config: :class:`RoomsConfig`.

    Returns:
      int32[S, 2] (read-only NumPy).
    """
    return base_layout(config.rows, config.cols, config.room_size)[3]


def four_rooms_segments() -> np.ndarray:
    """The segment here (1-based) of each four-rooms segment s = 1..4.

    These are its 1|2, 2|3, 3|4 and 4|1 walls; four-rooms numbers its rooms clockwise, so its
    rooms 1, 2, 3, 4 are rooms 1, 2, 4, 3 here. The cells of each are in the same order.

    Returns:
      int32[4], index s - 1 the segment here of four-rooms segment s.
    """
    # here: 1 = rooms 1|2 (top vertical), 2 = 3|4 (bottom vertical), 3 = 1|3 (left horizontal),
    # 4 = 2|4 (right horizontal).
    return np.array([1, 4, 2, 3], np.int32)


def _spanning_tree(key: jax.Array, ends: np.ndarray, num_rooms: int) -> jax.Array:
    """bool[S]: the segments of a random spanning tree of the room graph (Prim, random weights)."""
    s = ends.shape[0]
    if s == 0:
        return jnp.zeros((0,), bool)
    weight = jax.random.uniform(key, (s,))
    a, b = jnp.asarray(ends[:, 0] - 1), jnp.asarray(ends[:, 1] - 1)

    def body(_, carry):
        in_tree, tree = carry
        crossing = in_tree[a] != in_tree[b]
        e = jnp.argmin(jnp.where(crossing, weight, jnp.inf))
        in_tree = in_tree.at[a[e]].set(True).at[b[e]].set(True)
        return in_tree, tree.at[e].set(True)

    init = (jnp.zeros(num_rooms, bool).at[0].set(True), jnp.zeros(s, bool))
    return jax.lax.fori_loop(0, num_rooms - 1, body, init)[1]


def sample_doors(key: jax.Array, config: RoomsConfig) -> jax.Array:
    """Which cells of each segment are doors (see the module docstring).

    Args:
      key: a PRNG key.
      config: static :class:`RoomsConfig`.

    Returns:
      bool[S, n], row s - 1 the doors of segment s; the rooms are connected.
    """
    check_key(key)
    _, _, cells, ends = base_layout(config.rows, config.cols, config.room_size)
    s, n = cells.shape[:2]
    k_tree, k_count, k_tree_count, k_perm = jax.random.split(key, 4)
    tree = _spanning_tree(k_tree, ends, config.num_rooms)
    count = jax.random.randint(k_count, (s,), 0, config.max_doors + 1)
    tree_count = jax.random.randint(k_tree_count, (s,), 1, config.max_doors + 1)
    count = jnp.where(tree, tree_count, count)
    ranks = jax.vmap(lambda k: jax.random.permutation(k, n))(jax.random.split(k_perm, s))
    return ranks < count[:, None]


def wall_layout(doors: jax.Array, config: RoomsConfig):
    """The walls with the given doors.

    Args:
      doors: bool[S, n], the doors of each segment.
      config: static :class:`RoomsConfig` the doors are laid out for.

    Returns:
      ``(obstacles bool[H, W], room int32[H, W], door int32[H, W], num_doors int32[S])``.
    """
    walls, room, cells, _ = base_layout(config.rows, config.cols, config.room_size)
    if doors.shape != cells.shape[:2] or doors.dtype != jnp.bool_:
        raise ValueError(
            f"doors: expected bool{list(cells.shape[:2])}, got {doors.dtype}{doors.shape}"
        )
    seg = jnp.arange(1, cells.shape[0] + 1, dtype=jnp.int32)[:, None]
    door = (
        jnp.zeros(walls.shape, jnp.int32)
        .at[cells[..., 0], cells[..., 1]]
        .set(jnp.where(doors, seg, 0))
    )
    obstacles = jnp.asarray(walls) & (door == 0)
    return obstacles, jnp.asarray(room), door, doors.sum(-1).astype(jnp.int32)


def sample_pair(key: jax.Array, room: jax.Array) -> tuple[jax.Array, jax.Array]:
    """A uniform pair of distinct room cells (the rooms are connected).

    Args:
      key: a PRNG key.
      room: int32[H, W], 1..R*C on room cells, 0 on walls and doors.

    Returns:
      ``(start, goal)``, int32[2] each.
    """
    check_key(key)
    k_goal, k_start = jax.random.split(key)
    in_room = room > 0
    goal = sampler.uniform_cell_from_key(k_goal, in_room)
    h, w = room.shape
    at_goal = (jnp.arange(h)[:, None] == goal[0]) & (jnp.arange(w)[None, :] == goal[1])
    return sampler.uniform_cell_from_key(k_start, in_room & ~at_goal), goal


def _check_config(config) -> None:
    if not isinstance(config, RoomsConfig):
        raise ValueError(f"config: expected a RoomsConfig, got {type(config).__name__}")


def generate(key: jax.Array, config: RoomsConfig = RoomsConfig()) -> RoomsMap:
    """Sample one rooms world: doors (connected rooms), then a (start, goal) pair of room cells.

    Args:
      key: a PRNG key.
      config: static :class:`RoomsConfig`.

    Returns:
      :class:`RoomsMap` (``obstacles`` bool[H, W], ``start``/``goal`` int32[2], ``room`` and
      ``door`` int32[H, W], ``num_doors`` int32[S]), (H, W) = ``config.shape``.
    """
    check_key(key)
    _check_config(config)
    k_doors, k_pair = jax.random.split(key)
    obstacles, room, door, num_doors = wall_layout(sample_doors(k_doors, config), config)
    start, goal = sample_pair(k_pair, room)
    return RoomsMap(obstacles, start, goal, room, door, num_doors)


def resample_pair(key: jax.Array, rmap: RoomsMap) -> RoomsMap:
    """The same walls with a new (start, goal) pair.

    Args:
      key: a PRNG key.
      rmap: one (unbatched) :class:`RoomsMap`.

    Returns:
      :class:`RoomsMap`, ``rmap`` with a new ``start`` and ``goal``.
    """
    start, goal = sample_pair(key, rmap.room)
    return dataclasses.replace(rmap, start=start, goal=goal)


def make_map(doors, start, goal, config: RoomsConfig) -> RoomsMap:
    """A map from explicit doors and a (start, goal) pair (for tests and figures).

    Args:
      doors: bool[S, n], the doors of each segment.
      start: int[2], (row, col) of the start (not checked).
      goal: int[2], (row, col) of the goal (not checked).
      config: :class:`RoomsConfig` the doors are laid out for.

    Returns:
      :class:`RoomsMap`.
    """
    _check_config(config)
    obstacles, room, door, num_doors = wall_layout(jnp.asarray(doors), config)
    return RoomsMap(
        obstacles, jnp.asarray(start, jnp.int32), jnp.asarray(goal, jnp.int32), room, door,
        num_doors,
    )  # fmt: skip


# ---------------------------------------------------------------------------------------------
# Reading a rooms world back from its obstacles.


def rooms_shape(shape: tuple[int, ...], room_size: int = ROOM_SIZE) -> tuple[int, int] | None:
    """(R, C) of a grid of ``shape`` laid out in rooms of ``room_size``, else None.

    Args:
      shape: ``[..., H, W]``, the grid's shape.
      room_size: n, the side of each square room.

    Returns:
      ``(R, C)``, or None if no rooms world of ``room_size`` rooms has that shape.
    """
    h, w = shape[-2:]
    p = room_size + 1
    if h < p + 1 or w < p + 1 or (h - 1) % p or (w - 1) % p:
        return None
    return (h - 1) // p, (w - 1) // p


def config_for(shape: tuple[int, ...], room_size: int = ROOM_SIZE, **kw) -> RoomsConfig:
    """The RoomsConfig of grids of ``shape``; ValueError if no rooms world has it.

    Args:
      shape: ``[..., H, W]``, the grid's shape.
      room_size: n, the side of each square room.
      **kw: further :class:`RoomsConfig` fields (e.g. ``corner_cutting``; not ``max_doors``).

    Returns:
      :class:`RoomsConfig` with ``rows``, ``cols``, ``room_size`` and ``max_doors=1``.
    """
    rc = rooms_shape(shape, room_size)
    if rc is None:
        raise ValueError(
            f"obstacles: a {shape[-2]}x{shape[-1]} grid is not a rooms world of {room_size}x"
            f"{room_size} rooms; expected ({room_size + 1} R + 1) x ({room_size + 1} C + 1) cells"
        )
    return RoomsConfig(rows=rc[0], cols=rc[1], room_size=room_size, max_doors=1, **kw)


def parse(obstacles: jax.Array, config: RoomsConfig) -> tuple[jax.Array, jax.Array, jax.Array]:
    """The rooms and doors of a rooms world's obstacles.

    Its doors are the free cells of its segments; jittable, no checks: see
    :func:`check_rooms_world`.

    Args:
      obstacles: bool[H, W], (H, W) = ``config.shape``.
      config: static :class:`RoomsConfig`.

    Returns:
      ``(room int32[H, W], door int32[H, W], num_doors int32[S])``, as :func:`wall_layout`.
    """
    walls, room, cells, _ = base_layout(config.rows, config.cols, config.room_size)
    doors = ~obstacles[cells[..., 0], cells[..., 1]]
    _, room, door, num = wall_layout(doors, config)
    return room, door, num


def check_rooms_world(
    obstacles: np.ndarray,
    room_size: int = ROOM_SIZE,
    name: str = "obstacles",
    connected: bool = False,
):
    """Host-side: raise ValueError unless every map of ``obstacles`` is a rooms world.

    A rooms world has the layout's walls, doors only on segment cells and obstacle-free rooms.

    Args:
      obstacles: bool[B, H, W] or bool[H, W].
      room_size: n, the side of each square room.
      name: the argument's name in the error message.
      connected: also require every room reachable from every other, as :func:`generate` makes
        them (the report's four rooms may seal a room off).

    Returns:
      :class:`RoomsConfig` of the maps' grid (``max_doors=1``).
    """
    obstacles = np.asarray(obstacles)
    if obstacles.dtype != np.bool_ or obstacles.ndim not in (2, 3):
        raise ValueError(f"{name}: expected bool[B, H, W], got {obstacles.dtype}{obstacles.shape}")
    obstacles = obstacles.reshape((-1,) + obstacles.shape[-2:])
    config = config_for(obstacles.shape, room_size)
    walls, room, cells, _ = base_layout(config.rows, config.cols, room_size)
    fixed = np.ones(walls.shape, bool)
    fixed[cells[..., 0], cells[..., 1]] = False
    bad = ((obstacles != walls) & fixed).any((1, 2))
    if bad.any():
        i = int(np.argmax(bad))
        r, c = np.argwhere((obstacles[i] != walls) & fixed)[0].tolist()
        raise ValueError(
            f"{name}: row {i} is not a rooms world: cell {(r, c)} is "
            f"{'free' if walls[r, c] else 'an obstacle'}; expected {config.rows}x{config.cols} "
            f"obstacle-free {room_size}x{room_size} rooms inside one-cell walls, doors only on "
            "the walls between two rooms"
        )
    if not connected:
        return config
    # Connected: BFS from one room cell reaches every room.
    corner = np.array([1, 1], np.int32)
    for i, obs in enumerate(obstacles):
        dist = bfs.numpy_bfs(obs, corner, True)
        if (dist[room > 0] >= bfs.UNREACHABLE).any():
            raise ValueError(
                f"{name}: row {i} is not a connected rooms world: some room has no doorway path "
                "to room 1"
            )
    return config
