"""The success metrics of plan rollouts, defined once (paper section 2.8).

Every experiment, :func:`vin_jax.evaluation.summarize`, the options' and the exporters' figures
compute their numbers here. Inputs are per-pair arrays of P rollouts (NumPy or jax arrays):

- ``reached``: bool[P], the rollout reached its goal (within its budget);
- ``steps``: int[P], primitive moves taken;
- ``length``: int[P], each pair's BFS shortest-path length (>= 1);
- ``decisions``: int[P], choices the planner made (a flat planner: one per step);
- ``options``: int[P], how many of those choices were options (not primitive moves).

Per pair, with BFS length L:

- strict success (the paper's): the goal in exactly L moves;
- loose success: the goal within 2 L moves (twice the pair's *own* BFS length);
- length ratio: moves / L, averaged over the loosely successful pairs;
- Table 1's success (:func:`demo_success`): within ``2 * (D + 1) - 1`` moves of the pair's
  demonstration length D (the original VIN code's test metric).

The per-pair functions (:func:`strict`, :func:`loose`, :func:`demo_success`) use only elementwise operators, so they
also run inside ``jit`` and ``vmap``; the aggregates return Python floats (NaN on no pairs).

    from vin_jax.evaluation import metrics
    ok = metrics.strict(reached, steps, length)                 # bool[P]
    row = metrics.summarize(reached, steps, length)             # a flat dict of floats
    row = metrics.summarize(reached, steps, length, decisions=d, options=o)  # + option figures
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

# Lower edges of the default length bins: 1-3, 4-7, 8-11, 12-15, 16+ moves.
LENGTH_BINS: tuple[int, ...] = (1, 4, 8, 12, 16)
LOOSE_FACTOR = 2  # loose success: within this many times the pair's BFS length


def strict(reached, steps, length):
    """The goal reached in exactly the pair's BFS length.

    Args:
      reached: bool[P], the rollout reached its goal.
      steps: int[P], primitive moves taken.
      length: int[P], each pair's BFS length.

    Returns:
      bool[P] (of the inputs' array type; jittable).
    """
    return reached & (steps == length)


def loose(reached, steps, length, factor: int = LOOSE_FACTOR):
    """The goal reached within ``factor`` times the pair's own BFS length.

    Args:
      reached: bool[P], the rollout reached its goal.
      steps: int[P], primitive moves taken.
      length: int[P], each pair's BFS length.
      factor: int, the allowed multiple of the length (default 2, :data:`LOOSE_FACTOR`).

    Returns:
      bool[P] (of the inputs' array type; jittable).
    """
    return reached & (steps <= factor * length)


def demo_success(reached, steps, demo_length):
    """Table 1's success (the original ``test_network.m``).

    The goal within ``2 * (demo_length + 1) - 1`` moves, relative to the demonstration's length,
    not the BFS's.

    Args:
      reached: bool[P], the rollout reached its goal.
      steps: int[P], primitive moves taken.
      demo_length: int[P], each pair's demonstration length D.

    Returns:
      bool[P] (of the inputs' array type; jittable).
    """
    return reached & (steps <= 2 * demo_length + 1)


def _mean(x) -> float:
    x = np.asarray(x)
    return float(x.mean()) if x.size else float("nan")


def length_ratio(steps, length, where=None) -> float:
    """Mean of moves / BFS length over the pairs ``where``.

    Args:
      steps: int[P], primitive moves taken.
      length: int[P], each pair's BFS length.
      where: bool[P], the pairs to average over; None (default): all.

    Returns:
      float (NaN with no pair selected).
    """
    steps, length = np.asarray(steps, float), np.asarray(length, float)
    sel = np.ones(steps.shape, bool) if where is None else np.asarray(where, bool)
    return _mean(steps[sel] / length[sel])


def length_bins(bins: Sequence[int] = LENGTH_BINS) -> list[tuple[str, int, float]]:
    """``(name, lo, hi)`` of each length bin from its lower edges.

    Args:
      bins: the bins' lower edges, increasing (default :data:`LENGTH_BINS`).

    Returns:
      A list of ``(name, lo, hi)``: ``lo <= length < hi``, named ``"lo-(hi-1)"``, the last
      open-ended (``"16+"``, ``hi = inf``).
    """
    edges = [*bins, np.inf]
    return [
        (f"{lo}+" if hi == np.inf else f"{lo}-{int(hi) - 1}", lo, hi)
        for lo, hi in zip(edges[:-1], edges[1:], strict=True)
    ]


def by_length(success, length, bins: Sequence[int] = LENGTH_BINS) -> dict[str, dict]:
    """Strict success binned by the pairs' BFS length (:func:`length_bins`).

    Args:
      success: bool[P], each pair's success.
      length: int[P], each pair's BFS length.
      bins: the bins' lower edges (default :data:`LENGTH_BINS`).

    Returns:
      ``{bin name: {"pairs": n, "strict_success": rate}}`` (rate NaN for an empty bin).
    """
    success, length = np.asarray(success, bool), np.asarray(length)
    out = {}
    for name, lo, hi in length_bins(bins):
        sel = (length >= lo) & (length < hi)
        out[name] = {"pairs": int(sel.sum()), "strict_success": _mean(success[sel])}
    return out


def option_fraction(decisions, options, where=None) -> float:
    """Options among the planner's choices, over the pairs ``where``.

    Args:
      decisions: int[P], the planner's choices per pair.
      options: int[P], how many of them were options.
      where: bool[P], the pairs to count; None (default): all.

    Returns:
      float, sum(options) / sum(decisions) (0 with no decisions).
    """
    decisions, options = np.asarray(decisions), np.asarray(options)
    sel = np.ones(decisions.shape, bool) if where is None else np.asarray(where, bool)
    return float(options[sel].sum() / max(int(decisions[sel].sum()), 1))


def decisions_per_step(decisions, steps, where=None) -> float:
    """Choices per primitive move over the pairs ``where``.

    A flat planner: 1; two-step options lower it towards 0.5.

    Args:
      decisions: int[P], the planner's choices per pair.
      steps: int[P], primitive moves taken.
      where: bool[P], the pairs to count; None (default): all.

    Returns:
      float, sum(decisions) / sum(steps) (over at least one step).
    """
    decisions, steps = np.asarray(decisions), np.asarray(steps)
    sel = np.ones(decisions.shape, bool) if where is None else np.asarray(where, bool)
    return float(decisions[sel].sum() / max(int(steps[sel].sum()), 1))


def check(reached, steps, length) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The three per-pair arrays as NumPy, checked.

    One shape [P], lengths >= 1, and no pair reached in fewer moves than its BFS length (its
    ``length`` is then not the shortest path: another corner rule, or lengths of other pairs).
    A ValueError names the argument otherwise.

    Args:
      reached: bool[P], the rollout reached its goal.
      steps: int[P], primitive moves taken.
      length: int[P], each pair's BFS length.

    Returns:
      ``(reached, steps, length)`` as NumPy arrays.
    """
    reached, steps, length = (np.asarray(x) for x in (reached, steps, length))
    if reached.ndim != 1 or steps.shape != reached.shape or length.shape != reached.shape:
        raise ValueError(
            f"reached, steps, length: expected one shape [P], got {reached.shape}, "
            f"{steps.shape}, {length.shape}"
        )
    if reached.dtype != np.bool_:
        raise ValueError(f"reached: expected bool[P], got {reached.dtype}")
    if length.size and length.min() < 1:
        raise ValueError(f"length: expected BFS lengths >= 1, got min {length.min()}")
    short = reached & (steps < length)
    if short.any():
        i = int(np.argmax(short))
        raise ValueError(
            f"length: pair {i} reached its goal in {int(steps[i])} moves, fewer than its BFS "
            f"length {int(length[i])}: the lengths are not these pairs' shortest paths"
        )
    return reached, steps, length


def summarize(
    reached,
    steps,
    length,
    *,
    hit=None,
    decisions=None,
    options=None,
    bins: Sequence[int] = LENGTH_BINS,
) -> dict:
    """The aggregate figures of P rollouts, a flat dict.

    Args:
      reached: bool[P], the rollout reached its goal.
      steps: int[P], primitive moves taken.
      length: int[P], each pair's BFS length (>= 1).
      hit: bool[P], the rollout ended on a blocked move; None: no ``hit_rate``.
      decisions: int[P], the planner's choices; give with ``options`` (None: no option figures).
      options: int[P], how many of the choices were options.
      bins: the length bins' lower edges (default :data:`LENGTH_BINS`).

    Returns:
      dict: ``pairs``, ``strict_success``, ``loose_success``, ``length_ratio`` (over loose
      successes), ``strict_by_length`` (:func:`by_length`), ``hit_rate`` (with ``hit``); with
      ``decisions`` and ``options`` also ``option_fraction`` (all pairs),
      ``option_fraction_strict`` and ``decisions_per_step`` (over strict successes) and
      ``decisions_mean``.
    """
    reached, steps, length = check(reached, steps, length)
    ok, lo = strict(reached, steps, length), loose(reached, steps, length)
    out = {
        "pairs": int(reached.size),
        "strict_success": _mean(ok),
        "loose_success": _mean(lo),
    }
    if hit is not None:
        out["hit_rate"] = _mean(hit)
    out["length_ratio"] = length_ratio(steps, length, lo)
    out["strict_by_length"] = by_length(ok, length, bins)
    if (decisions is None) != (options is None):
        raise ValueError("decisions, options: give both or neither")
    if decisions is not None:
        out["option_fraction"] = option_fraction(decisions, options)
        out["option_fraction_strict"] = option_fraction(decisions, options, ok)
        out["decisions_per_step"] = decisions_per_step(decisions, steps, ok)
        out["decisions_mean"] = _mean(decisions)
    return out


def path_cost(path, steps, move_cost: str = "unit") -> np.ndarray:
    """The cost of each rollout's first ``steps`` moves, from exact move counts.

    :func:`vin_jax.domains.shortest_path.path_cost` is the jittable one.

    Args:
      path: int[P, T + 1, 2], each rollout's cells (as :class:`vin_jax.PlanResult.path`).
      steps: int[P], the moves to count.
      move_cost: ``"unit"`` (moves) or ``"octile"`` (a diagonal move sqrt 2).

    Returns:
      float64[P] (NumPy).
    """
    from vin_jax.domains.shortest_path import SQRT2, check_move_cost

    check_move_cost(move_cost)
    path, steps = np.asarray(path), np.asarray(steps)
    if path.ndim != 3 or path.shape[-1] != 2 or steps.shape != path.shape[:1]:
        raise ValueError(
            f"path, steps: expected [P, T + 1, 2] and [P], got {path.shape}, {steps.shape}"
        )
    delta = np.abs(np.diff(path, axis=1)) > 0
    counted = np.arange(delta.shape[1])[None] < steps[:, None]
    moved = (delta[..., 0] | delta[..., 1]) & counted
    if move_cost == "unit":
        return moved.sum(1).astype(np.float64)
    diagonal = (delta[..., 0] & delta[..., 1] & counted).sum(1)
    return (moved.sum(1) - diagonal) + diagonal * SQRT2


def suboptimality(reached, cost, optimal, where=None) -> float:
    """Mean of path cost / optimal cost over the reached pairs (and ``where``).

    Both in the rule's cost (:func:`path_cost`). 1.0: every reached path shortest.

    Args:
      reached: bool[P], the rollout reached its goal.
      cost: float[P], each rollout's path cost.
      optimal: float[P], each pair's optimal cost (pairs with 0 are left out).
      where: bool[P], a further selection of pairs; None (default): all.

    Returns:
      float (NaN with no such pair).
    """
    reached, cost, optimal = np.asarray(reached, bool), np.asarray(cost), np.asarray(optimal)
    sel = reached & (optimal > 0)
    if where is not None:
        sel &= np.asarray(where, bool)
    return _mean(cost[sel] / optimal[sel])


__all__ = [
    "LENGTH_BINS",
    "LOOSE_FACTOR",
    "by_length",
    "check",
    "decisions_per_step",
    "demo_success",
    "length_bins",
    "length_ratio",
    "loose",
    "option_fraction",
    "path_cost",
    "strict",
    "suboptimality",
    "summarize",
]
