"""Options (temporally extended actions) and the 16 length-2 options of the grid world (paper 2.6-2.7).

The grid options are an :class:`~vin_jax.core.option_set.OptionSet` (the option-set protocol,
:mod:`vin_jax.core.option_set`) with no per-map context. :func:`vin_jax.core.engine.rollout` with :func:`vin_jax.options.rollout.grid_executor`
executes any option set; the metacontroller's actions are the 8 primitive moves followed by the O
options.

The grid options: one per cell of the ring at Chebyshev distance exactly 2 (the border of the
5 x 5 neighbourhood), in row-major order of their offsets, each a fixed sequence of two primitive
moves: first ``trunc(offset / 2)`` (the straight move along the long axis for the eight knight-like
offsets), then the rest. The two moves never point against each other, so the middle cell is on
the grid whenever the end cell is::

    index   8     9     10    11    12    13    14    15
    offset  -2,-2 -2,-1 -2,0  -2,1  -2,2  -1,-2 -1,2  0,-2
    moves   NW NW N NW  N N   N NE  NE NE W NW  E NE  W W
    index   16    17    18    19    20    21    22    23
    offset  0,2   1,-2  1,2   2,-2  2,-1  2,0   2,1   2,2
    moves   E E   W SW  E SE  SW SW S SW  S S   S SE  SE SE

(action index = 8 + option index). An option is *feasible* at a cell where both moves are allowed
(:func:`vin_jax.core.moves.legal_moves`: obstacles, grid edges and the corner rule); executing it takes
two primitive steps.

The option-aware expert: at a cell at BFS distance d, a primitive move is optimal if it reaches
d - 1 (:func:`vin_jax.domains.bfs.optimal_actions`) and an option if it is feasible and ends at d - 2. The
label is the lowest-index optimal option when there is one, else the lowest-index optimal
primitive. Each label lowers the distance by its primitive cost, so the expert's trajectory reaches
the goal in exactly d primitive steps. Datasets of its decision states: :mod:`vin_jax.options.data`.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.core.moves import MOVE_NAMES, MOVES, NUM_MOVES, check_obstacles, legal_moves, shift
from vin_jax.core.option_set import OptionSet
from vin_jax.domains import bfs
from vin_jax.models import vin

NUM_PRIMITIVES: int = NUM_MOVES
NUM_GRID_OPTIONS: int = 16
NUM_ACTIONS: int = NUM_PRIMITIVES + NUM_GRID_OPTIONS


def _ring_offsets() -> np.ndarray:
    cells = [(r, c) for r in range(-2, 3) for c in range(-2, 3) if max(abs(r), abs(c)) == 2]
    return np.array(cells, np.int32)


def _move_index(delta) -> int:
    return int(np.flatnonzero((MOVES == np.asarray(delta)).all(-1))[0])


# int32[16, 2]: the (d_row, d_col) of each option's end cell.
OPTION_OFFSETS: np.ndarray = _ring_offsets()
# int32[16, 2]: each option's two primitive moves (indices into vin_jax.core.moves.MOVES).
OPTION_MOVES: np.ndarray = np.array(
    [
        [_move_index(np.trunc(o / 2)), _move_index(o - np.trunc(o / 2).astype(np.int32))]
        for o in OPTION_OFFSETS
    ],
    np.int32,
)
OPTION_NAMES: tuple[str, ...] = tuple(f"{MOVE_NAMES[a]}+{MOVE_NAMES[b]}" for a, b in OPTION_MOVES)
ACTION_NAMES: tuple[str, ...] = MOVE_NAMES + OPTION_NAMES
# int32[24, 2]: where each action ends (from a cell where it is feasible); int32[24]: its steps.
ACTION_OFFSETS: np.ndarray = np.concatenate([MOVES, OPTION_OFFSETS]).astype(np.int32)
ACTION_COST: np.ndarray = np.array([1] * NUM_PRIMITIVES + [2] * NUM_GRID_OPTIONS, np.int32)
for _a in (OPTION_OFFSETS, OPTION_MOVES, ACTION_OFFSETS, ACTION_COST):
    _a.setflags(write=False)


def _two_step_initiation(ctx, position):
    # Like a primitive move, an option may be chosen anywhere; a blocked move is a hit.
    return jnp.ones(NUM_GRID_OPTIONS, bool)


def _two_step_policy(ctx, option, position, t):
    return jnp.asarray(OPTION_MOVES)[option, jnp.minimum(t, 1)]


def _two_step_termination(ctx, option, position, t):
    return t >= 2


# The 16 grid options (ctx: None). Index o here is metacontroller action 8 + o.
GRID_OPTIONS = OptionSet(
    NUM_GRID_OPTIONS, 2, _two_step_initiation, _two_step_policy, _two_step_termination, OPTION_NAMES
)


# ---------------------------------------------------------------------------------------------
# The grid options' model and the option-aware expert.


def _shift2(x: jax.Array, delta, fill) -> jax.Array:
    """out[..., r, c] = x[..., r + dr, c + dc] for |dr|, |dc| <= 2 (edge-safe, two shifts)."""
    dr, dc = (int(v) for v in delta)
    half = (int(np.trunc(dr / 2)), int(np.trunc(dc / 2)))
    return shift(shift(x, dr - half[0], dc - half[1], fill), half[0], half[1], fill)


def option_feasible(obstacles: jax.Array, corner_cutting: bool = True) -> jax.Array:
    """bool[..., H, W, 16]: where both moves of each option are allowed (False on obstacles).

    Args:
      obstacles: bool[..., H, W].
      corner_cutting: static; the corner rule of :mod:`vin_jax.core.moves`.

    Returns:
      bool[..., H, W, 16], option ``o`` (of :data:`OPTION_MOVES`) on the last axis.
    """
    check_obstacles(obstacles, min_size=1)
    legal = legal_moves(obstacles, corner_cutting)
    out = []
    for first, second in OPTION_MOVES.tolist():
        # The second move is legal at the middle cell, p + MOVES[first].
        later = shift(legal[..., second], *MOVES[first].tolist(), False)
        out.append(legal[..., first] & later)
    return jnp.stack(out, axis=-1)


def action_feasible(obstacles: jax.Array, corner_cutting: bool = True) -> jax.Array:
    """Where each of the 24 actions is allowed: the 8 legal moves, then the 16 feasible options.

    Args:
      obstacles: bool[..., H, W].
      corner_cutting: static; the corner rule of :mod:`vin_jax.core.moves`.

    Returns:
      bool[..., H, W, 24].
    """
    return jnp.concatenate(
        [legal_moves(obstacles, corner_cutting), option_feasible(obstacles, corner_cutting)], -1
    )


def optimal_actions(
    obstacles: jax.Array, dist: jax.Array, corner_cutting: bool = True
) -> jax.Array:
    """Primitives that reach d - 1, and feasible options that end at d - 2.

    All False at the goal, on obstacles and on unreachable cells.

    Args:
      obstacles: bool[H, W].
      dist: int32[H, W], the BFS distance to the goal (:func:`vin_jax.domains.bfs.distance_map`).
      corner_cutting: static; the corner rule ``dist`` was computed under.

    Returns:
      bool[H, W, 24], the 8 moves then the 16 options on the last axis.
    """
    check_obstacles(obstacles, min_size=1)
    if dist.shape != obstacles.shape:
        raise ValueError(f"dist: expected shape {obstacles.shape}, got {dist.shape}")
    primitive = bfs.optimal_actions(obstacles, dist, corner_cutting)
    feasible = option_feasible(obstacles, corner_cutting)
    known = (dist < bfs.UNREACHABLE) & (dist >= 2)
    opts = [
        feasible[..., o] & known & (_shift2(dist, off, bfs.UNREACHABLE) == dist - 2)
        for o, off in enumerate(OPTION_OFFSETS.tolist())
    ]
    return jnp.concatenate([primitive, jnp.stack(opts, axis=-1)], axis=-1)


def expert_labels(optimal: jax.Array) -> jax.Array:
    """The option-aware expert's label at each cell.

    Args:
      optimal: bool[..., 24], the optimal actions (:func:`optimal_actions`).

    Returns:
      int32[...]: the lowest-index optimal option if any, else the lowest-index optimal
      primitive, else -1.
    """
    if optimal.shape[-1:] != (NUM_ACTIONS,) or optimal.dtype != jnp.bool_:
        raise ValueError(f"optimal: expected bool[..., 24], got {optimal.dtype}{optimal.shape}")
    prim, opt = optimal[..., :NUM_PRIMITIVES], optimal[..., NUM_PRIMITIVES:]
    return jnp.where(
        opt.any(-1),
        NUM_PRIMITIVES + jnp.argmax(opt, axis=-1),
        jnp.where(prim.any(-1), jnp.argmax(prim, axis=-1), -1),
    ).astype(jnp.int32)


class DecisionPath(NamedTuple):
    """The expert's trajectory over decisions (padded).

    Attributes:
      positions: int32[max_decisions + 1, 2], the decision states; after the goal, the goal.
      actions: int32[max_decisions], the action (0..23) taken at each; -1 after the goal.
      decisions: int32[], the number of decisions to the goal.
      steps: int32[], their primitive steps (the BFS distance when the path reaches the goal).
    """

    positions: jax.Array
    actions: jax.Array
    decisions: jax.Array
    steps: jax.Array


def expert_path(labels: jax.Array, start: jax.Array, max_decisions: int) -> DecisionPath:
    """Follow the option-aware labels from ``start``.

    Args:
      labels: int32[H, W], the expert's label at each cell (:func:`expert_labels`; -1: none).
      start: int32[2], (row, col) of the start.
      max_decisions: static int >= 1, the decisions the path is padded to.

    Returns:
      A :class:`DecisionPath`: ``positions`` int32[max_decisions + 1, 2], ``actions``
      int32[max_decisions], ``decisions`` and ``steps`` int32[].
    """
    if labels.ndim != 2:
        raise ValueError(f"labels: expected shape [H, W], got {labels.shape}")
    if not isinstance(max_decisions, int) or max_decisions < 1:
        raise ValueError(f"max_decisions: expected an int >= 1, got {max_decisions!r}")
    start = jnp.asarray(start).astype(jnp.int32)
    if start.shape != (2,):
        raise ValueError(f"start: expected shape (2,), got {start.shape}")
    offsets, cost = jnp.asarray(ACTION_OFFSETS), jnp.asarray(ACTION_COST)

    def body(pos, _):
        a = labels[pos[0], pos[1]]
        nxt = jnp.where(a >= 0, pos + offsets[jnp.maximum(a, 0)], pos)
        return nxt, (pos, a)

    last, (positions, actions) = jax.lax.scan(body, start, None, length=max_decisions)
    taken = actions >= 0
    return DecisionPath(
        jnp.concatenate([positions, last[None]], axis=0),
        actions,
        taken.sum().astype(jnp.int32),
        jnp.where(taken, cost[jnp.maximum(actions, 0)], 0).sum().astype(jnp.int32),
    )


# ---------------------------------------------------------------------------------------------
# The metacontroller's VIN.

# name -> (kernel_size, dilation) of the transition kernels (paper section 2.7, Figures 9-10).
KERNEL_VARIANTS: dict[str, tuple[int, int]] = {
    "3x3": (3, 1),
    "5x5": (5, 1),
    "3x3_dilated": (3, 2),
}


def metacontroller_config(
    kernel: str = "5x5", l_q: int = NUM_ACTIONS, **vin_kwargs
) -> vin.VINConfig:
    """A :class:`vin_jax.models.vin.VINConfig` reading 24 logits (8 moves, 16 options) from its Q image.

    Args:
      kernel: a key of :data:`KERNEL_VARIANTS` (``"3x3"``, ``"5x5"``, ``"3x3_dilated"``).
      l_q: int >= 24, the Q channels (head "direct" when 24, else "linear" unless ``head`` is
        given).
      **vin_kwargs: other fields of ``VINConfig`` (``k``, ``l_h``, ``head``, ...).

    Returns:
      The :class:`vin_jax.models.vin.VINConfig` (``num_actions=24``).
    """
    if kernel not in KERNEL_VARIANTS:
        raise ValueError(f"kernel: expected one of {tuple(KERNEL_VARIANTS)}, got {kernel!r}")
    if not isinstance(l_q, int) or l_q < NUM_ACTIONS:
        raise ValueError(
            f"l_q: expected an int >= {NUM_ACTIONS} (one channel per action), got {l_q!r}"
        )
    size, dilation = KERNEL_VARIANTS[kernel]
    return vin.VINConfig(
        l_q=l_q, num_actions=NUM_ACTIONS, kernel_size=size, dilation=dilation, **vin_kwargs
    )


__all__ = [
    "ACTION_COST",
    "ACTION_NAMES",
    "ACTION_OFFSETS",
    "GRID_OPTIONS",
    "KERNEL_VARIANTS",
    "NUM_ACTIONS",
    "NUM_GRID_OPTIONS",
    "NUM_PRIMITIVES",
    "OPTION_MOVES",
    "OPTION_NAMES",
    "OPTION_OFFSETS",
    "DecisionPath",
    "action_feasible",
    "expert_labels",
    "expert_path",
    "metacontroller_config",
    "option_feasible",
    "optimal_actions",
]
