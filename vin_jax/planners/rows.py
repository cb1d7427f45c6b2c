"""The host side of planning: checking (map, goal, start) rows, grouping them by (map, goal), and
the buckets that keep the number of compiled shapes small."""

from __future__ import annotations

from typing import Any

import numpy as np

from vin_jax.core.moves import as_bool_map, check_zero_one
from vin_jax.domains.bfs import UNREACHABLE


def bucket(n: int, cap: int, least: int = 1) -> int:
    """The power of two >= ``n`` and ``least``, at most ``cap``: few compiled shapes.

    Args:
      n: int, the size to hold.
      cap: int, the largest bucket returned (it wins over ``n`` and ``least``).
      least: int, the smallest bucket returned.

    Returns:
      int, ``min(max(next power of two >= n, least), cap)``.
    """
    return min(max(1 << max(int(n) - 1, 0).bit_length(), least), cap)


def budget_bucket(n: int) -> int:
    """The static step budget for ``n`` steps: the power of two >= ``n``, at least 8 (8, 16, 32,
    64, ...), as the batch is bucketed: a new longest path reuses the compiled rollout of its
    octave, so calls of any size compile a handful of rollout lengths. The rollouts skip the
    steps after they have all ended, so the padding costs memory (``PlanResult.path``), not
    steps.

    Args:
      n: int, the steps needed (at least 1 is used).

    Returns:
      int, the budget: a power of two >= ``max(n, 8)``.
    """
    return bucket(max(int(n), 1), cap=1 << 30, least=8)


def pad(x: np.ndarray, n: int) -> np.ndarray:
    """``x`` with its last row repeated up to ``n`` rows.

    Args:
      x: an array [N, ...] with N >= 1.
      n: int, the rows wanted.

    Returns:
      ``x`` itself where N >= ``n``, else an array [n, ...] of ``x``'s dtype.
    """
    return np.concatenate([x, np.repeat(x[-1:], n - len(x), axis=0)]) if len(x) < n else x


def check_rows(obstacles, *, start, goal) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Checks (map, goal, start) rows and broadcasts them to one batch.

    Args:
      obstacles: maps bool or 0/1 numbers (integers or floats, no NaN) [B, H, W], or [H, W]
        shared by every row.
      start: int[B, 2] (or [2], shared), keyword-only; (row, col) on the grid, off the obstacles.
      goal: int[B, 2] (or [2], shared), keyword-only; as ``start``.

    Returns:
      ``(obstacles bool[B, H, W], goal int32[B, 2], start int32[B, 2])``, contiguous NumPy
      arrays (B the largest batch of the three). A ValueError names the argument and what was
      expected.
    """
    obstacles = np.asarray(obstacles)
    if obstacles.ndim in (3, 4) and obstacles.shape[-1] == 1:
        raise ValueError(
            f"obstacles: expected bool[B, H, W] or [H, W], got shape {obstacles.shape}; a "
            "trailing channel axis of 1? pass obstacles[..., 0]"
        )
    if obstacles.ndim == 2:
        obstacles = obstacles[None]
    if obstacles.ndim != 3 or obstacles.size == 0:
        raise ValueError(
            f"obstacles: expected bool[B, H, W] or [H, W], got {obstacles.dtype}{obstacles.shape}"
        )
    if obstacles.dtype != np.bool_:
        if obstacles.dtype.kind not in "iuf":
            raise ValueError(
                f"obstacles: expected bool[B, H, W] (or 0/1 numbers), got {obstacles.dtype}"
                f"{obstacles.shape}"
            )
        check_zero_one(obstacles)  # a NaN cell or another value: named
        obstacles = obstacles.astype(bool)
    goal, start = np.asarray(goal), np.asarray(start)
    goal, start = (x[None] if x.ndim == 1 else x for x in (goal, start))
    b = max(len(obstacles), len(goal), len(start))
    out = []
    for name, a in (("obstacles", obstacles), ("goal", goal), ("start", start)):
        if len(a) not in (1, b):
            raise ValueError(
                f"{name}: a batch of {len(a)} rows, expected 1 or {b} (obstacles "
                f"{obstacles.shape}, goal {goal.shape}, start {start.shape})"
            )
        out.append(np.broadcast_to(a, (b, *a.shape[1:])))
    obstacles, goal, start = out
    for name, a in (("goal", goal), ("start", start)):
        if a.shape != (b, 2) or not np.issubdtype(a.dtype, np.integer):
            raise ValueError(f"{name}: expected int[{b}, 2] (row, col), got {a.dtype}{a.shape}")
        _check_cells(obstacles, a, name)
    return tuple(
        np.ascontiguousarray(x) for x in (obstacles, goal.astype(np.int32), start.astype(np.int32))
    )


def check_reachable(length: np.ndarray, *, start: np.ndarray, goal: np.ndarray) -> None:
    """ValueError naming the first row whose BFS ``length`` says its start cannot reach its goal.

    Args:
      length: int[B], each row's BFS length (``bfs.UNREACHABLE`` or more: unreachable).
      start: int[B, 2], keyword-only; the rows' starts (named in the error).
      goal: int[B, 2], keyword-only; the rows' goals (named in the error).
    """
    bad = np.asarray(length) >= UNREACHABLE
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(
            f"start: row {i} {tuple(start[i].tolist())} cannot reach its goal "
            f"{tuple(goal[i].tolist())} (an unreachable pair)"
        )


def check_traced_rows(obstacles: Any, *, start: Any, goal: Any) -> None:
    """:func:`vin_jax.plan_fn`'s checks of its arguments, at trace time (under ``jit``, ``vmap``
    and ``scan``): ``goal`` and ``start`` of an integer dtype (a float cell would be truncated to
    another cell), ``obstacles`` bool or numbers; a concrete number map (outside ``jit``) must
    hold only 0 and 1 (no NaN). A ValueError names the argument.

    Args:
      obstacles: bool or number [B, H, W], a concrete or traced array.
      start: int[B, 2], keyword-only; concrete or traced.
      goal: int[B, 2], keyword-only; concrete or traced.
    """
    for name, a in (("goal", goal), ("start", start)):
        dtype = np.dtype(a.dtype if hasattr(a, "dtype") else np.asarray(a).dtype)
        if not np.issubdtype(dtype, np.integer):
            raise ValueError(
                f"{name}: expected an integer dtype (int32 (row, col) cells), got {dtype}; "
                "cast the cells yourself (e.g. jnp.round(x).astype(jnp.int32))"
            )
    as_bool_map(obstacles)  # bool or numbers; a concrete map's values checked too


def _check_cells(obstacles: np.ndarray, cells: np.ndarray, name: str) -> None:
    """ValueError naming the first row whose cell is off the grid or on an obstacle (NumPy: no
    XLA computation, so no compilation per batch size)."""
    h, w = obstacles.shape[-2:]
    off = ~((cells[:, 0] >= 0) & (cells[:, 0] < h) & (cells[:, 1] >= 0) & (cells[:, 1] < w))
    if off.any():
        i = int(np.argmax(off))
        raise ValueError(f"{name}: {tuple(cells[i].tolist())} (row {i}) is off the {h}x{w} grid")
    hit = obstacles[np.arange(len(cells)), cells[:, 0], cells[:, 1]]
    if hit.any():
        i = int(np.argmax(hit))
        raise ValueError(f"{name}: {tuple(cells[i].tolist())} (row {i}) is on an obstacle")


def groups(obstacles: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One row per distinct (map, goal), and the group of every row.

    Args:
      obstacles: bool[B, H, W].
      goal: int[B, 2], (row, col) of each row's goal.

    Returns:
      ``(first, inverse)``: int[U], the index of one row per distinct (map, goal) (U of them),
      and int[B], the group of every row (``obstacles[first][inverse] == obstacles``).
    """
    keys = np.concatenate(
        [
            np.packbits(obstacles.reshape(len(obstacles), -1), axis=1),
            goal.astype(np.int32).view(np.uint8).reshape(len(goal), -1),
        ],
        axis=1,
    )
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    return first, inverse.reshape(-1)


__all__ = [
    "bucket",
    "budget_bucket",
    "check_reachable",
    "check_rows",
    "check_traced_rows",
    "groups",
    "pad",
]
