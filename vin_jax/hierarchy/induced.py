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

Executing an option (the one tabular executor, :func:`rooms_executor`, with the plan's
:class:`RoomsContext`): the engine's option index is
``side * K + k``; at a room cell the option runs in the cell's room (side ignored), at a doorway
in the room on ``side`` 0 (north or west of it) or 1 (south or east). An option ends on arriving
at a doorway (every doorway is a decision state), where its sub-controller says ``STOP`` (its
learned termination; elsewhere than at a doorway this is an *early* termination), at the goal,
or after ``option_cap`` moves.

The semi-MDP (:func:`smdp_plan`): the option model of each (room, slot) is read off its action
map (follow the moves from every cell to where the option ends: its cost in moves and its end
cell; a move that is blocked or loops costs ``UNREACHABLE``), then value iteration over the grid's
cells with these options as actions (Bellman-Ford sweeps until nothing changes; each sweep moves
values one option across the map). It gives the option-level cost-to-go at every cell and the
option of least cost (lowest engine index ``side * K + slot`` among ties): the plan's choice map.
With the BFS expert's action maps (:func:`expert_actions`) this is the exact SMDP optimum; with a
learned sub-controller's maps it is planning over the learned options' own models (SMDP planning
with option models, Sutton, Precup and Singh 1999), so a sub-controller that loops or walks into
a wall makes its option cost ``UNREACHABLE`` and the plan avoids it.

The sweeps run over the doorways first (the abstract graph of the any-map hierarchy: a doorway's
options end at doorways or at the goal), then over every cell until nothing changes (a learned
option may end inside a room); Bellman-Ford reaches the same fixed point in any order.

Once per map, cheap per query (as the any-map hierarchy's cache, :mod:`vin_jax.hierarchy.abstract`):
the doorway options do not depend on the goal, so :func:`map_cache` holds every option's action
map and model of a map, and :func:`query_plan` recomputes only the goal's room (its goal option,
and its doorway options, which end on arriving at the goal) before the value iteration; the plan
is bit for bit that of :func:`smdp_plan` on the whole map (tested).

All functions are pure and jittable with the static :class:`OptionSpec`; vmap over maps.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.core import engine
from vin_jax.core.moves import MOVES, legal_moves, shift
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


# ---------------------------------------------------------------------------------------------
# Option models and the semi-MDP.


def _add(a: jax.Array, b: jax.Array) -> jax.Array:
    return jnp.where((a < UNREACHABLE) & (b < UNREACHABLE), a + b, UNREACHABLE)


class OptionModels(NamedTuple):
    """Each (room, slot) option started at each window cell: ``cost`` int32[RC, K, w, w] (its
    moves; ``UNREACHABLE`` where it cannot start or never ends) and ``end`` int32[RC, K, w, w]
    (the flat grid index ``row * W + col`` of the cell it ends on; -1 with ``UNREACHABLE``)."""

    cost: jax.Array
    end: jax.Array


def option_models(
    actions: jax.Array, win: RoomWindows, spec: OptionSpec, corner_cutting: bool = True
) -> OptionModels:
    """Follow each option's action map from every cell of its region to where it ends (see the
    module docstring), with sweeps until nothing changes.

    Args:
      actions: int[RC, K, w, w], moves 0..7 or ``STOP`` (-1: none).
      win: the map's :class:`RoomWindows`.
      spec: its static option shape.
      corner_cutting: the corner rule of the moves.

    Returns:
      The :class:`OptionModels` (cost and end cell of every option from every window cell).
    """
    origin = jnp.asarray(geometry(spec)[0])
    grid_w = geometry(spec)[2].shape[1]
    arrive = win.doorway | win.goal  # an option arriving here ends here
    return _window_models(actions, win.region, arrive, win.exists, origin, grid_w, corner_cutting)


def _window_models(actions, region, arrive, exists, origin, grid_w: int, corner_cutting: bool):
    """:func:`option_models` of R windows: actions int[R, K, w, w], region and arrive bool[R, w,
    w], exists bool[R, K], origin int32[R, 2] (grid cell of window cell (0, 0))."""
    w = actions.shape[-1]
    legal = legal_moves(~region, corner_cutting)[:, None]  # [R, 1, w, w, 8]
    iw = jnp.arange(w)
    flat = (origin[:, 0, None, None] + iw[:, None]) * grid_w + origin[:, 1, None, None] + iw
    flat = jnp.broadcast_to(flat[:, None], actions.shape)
    stop = actions == STOP
    arrive_end = arrive[:, None] | stop
    region = jnp.broadcast_to(region[:, None], actions.shape)

    def follow(x, fill):
        """x at the cell each action moves to (``fill`` where the move is not allowed)."""
        out = jnp.full_like(x, fill)
        for a, (dr, dc) in enumerate(MOVES.tolist()):
            ok = (actions == a) & legal[..., a]
            out = jnp.where(ok, shift(x, dr, dc, fill), out)
        return out

    def sweep(carry):
        cont, end, _ = carry
        nc = jnp.where(arrive_end, 0, _add(follow(cont, UNREACHABLE), 1))
        ne = jnp.where(arrive_end, flat, follow(end, -1))
        nc = jnp.where(region, nc, UNREACHABLE)
        return nc, ne, jnp.any(nc != cont)

    init = (jnp.where(arrive_end & region, 0, UNREACHABLE), jnp.where(arrive_end, flat, -1))
    cont, end, _ = jax.lax.while_loop(lambda c: c[2], sweep, (*init, jnp.array(True)))
    cost = jnp.where(region & ~stop, _add(follow(cont, UNREACHABLE), 1), UNREACHABLE)
    cost = jnp.where(exists[..., None, None], cost, UNREACHABLE)
    end = jnp.where(cost < UNREACHABLE, follow(end, -1), -1)
    return OptionModels(cost, end)


class RoomsPlan(NamedTuple):
    """What a rollout of the induced hierarchy reads on one map (leading axis U under vmap).

    Attributes:
      actions: int8[RC, K, w, w], each option's sub-controller moves (``STOP``: terminate).
      exists: bool[RC, K].
      choice: int32[H, W], the engine option ``side * K + slot`` chosen at each cell (-1 at the
        goal, on walls and where no option path reaches the goal).
      value: int32[H, W], the option-level cost-to-go of the plan (``UNREACHABLE`` where none).
      sweeps: int32[], the value-iteration sweeps it took (over the doorways, then over every
        cell).
    """

    actions: jax.Array
    exists: jax.Array
    choice: jax.Array
    value: jax.Array
    sweeps: jax.Array


def smdp_plan(
    actions: jax.Array,
    win: RoomWindows,
    goal: jax.Array,
    spec: OptionSpec,
    corner_cutting: bool = True,
) -> RoomsPlan:
    """Value iteration over the options of ``actions`` on one map.

    Args:
      actions: int[RC, K, w, w], every option's action map (moves 0..7 or ``STOP``).
      win: the map's :class:`RoomWindows` (with the goal: :func:`room_windows`).
      goal: int32[2].
      spec: its static option shape.
      corner_cutting: the corner rule of the moves.

    Returns:
      The :class:`RoomsPlan` (choice and option-level value at every cell).
    """
    model = option_models(actions, win, spec, corner_cutting)
    return _plan_from_models(model, actions, win.exists, goal, spec)


def relax(
    value: jax.Array, node: jax.Array, cost: jax.Array, end: jax.Array, keep=None
) -> tuple[jax.Array, jax.Array]:
    """Bellman-Ford over an abstract graph of options, to its fixed point: the one value
    iteration over decision states of the rooms worlds (their doorways) and of the four rooms
    (their gaps, :func:`vin_jax.hierarchy.options.smdp_values`).

    Args:
      value: int32[N], the values to start from (0 at the goal, ``UNREACHABLE`` elsewhere): every
        cell an option may end on.
      node: int32[M], the entries of ``value`` updated (the decision states).
      cost: int32[M, A], the cost of each option from each node (``UNREACHABLE``: none).
      end: int32[M, A], the entry of ``value`` each option ends on (read only where ``cost`` is
        finite).
      keep: bool[M] or None, nodes whose value is not updated (a goal among them).

    Returns:
      ``(value, sweeps)``: int32[N] at the fixed point (each node the least option cost plus the
      value where it ends) and int32[], the sweeps it took.
    """
    end = jnp.maximum(end, 0)

    def sweep(carry):
        v, _, i = carry
        new = _add(cost, v[end]).min(-1)
        if keep is not None:
            new = jnp.where(keep, v[node], new)
        return v.at[node].set(new), jnp.any(new != v[node]), i + 1

    value, _, sweeps = jax.lax.while_loop(
        lambda c: c[1], sweep, (value, jnp.array(node.shape[0] > 0), 0)
    )
    return value, sweeps


def _plan_from_models(model: OptionModels, actions, exists, goal, spec: OptionSpec) -> RoomsPlan:
    """Value iteration with ``model``'s options as actions: first over the doorways alone (the
    abstract graph: a doorway's options end at doorways or the goal, unless a learned option says
    ``STOP`` inside a room), then over every cell: once, or until nothing changes where an option
    ends inside a room. Bellman-Ford reaches the same fixed point in any order, so the plan is
    that of sweeps over every cell, for a fraction of the work: a doorway sweep reads 2 K options
    at each doorway, a cell sweep at every cell."""
    _, _, room, side_room, cell_window = geometry(spec)
    h, grid_w = room.shape
    k = spec.num_slots
    cw = np.maximum(cell_window, 0)
    has = cell_window[..., 0] >= 0  # [H, W, 2]
    goal_flat = goal[0] * grid_w + goal[1]
    is_goal = jnp.arange(h * grid_w).reshape(h, grid_w) == goal_flat

    def q_of(value):
        q = _add(model.cost, value.reshape(-1)[jnp.maximum(model.end, 0)])  # [RC, K, w, w]
        q_cell = q[cw[..., 0], :, cw[..., 1], cw[..., 2]]  # [H, W, 2, K]
        return jnp.where(has[..., None], q_cell, UNREACHABLE)

    # The doorways' options (static cells): cost and end of every (side, slot) at each doorway.
    door = np.argwhere(side_room[..., 0] > 0)  # [D, 2]
    door_flat = jnp.asarray(door[:, 0] * grid_w + door[:, 1])
    dw = cw[door[:, 0], door[:, 1]]  # [D, 2, 3]
    d_has = has[door[:, 0], door[:, 1]][..., None]  # [D, 2, 1]
    d_cost = jnp.where(d_has, model.cost[dw[..., 0], :, dw[..., 1], dw[..., 2]], UNREACHABLE)
    d_end = jnp.maximum(model.end[dw[..., 0], :, dw[..., 1], dw[..., 2]], 0)  # [D, 2, K]
    d_keep = door_flat == goal_flat  # a goal on a doorway keeps its 0
    d_cost = d_cost.reshape(len(door), 2 * k)  # a world of one room has no doorway: D = 0
    d_end = d_end.reshape(len(door), 2 * k)

    # Only an option that ends inside a room (a learned STOP) makes the cell sweeps iterate: with
    # none, every option ends at a doorway or the goal, whose values the doorway sweeps settled,
    # so one cell sweep gives every cell its value (and the q the choice reads).
    is_node = jnp.zeros(h * grid_w, bool).at[door_flat].set(True) | is_goal.reshape(-1)
    inner = jnp.any((model.cost < UNREACHABLE) & ~is_node[jnp.maximum(model.end, 0)])

    def sweep(carry):
        value, _, i, _ = carry
        q = q_of(value)
        new = jnp.where(is_goal, 0, q.min((-1, -2)))
        return new, jnp.any(new != value), i + 1, q

    init = jnp.where(is_goal, 0, UNREACHABLE).astype(jnp.int32)
    flat, door_sweeps = relax(init.reshape(-1), door_flat, d_cost, d_end, d_keep)
    value = flat.reshape(h, grid_w)
    q = q_of(value)
    first = jnp.where(is_goal, 0, q.min((-1, -2)))
    carry = (first, jnp.any(first != value), jnp.int32(1), q)
    value, _, sweeps, q = jax.lax.while_loop(lambda c: c[1] & inner, sweep, carry)
    q = q.reshape(h, grid_w, 2 * k)  # option index side * K + slot
    best = jnp.argmin(q, -1).astype(jnp.int32)
    ok = (q.min(-1) < UNREACHABLE) & ~is_goal
    return RoomsPlan(
        actions.astype(jnp.int8), exists, jnp.where(ok, best, -1), value, door_sweeps + sweeps
    )


# ---------------------------------------------------------------------------------------------
# Once per map, cheap per query: the doorway options do not depend on the goal.

NO_GOAL = np.array([-1, -1], np.int32)  # room_windows of a map with no goal: the map's cache


class RoomsCache(NamedTuple):
    """One rooms world's options without a goal, computed once per map and shared by every
    query on it (a pytree; reusable under ``jax.jit``).

    Attributes:
      obstacles: bool[H, W], the map.
      windows: :class:`RoomWindows` of the map with no goal (:data:`NO_GOAL`): every doorway
        option, the goal slot empty.
      actions: int[RC, K, w, w], every option's action map (the goal slot's: the sub-controller
        on empty targets, as a map with the goal elsewhere has it).
      models: :class:`OptionModels` of those options.
    """

    obstacles: jax.Array
    windows: RoomWindows
    actions: jax.Array
    models: OptionModels


def map_cache(
    obstacles: jax.Array,
    actions: jax.Array,
    win: RoomWindows,
    spec: OptionSpec,
    corner_cutting: bool = True,
) -> RoomsCache:
    """The per-map cache from the map's goal-free windows and their action maps.

    Args:
      obstacles: bool[H, W], the map.
      actions: int[RC, K, w, w], the sub-controller's (or the expert's) action maps on ``win``.
      win: :func:`room_windows` of the map with goal :data:`NO_GOAL`.
      spec: the static option shape.
      corner_cutting: the corner rule of the moves.

    Returns:
      The :class:`RoomsCache`.
    """
    return RoomsCache(obstacles, win, actions, option_models(actions, win, spec, corner_cutting))


def goal_window(cache: RoomsCache, goal: jax.Array, spec: OptionSpec):
    """The goal option's window: the goal's room with the goal as its one target.

    Args:
      cache: the map's :class:`RoomsCache`.
      goal: int32[2], a room cell.
      spec: the static option shape.

    Returns:
      ``(room, window)``: int32[], the goal's room (0-based), and a :class:`RoomWindows` of one
      room and one slot (the goal option) to run the sub-controller on.
    """
    origin, _, room_of, _, _ = geometry(spec)
    r = jnp.asarray(room_of)[goal[0], goal[1]] - 1
    o = jnp.asarray(origin)[r]
    w = spec.window
    cell = (jnp.arange(w)[:, None] == goal[0] - o[0]) & (jnp.arange(w)[None, :] == goal[1] - o[1])
    win = cache.windows
    goal_win = cell & win.region[r]
    one = RoomWindows(
        win.region[r][None], goal_win[None, None], goal_win.any()[None, None],
        win.doorway[r][None], goal_win[None],
    )  # fmt: skip
    return r, one


def query_plan(
    cache: RoomsCache,
    room: jax.Array,
    goal_actions: jax.Array,
    goal: jax.Array,
    spec: OptionSpec,
    corner_cutting: bool = True,
) -> RoomsPlan:
    """One goal's plan on a cached map: the goal's room recomputed with the goal (its goal
    option, and its doorway options, which end on arriving at the goal), then value iteration.
    Equal to :func:`smdp_plan` on the map's windows with the goal (tested).

    Args:
      cache: the map's :class:`RoomsCache`.
      room: int32[], the goal's room (:func:`goal_window`).
      goal_actions: int[w, w], the goal option's action map in that room's window.
      goal: int32[2].
      spec: the static option shape.
      corner_cutting: the corner rule of the moves.

    Returns:
      The :class:`RoomsPlan` of (map, goal).
    """
    win = cache.windows
    r = room
    g = spec.goal_slot
    _, one = goal_window(cache, goal, spec)
    actions = cache.actions.at[r, g].set(goal_actions.astype(cache.actions.dtype))
    exists = win.exists.at[r, g].set(one.exists[0, 0])
    origin = jnp.asarray(geometry(spec)[0])[r][None]
    grid_w = geometry(spec)[2].shape[1]
    arrive = (win.doorway[r] | one.goal[0])[None]
    here = _window_models(
        actions[r][None], win.region[r][None], arrive, exists[r][None], origin, grid_w,
        corner_cutting,
    )  # fmt: skip
    model = OptionModels(
        cache.models.cost.at[r].set(here.cost[0]), cache.models.end.at[r].set(here.end[0])
    )
    return _plan_from_models(model, actions, exists, goal, spec)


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
# The executor: the one tabular executor of the hierarchies (vin_jax.core.engine).


class RoomsContext(NamedTuple):
    """What a rollout of the induced hierarchy reads on one map (leading axis U under vmap): the
    options in the tabular form of :func:`vin_jax.core.engine.tabular_executor` (engine option
    ``side * K + slot``; O = 2 K) and the plan's choice.

    Attributes:
      initiation: bool[O, H, W], where each option may start: its sub-controller moves there
        (not ``STOP``), and side 1 only at a doorway.
      policy: int8[O, H, W], its move at each cell (-1: none, or ``STOP``).
      termination: bool[O, H, W], where it ends: every doorway, and where it says ``STOP``.
      choice: int32[H, W], the plan's option at each cell (:attr:`RoomsPlan.choice`).
      value: int32[H, W], the plan's option-level cost-to-go.
    """

    initiation: jax.Array
    policy: jax.Array
    termination: jax.Array
    choice: jax.Array
    value: jax.Array


def option_names(mode: str, door_slots: int) -> tuple[str, ...]:
    """The engine options' names, ``"nw:N0"`` ... ``"se:goal"``.

    Args:
      mode: "door" or "segment".
      door_slots: doorways per wall with an option of their own (mode "door").

    Returns:
      2 K names, side 0 ("nw") then side 1 ("se").
    """
    per = door_slots if mode == "door" else 1
    slots = [f"{d}{i}" if mode == "door" else f"{d}" for d in DIRECTIONS for i in range(per)] + [
        "goal"
    ]
    return tuple(f"{s}:{name}" for s in ("nw", "se") for name in slots)


def rooms_executor(
    mode: str = "door", door_slots: int = 5, option_cap: int = 64, corner_cutting: bool = True
) -> engine.Executor:
    """The executor of the induced options (context: :func:`rollout_context`): the one tabular
    executor over the 2 K engine options.

    Args:
      mode, door_slots: the option set (:class:`OptionSpec`).
      option_cap: int >= 1, moves before a running option is stopped.
      corner_cutting: the corner rule of the moves.

    Returns:
      The :class:`~vin_jax.core.engine.Executor`.
    """
    names = option_names(mode, door_slots)
    return engine.tabular_executor(len(names), option_cap, names, corner_cutting)


def rollout_context(plan: RoomsPlan, spec: OptionSpec) -> RoomsContext:
    """The tabular options of one plan: each (room, slot) window's action map read at every
    grid cell for both sides of the doorways.

    Args:
      plan: the :class:`RoomsPlan` of one map.
      spec: its static option shape.

    Returns:
      The :class:`RoomsContext` (O = 2 K options on the H x W grid).
    """
    _, _, room, side_room, cell_window = geometry(spec)
    k = spec.num_slots
    # A room cell is seen in its room's window from both sides; a doorway from each side's room.
    cw = np.where((room > 0)[..., None, None], cell_window[:, :, :1], cell_window)  # [H, W, 2, 3]
    has = cw[..., 0] >= 0
    cw = np.maximum(cw, 0)
    a = plan.actions[cw[..., 0], :, cw[..., 1], cw[..., 2]].astype(jnp.int32)  # [H, W, 2, K]
    ok = has[..., None] & plan.exists[cw[..., 0]]
    a = jnp.where(ok, a, -1)
    a = jnp.moveaxis(a.reshape(a.shape[:2] + (2 * k,)), -1, 0)  # [2K, H, W], side * K + slot
    at_door = jnp.asarray(side_room[..., 0] > 0)
    side_ok = (jnp.arange(2 * k) < k)[:, None, None] | at_door
    initiation = side_ok & (a >= 0) & (a < STOP)
    policy = jnp.where(a == STOP, -1, a).astype(jnp.int8)
    termination = at_door | (a == STOP)
    return RoomsContext(initiation, policy, termination, plan.choice, plan.value)


def plan_choice(context: RoomsContext, positions: jax.Array) -> jax.Array:
    """The plan's option at each row's cell.

    Args:
      context: :class:`RoomsContext` (or :class:`RoomsPlan`) with leading axis B.
      positions: int32[B, 2].

    Returns:
      int32[B], the engine option (-1 where none).
    """
    b = jnp.arange(positions.shape[0])
    return context.choice[b, positions[:, 0], positions[:, 1]]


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
