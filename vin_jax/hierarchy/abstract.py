"""The per-map cache of the any-map hierarchy and its queries: pure, jittable, vmappable.

Once per map (:func:`prepare_map`): the learned cost image of the map (the trained gated
propagation's ``cost_image``, goal channel blank), the cluster entrances
(:mod:`vin_jax.hierarchy.clusters`), and for every entrance node its *option model*: the learned
cost-to-go from every cell of its cluster to it, the gated propagation's fixed point
(``gated_prop.propagate``'s iteration) run on the cluster's ``C x C`` window with every cell outside
closed. The windows share the network's weights by translation; the abstract graph's intra-cluster
edge costs are read off those fields.

Per query (:func:`query`): the goal's option (the propagation on the goal's one window), value
iteration (min-plus) over the abstract graph from the goal's cluster to every node, and
:func:`rollout`: at each cell the hierarchy picks the best of (go to the goal in its window, go to
node p of the cell's cluster, cross from the node at the cell to its partner), then takes the
option field's greedy move. Every choice lowers ``W(x) = min_p field_p(x) + V(p)`` by at least
the cell's learned cost, so the rollout cannot cycle. Queries in the goal's own cluster are the
same: the in-window path competes with paths that leave the cluster.

Costs are paid on leaving a cell, as in ``gated_prop.step`` (``u(s) = max(u0, max u(s + a) -
cost(s))``): a crossing from node p costs ``cost(p)``.
"""

from __future__ import annotations

from typing import NamedTuple

import chex
import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.core.moves import MOVES
from vin_jax.hierarchy.clusters import (
    ClusterConfig,
    Layout,
    cluster_nodes,
    pad_map,
    partner_index,
    windows,
)
from vin_jax.models import gated_prop
from vin_jax.models.gated_prop import GatedPropConfig
from vin_jax.models.mvprop import BIG


class MapCache(NamedTuple):
    """Everything a query reads about one map (N = clusters, P = node slots, C = cluster side).

    Attributes:
      cost: float32[Hp, Wp], the learned cost of leaving each cell (BIG: closed or padding).
      free: bool[Hp, Wp], the map's free cells (padding blocked).
      node_cell: int32[N, P, 2], each entrance node's cell.
      node_valid: bool[N, P].
      node_cost: float32[N, P], the learned cost at each node (the crossing's cost).
      field: float32[N, P, C, C], option models: learned cost from each cell of the cluster to
        the node inside the cluster (BIG where it cannot be reached so).
      dist: float32[N, P, P], ``dist[c, p, q]``: learned cost from node p to node q in cluster c.
      dropped: int32[], transitions dropped for want of slots (0: the graph keeps every one).
      sweeps: int32[], the sub-controller's propagation iterations (all windows at once).
      obstacles: bool[H, W], the map itself (unpadded).
    """

    cost: jax.Array
    free: jax.Array
    node_cell: jax.Array
    node_valid: jax.Array
    node_cost: jax.Array
    field: jax.Array
    dist: jax.Array
    dropped: jax.Array
    sweeps: jax.Array
    obstacles: jax.Array


class Query(NamedTuple):
    """One goal's abstract values on a map.

    Attributes:
      goal: int32[2].
      goal_origin: int32[2], the top-left cell (padded map) of the goal's window: its cluster
        grown by ``margin`` cells on every side.
      goal_field: float32[C + 2 margin, C + 2 margin], learned cost to the goal inside that
        window (the sub-controller on it).
      value: float32[N, P], learned cost from each node to the goal (through the abstract graph).
      sweeps: int32[], abstract value-iteration sweeps.
      goal_sweeps: int32[], the sub-controller's iterations on the goal's window.
    """

    goal: jax.Array
    goal_origin: jax.Array
    goal_field: jax.Array
    value: jax.Array
    sweeps: jax.Array
    goal_sweeps: jax.Array


def _window_fixed_point(
    u0: jax.Array, cost: jax.Array, size: int, model: GatedPropConfig
) -> tuple[jax.Array, jax.Array]:
    """(field, iterations): the gated propagation's fixed point on [..., C, C] windows, as a
    cost-to-go (``-u``, capped at BIG)."""
    u, t = gated_prop.fixed_point(u0, cost, size * size, model.check_every, model.schedule)
    return jnp.minimum(-u, BIG), t


def prepare_map(
    params: dict, model: GatedPropConfig, config: ClusterConfig, obstacles: jax.Array
) -> MapCache:
    """The per-map cache (pure; jit it with ``model`` and ``config`` static).

    Args:
      params: the gated propagation's parameters (e.g. ``vin_jax.pretrained.load("gated32")``).
      model: its config.
      config: the cluster decomposition.
      obstacles: bool[H, W].

    Returns:
      A :class:`MapCache` (a pytree: reusable across jitted query calls).
    """
    chex.assert_rank(obstacles, 2)
    h, w = obstacles.shape
    layout = Layout(h, w, config)
    c = config.size
    obs = jnp.stack([jnp.zeros((h, w)), obstacles.astype(jnp.float32)], -1)[None]
    cost = gated_prop.cost_image(params, obs, model)[0]
    hp, wp = layout.padded
    cost = jnp.pad(cost, ((0, hp - h), (0, wp - w)), constant_values=BIG)
    free = ~pad_map(obstacles, layout)
    nodes = cluster_nodes(free, layout)
    n, p = layout.clusters, config.nodes
    origin = _origins(layout)  # [N, 2]
    local = nodes.cell - origin[:, None, :]  # [N, P, 2]
    onehot = (jnp.arange(c)[None, None, :, None] == local[..., 0, None, None]) & (
        jnp.arange(c)[None, None, None, :] == local[..., 1, None, None]
    )
    u0 = jnp.where(onehot & nodes.valid[..., None, None], 0.0, -BIG)
    cost_w = windows(cost, layout)  # [N, C, C]
    field, sweeps = _window_fixed_point(u0, cost_w[:, None], c, model)
    chex.assert_shape(field, (n, p, c, c))
    # dist[c, p, q] = field[c, q] at node p's cell
    at = jax.vmap(lambda f, loc: f[:, loc[:, 0], loc[:, 1]])(field, local)  # [N, Q, P]
    dist = jnp.swapaxes(at, 1, 2)
    node_cost = cost[nodes.cell[..., 0], nodes.cell[..., 1]]
    return MapCache(
        cost, free, nodes.cell, nodes.valid, node_cost, field, dist, nodes.dropped, sweeps,
        obstacles,
    )  # fmt: skip


def _origins(layout: Layout) -> jax.Array:
    c = layout.config.size
    i, j = np.divmod(np.arange(layout.clusters), layout.cols)
    return jnp.asarray(np.stack([i * c, j * c], -1), jnp.int32)


def _cluster_of(cell: jax.Array, layout: Layout) -> jax.Array:
    c = layout.config.size
    return (cell[0] // c) * layout.cols + cell[1] // c


def query(
    cache: MapCache,
    goal: jax.Array,
    model: GatedPropConfig,
    margin: int = 0,
    max_sweeps: int | None = None,
) -> Query:
    """The abstract values of one goal int32[2] (:func:`query_batch` of one goal).

    Args:
      cache: a map's :class:`MapCache`.
      goal: int32[2], a free cell.
      model: the gated propagation's config (its schedule).
      margin: static, cells added to each side of the goal's window.
      max_sweeps: cap on the abstract sweeps (None: every node, enough for any map).

    Returns:
      A :class:`Query` of the one goal (no leading axis).
    """
    chex.assert_shape(goal, (2,))
    q = query_batch(cache, goal[None], model, margin, max_sweeps)
    return jax.tree.map(lambda x: x[0], q)


def query_batch(
    cache: MapCache,
    goal: jax.Array,
    model: GatedPropConfig,
    margin: int = 0,
    max_sweeps: int | None = None,
) -> Query:
    """The abstract values of B goals int32[B, 2] (a :class:`Query` with leading axis B).

    The goal's option: the sub-controller on the goal's cluster grown by ``margin`` cells on
    every side (so a start near the goal, across a border, is reached without going through
    an entrance); every node inside that window starts from its cost there. Then min-plus
    value iteration over the abstract graph, on values laid out [N, P, B] (the goals the minor
    axis, so the product vectorizes over them), until every goal's values have converged
    (``sweeps``: that shared count).

    Args:
      cache: a map's :class:`MapCache`.
      goal: int32[B, 2], free cells.
      model: the gated propagation's config (its schedule).
      margin: static, cells added to each side of the goal's window.
      max_sweeps: cap on the abstract sweeps (None: every node, enough for any map).

    Returns:
      A :class:`Query` with leading axis B.
    """
    chex.assert_rank(goal, 2)
    n, p, c, _ = cache.field.shape
    b = goal.shape[0]
    hp, wp = cache.cost.shape
    layout = Layout(hp, wp, ClusterConfig(size=c, slots=(p - 4) // 4, piece=c))
    origin = _origins(layout)
    m = int(margin)
    side = c + 2 * m
    cost_p = jnp.pad(cache.cost, m, constant_values=BIG)  # window origins shift by m

    def goal_side(g):
        cg = _cluster_of(g, layout)
        og = origin[cg] - m  # on the padded map (may be negative: cost_p's padding)
        gl = g - og
        cost_g = jax.lax.dynamic_slice(cost_p, (og[0] + m, og[1] + m), (side, side))
        u0 = jnp.full((side, side), -BIG).at[gl[0], gl[1]].set(0.0)
        gfield, gsweeps = _window_fixed_point(u0, cost_g, side, model)
        loc = cache.node_cell - og
        inside = jnp.all((loc >= 0) & (loc < side), -1) & cache.node_valid
        lr, lc = jnp.clip(loc[..., 0], 0, side - 1), jnp.clip(loc[..., 1], 0, side - 1)
        return og, gfield, gsweeps, jnp.where(inside, gfield[lr, lc], BIG)

    og, gfield, gsweeps, v_init = jax.vmap(goal_side)(goal)
    v_init = jnp.moveaxis(v_init, 0, -1)  # [N, P, B]
    partner = jnp.asarray(partner_index(layout))
    has = ((partner >= 0) & cache.node_valid)[..., None]
    pflat = jnp.maximum(partner, 0).reshape(-1)
    cap = max_sweeps or n * p

    def relax(v):
        across = v.reshape(n * p, b)[pflat].reshape(n, p, b)
        vx = jnp.where(has, cache.node_cost[..., None] + across, BIG)
        via = jnp.min(cache.dist[..., None] + vx[:, None, :, :], axis=2)
        return jnp.minimum(jnp.minimum(v_init, jnp.minimum(vx, via)), BIG)

    def cond(carry):
        v, prev, t = carry
        return (t < cap) & jnp.any(v != prev)

    def body(carry):
        v, _, t = carry
        return relax(v), v, t + 1

    v1 = relax(v_init)
    v, _, t = jax.lax.while_loop(cond, body, (v1, v_init, jnp.int32(1)))
    value = jnp.moveaxis(v, -1, 0)
    return Query(goal, og, gfield, value, jnp.full(b, t), gsweeps)


def value_at(cache: MapCache, q: Query, pos: jax.Array) -> jax.Array:
    """``W(pos)``, the hierarchy's learned cost from ``pos`` to the goal: the best of the goal's
    option (in the goal's window), the options to the nodes of ``pos``'s cluster and the crossing
    from a node at ``pos``.

    Args:
      cache: the map's :class:`MapCache`.
      q: the goal's :class:`Query` (one goal, no leading axis).
      pos: int32[2], a cell of the padded map (or off it).

    Returns:
      float32[], ``W(pos)`` (BIG: none; ``pos`` off the padded map reads BIG).
    """
    n, p, c, _ = cache.field.shape
    hp, wp = cache.cost.shape
    on = (pos[0] >= 0) & (pos[0] < hp) & (pos[1] >= 0) & (pos[1] < wp)
    pos = jnp.clip(pos, 0, jnp.array([hp - 1, wp - 1]))
    cols = wp // c
    cl = (pos[0] // c) * cols + pos[1] // c
    loc = pos % c
    f = cache.field[cl, :, loc[0], loc[1]]  # [P], one gather
    valid = cache.node_valid[cl]
    at_node = jnp.all(cache.node_cell[cl] == pos, -1) & valid
    v = q.value[cl]
    opt = jnp.min(jnp.where(valid & ~at_node, f + v, BIG))
    partner = _partner(cache)[cl]
    vx = cache.node_cost[cl] + q.value.reshape(-1)[jnp.maximum(partner, 0)]
    cross = jnp.min(jnp.where(at_node & (partner >= 0), vx, BIG))
    side = q.goal_field.shape[-1]
    gl = pos - q.goal_origin
    in_goal = jnp.all((gl >= 0) & (gl < side))
    gl = jnp.clip(gl, 0, side - 1)
    goal_v = jnp.where(in_goal, q.goal_field[gl[0], gl[1]], BIG)
    best = jnp.minimum(jnp.minimum(goal_v, jnp.minimum(opt, cross)), BIG)
    return jnp.where(on, best, BIG)


def _partner(cache: MapCache) -> jax.Array:
    n, p, c, _ = cache.field.shape
    hp, wp = cache.cost.shape
    layout = Layout(hp, wp, ClusterConfig(size=c, slots=(p - 4) // 4, piece=c))
    return jnp.asarray(partner_index(layout))


def choose(cache: MapCache, q: Query, pos: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The hierarchy's move at ``pos``: the neighbour of least ``W`` (:func:`value_at`).

    Following the option the abstract values pick at ``pos`` (towards the node of least
    ``field_p(pos) + V(p)``, or across from the node at ``pos``) lowers ``W`` by the cell's
    learned cost; the least neighbour does at least as well and may cut a corner across a
    border between two entrances.

    Args:
      cache: the map's :class:`MapCache`.
      q: the goal's :class:`Query`.
      pos: int32[2], the current cell.

    Returns:
      ``(move, value)``: int32[] the index of the move (into :data:`vin_jax.core.moves.MOVES`)
      and float32[] ``W`` of the cell it leads to (BIG: no way to the goal).
    """
    nbr = pos[None] + jnp.asarray(MOVES)
    w = jax.vmap(lambda y: value_at(cache, q, y))(nbr)
    move = jnp.argmin(w).astype(jnp.int32)
    return move, w[move]


class Rollout(NamedTuple):
    """One query's rollout (the engine's conventions: a blocked move counts a step in place).

    Attributes:
      path: int32[T + 1, 2], the cell after each move, the last repeated after the end.
      steps: int32[], moves taken.
      reached: bool[], at the goal within the budget without a blocked move.
      hit: bool[], ended on a blocked move.
    """

    path: jax.Array
    steps: jax.Array
    reached: jax.Array
    hit: jax.Array


def rollout(
    cache: MapCache, q: Query, start: jax.Array, budget: jax.Array, max_steps: int
) -> Rollout:
    """Follow the hierarchy from ``start`` to ``q.goal`` for at most ``budget`` moves.

    Args:
      cache: the map's :class:`MapCache`.
      q: the goal's :class:`Query`.
      start: int32[2].
      budget: int32[], at most ``max_steps``.
      max_steps: static, the path buffer's length.

    Returns:
      A :class:`Rollout`.
    """
    chex.assert_shape(start, (2,))
    hp, wp = cache.free.shape
    moves = jnp.asarray(MOVES)
    path = jnp.broadcast_to(start, (max_steps + 1, 2)).astype(jnp.int32)

    def cond(carry):
        _, _, _, done, _ = carry
        return ~done

    def body(carry):
        t, pos, path, _, hit = carry
        move, _ = choose(cache, q, pos)
        new = pos + moves[move]
        ok = (
            jnp.all((new >= 0) & (new < jnp.array([hp, wp])))
            & cache.free[jnp.clip(new[0], 0, hp - 1), jnp.clip(new[1], 0, wp - 1)]
        )
        pos = jnp.where(ok, new, pos)
        t = t + 1
        path = path.at[t].set(pos)
        hit = ~ok
        done = hit | jnp.all(pos == q.goal) | (t >= budget)
        return t, pos, path, done, hit

    done0 = jnp.all(start == q.goal) | (budget <= 0)
    init = (jnp.int32(0), start.astype(jnp.int32), path, done0, jnp.array(False))
    t, pos, path, _, hit = jax.lax.while_loop(cond, body, init)
    path = jnp.where(jnp.arange(max_steps + 1)[:, None] > t, pos, path)  # frozen after the end
    return Rollout(path, t, jnp.all(pos == q.goal) & ~hit & (t <= budget), hit)


CHUNK = 128  # queries a solve runs at once (the min-plus product holds N * P * P * CHUNK)


def solve(
    cache: MapCache,
    model: GatedPropConfig,
    start: jax.Array,
    goal: jax.Array,
    budget: jax.Array,
    max_steps: int,
    margin: int = 0,
    chunk: int = CHUNK,
) -> tuple[Rollout, Query]:
    """B queries on one map (:func:`query_batch`, then :func:`rollout` vmapped), ``chunk``
    queries at a time (``lax.map`` over chunks; the last padded).

    Args:
      cache: the map's :class:`MapCache`.
      model: the gated propagation's config.
      start, goal: int32[B, 2].
      budget: int32[B], each at most ``max_steps``.
      max_steps: static, the paths' length.
      margin: static, the goal window's margin (:func:`query_batch`).
      chunk: static, queries per chunk.

    Returns:
      ``(Rollout, Query)`` with leading axis B.
    """
    chex.assert_rank([start, goal, budget], [2, 2, 1])
    b = start.shape[0]
    chex.assert_shape([goal, budget], [(b, 2), (b,)])

    def one(args):
        s, g, bud = args
        q = query_batch(cache, g, model, margin)
        r = jax.vmap(lambda qq, ss, bb: rollout(cache, qq, ss, bb, max_steps))(q, s, bud)
        return r, q

    if b <= chunk:
        return one((start, goal, budget))
    k = -(-b // chunk)
    padded = k * chunk

    def split(x):
        x = jnp.concatenate([x, jnp.repeat(x[-1:], padded - b, axis=0)])
        return x.reshape(k, chunk, *x.shape[1:])

    out = jax.lax.map(one, (split(start), split(goal), split(budget)))
    return jax.tree.map(lambda x: x.reshape(padded, *x.shape[2:])[:b], out)


__all__ = [
    "MapCache",
    "Query",
    "Rollout",
    "choose",
    "prepare_map",
    "query",
    "query_batch",
    "rollout",
    "solve",
    "value_at",
]
