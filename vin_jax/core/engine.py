"""The rollout engine: one executor for primitive moves, the grid world's options and the hierarchy.

A rollout is a fixed-length ``lax.scan`` over a static budget of primitive steps with a done mask (no
auto-reset, no while loop). At a *decision* step (no option running) the policy picks an action:
actions ``[0, num_primitives)`` are primitive moves (one-step options), the next O are the options
of an :class:`vin_jax.core.option_set.OptionSet`. A chosen option runs its policy one primitive
step at a time until its termination rule, or its ``max_steps`` cap, ends it; then the policy
decides again. So flat moves (no option set), the grid world's two-step options (a fixed sequence
of two moves) and the four-rooms hierarchy (options that run a sub-controller's action map until
its targets) are option sets of this one executor. Every move is made with
:func:`vin_jax.core.moves.step`.

A rollout ends
- at the goal (also in the middle of an option: the goal is absorbing): ``reached``;
- at a blocked move (an obstacle, the edge, the corner rule, an invalid action, an option chosen
  outside its initiation set): ``hit``; the step counts;
- when a running option leaves its region (:attr:`Executor.region`): ``strayed``; the step counts;
- at a decision where no action is available (an options-only policy where no option is
  initiable): ``stuck``; no step is taken;
- with :attr:`Executor.early_exit`, on arriving at a decision cell where it decided before:
  ``cycled`` (a policy that is a function of (map, cell, goal) would loop there forever, the same
  outcome as running out the budget, found sooner);
- when its budget runs out: ``max_steps`` (static), or a traced per-rollout ``budget``.

Entry points: :func:`rollout` (one rollout; vmap it), :func:`batched_rollout` (a batch with a
batch-level policy; with early exit it skips the remaining steps once every rollout is over),
and, above this layer, :mod:`vin_jax.evaluation.outcomes` (a model's greedy rollouts).
Budgets are rounded with
:func:`bucket_budget` everywhere, so few static budgets compile.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from vin_jax.core import checks
from vin_jax.core.moves import NUM_MOVES, step
from vin_jax.core.option_set import OptionSet, tabular_options, tabular_region

# policy(obstacles bool[H, W], position int32[2], goal int32[2]) -> action int32[]
Policy = Callable[[jax.Array, jax.Array, jax.Array], jax.Array]
# batch_policy(obstacles bool[B, H, W], positions int32[B, 2], goals int32[B, 2]) -> int32[B]
BatchPolicy = Callable[[jax.Array, jax.Array, jax.Array], jax.Array]


def bucket_budget(n: int, multiple: int = 8) -> int:
    """The static step budget for ``n`` steps: ``n`` (at least 1) rounded up to a multiple of
    ``multiple``, so that rollouts of similar lengths share one compiled scan.

    Args:
      n: the steps needed (int; at least 1 is used).
      multiple: int >= 1, the rounding step.

    Returns:
      int, the budget: a multiple of ``multiple``, at least ``max(n, 1)``.
    """
    if not isinstance(multiple, int) or multiple < 1:
        raise ValueError(f"multiple: expected an int >= 1, got {multiple!r}")
    return int(-(-max(int(n), 1) // multiple) * multiple)


@dataclasses.dataclass(frozen=True)
class Executor:
    """What a rollout executes and when it ends (static: hashable, a jit static argument).

    Attributes:
      option_set: the options after the primitive moves; None: primitive moves only.
      num_primitives: 8 (actions 0..7 are moves), or 0 for a policy that only chooses options.
      corner_cutting: the corner rule of :mod:`vin_jax.core.moves`.
      region: ``(ctx, option int32[], position int32[2]) -> bool[]``: where a running option may
        be; a move that leaves it ends the rollout (``strayed``). None: options go anywhere.
      early_exit: end a rollout that arrives at a decision cell it decided at before, and skip
        the remaining steps of a batch once all its rollouts are over.
    """

    option_set: OptionSet | None = None
    num_primitives: int = NUM_MOVES
    corner_cutting: bool = True
    region: Callable[[Any, jax.Array, jax.Array], jax.Array] | None = None
    early_exit: bool = False

    def __post_init__(self):
        if self.num_primitives not in (0, NUM_MOVES):
            raise ValueError(
                f"num_primitives: expected 0 or {NUM_MOVES}, got {self.num_primitives!r}"
            )
        if self.option_set is not None and not isinstance(self.option_set, OptionSet):
            raise ValueError(
                f"option_set: expected an OptionSet or None, got {type(self.option_set).__name__}"
            )
        if self.option_set is None and (self.num_primitives == 0 or self.region is not None):
            raise ValueError("option_set: needed for num_primitives=0 and for a region")
        if self.region is not None and not callable(self.region):
            raise ValueError(f"region: expected a callable or None, got {self.region!r}")

    @property
    def num_options(self) -> int:
        return 0 if self.option_set is None else self.option_set.num_options

    @property
    def num_actions(self) -> int:
        """The policy's actions: the primitive moves, then the options."""
        return self.num_primitives + self.num_options


MOVES_ONLY = Executor()  # the 8 primitive moves, corner cutting allowed


@functools.cache
def tabular_executor(
    num_options: int,
    max_steps: int | None,
    names: tuple[str, ...] = (),
    corner_cutting: bool = True,
    strays: bool = False,
) -> Executor:
    """The one executor of every hierarchy: O options read from a tabular context
    (:class:`~vin_jax.core.option_set.TabularOptions`: where each option may start, its move and
    its termination at every cell), chosen by the policy (no primitive moves).

    Args:
      num_options: O.
      max_steps: moves before a running option is stopped (its cap), or None.
      names: one name per option, or ().
      corner_cutting: the corner rule of the moves.
      strays: a running option that leaves its ``region`` ends the rollout (``strayed``).

    Returns:
      The :class:`Executor` (cached: equal arguments give the same, hashable, executor).
    """
    checks.check_int(max_steps, "option_cap", 1, none="no cap")
    options = tabular_options(num_options, tuple(names), max_steps)
    return Executor(options, 0, corner_cutting, region=tabular_region if strays else None)


class Trace(NamedTuple):
    """One rollout over a budget of T primitive steps (a leading batch axis when batched).

    Attributes:
      positions: int32[T + 1, 2], the cell after each step; frozen after the end.
      moves: int32[T], the primitive move attempted at each step; -1 after the end.
      choices: int32[T], the policy's action where a step starts a decision, else -1.
      options: int32[T], the option running at each step (an index into the option set); -1 for
        a primitive move and after the end.
      steps: int32[], primitive steps taken.
      decisions: int32[], the policy's choices.
      option_choices: int32[], how many of them were options.
      capped: int32[], options ended by their ``max_steps`` cap (not by termination, not at the
        goal).
      reached: bool[], the goal was reached (without a hit).
      hit, strayed, stuck, cycled: bool[], how the rollout ended (see the module docstring).
    """

    positions: jax.Array
    moves: jax.Array
    choices: jax.Array
    options: jax.Array
    steps: jax.Array
    decisions: jax.Array
    option_choices: jax.Array
    capped: jax.Array
    reached: jax.Array
    hit: jax.Array
    strayed: jax.Array
    stuck: jax.Array
    cycled: jax.Array


class _Carry(NamedTuple):
    pos: jax.Array
    done: jax.Array
    steps: jax.Array
    option: jax.Array  # the running option, -1 at a decision
    t: jax.Array  # primitive steps of the running option so far
    decisions: jax.Array
    option_choices: jax.Array
    capped: jax.Array
    hit: jax.Array
    strayed: jax.Array
    stuck: jax.Array
    cycled: jax.Array
    visited: jax.Array | None  # bool[H, W], the decision cells so far (early exit only)


def _init(ex: Executor, obstacles, start, goal, budget) -> _Carry:
    z, f = jnp.int32(0), jnp.array(False)
    visited = None
    if ex.early_exit:
        visited = jnp.zeros(obstacles.shape, bool).at[start[0], start[1]].set(True)
    done = jnp.all(start == goal) | (budget <= 0)
    return _Carry(start, done, z, jnp.int32(-1), z, z, z, z, f, f, f, f, visited)


def _step(ex: Executor, action, obstacles, goal, ctx, budget, c: _Carry):
    """One primitive step of one rollout, given the policy's ``action`` at ``c.pos``."""
    opts = ex.option_set
    deciding = c.option < 0
    action = action.astype(jnp.int32)
    valid = (action >= 0) & (action < ex.num_actions)
    f = jnp.array(False)
    if opts is None:
        o, o_safe, t, starts, stuck = jnp.int32(-1), jnp.int32(0), c.t, f, f
        refused = ~valid
        move = action
    else:
        initiable = opts.initiation(ctx, c.pos)
        starts = deciding & (action >= ex.num_primitives)
        o = jnp.where(deciding, jnp.where(starts, action - ex.num_primitives, -1), c.option)
        o_safe = jnp.clip(o, 0, opts.num_options - 1)
        t = jnp.where(deciding, 0, c.t)
        refused = deciding & (~valid | (starts & ~initiable[o_safe]))
        stuck = (~c.done & deciding & ~initiable.any()) if ex.num_primitives == 0 else f
        move = jnp.where(o >= 0, opts.policy(ctx, o_safe, c.pos, t), action)
    move = jnp.where(refused, -1, move).astype(jnp.int32)
    active = ~c.done & ~stuck
    new, blocked = step(obstacles, c.pos, move, ex.corner_cutting)
    hit = active & blocked
    pos = jnp.where(active & ~blocked, new, c.pos)
    at_goal = jnp.all(pos == goal)
    steps = c.steps + active.astype(jnp.int32)
    running = o >= 0
    capped, strayed, nxt = f, f, jnp.int32(-1)
    if opts is not None:
        ends = opts.termination(ctx, o_safe, pos, t + 1)
        if opts.max_steps is not None:
            cap = t + 1 >= opts.max_steps
            capped = active & running & cap & ~ends & ~at_goal
            ends = ends | cap
        nxt = jnp.where(running & ~ends, o, -1)
        if ex.region is not None:
            strayed = active & running & ~blocked & ~at_goal & ~ex.region(ctx, o_safe, pos)
    cycled, visited = f, c.visited
    if ex.early_exit:
        arrives = active & ~blocked & (nxt < 0)  # the next step is a decision at pos
        cycled = arrives & c.visited[pos[0], pos[1]]
        visited = visited.at[pos[0], pos[1]].set(visited[pos[0], pos[1]] | arrives)
    decides = active & deciding
    new_c = _Carry(
        pos=pos,
        done=c.done | stuck | hit | strayed | at_goal | cycled | (steps >= budget),
        steps=steps,
        option=jnp.where(active, nxt, c.option),
        t=t + 1,
        decisions=c.decisions + decides.astype(jnp.int32),
        option_choices=c.option_choices + (active & starts & valid).astype(jnp.int32),
        capped=c.capped + capped.astype(jnp.int32),
        hit=c.hit | hit,
        strayed=c.strayed | strayed,
        stuck=c.stuck | stuck,
        cycled=c.cycled | cycled,
        visited=visited,
    )
    record = (
        pos,
        jnp.where(active, move, -1),
        jnp.where(decides, action, -1),
        jnp.where(active, o, -1),
    )
    return new_c, record


def _check_max_steps(max_steps) -> None:
    if not isinstance(max_steps, int) or isinstance(max_steps, bool) or max_steps < 1:
        raise ValueError(f"max_steps: expected an int >= 1, got {max_steps!r}")


def batched_rollout(
    policy: BatchPolicy,
    obstacles: jax.Array,
    start: jax.Array,
    goal: jax.Array,
    max_steps: int,
    executor: Executor = MOVES_ONLY,
    ctx: Any = None,
    budget: jax.Array | None = None,
) -> Trace:
    """B rollouts of at most ``max_steps`` (static) primitive steps, each at most ``budget[b]``.

    Args:
      policy: a :data:`BatchPolicy` (``jax.vmap`` of a :data:`Policy` is one), called every step
        on all B rollouts (its action is read at decision steps only).
      obstacles: bool[B, H, W]. start, goal: int32[B, 2].
      max_steps: static; the scan's length.
      executor: static; see :class:`Executor`.
      ctx: the option set's per-map context, a pytree with leading axis B (None for none).
      budget: int32[B], traced, each <= ``max_steps``; None: ``max_steps`` for all.

    Returns:
      A :class:`Trace` with leading axis B.
    """
    _check_max_steps(max_steps)
    if not isinstance(executor, Executor):
        raise ValueError(f"executor: expected an Executor, got {type(executor).__name__}")
    start = jnp.asarray(start, jnp.int32)
    goal = jnp.asarray(goal, jnp.int32)
    n = start.shape[0]
    budget = jnp.full(n, max_steps, jnp.int32) if budget is None else jnp.asarray(budget, jnp.int32)
    init = jax.vmap(functools.partial(_init, executor))(obstacles, start, goal, budget)
    step_all = jax.vmap(functools.partial(_step, executor))

    def advance(c):
        return step_all(policy(obstacles, c.pos, goal), obstacles, goal, ctx, budget, c)

    def idle(c):  # every rollout is over: what a step of finished rollouts records
        none = jnp.full(n, -1, jnp.int32)
        return c, (c.pos, none, none, none)

    def body(c, _):
        if executor.early_exit:
            return jax.lax.cond(jnp.all(c.done), idle, advance, c)
        return advance(c)

    c, (positions, moves, choices, options) = jax.lax.scan(body, init, None, length=max_steps)
    tb = lambda x: jnp.swapaxes(x, 0, 1)  # noqa: E731  [T, B, ...] -> [B, T, ...]
    return Trace(
        positions=jnp.concatenate([start[:, None], tb(positions)], axis=1),
        moves=tb(moves),
        choices=tb(choices),
        options=tb(options),
        steps=c.steps,
        decisions=c.decisions,
        option_choices=c.option_choices,
        capped=c.capped,
        reached=jnp.all(c.pos == goal, -1) & ~c.hit,
        hit=c.hit,
        strayed=c.strayed,
        stuck=c.stuck,
        cycled=c.cycled,
    )


def rollout(
    policy: Policy,
    obstacles: jax.Array,
    start: jax.Array,
    goal: jax.Array,
    max_steps: int,
    executor: Executor = MOVES_ONLY,
    ctx: Any = None,
    budget: jax.Array | None = None,
) -> Trace:
    """One rollout (vmap to batch): :func:`batched_rollout` of a batch of one.

    Args:
      policy: a :data:`Policy`.
      obstacles: bool[H, W].
      start, goal: int32[2].
      max_steps: static; the scan's length.
      executor: static; see :class:`Executor`.
      ctx: the option set's context for this map, without a batch axis (None for none).
      budget: int32[], traced, <= ``max_steps``; None: ``max_steps``.

    Returns:
      A :class:`Trace` without a batch axis (``positions`` int32[max_steps + 1, 2]).
    """
    one = lambda x: jnp.asarray(x)[None]  # noqa: E731
    out = batched_rollout(
        jax.vmap(policy),
        one(obstacles),
        one(start),
        one(goal),
        max_steps,
        executor,
        jax.tree.map(one, ctx),
        None if budget is None else one(budget),
    )
    return jax.tree.map(lambda x: x[0], out)


__all__ = [
    "MOVES_ONLY",
    "BatchPolicy",
    "Executor",
    "Policy",
    "Trace",
    "batched_rollout",
    "bucket_budget",
    "rollout",
    "tabular_executor",
]
