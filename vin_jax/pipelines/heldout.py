"""The held-out pairs a shipped planner's figure is measured on, and the measurement: the rows
``experiments.export_pretrained`` draws when it ships a planner, which ``tests/test_pretrained.py``
draws again from another seed to check the stated figure on pairs it was not measured on.

A planner's ``heldout`` metadata names its ``source``: ``generated`` (fresh layouts of the run's
grid, none a training layout), ``original`` (the original VIN test file of a size) or ``random``
(fresh random-obstacle maps of a size and density).
"""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

from vin_jax.data import building, datasets, original
from vin_jax.domains import gridworld
from vin_jax.evaluation import metrics

HELDOUT = ("auto", "generated", "original", "random")
TABLE1_SIZES = (8, 16, 28)  # the shipped original test files


def heldout_pairs(data_config: dict, pairs: int, seed: int):
    """``pairs`` (map, start, goal) rows on fresh layouts of the run's grid, none a training layout.

    The run's training split is rebuilt from ``data_config`` to exclude its layouts.

    Args:
      data_config: the run's :class:`~vin_jax.data.datasets.DatasetConfig` as a dict (its
        ``to_dict``).
      pairs: int >= 1, the rows (one per fresh layout).
      seed: int >= 0, the fresh layouts' seed.

    Returns:
      ``(obstacles bool[P, H, W], start int32[P, 2], goal int32[P, 2])``, P = ``pairs``.
    """
    cfg = datasets.DatasetConfig.from_dict(data_config)
    train = building.build_dataset(jax.random.key(cfg.seed), cfg)
    fresh = dataclasses.replace(cfg, num_maps=pairs, pairs_per_map=1, seed=seed)
    exclude = {datasets.layout_key(o) for o in np.asarray(train.obstacles)}
    ds = building.build_dataset(jax.random.key(seed), fresh, exclude=exclude)
    obstacles = np.asarray(ds.obstacles)[np.asarray(ds.pair_map)]
    return obstacles, np.asarray(ds.start), np.asarray(ds.goal)


def original_rows(size: int, pairs: int | None, seed: int):
    """The original test file of ``size`` (the instances our BFS finds reachable).

    Args:
      size: 8, 16 or 28, the test file's grid size.
      pairs: the instances drawn (without replacement) from ``seed``; None (or at least as many
        as there are): all of them, in file order.
      seed: int, the draw's seed.

    Returns:
      ``(obstacles bool[P, n, n], start int32[P, 2], goal int32[P, 2], demo_length int32[P])``.
    """
    test = original.load_test(size)
    idx = np.flatnonzero(np.asarray(test.bfs_length) > 0)
    if pairs is not None and pairs < len(idx):
        idx = np.sort(np.random.default_rng(seed).choice(idx, pairs, replace=False))
    get = lambda x: np.asarray(x)[idx]  # noqa: E731
    return get(test.obstacles), get(test.start), get(test.goal), get(test.demo_length)


def random_rows(size: int, density: float, pairs: int, seed: int):
    """``pairs`` fresh random-obstacle ``size`` x ``size`` maps, one pair each.

    Args:
      size: int, the maps' side.
      density: float, at most ``int(density * size * size)`` obstacles per map.
      pairs: int >= 1, the maps (= rows).
      seed: int >= 0, the maps' seed.

    Returns:
      ``(obstacles bool[P, size, size], start int32[P, 2], goal int32[P, 2])``.
    """
    grid = gridworld.GridWorldConfig(size, size, int(density * size * size))
    ds = building.build_dataset(
        jax.random.key(seed), datasets.DatasetConfig(grid, pairs, 1, seed=seed)
    )
    return (
        np.asarray(ds.obstacles)[np.asarray(ds.pair_map)],
        np.asarray(ds.start),
        np.asarray(ds.goal),
    )


def heldout_rows(heldout: dict, train_data: dict | None, pairs: int, seed: int):
    """The rows a figure is measured on, from a planner's ``heldout`` metadata.

    Args:
      heldout: the planner's ``heldout`` metadata: ``source`` (``"generated"``, the default,
        ``"original"`` or ``"random"``), and ``size`` (and ``density``) for the latter two.
      train_data: the run's data config dict (for ``"generated"``; see :func:`heldout_pairs`);
        None for the other sources.
      pairs: the rows wanted (``"original"``: None for all).
      seed: int, the rows' seed.

    Returns:
      ``(obstacles bool[P, H, W], start int32[P, 2], goal int32[P, 2], demo_length)``, the last
      int32[P] for ``"original"``, else None.
    """
    source = heldout.get("source", "generated")
    if source == "generated":
        return (*heldout_pairs(train_data, pairs, seed), None)
    if source == "original":
        return original_rows(heldout["size"], pairs, seed)
    if source == "random":
        return (*random_rows(heldout["size"], heldout["density"], pairs, seed), None)
    raise ValueError(f"heldout: unknown source {source!r}; expected one of {HELDOUT[1:]}")


def measure(planner, obstacles, *, start, goal, demo_length=None) -> dict:
    """Strict success (the goal in exactly the BFS number of moves), overall and on 16+ moves.

    Args:
      planner: any planner :func:`vin_jax.plan` takes.
      obstacles: bool[P, H, W], each row's map.
      start: int[P, 2], (row, col) of each start.
      goal: int[P, 2], (row, col) of each goal.
      demo_length: int[P], each row's demonstration moves; then also Table 1's success (within
        ``2 * (demo + 1) - 1`` moves) and a budget of ``2 * max(demo) + 1``; None: neither.

    Returns:
      dict: ``pairs``, ``strict_success``, ``strict_success_16plus`` (None without 16+ pairs),
      ``pairs_16plus``, ``decisions_per_step``, ``option_fraction`` and, with ``demo_length``,
      ``table1_success``.
    """
    budget = None if demo_length is None else int(2 * np.max(demo_length) + 1)
    import vin_jax  # the planners import the library's pipelines' dependencies

    r = vin_jax.plan(planner, obstacles, start=start, goal=goal, budget=budget)
    m = metrics.summarize(r.reached, r.steps, r.length, bins=(1, 16))
    long = m["strict_by_length"]["16+"]
    out = {
        "pairs": m["pairs"],
        "strict_success": m["strict_success"],
        "strict_success_16plus": long["strict_success"] if long["pairs"] else None,
        "pairs_16plus": long["pairs"],
        # Over every pair (the shipped figures' definition), not only the strict successes.
        "decisions_per_step": metrics.decisions_per_step(r.decisions, r.steps),
        # PlanResult has no option count: each two-step option is one decision for two steps.
        "option_fraction": metrics.option_fraction(r.decisions, r.steps - r.decisions),
    }
    if demo_length is not None:
        demo = np.asarray(demo_length)
        out["table1_success"] = float(metrics.demo_success(r.reached, r.steps, demo).mean())
    return out


__all__ = ["heldout_pairs", "heldout_rows", "measure", "original_rows", "random_rows"]
