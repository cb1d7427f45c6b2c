"""Planning over the options induced from a rooms world's map (:mod:`vin_jax.hierarchy.induced`).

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
With the BFS expert's action maps (:func:`~vin_jax.hierarchy.induced.expert_actions`) this is
the exact SMDP optimum; with a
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

All functions are pure and jittable with the static
:class:`~vin_jax.hierarchy.induced.OptionSpec`; vmap over maps.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.core import engine
from vin_jax.core.moves import MOVES, legal_moves, shift
from vin_jax.hierarchy.induced import (
    DIRECTIONS,
    STOP,
    UNREACHABLE,
    OptionSpec,
    RoomWindows,
    geometry,
)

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
      win: the map's :class:`~vin_jax.hierarchy.induced.RoomWindows`.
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
      win: the map's :class:`~vin_jax.hierarchy.induced.RoomWindows` (with the goal:
        :func:`~vin_jax.hierarchy.induced.room_windows`).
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
      windows: :class:`~vin_jax.hierarchy.induced.RoomWindows` of the map with no goal
        (:data:`NO_GOAL`): every doorway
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
      win: :func:`~vin_jax.hierarchy.induced.room_windows` of the map with goal :data:`NO_GOAL`.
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
      ``(room, window)``: int32[], the goal's room (0-based), and a
      :class:`~vin_jax.hierarchy.induced.RoomWindows` of one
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
      mode, door_slots: the option set (:class:`~vin_jax.hierarchy.induced.OptionSpec`).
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
