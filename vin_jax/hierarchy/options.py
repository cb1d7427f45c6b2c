"""The 9 options of the four-rooms domain, their BFS sub-controllers, and the SMDP expert.

Options (paper section 2.7), in a fixed order: for each room r = 1..4, "from room r, go to the
nearest gap into its clockwise neighbour", then "... into its counter-clockwise neighbour"; option 8
is "go to the goal" (0-based indices; the paper's 1-based "option 5: room 3 to the room 3 / room 4
gap" is index 4 here)::

    index  0    1    2    3    4    5    6    7    8
    room   1    1    2    2    3    3    4    4    goal's room
    to     2    4    3    1    4    2    1    3    the goal
    via    s1   s4   s2   s1   s3   s2   s4   s3   -

(``OPTION_ROOM``, ``OPTION_TARGET_ROOM``, ``OPTION_SEGMENT``; segments as in
:mod:`vin_jax.domains.four_rooms`.)

Per option o:

- region: the cells the option may start in and move through: the cells of its room (room cells
  plus the gaps of the room's two segments, see ``four_rooms.room_masks``). Option 8's room is the
  goal's room. Each sub-controller's BFS is restricted to its region, so an option never wanders
  through other rooms. (In this layout the restriction never lengthens a path: rooms are
  obstacle-free rectangles and every target borders its room. It fixes what each sub-controller
  sees and does.)
- targets: the gap cells of its segment (option 8: the goal cell).
- initiation: region minus targets (an option cannot start on one of its own targets, so every
  option takes at least one step). A gap cell is in two rooms, so options of either room may start
  there.
- available: initiation, and the option has a target: a gap option is unavailable (everywhere) when
  its segment has no gap; option 8 is available everywhere in the goal's room (the goal is a room
  cell, so its room always reaches it) and nowhere else.
- policy: the BFS expert toward the nearest target within the region (lowest-index optimal move,
  as in :func:`vin_jax.domains.bfs.expert_labels`); it terminates on the first target cell it reaches (the
  end of a shortest path to the nearest target: no earlier cell of the path is a target). Gap
  options do not stop at the goal: the expert's option path never crosses the goal before its last
  option, so a rollout that stops at the goal agrees with it.

The SMDP expert plans over decision states (the start, the gap cells and the goal): each available
option is an edge to its end cell with its primitive cost. Bellman-Ford with a fixed number of
sweeps gives the option-level optimal cost-to-go; the expert's label is the first option of a
cheapest option path, ties broken by the lowest option index. Every option costs >= 1, so following
the labels strictly decreases the cost-to-go and reaches the goal.

The options' model (:func:`option_model`) is read off the rooms hierarchy's windows
(:mod:`vin_jax.hierarchy.induced`), where these 9 options are the segment options of 2 x 2 rooms.

All functions are pure and jittable (``corner_cutting`` is static); vmap over maps to batch.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.core.moves import MOVES, shift
from vin_jax.domains import bfs
from vin_jax.domains.four_rooms import (
    NUM_SEGMENTS,
    ROOM_SEGMENTS,
    SEGMENT_ROOMS,
    FourRoomsMap,
    check_map,
    room_masks,
    segment_cells,
)
from vin_jax.hierarchy import induced
from vin_jax.hierarchy import rooms_plan as rp

UNREACHABLE = bfs.UNREACHABLE
NUM_FOUR_ROOMS_OPTIONS: int = 9
GOAL_OPTION: int = 8
# int32[9]: the room each option starts in (0 for the goal option: the goal's room).
OPTION_ROOM: np.ndarray = np.array([1, 1, 2, 2, 3, 3, 4, 4, 0], np.int32)
# int32[9]: the segment whose gaps are the option's targets (0 for the goal option).
OPTION_SEGMENT: np.ndarray = np.append(ROOM_SEGMENTS.reshape(-1), 0).astype(np.int32)
# int32[9]: the room the option leads into (0 for the goal option).
OPTION_TARGET_ROOM: np.ndarray = np.array(
    [
        SEGMENT_ROOMS[s - 1][SEGMENT_ROOMS[s - 1] != r][0]
        for r, s in zip(OPTION_ROOM[:-1], OPTION_SEGMENT[:-1], strict=True)
    ]
    + [0],
    np.int32,
)
OPTION_NAMES: tuple[str, ...] = tuple(
    f"room{r}->room{t}" for r, t in zip(OPTION_ROOM[:-1], OPTION_TARGET_ROOM[:-1], strict=True)
) + ("goal",)
for _a in (OPTION_ROOM, OPTION_SEGMENT, OPTION_TARGET_ROOM):
    _a.setflags(write=False)


def _goal_mask(fmap: FourRoomsMap) -> jax.Array:
    h, w = fmap.obstacles.shape
    return (jnp.arange(h)[:, None] == fmap.goal[0]) & (jnp.arange(w)[None, :] == fmap.goal[1])


def option_regions(fmap: FourRoomsMap) -> jax.Array:
    """Where each option may start and move (its room's cells, gaps included).

    Args:
      fmap: a :class:`~vin_jax.domains.four_rooms.FourRoomsMap` (one map, H = W = size).

    Returns:
      bool[9, H, W], the regions in option order; the goal option's is the goal's room (the goal
      cell alone for a goal off the room cells, in hand-made maps).
    """
    check_map(fmap)
    masks = room_masks(fmap)
    goal_room = fmap.room[fmap.goal[0], fmap.goal[1]]
    # A goal off the room cells (only in hand-made maps) gets a region of the goal alone.
    goal_region = jnp.where(goal_room > 0, masks[jnp.maximum(goal_room - 1, 0)], _goal_mask(fmap))
    return jnp.concatenate([masks[OPTION_ROOM[:-1] - 1], goal_region[None]])


def option_targets(fmap: FourRoomsMap) -> jax.Array:
    """Each option's termination cells (its segment's gaps; option 8: the goal).

    Args:
      fmap: a :class:`~vin_jax.domains.four_rooms.FourRoomsMap` (one map).

    Returns:
      bool[9, H, W], the targets in option order.
    """
    check_map(fmap)
    segs = jnp.asarray(OPTION_SEGMENT[:-1])[:, None, None]
    return jnp.concatenate([fmap.gap_segment[None] == segs, _goal_mask(fmap)[None]])


def option_initiation(fmap: FourRoomsMap) -> jax.Array:
    """The option's region minus its targets (regardless of availability).

    Args:
      fmap: a :class:`~vin_jax.domains.four_rooms.FourRoomsMap` (one map).

    Returns:
      bool[9, H, W], where each option may be started.
    """
    return option_regions(fmap) & ~option_targets(fmap)


def option_availability(fmap: FourRoomsMap) -> jax.Array:
    """Initiable there and the option has a target (its segment has a gap).

    Args:
      fmap: a :class:`~vin_jax.domains.four_rooms.FourRoomsMap` (one map).

    Returns:
      bool[9, H, W], where each option is available.
    """
    has_target = jnp.append(fmap.num_gaps[OPTION_SEGMENT[:-1] - 1] > 0, True)
    return option_initiation(fmap) & has_target[:, None, None]


def _check_position(position) -> jax.Array:
    position = jnp.asarray(position)
    if position.shape != (2,) or not jnp.issubdtype(position.dtype, jnp.integer):
        raise ValueError(f"position: expected int (row, col) of shape (2,), got {position.shape}")
    return position.astype(jnp.int32)


def option_available(fmap: FourRoomsMap, position: jax.Array) -> jax.Array:
    """Which options may be started at ``position``; all False on walls.

    Args:
      fmap: a :class:`~vin_jax.domains.four_rooms.FourRoomsMap` (one map).
      position: int[2], the (row, col) cell; another shape or dtype is a ValueError.

    Returns:
      bool[9], the options available at ``position``.
    """
    position = _check_position(position)
    return option_availability(fmap)[:, position[0], position[1]]


class OptionModel(NamedTuple):
    """Everything about the 9 options on one map (the leading axis of every array is the option).

    Attributes:
      regions, targets, initiation, available: bool[9, H, W], see the module docstring.
      distance: int32[9, H, W], primitive steps to the option's nearest target within its region
        (0 on targets; ``UNREACHABLE`` outside the region or when it has no target).
      optimal: bool[9, H, W, 8], the sub-controller's optimal moves (``bfs.optimal_actions`` on the
        region).
      labels: int32[9, H, W], the sub-controller's move (lowest-index optimal move; -1 on targets
        and outside the region): the option's policy.
      end: int32[9, H, W, 2], where the option terminates when started there; -1 where unavailable.
      cost: int32[9, H, W], its primitive steps (== distance); ``UNREACHABLE`` where unavailable.
    """

    regions: jax.Array
    targets: jax.Array
    initiation: jax.Array
    available: jax.Array
    distance: jax.Array
    optimal: jax.Array
    labels: jax.Array
    end: jax.Array
    cost: jax.Array


def _follow_to_end(labels: jax.Array) -> jax.Array:
    """int32[..., H, W, 2]: the cell reached by following ``labels`` (move ids) until a -1.

    Sweeps ``end(p) <- end(p + move(label(p)))`` with edge-safe shifts (no gathers, which are
    slow on CPU) until nothing changes: one sweep per step of the longest path. Labels must not
    cycle (true of BFS labels, which strictly decrease the distance)."""
    h, w = labels.shape[-2:]
    flat = jnp.broadcast_to(jnp.arange(h * w, dtype=jnp.int32).reshape(h, w), labels.shape)

    def sweep(end):
        new = end
        for a, (dr, dc) in enumerate(MOVES.tolist()):
            new = jnp.where(labels == a, shift(end, dr, dc, -1), new)
        return new

    def body(carry):
        end, _ = carry
        new = sweep(end)
        return new, jnp.any(new != end)

    end = jax.lax.while_loop(lambda c: c[1], body, (flat, jnp.array(True)))[0]
    return jnp.stack([end // w, end % w], axis=-1)


def option_model(fmap: FourRoomsMap, corner_cutting: bool = True) -> OptionModel:
    """The options' regions, targets, sub-controller experts and outcomes on one map.

    Read off the rooms hierarchy's windows (:mod:`vin_jax.hierarchy.induced`: the 9 options are
    the segment options of 2 x 2 rooms, :func:`~vin_jax.hierarchy.induced.four_rooms_windows`),
    pasted on the full grid: one option-model code for the four rooms and the rooms worlds.

    Args:
      fmap: a :class:`~vin_jax.domains.four_rooms.FourRoomsMap` (one map).
      corner_cutting: static bool, the moves' corner rule.

    Returns:
      An :class:`OptionModel` (leading axis 9, the option): ``regions``, ``targets``,
      ``initiation``, ``available`` bool[9, H, W], ``distance`` and ``cost`` int32[9, H, W],
      ``optimal`` bool[9, H, W, 8], ``labels`` int32[9, H, W] and ``end`` int32[9, H, W, 2].
    """
    check_map(fmap)
    spec = induced.four_rooms_spec(fmap.size)
    win = induced.room_windows(fmap.obstacles, fmap.goal, spec)
    expert = induced.window_expert(win, corner_cutting)
    fw = induced.four_rooms_windows(win, expert, fmap.goal, spec)
    slots = np.append(induced.FOUR_ROOMS_SLOTS[:, 1], spec.goal_slot)
    optimal = expert.optimal[fw.room, slots][..., :8]

    def paste(x, fill):
        return induced.paste_windows(x, fw.room, spec, fill)

    regions, targets = paste(fw.region, False), paste(fw.targets, False)
    distance, labels, optimal = (
        paste(fw.distance, UNREACHABLE),
        paste(fw.labels, -1),
        paste(optimal, False),
    )
    # A goal off the room cells (only in hand-made maps): the goal option's region is the goal.
    off = fmap.room[fmap.goal[0], fmap.goal[1]] == 0
    goal = _goal_mask(fmap)
    regions = regions.at[GOAL_OPTION].set(jnp.where(off, goal, regions[GOAL_OPTION]))
    targets = targets.at[GOAL_OPTION].set(jnp.where(off, goal, targets[GOAL_OPTION]))
    distance = distance.at[GOAL_OPTION].set(
        jnp.where(off, jnp.where(goal, 0, UNREACHABLE), distance[GOAL_OPTION])
    )
    labels = labels.at[GOAL_OPTION].set(jnp.where(off, -1, labels[GOAL_OPTION]))
    optimal = optimal.at[GOAL_OPTION].set(optimal[GOAL_OPTION] & ~off)
    initiation = regions & ~targets
    available = initiation & (distance < UNREACHABLE)
    end = jnp.where(available[..., None], _follow_to_end(labels), -1)
    cost = jnp.where(available, distance, UNREACHABLE)
    return OptionModel(
        regions, targets, initiation, available, distance, optimal, labels, end, cost
    )


def option_outcomes(fmap: FourRoomsMap, corner_cutting: bool = True) -> tuple[jax.Array, jax.Array]:
    """Where each option ends when started at each cell, and its primitive steps.

    Args:
      fmap: a :class:`~vin_jax.domains.four_rooms.FourRoomsMap` (one map).
      corner_cutting: static bool, the moves' corner rule.

    Returns:
      ``(end int32[9, H, W, 2], cost int32[9, H, W])``; ``end = -1`` and ``cost = UNREACHABLE``
      where the option is not available.
    """
    model = option_model(fmap, corner_cutting)
    return model.end, model.cost


# ---------------------------------------------------------------------------------------------
# The SMDP expert.


class SMDPValues(NamedTuple):
    """The option-level optimum from every cell taken as a decision state.

    Attributes:
      value: int32[H, W], the least primitive cost of an option path to the goal (0 at the goal;
        ``UNREACHABLE`` on walls and where no option path exists).
      label: int32[H, W], the first option of a cheapest path (lowest index among ties); -1 at the
        goal and where ``value`` is ``UNREACHABLE``.
      q: int32[9, H, W], the cost of starting with each option then following the expert
        (``UNREACHABLE`` where unavailable or no path).
    """

    value: jax.Array
    label: jax.Array
    q: jax.Array


class OptionPath(NamedTuple):
    """The SMDP expert's option path from the start, padded to ``P = 4 L + 1`` options.

    Attributes:
      cells: int32[P + 1, 2], the decision cells: the start, then the end of each option; after
        the goal (or once stuck), the last cell repeated.
      options: int32[P], the option taken at ``cells[t]``; -1 after the last.
      costs: int32[P], each option's primitive steps; 0 after the last.
      length: int32[], the number of options (0 if start == goal); -1 if there is no option path.
      cost: int32[], the total primitive cost (the option-level optimal cost); ``UNREACHABLE`` if
        there is no option path.
    """

    cells: jax.Array
    options: jax.Array
    costs: jax.Array
    length: jax.Array
    cost: jax.Array


def decision_states(fmap: FourRoomsMap) -> jax.Array:
    """The SMDP's decision states: the start, the gap cells and the goal.

    Args:
      fmap: a :class:`~vin_jax.domains.four_rooms.FourRoomsMap` (one map).

    Returns:
      bool[H, W], True on the decision states.
    """
    check_map(fmap)
    h, w = fmap.obstacles.shape
    start = (jnp.arange(h)[:, None] == fmap.start[0]) & (jnp.arange(w)[None, :] == fmap.start[1])
    return start | (fmap.gap_segment > 0) | _goal_mask(fmap)


def _add(cost: jax.Array, value: jax.Array) -> jax.Array:
    """cost + value without int32 overflow: ``UNREACHABLE`` if either is."""
    return jnp.where((cost < UNREACHABLE) & (value < UNREACHABLE), cost + value, UNREACHABLE)


def _node_values(fmap: FourRoomsMap, model: OptionModel) -> jax.Array:
    """int32[H, W]: the option-level cost-to-go at the gap cells and the goal
    (:func:`vin_jax.hierarchy.rooms_plan.relax` over the gap cells; ``UNREACHABLE`` elsewhere, and
    at closed gaps, which no option ends on)."""
    size = fmap.obstacles.shape[0]
    gaps = segment_cells(size).reshape(-1, 2)
    cost = model.cost[:, gaps[:, 0], gaps[:, 1]].T  # [M, 9]
    end = jnp.maximum(model.end[:, gaps[:, 0], gaps[:, 1]], 0)  # [9, M, 2]
    end = (end[..., 0] * size + end[..., 1]).T  # [M, 9], flat cells
    goal = _goal_mask(fmap).reshape(-1)
    init = jnp.where(goal, 0, UNREACHABLE).astype(jnp.int32)
    node = jnp.asarray(gaps[:, 0] * size + gaps[:, 1])
    value, _ = rp.relax(init, node, cost, end)
    return value.reshape(size, size)


def smdp_values(
    fmap: FourRoomsMap, corner_cutting: bool = True, model: OptionModel | None = None
) -> SMDPValues:
    """The SMDP expert's cost-to-go and label from every cell (see :class:`SMDPValues`).

    Args:
      fmap: a :class:`~vin_jax.domains.four_rooms.FourRoomsMap` (one map).
      corner_cutting: static bool, the moves' corner rule.
      model: a precomputed ``option_model(fmap, corner_cutting)`` to reuse; None (default):
        computed here.

    Returns:
      An :class:`SMDPValues`: ``value`` int32[H, W] (the option-level cost-to-go), ``label``
      int32[H, W] (the first option of a cheapest path, -1 at the goal and where none) and ``q``
      int32[9, H, W].
    """
    check_map(fmap)
    if model is None:
        model = option_model(fmap, corner_cutting)
    grid = _node_values(fmap, model)
    end = jnp.maximum(model.end, 0)
    q = _add(model.cost, grid[end[..., 0], end[..., 1]])
    goal = _goal_mask(fmap)
    value = jnp.where(goal, 0, q.min(0))
    label = jnp.where(goal | (value >= UNREACHABLE), -1, jnp.argmin(q, axis=0)).astype(jnp.int32)
    return SMDPValues(value.astype(jnp.int32), label, q)


def smdp_expert(
    fmap: FourRoomsMap, corner_cutting: bool = True, model: OptionModel | None = None
) -> OptionPath:
    """The SMDP expert's option path from ``fmap.start`` to the goal (see :class:`OptionPath`).

    Args:
      fmap: a :class:`~vin_jax.domains.four_rooms.FourRoomsMap` (one map).
      corner_cutting: static bool, the moves' corner rule.
      model: a precomputed ``option_model(fmap, corner_cutting)`` to reuse; None (default):
        computed here.

    Returns:
      An :class:`OptionPath` padded to ``P = 4 L + 1`` options: ``cells`` int32[P + 1, 2],
      ``options`` and ``costs`` int32[P], ``length`` and ``cost`` int32[] (-1 and
      ``UNREACHABLE`` where there is no option path).
    """
    check_map(fmap)
    if model is None:
        model = option_model(fmap, corner_cutting)
    values = smdp_values(fmap, corner_cutting, model)
    max_options = NUM_SEGMENTS * ((fmap.obstacles.shape[0] - 3) // 2) + 1

    def body(pos, _):
        o = values.label[pos[0], pos[1]]
        ok = o >= 0
        oc = jnp.maximum(o, 0)
        nxt = jnp.where(ok, model.end[oc, pos[0], pos[1]], pos)
        cost = jnp.where(ok, model.cost[oc, pos[0], pos[1]], 0)
        return nxt, (pos, jnp.where(ok, o, -1), cost)

    last, (cells, options, costs) = jax.lax.scan(body, fmap.start, None, length=max_options)
    cells = jnp.concatenate([cells, last[None]])
    total = values.value[fmap.start[0], fmap.start[1]]
    found = total < UNREACHABLE
    length = jnp.where(found, (options >= 0).sum(), -1).astype(jnp.int32)
    return OptionPath(cells, options, costs, length, total)
