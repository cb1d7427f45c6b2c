"""Options induced from the map of a rooms world, planned over as a semi-MDP.

The options are found from the obstacle image (:mod:`vin_jax.domains.rooms`), not listed by
hand. Every room has four walls, N, E, S, W (``DIRECTIONS``); an inner wall is a segment whose
free cells are doorways. A room's options, in *slots* ``k = 0 .. K - 1``:

- ``mode="door"``: one option per doorway: slot ``d * D + i`` is "go to the i-th doorway (in
  row/column order) of wall d" (``D = door_slots`` doorways per wall at most), slot ``4 D`` is
  "go to the goal" (only in the goal's room). ``K = 4 D + 1``.
- ``mode="segment"``: the report's options: slot d is "go to the nearest doorway of wall d"
  (every doorway of the wall is a target), slot 4 the goal. ``K = 5``. On 2 x 2 rooms these are
  the report's 9 four-rooms options (:data:`FOUR_ROOMS_SLOTS`, tested against
  :mod:`vin_jax.hierarchy.options`).

An option of room r may start and move in the room's *region*: its cells and its doorways (a
doorway is in both rooms it joins). Its targets are its doorways (or the goal). Every room looks
the same from inside, so one sub-controller (:mod:`vin_jax.hierarchy.rooms_controller`) plans every
option of every room, on the room's *window*: the ``(n + 4) x (n + 4)`` box of the room, its walls
and one ring (19 x 19 for 15 x 15 rooms), with the option's targets in the goal channel and
everything outside its region in the obstacle channel (translation: one network for all rooms).
A sub-controller's action map holds a move 0..7 or ``STOP`` (8) at every window cell.

Planning over these options (their models, the value iteration over decision states, the
per-map cache and the executor's tabular context) is :mod:`vin_jax.hierarchy.rooms_plan`. The
report's four rooms read their options' model from here (:func:`four_rooms_windows`).

All functions are pure and jittable with the static :class:`OptionSpec`; vmap over maps.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.domains import bfs
from vin_jax.domains import rooms as rw

UNREACHABLE = bfs.UNREACHABLE
STOP: int = 8  # the sub-controller's "terminate here" action, after the 8 moves
DIRECTIONS: tuple[str, ...] = ("N", "E", "S", "W")
MODES = ("door", "segment")
# The report's 9 four-rooms options (vin_jax.hierarchy.options order) as (room here, wall)
# slots of mode "segment" on 2 x 2 rooms (four-rooms rooms 1, 2, 3, 4 are rooms 1, 2, 4, 3 here,
# 0-based 0, 1, 3, 2); the goal option is slot 4 of the goal's room.
FOUR_ROOMS_SLOTS: np.ndarray = np.array(
    [[0, 1], [0, 2], [1, 2], [1, 3], [3, 3], [3, 0], [2, 0], [2, 1]], np.int32
)
FOUR_ROOMS_SLOTS.setflags(write=False)


@dataclasses.dataclass(frozen=True)
class OptionSpec:
    """The static shape of the induced options on R x C rooms of n x n cells.

    Attributes:
      rows, cols, room_size: the rooms world.
      mode: "door" (one option per doorway) or "segment" (one per wall, the report's).
      door_slots: D, doorways per wall with an option of their own (mode "door"); a wall with
        more is refused by :func:`check_door_counts`.
    """

    rows: int
    cols: int
    room_size: int = rw.ROOM_SIZE
    mode: str = "door"
    door_slots: int = 5

    def __post_init__(self):
        rw.RoomsConfig(self.rows, self.cols, self.room_size, 1)
        if self.mode not in MODES:
            raise ValueError(f"mode: expected one of {MODES}, got {self.mode!r}")
        d = self.door_slots
        top = self.room_size if self.mode == "door" else d
        if isinstance(d, bool) or not isinstance(d, int) or not 1 <= d <= top:
            raise ValueError(f"door_slots: expected an int in [1, room_size], got {d!r}")

    @classmethod
    def for_shape(cls, shape, room_size: int = rw.ROOM_SIZE, **kw) -> OptionSpec:
        """The spec of the rooms world of grids of ``shape``; ValueError if no rooms world has it.

        Args:
          shape: ``[..., H, W]``, the grid's shape.
          room_size: n, the side of each square room.
          **kw: further :class:`OptionSpec` fields (``mode``, ``door_slots``).

        Returns:
          The :class:`OptionSpec` of the ``rows x cols`` rooms that tile ``H x W``.
        """
        cfg = rw.config_for(shape, room_size)
        return cls(cfg.rows, cfg.cols, room_size, **kw)

    @property
    def rooms(self) -> rw.RoomsConfig:
        return rw.RoomsConfig(self.rows, self.cols, self.room_size, 1)

    @property
    def per_wall(self) -> int:
        return self.door_slots if self.mode == "door" else 1

    @property
    def num_slots(self) -> int:
        """K: option slots per room (the last is the goal option)."""
        return 4 * self.per_wall + 1

    @property
    def goal_slot(self) -> int:
        return 4 * self.per_wall

    @property
    def window(self) -> int:
        """w = n + 4."""
        return self.room_size + 4

    @property
    def num_rooms(self) -> int:
        return self.rows * self.cols


def num_options(mode: str, door_slots: int) -> int:
    """The engine's option count ``2 K`` (two sides of a doorway).

    Args:
      mode: "door" or "segment".
      door_slots: doorways per wall with an option of their own (mode "door"; ignored otherwise).

    Returns:
      int, ``2 K``: ``2 (4 door_slots + 1)`` in mode "door", 10 in mode "segment".
    """
    per = door_slots if mode == "door" else 1
    return 2 * (4 * per + 1)


@functools.cache
def geometry(spec: OptionSpec):
    """Static numpy arrays of the layout (cached per spec; read-only).

    Args:
      spec: the static option shape (R x C rooms of n x n cells on an H x W grid).

    Returns:
      ``(origin, wall_cells, room, side_room, cell_window)``:

      - origin int32[RC, 2]: the grid cell of window cell (0, 0) of each room;
      - wall_cells int32[RC, 4, n, 2]: each wall's candidate doorway cells (grid coordinates;
        an outer wall: -1);
      - room int32[H, W]: the room (1-based) of each room cell, 0 elsewhere;
      - side_room int32[H, W, 2]: the rooms (1-based) on side 0 (N/W) and 1 (S/E) of each
        candidate doorway cell (0 elsewhere);
      - cell_window int32[H, W, 2, 3]: for each cell and side, (room index, window row, window
        col) of the window it is seen in (room index -1 where none).
    """
    n, rows, cols = spec.room_size, spec.rows, spec.cols
    cfg = spec.rooms
    _, room, cells, ends = rw.base_layout(rows, cols, n)
    h, w = room.shape
    rc = rows * cols
    origin = np.array(
        [[i * (n + 1) - 1, j * (n + 1) - 1] for i in range(rows) for j in range(cols)]
    )
    wall_cells = np.full((rc, 4, n, 2), -1, np.int32)
    seg_of = {}
    for s, (a, b) in enumerate(ends):
        seg_of[(int(a), int(b))] = s
    for i in range(rows):
        for j in range(cols):
            r = i * cols + j + 1
            nbrs = [(i - 1, j), (i, j + 1), (i + 1, j), (i, j - 1)]
            for d, (ii, jj) in enumerate(nbrs):
                if 0 <= ii < rows and 0 <= jj < cols:
                    o = ii * cols + jj + 1
                    wall_cells[r - 1, d] = cells[seg_of[(min(r, o), max(r, o))]]
    side_room = np.zeros((h, w, 2), np.int32)
    side_room[cells[..., 0], cells[..., 1]] = ends[:, None, :]
    cell_window = np.full((h, w, 2, 3), -1, np.int32)
    for rr, cc in np.argwhere(room > 0):
        k = room[rr, cc] - 1
        cell_window[rr, cc, 0] = [k, rr - origin[k, 0], cc - origin[k, 1]]
    for rr, cc in np.argwhere(side_room[..., 0] > 0):
        for s in (0, 1):
            k = side_room[rr, cc, s] - 1
            cell_window[rr, cc, s] = [k, rr - origin[k, 0], cc - origin[k, 1]]
    del cfg
    out = (origin.astype(np.int32), wall_cells, room, side_room, cell_window)
    for a in out:
        a.setflags(write=False)
    return out


def _crop(image: jax.Array, origin: jax.Array, w: int, fill) -> jax.Array:
    pad = jnp.pad(image, 1, constant_values=fill)
    return jax.lax.dynamic_slice(pad, (origin[0] + 1, origin[1] + 1), (w, w))


class RoomWindows(NamedTuple):
    """The options of one map, in window coordinates (RC rooms, K slots, w = window side).

    Attributes:
      region: bool[RC, w, w], the room's cells and doorways.
      targets: bool[RC, K, w, w], each option's targets.
      exists: bool[RC, K], the option has a target (its doorway is open; the goal is in the room).
      doorway: bool[RC, w, w], the doorway cells of the region.
      goal: bool[RC, w, w], the goal cell (if in the window).
    """

    region: jax.Array
    targets: jax.Array
    exists: jax.Array
    doorway: jax.Array
    goal: jax.Array


def room_windows(obstacles: jax.Array, goal: jax.Array, spec: OptionSpec) -> RoomWindows:
    """The induced options of one rooms world.

    Args:
      obstacles: bool[H, W], True where a cell is blocked.
      goal: int32[2], a room cell (:data:`NO_GOAL`: none, the goal slot empty everywhere).
      spec: the static option shape.

    Returns:
      The :class:`RoomWindows` (RC rooms, K slots, w x w windows).
    """
    origin, wall_cells, room, _, _ = geometry(spec)
    h, w_grid = room.shape
    w, rc = spec.window, spec.num_rooms
    rr = jnp.arange(h)[:, None]
    cc = jnp.arange(w_grid)[None, :]
    goal_img = (rr == goal[0]) & (cc == goal[1])
    valid = wall_cells[..., 0] >= 0  # [RC, 4, n]
    wc = np.maximum(wall_cells, 0)
    open_ = valid & ~obstacles[wc[..., 0], wc[..., 1]]  # [RC, 4, n]
    rank = jnp.cumsum(open_, axis=-1) - 1
    # Window coordinates of each wall cell.
    wr, wcol = wc[..., 0] - origin[:, None, None, 0], wc[..., 1] - origin[:, None, None, 1]
    room_win = jax.vmap(lambda o: _crop(jnp.asarray(room), o, w, 0))(jnp.asarray(origin))
    own = room_win == (jnp.arange(rc) + 1)[:, None, None]
    empty = jnp.zeros((rc, w, w), bool)
    ridx = np.broadcast_to(np.arange(rc)[:, None, None], wr.shape)
    doorway = empty.at[ridx, wr, wcol].max(open_)
    region = own | doorway
    goal_win = jax.vmap(lambda o: _crop(goal_img, o, w, False))(jnp.asarray(origin)) & own
    per = spec.per_wall
    if spec.mode == "door":
        slot = jnp.arange(4)[None, :, None] * per + rank  # [RC, 4, n]
        use = open_ & (rank < per)
    else:
        slot = jnp.broadcast_to(jnp.arange(4)[None, :, None], open_.shape)
        use = open_
    k = spec.num_slots
    targets = jnp.zeros((rc, k, w, w), bool)
    targets = targets.at[ridx, jnp.where(use, slot, k - 1), wr, wcol].max(use)
    targets = targets.at[:, k - 1].set(goal_win)
    exists = targets.any((-1, -2))
    return RoomWindows(region, targets, exists, doorway, goal_win)


def check_door_counts(obstacles: np.ndarray, spec: OptionSpec, name: str = "obstacles") -> None:
    """Host-side: ValueError if a wall of some map has more doorways than ``spec.door_slots``
    (mode "door"; any other mode passes).

    Args:
      obstacles: bool[B, H, W], the maps (NumPy or JAX).
      spec: the static option shape.
      name: the argument's name in the error message.
    """
    if spec.mode != "door":
        return
    cells = rw.segment_cells(spec.rooms)
    counts = (~np.asarray(obstacles)[:, cells[..., 0], cells[..., 1]]).sum(-1)  # [B, S]
    if counts.size and counts.max() > spec.door_slots:
        i, s = np.unravel_index(np.argmax(counts), counts.shape)
        raise ValueError(
            f"{name}: row {int(i)} has {int(counts[i, s])} doorways in one wall; this planner "
            f"has options for at most {spec.door_slots} per wall (door_slots)"
        )


# ---------------------------------------------------------------------------------------------
# The BFS expert's sub-policies (the sub-controller's training labels and the exact plan).


class WindowExpert(NamedTuple):
    """The BFS expert of every (room, slot) window: labels int32[RC, K, w, w] (a move, ``STOP``
    on targets, -1 outside the region or where no target is reachable), optimal bool[RC, K, w, w,
    9] (every optimal action; ``STOP`` only on targets), distance int32[RC, K, w, w]."""

    labels: jax.Array
    optimal: jax.Array
    distance: jax.Array


def window_expert(win: RoomWindows, corner_cutting: bool = True) -> WindowExpert:
    """The expert of each option: a shortest path inside its region to its nearest target.

    Args:
      win: the map's :class:`RoomWindows`.
      corner_cutting: the corner rule of the moves.

    Returns:
      The :class:`WindowExpert` (labels, optimal actions and distances of every (room, slot)).
    """
    outside = jnp.broadcast_to(~win.region[:, None], win.targets.shape)
    dist_fn = lambda o, t: bfs.multi_source_distance(o, t, corner_cutting)  # noqa: E731
    dist = jax.vmap(jax.vmap(dist_fn))(outside, win.targets)
    opt = jax.vmap(jax.vmap(lambda o, d: bfs.optimal_actions(o, d, corner_cutting)))(outside, dist)
    moves = bfs.expert_labels(opt)
    labels = jnp.where(win.targets, STOP, jnp.where(dist < UNREACHABLE, moves, -1))
    optimal = jnp.concatenate([opt & ~win.targets[..., None], win.targets[..., None]], -1)
    return WindowExpert(labels.astype(jnp.int32), optimal, dist)


def sub_observation(win: RoomWindows) -> jax.Array:
    """The sub-controller's observation of every (room, slot) window, as
    :func:`vin_jax.hierarchy.windows.sub_observation`.

    Args:
      win: the map's :class:`RoomWindows`.

    Returns:
      float32[RC, K, w, w, 2]: (goal channel = the option's targets, obstacle channel = outside
      its region).
    """
    outside = jnp.broadcast_to(~win.region[:, None], win.targets.shape)
    return jnp.stack([win.targets, outside], -1).astype(jnp.float32)


def expert_actions(win: RoomWindows, corner_cutting: bool = True) -> jax.Array:
    """The BFS expert's action maps (:attr:`WindowExpert.labels` of :func:`window_expert`).

    Args:
      win: the map's :class:`RoomWindows`.
      corner_cutting: the corner rule of the moves.

    Returns:
      int32[RC, K, w, w], a move 0..7, ``STOP`` on targets, -1 outside the region or where no
      target is reachable.
    """
    return window_expert(win, corner_cutting).labels


# ---------------------------------------------------------------------------------------------
# The report's four-rooms options on the same windows: its 9 options are the segment options of
# 2 x 2 rooms (FOUR_ROOMS_SLOTS, and the goal slot of the goal's room); the four rooms' option
# model (vin_jax.hierarchy.options.option_model) is read from here.


def four_rooms_spec(size: int) -> OptionSpec:
    """The segment options of the ``size`` x ``size`` four-rooms map (2 x 2 rooms of
    ``(size - 3) // 2`` cells).

    Args:
      size: odd int >= 7, the four-rooms map's side.

    Returns:
      The :class:`OptionSpec`.
    """
    return OptionSpec(2, 2, (size - 3) // 2, "segment", 1)


class FourRoomsWindows(NamedTuple):
    """The report's 9 options of one map in their rooms' windows (option order of
    :mod:`vin_jax.hierarchy.options`).

    Attributes:
      room: int32[9], each option's room (0-based, :func:`geometry` order; the goal option's: the
        goal's room).
      region, targets: bool[9, w, w], where each option may move and its targets.
      distance: int32[9, w, w], the BFS distance to its targets inside its region.
      labels: int32[9, w, w], the BFS expert's move (-1 on targets, outside the region and where
        no target is reachable).
    """

    room: jax.Array
    region: jax.Array
    targets: jax.Array
    distance: jax.Array
    labels: jax.Array


def four_rooms_windows(
    win: RoomWindows, expert: WindowExpert, goal: jax.Array, spec: OptionSpec
) -> FourRoomsWindows:
    """The 9 options' windows, read off the map's segment options.

    Args:
      win: :func:`room_windows` of the map (``spec``: :func:`four_rooms_spec`).
      expert: :func:`window_expert` of ``win``.
      goal: int32[2], a room cell.
      spec: the static option shape.

    Returns:
      The :class:`FourRoomsWindows`.
    """
    room_of = jnp.asarray(geometry(spec)[2])
    goal_room = room_of[goal[0], goal[1]] - 1
    rooms = jnp.append(jnp.asarray(FOUR_ROOMS_SLOTS[:, 0]), goal_room).astype(jnp.int32)
    slots = np.append(FOUR_ROOMS_SLOTS[:, 1], spec.goal_slot)
    labels = expert.labels[rooms, slots]
    return FourRoomsWindows(
        rooms, win.region[rooms], win.targets[rooms, slots], expert.distance[rooms, slots],
        jnp.where(labels == STOP, -1, labels),
    )  # fmt: skip


def paste_windows(x: jax.Array, room: jax.Array, spec: OptionSpec, fill) -> jax.Array:
    """Room windows on the full grid.

    Args:
      x: [N, w, w, ...], one window per row.
      room: int32[N], the room (0-based) each window belongs to.
      spec: the static option shape.
      fill: the value off the windows.

    Returns:
      [N, H, W, ...], each window pasted at its room's origin (the ring off the grid dropped).
    """
    origin = jnp.asarray(geometry(spec)[0])[room]
    h, w = geometry(spec)[2].shape

    def one(window, o):
        canvas = jnp.full((h + 2, w + 2) + window.shape[2:], fill, window.dtype)
        at = (o[0] + 1, o[1] + 1) + (0,) * (window.ndim - 2)
        return jax.lax.dynamic_update_slice(canvas, window, at)[1:-1, 1:-1]

    return jax.vmap(one)(x, origin)
