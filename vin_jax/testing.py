"""A conformance kit: checks that a planner, a generator or an option set keeps the library's
contracts, for the library's own tests and for one's own planners (as jumanji and pgx ship API
tests every environment must pass).

    from vin_jax import testing
    testing.check_planner(my_planner)                       # jit, vmap, retraces, dtypes, legality,
                                                            # no wall hits, actions in range
    testing.check_planner(trained, min_success=0.95)        # ... and optimality against BFS
    testing.check_generator(gridworld.generate, GridWorldConfig(height=8, width=8))
    testing.check_option_set(GRID_OPTIONS, None, obstacles)

Every check raises AssertionError with what broke.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import chex
import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.core.moves import MOVES
from vin_jax.core.option_set import OptionSet
from vin_jax.core.protocol import check_registered
from vin_jax.domains import gridworld
from vin_jax.planners import core, is_planner
from vin_jax.planners.dispatch import as_planner

_STEPS = {tuple(m) for m in MOVES.tolist()}


def random_rows(key: jax.Array, grid_shape: tuple[int, int], n: int = 16):
    """``n`` fresh grid-world rows from ``key`` (up to 10% of the cells blocked).

    Args:
      key: a JAX PRNG key.
      grid_shape: (H, W), the maps' size.
      n: int, the rows.

    Returns:
      ``(obstacles bool[n, H, W], start int32[n, 2], goal int32[n, 2])`` NumPy arrays (start
      before goal, as everywhere in vin_jax).
    """
    h, w = grid_shape
    cfg = gridworld.GridWorldConfig(height=h, width=w, max_obstacles=max(h * w // 10, 1))
    m = jax.vmap(lambda k: gridworld.generate(k, cfg))(jax.random.split(key, n))
    return np.asarray(m.obstacles), np.asarray(m.start), np.asarray(m.goal)


def check_paths(result: core.PlanResult, obstacles, *, start, goal) -> None:
    """Check the rollouts' paths; AssertionError with what broke.

    Every rollout starts at its start, moves by one of the 8 moves into free cells of the grid (a
    rollout that ended on a blocked move counts that step in place), is frozen after its end, and
    a reached one ends at its goal in at least the BFS length.

    Args:
      result: the :class:`vin_jax.PlanResult` of B rollouts (NumPy or JAX arrays).
      obstacles: bool[B, H, W], the maps planned on.
      start, goal: int[B, 2], keyword-only.
    """
    path, steps = np.asarray(result.path), np.asarray(result.steps)
    h, w = obstacles.shape[-2:]
    assert (path[:, 0] == start).all(), "path: row 0 of a path is not its start"
    assert ((path >= 0) & (path < (h, w))).all(), "path: leaves the grid"
    for i in range(len(path)):
        p, n = path[i], int(steps[i])
        cells = obstacles[i][p[:, 0], p[:, 1]]
        assert not cells.any(), f"path: row {i} enters an obstacle"
        moved = n - 1 if result.hit[i] else n  # a blocked move counts as a step, in place
        deltas = {tuple(d) for d in (p[1 : moved + 1] - p[:moved]).tolist()}
        assert deltas <= _STEPS, f"path: row {i} takes a step that is not a move: {deltas - _STEPS}"
        assert (p[n:] == p[n]).all(), f"path: row {i} moves after its end"
        if result.reached[i]:
            assert tuple(p[n]) == tuple(goal[i]), f"reached: row {i} does not end at its goal"
            assert n >= result.length[i], f"steps: row {i} is shorter than the BFS length"


def _dtypes(r: core.PlanResult, b: int, grid_shape) -> None:
    for name, dtype in (("reached", np.bool_), ("hit", np.bool_), ("steps", np.int32),
                        ("decisions", np.int32), ("length", np.int32),
                        ("option_choices", np.int32)):  # fmt: skip
        x = np.asarray(getattr(r, name))
        assert x.dtype == dtype and x.shape == (b,), f"{name}: {x.dtype}{x.shape}, expected [{b}]"
    path = np.asarray(r.path)
    assert path.dtype == np.int32 and path.shape[0] == b and path.shape[2] == 2, "path: dtype/shape"
    if r.value is not None:
        v = np.asarray(r.value)
        assert v.dtype == np.float32 and v.shape == (b, *grid_shape), f"value: {v.dtype}{v.shape}"


DEFAULT_GRID = (16, 16)  # check_planner's default map size (a planner without grid_shape)
DEFAULT_ROWS = 16  # its default rows: the longest paths of 4x as many fresh rows


def hard_rows(
    key: jax.Array, grid_shape: tuple[int, int], n: int = DEFAULT_ROWS, corner_cutting: bool = True
):
    """The ``n`` rows with the longest BFS paths of ``4 * n`` fresh rows (:func:`random_rows`).

    Under ``corner_cutting=False`` the lengths are the rule's and a row whose start reaches its
    goal only through a cut corner is never kept.

    Args:
      key: a JAX PRNG key.
      grid_shape: (H, W), the maps' size.
      n: int, the rows kept.
      corner_cutting: bool, the moves' corner rule of the BFS.

    Returns:
      ``(obstacles bool[n, H, W], start int32[n, 2], goal int32[n, 2])`` NumPy arrays, in the
      order they were drawn.
    """
    from vin_jax.domains import bfs

    obstacles, start, goal = random_rows(key, grid_shape, 4 * n)
    dist = np.asarray(
        jax.vmap(lambda o, g: bfs.distance_map(o, g, corner_cutting))(
            jnp.asarray(obstacles), jnp.asarray(goal)
        )
    )
    length = dist[np.arange(len(start)), start[:, 0], start[:, 1]]
    length = np.where(length >= bfs.UNREACHABLE, -1, length)
    keep = np.sort(np.argsort(-length, kind="stable")[:n])
    return obstacles[keep], start[keep], goal[keep]


def check_planner(
    planner: Any,
    rows: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    *,
    key: jax.Array | None = None,
    grid_shape: tuple[int, int] | None = None,
    max_steps: int | None = None,
    min_success: float | None = None,
    corner_cutting: bool = True,
    max_hits: float = 0.0,
    move_cost: str = "unit",
) -> core.PlanResult:
    """Check ``planner`` against the protocol and :func:`vin_jax.plan`'s contracts.

    On ``rows``: the planner is a registered pytree of the protocol; ``plan`` returns the
    documented dtypes and shapes and legal paths; no more than ``max_hits`` of the rollouts end on
    a blocked move (walking into a wall or off the grid), whatever ``min_success``; the planner's
    actions (at every start, and at every cell a flat planner's rollouts visit) are in the
    executor's range; ``jax.jit(plan_fn)`` equals ``plan`` with the same budget and traces once for
    two calls; ``jax.vmap`` over a further leading axis equals the flat call; ``plan`` of another
    batch size in the same bucket compiles nothing new. AssertionError with what broke.

    Args:
      planner: a planner of the protocol, a :class:`vin_jax.RestoredRun` or a run folder.
      rows: ``(obstacles bool[B, H, W], start int[B, 2], goal int[B, 2])``, B even and >= 2;
        None (default): :func:`hard_rows`, the 16 longest paths of 64 fresh grid-world rows.
      key: the PRNG key of the default rows; None: ``jax.random.key(0)``.
      grid_shape: (H, W) of the default rows; None: the planner's ``metadata["grid_shape"]``,
        else 16x16.
      max_steps: the budget of the ``plan_fn`` checks; None: the budget bucket of twice the
        longest BFS length.
      min_success: also check that the fraction of rows reached in exactly the BFS length (strict
        success; under ``move_cost="octile"``, at exactly the optimal octile cost) is at least
        this; None (default): no optimality check.
      corner_cutting: bool, the moves' corner rule every plan is asked for.
      max_hits: float, the fraction of rows that may end on a blocked move (e.g. 1.0 for an
        untrained network's random moves: the protocol's checks only).
      move_cost: ``"unit"`` or ``"octile"``, the move cost every plan is asked for.

    Returns:
      ``plan``'s :class:`vin_jax.PlanResult` on the rows.
    """
    if is_planner(planner):
        try:
            check_registered(planner)
        except ValueError as e:
            raise AssertionError(str(e)) from None
    planner = as_planner(planner)
    assert is_planner(planner), f"planner: {type(planner).__name__} is not of the protocol"
    if rows is None:
        shape = grid_shape or tuple(
            getattr(planner, "metadata", {}).get("grid_shape", DEFAULT_GRID)
        )
        rows = hard_rows(
            jax.random.key(0) if key is None else key, shape, corner_cutting=corner_cutting
        )
    obstacles, start, goal = (np.asarray(x) for x in rows)
    b = len(obstacles)
    assert b >= 2 and b % 2 == 0, "rows: expected an even number of rows, at least 2"
    rule = {"corner_cutting": corner_cutting, "move_cost": move_cost}
    r = core.plan(planner, obstacles, start=start, goal=goal, **rule)
    _dtypes(r, b, obstacles.shape[-2:])
    check_actions(planner, r, obstacles, start=start, goal=goal, corner_cutting=corner_cutting)
    check_paths(r, obstacles, start=start, goal=goal)
    hits = np.flatnonzero(np.asarray(r.hit))
    assert len(hits) <= max_hits * b, (
        f"hit: {len(hits)} of {b} rollouts end on a blocked move (a wall or the grid's edge; "
        f"rows {hits[:8].tolist()}); a planner must not walk into walls (max_hits: the fraction "
        f"allowed, {max_hits:g})"
    )
    steps = max_steps or core.budget_bucket(2 * int(r.length.max()))

    f = plan_fn_traced_once(planner, steps, corner_cutting, move_cost)
    jitted = f(obstacles, start=start, goal=goal)
    again = f(obstacles[::-1], start=start[::-1], goal=goal[::-1])  # other values, the same shapes
    host = core.plan(planner, obstacles, start=start, goal=goal, budget=steps, **rule)
    for name in core.PlanResult._fields:
        a, h = getattr(jitted, name), getattr(host, name)
        assert (a is None) == (h is None), f"{name}: plan_fn and plan disagree on None"
        if a is not None and name == "value":  # float rounding depends on the batch's padding
            scale = float(np.abs(h).max()) if np.isfinite(h).all() else 1.0
            np.testing.assert_allclose(np.asarray(a), h, rtol=1e-4, atol=1e-4 * scale, err_msg=name)
        elif a is not None:
            np.testing.assert_array_equal(np.asarray(a), h, err_msg=name)
    np.testing.assert_array_equal(np.asarray(again.steps), host.steps[::-1], err_msg="again")

    split = lambda x: x.reshape(2, b // 2, *x.shape[1:])  # noqa: E731
    vm = jax.jit(jax.vmap(core.plan_fn(planner, max_steps=steps, **rule)))
    out = vm(split(obstacles), start=split(start), goal=split(goal))
    for name in ("reached", "steps", "path", "hit"):
        np.testing.assert_array_equal(
            np.asarray(getattr(out, name)).reshape(getattr(host, name).shape),
            getattr(host, name), err_msg=f"vmap: {name}",
        )  # fmt: skip

    before = core.compiled_shapes()
    core.plan(planner, obstacles[:-1], start=start[:-1], goal=goal[:-1], budget=steps, **rule)
    after = core.compiled_shapes()
    assert after == before, (
        f"plan: a batch of {b - 1} after {b} compiled again ({before} -> {after})"
    )

    if min_success is not None:
        if move_cost == "unit":
            exact = r.steps == r.length
        else:
            exact = _octile_optimal(r, obstacles, goal, corner_cutting)
        strict = float(np.mean(r.reached & exact))
        assert strict >= min_success, f"strict success {strict:.3f} < {min_success}"
    return r


def check_actions(
    planner, result: core.PlanResult, obstacles, *, start, goal, corner_cutting: bool = True
) -> None:
    """The planner's actions are in its executor's range ``[0, num_actions)``.

    Checked at every start (a decision of every planner) and, for a planner without options
    (every step a decision), at every cell its rollouts visit. An action outside is executed as a
    blocked move, so without this check it reads as a wall hit. AssertionError naming the first.

    Args:
      planner: a planner of the protocol.
      result: its :class:`vin_jax.PlanResult` on the rows (its paths give the cells visited).
      obstacles: bool[B, H, W].
      start, goal: int[B, 2], keyword-only.
      corner_cutting: bool, the moves' corner rule (picks the executor).
    """
    executor = planner.executor(corner_cutting=corner_cutting)
    n_actions = executor.num_actions
    b = len(obstacles)
    if executor.num_options == 0:
        path = np.asarray(result.path)
        cells = np.unique(
            np.concatenate([np.repeat(np.arange(b), path.shape[1])[:, None],
                            path.reshape(-1, 2)], 1), axis=0,
        )  # fmt: skip
        row, cells = cells[:, 0], cells[:, 1:]
    else:
        row, cells = np.arange(b), np.asarray(start)
    o, g = jnp.asarray(obstacles), jnp.asarray(goal, jnp.int32)
    maps = planner.prepare(o, g, corner_cutting=corner_cutting)
    for i in range(0, len(row), 256):  # chunks: a planner may run its network at each cell
        rr = row[i : i + 256]
        picked = jax.tree.map(lambda x, rr=rr: x[rr], maps)
        act = np.asarray(planner.decide(picked, o[rr], jnp.asarray(cells[i : i + 256]), g[rr]))
        bad = np.flatnonzero((act < 0) | (act >= n_actions))
        assert not len(bad), (
            f"actions: the planner emits action {int(act[bad[0]])} at {tuple(cells[i + bad[0]])} "
            f"(row {int(rr[bad[0]])}); its executor runs actions 0..{n_actions - 1}"
        )


def _octile_optimal(r: core.PlanResult, obstacles, goal, corner_cutting: bool) -> np.ndarray:
    """bool[B]: each rollout's path costs exactly its pair's optimal octile cost."""
    from vin_jax.domains import shortest_path as sp
    from vin_jax.evaluation import metrics

    cost = metrics.path_cost(r.path, r.steps, "octile")
    out = []
    for i, o in enumerate(obstacles):
        c = sp.cost_map(o, goal[i], corner_cutting, "octile")
        s = tuple(np.asarray(r.path)[i, 0])
        out.append(abs(cost[i] - sp.cost_value(c.ones[s], c.roots[s])) <= 1e-9 * cost[i])
    return np.asarray(out)


def plan_fn_traced_once(
    planner, max_steps: int, corner_cutting: bool = True, move_cost: str = "unit"
) -> Callable:
    """``jax.jit(plan_fn(planner))`` that fails (chex) if it traces more than once.

    chex counts the traces of a function by its code, shared by every ``plan_fn``: the count
    starts again.

    Args:
      planner: a planner of the protocol.
      max_steps: int, the ``plan_fn``'s static budget.
      corner_cutting: bool, the moves' corner rule.
      move_cost: ``"unit"`` or ``"octile"``.

    Returns:
      The jitted ``f(obstacles, *, start, goal) -> PlanResult``.
    """
    chex.clear_trace_counter()
    return jax.jit(
        chex.assert_max_traces(core.plan_fn(planner, max_steps=max_steps,
                                            corner_cutting=corner_cutting,
                                            move_cost=move_cost), n=1)
    )  # fmt: skip


def check_generator(generate: Callable, config: Any, *, n: int = 8) -> None:
    """Check a domain's ``generate(key, config)``; AssertionError with what broke.

    It must be pure in its key (the same key, the same map; other keys, other maps), jittable and
    vmappable (equal to one call per key), traced once for two calls, with bool[H, W] obstacles
    and int32[2] start and goal on free cells, distinct and reachable.

    Args:
      generate: ``generate(key, config)``, returning a map with ``obstacles``, ``start``, ``goal``.
      config: the generator's config (static).
      n: int, the keys drawn.
    """
    from vin_jax.domains import bfs

    keys = jax.random.split(jax.random.key(1), n)
    chex.clear_trace_counter()
    f = jax.jit(chex.assert_max_traces(lambda k: generate(k, config), n=1))
    one = f(keys[0])
    f(keys[1])
    np.testing.assert_array_equal(np.asarray(f(keys[0]).obstacles), np.asarray(one.obstacles))
    batch = jax.vmap(lambda k: generate(k, config))(keys)
    np.testing.assert_array_equal(np.asarray(batch.obstacles[0]), np.asarray(one.obstacles))
    obstacles, start, goal = (np.asarray(x) for x in (batch.obstacles, batch.start, batch.goal))
    assert obstacles.dtype == np.bool_ and obstacles.ndim == 3, f"obstacles: {obstacles.dtype}"
    for name, cell in (("start", start), ("goal", goal)):
        assert cell.dtype == np.int32 and cell.shape == (n, 2), f"{name}: {cell.dtype}{cell.shape}"
        assert not obstacles[np.arange(n), cell[:, 0], cell[:, 1]].any(), f"{name}: on an obstacle"
    assert (start != goal).any(1).all(), "start: equal to its goal"
    assert len({o.tobytes() for o in obstacles}) > 1 or n == 1, "obstacles: every key the same"
    dist = jax.vmap(bfs.distance_map)(jnp.asarray(obstacles), jnp.asarray(goal))
    assert (np.asarray(dist)[np.arange(n), start[:, 0], start[:, 1]] < bfs.UNREACHABLE).all(), (
        "start: cannot reach its goal"
    )


def check_option_set(option_set: OptionSet, ctx: Any, obstacles: np.ndarray) -> None:
    """Check an option set's functions; AssertionError with what broke.

    They must be jittable and vmappable over cells, with bool[O] initiation, int32 moves in
    [-1, 8) and bool termination, the same under ``jit`` as eagerly.

    Args:
      option_set: the :class:`vin_jax.core.option_set.OptionSet`.
      ctx: its context for the map (None for the grid options).
      obstacles: bool[H, W] (NumPy), the map; up to 16 of its free cells are tried.
    """
    assert isinstance(option_set, OptionSet), f"option_set: {type(option_set).__name__}"
    o = option_set.num_options
    h, w = obstacles.shape
    cells = jnp.asarray(np.argwhere(~obstacles)[:16], jnp.int32)

    def at(pos):
        opts = jnp.arange(o)
        t = jnp.ones(o, jnp.int32)
        moves = jax.vmap(lambda k: option_set.policy(ctx, k, pos, t[0]))(opts)
        ends = jax.vmap(lambda k: option_set.termination(ctx, k, pos, t[0]))(opts)
        return option_set.initiation(ctx, pos), moves, ends

    init, moves, ends = jax.jit(jax.vmap(at))(cells)
    e_init, e_moves, e_ends = at(cells[0])
    assert init.dtype == jnp.bool_ and init.shape == (len(cells), o), f"initiation: {init.shape}"
    assert ends.dtype == jnp.bool_, f"termination: {ends.dtype}"
    assert jnp.issubdtype(moves.dtype, jnp.integer), f"policy: {moves.dtype}"
    assert ((moves >= -1) & (moves < len(MOVES))).all(), "policy: a move outside [-1, 8)"
    np.testing.assert_array_equal(np.asarray(init[0]), np.asarray(e_init))
    np.testing.assert_array_equal(np.asarray(moves[0]), np.asarray(e_moves))
    np.testing.assert_array_equal(np.asarray(ends[0]), np.asarray(e_ends))


__all__ = [
    "check_actions",
    "check_generator",
    "check_option_set",
    "check_paths",
    "check_planner",
    "hard_rows",
    "random_rows",
]
