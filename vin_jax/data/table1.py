"""Data and metrics of the Table 1 experiment (:mod:`experiments.vin_table1`).

Data: the original training files regrouped so that one VIN pass serves every path to the same
goal (:func:`group_by_goal`), a uniform subsample for the costly CNN (:func:`subsample`), dense
BFS supervision for generated maps (:func:`densify`), 28x28 maps tiled from the 16x16 ones
(:func:`tiled_maps`) or made of blocks (:func:`block_map_set`), the test files as Datasets
(:func:`test_dataset`), and a validation split carved out of the training maps
(:func:`carve_validation`: whole layouts held out, none a test layout; :func:`split_paths` and
:func:`instances` make test-file-like instances of them, for the learning curves). The scoring lives above the data layer, in :mod:`vin_jax.evaluation.table1`.
"""

from __future__ import annotations

import jax
import numpy as np

from vin_jax.core import checks
from vin_jax.core.moves import MOVES
from vin_jax.data import original as od
from vin_jax.data.datasets import Dataset, layout_key
from vin_jax.domains import bfs, block_maps

# ---------------------------------------------------------------------------------------------
# Data.


def select_samples(ds: Dataset, sel: np.ndarray, pair_of: np.ndarray | None = None) -> Dataset:
    """The samples ``sel`` (in order) of ``ds``, regrouped into pairs by ``pair_of``.

    Pairs keep their map, goal and first selected sample's start; ``length`` is each pair's sample
    count. Every map of ``ds`` is kept.

    Args:
      ds: the :class:`~vin_jax.data.datasets.Dataset`.
      sel: int[K], the indices of the samples to keep, in the order wanted.
      pair_of: int[K], one pair id per selected sample, non-decreasing; None: their own pairs.

    Returns:
      A :class:`~vin_jax.data.datasets.Dataset` of NumPy arrays with K samples.
    """
    sel = np.asarray(sel)
    old = np.asarray(ds.sample_pair)[sel]
    pair_of = old if pair_of is None else np.asarray(pair_of)
    uniq, first, new = np.unique(pair_of, return_index=True, return_inverse=True)
    rep = old[first]  # a representative old pair of each new pair
    take = lambda x, i: np.asarray(x)[i]  # noqa: E731
    return Dataset(
        obstacles=np.asarray(ds.obstacles),
        pair_map=take(ds.pair_map, rep),
        start=take(ds.position, sel[first]),
        goal=take(ds.goal, rep),
        length=np.bincount(new.reshape(-1), minlength=len(uniq)).astype(np.int32),
        sample_pair=new.reshape(-1).astype(np.int32),
        position=take(ds.position, sel),
        label=take(ds.label, sel),
        optimal=take(ds.optimal, sel),
        distance=take(ds.distance, sel),
    )


def select_pairs(ds: Dataset, keep: np.ndarray) -> Dataset:
    """The pairs ``keep`` of ``ds`` with their samples, and only the maps they use.

    Args:
      ds: the :class:`~vin_jax.data.datasets.Dataset` (P pairs).
      keep: bool[P], True for each pair kept.

    Returns:
      A :class:`~vin_jax.data.datasets.Dataset` of NumPy arrays, its maps renumbered in order.
    """
    keep = np.asarray(keep, bool)
    pair_map = np.asarray(ds.pair_map)[keep]
    maps, new_map = np.unique(pair_map, return_inverse=True)
    pair_id = np.cumsum(keep) - 1
    sample_pair = np.asarray(ds.sample_pair)
    on = keep[sample_pair]
    take = lambda x: np.asarray(x)[on]  # noqa: E731
    return Dataset(
        obstacles=np.asarray(ds.obstacles)[maps],
        pair_map=new_map.reshape(-1).astype(np.int32),
        start=np.asarray(ds.start)[keep],
        goal=np.asarray(ds.goal)[keep],
        length=np.asarray(ds.length)[keep],
        sample_pair=pair_id[sample_pair[on]].astype(np.int32),
        position=take(ds.position),
        label=take(ds.label),
        optimal=take(ds.optimal),
        distance=take(ds.distance),
    )


def carve_validation(ds: Dataset, num_maps: int, seed: int, exclude=()) -> tuple[Dataset, Dataset]:
    """Hold ``num_maps`` whole layouts of ``ds`` out of training, each part with only its own maps.

    The layouts are drawn uniformly (NumPy, ``[seed, 8]``) among the distinct layouts of ``ds``
    that are not in ``exclude`` (:func:`vin_jax.data.datasets.layout_key` of, e.g., the test
    files' maps, some of which recur in the 8x8 training file); every map of a drawn layout is
    held out, so no validation layout is a training or excluded one. Raises ValueError (naming
    ``val_maps``) unless at least one training layout would be left.

    Args:
      ds: the training :class:`~vin_jax.data.datasets.Dataset`.
      num_maps: int >= 1, the layouts to hold out.
      seed: int, the draw's seed.
      exclude: an iterable of layout keys that must not be drawn (default: none).

    Returns:
      ``(train, validation)``: the pairs on every other layout and those on the held-out ones, two
      :class:`~vin_jax.data.datasets.Dataset` s of NumPy arrays.
    """
    checks.check_int(num_maps, "val_maps", 1)
    obstacles = np.asarray(ds.obstacles)
    keys = [layout_key(o) for o in obstacles]
    used = np.zeros(len(keys), bool)
    used[np.asarray(ds.pair_map)] = True
    excluded = set(exclude)
    first: dict[bytes, int] = {}
    for i, k in enumerate(keys):
        if used[i]:
            first.setdefault(k, i)
    eligible = [k for k in first if k not in excluded]  # in order of first appearance
    if num_maps >= len(first) or num_maps > len(eligible):
        raise ValueError(
            f"val_maps: {num_maps} held-out layouts, but the training maps have {len(first)} "
            f"distinct layouts ({len(eligible)} not among the test maps): expected fewer, so "
            "that some are left to train on"
        )
    pick = np.random.default_rng([seed, 8]).choice(len(eligible), num_maps, replace=False)
    held = {eligible[i] for i in pick}
    held_map = np.array([k in held for k in keys], bool)
    on_held = held_map[np.asarray(ds.pair_map)]
    return select_pairs(ds, ~on_held), select_pairs(ds, on_held)


def split_paths(ds: Dataset) -> Dataset:
    """One pair per demonstrated path of ``ds``.

    A path ends at the sample whose labelled move reaches the goal (as in the original training
    files and :func:`goal_paths`, whose pairs hold several paths to one goal).

    Args:
      ds: a :class:`~vin_jax.data.datasets.Dataset` whose pairs hold whole demonstrated paths.

    Returns:
      A :class:`~vin_jax.data.datasets.Dataset` of NumPy arrays, the same samples: ``start`` is each
      path's first state, ``length`` its moves.
    """
    pos, label = np.asarray(ds.position), np.asarray(ds.label)
    sp = np.asarray(ds.sample_pair)
    goal = np.asarray(ds.goal)[sp]
    ends = ((pos + MOVES[label]) == goal).all(1)
    if len(ends) and not ends[-1]:
        raise ValueError("ds: its last sample's move does not reach the goal (not paths?)")
    path = np.r_[0, np.cumsum(ends)[:-1]].astype(np.int32) if len(ends) else sp
    first = np.r_[0, np.flatnonzero(ends)[:-1] + 1].astype(int) if len(ends) else sp
    return Dataset(
        obstacles=np.asarray(ds.obstacles),
        pair_map=np.asarray(ds.pair_map)[sp[first]].astype(np.int32),
        start=pos[first].astype(np.int32),
        goal=goal[first].astype(np.int32),
        length=np.bincount(path, minlength=len(first)).astype(np.int32),
        sample_pair=path,
        position=pos.astype(np.int32),
        label=label.astype(np.int32),
        optimal=np.asarray(ds.optimal),
        distance=np.asarray(ds.distance).astype(np.int32),
    )


def instances(ds: Dataset) -> od.TestSet:
    """The pairs of ``ds`` (one demonstrated path each) as a test set of the original files' kind.

    So that :func:`evaluate` scores them as the test files' instances: the demonstration is the
    pair's samples, then the goal (see :func:`split_paths`).

    Args:
      ds: a :class:`~vin_jax.data.datasets.Dataset` of P pairs of >= 1 move, samples in pair order.

    Returns:
      A :class:`vin_jax.data.original.TestSet` of NumPy arrays, one instance per pair:
      ``obstacles`` bool[P, H, W], ``demo_path`` int32[P, L + 1, 2], ``bfs_length`` int32[P].
    """
    sp, pos = np.asarray(ds.sample_pair), np.asarray(ds.position)
    n, goal = np.asarray(ds.length), np.asarray(ds.goal)
    if not len(n) or (n < 1).any() or (np.diff(sp) < 0).any():
        raise ValueError("ds: expected pairs of at least one move each, samples in pair order")
    offset = np.r_[0, np.cumsum(n)[:-1]]
    demo_path = np.repeat(goal[:, None, :], int(n.max()) + 1, axis=1)
    demo_path[sp, np.arange(len(sp)) - offset[sp]] = pos
    dist = np.asarray(ds.distance)[offset]
    return od.TestSet(
        obstacles=np.asarray(ds.obstacles)[np.asarray(ds.pair_map)],
        start=pos[offset].astype(np.int32),
        goal=goal.astype(np.int32),
        demo_length=n.astype(np.int32),
        demo_path=demo_path.astype(np.int32),
        bfs_length=np.where(dist < bfs.UNREACHABLE, dist, -1).astype(np.int32),
    )


def group_by_goal(ds: Dataset) -> Dataset:
    """Merge the pairs that share (map, goal) into one: the same samples, one VIN pass for all.

    (The original files hold ~7 paths to one goal per map; a VIN without the agent channel sees
    the same input for each.)

    Args:
      ds: the :class:`~vin_jax.data.datasets.Dataset`.

    Returns:
      A :class:`~vin_jax.data.datasets.Dataset` of NumPy arrays, one pair per distinct (map, goal).
    """
    key = np.stack([np.asarray(ds.pair_map), *np.asarray(ds.goal).T], 1)
    _, group = np.unique(key, axis=0, return_inverse=True)
    group = group.reshape(-1)[np.asarray(ds.sample_pair)]
    order = np.argsort(group, kind="stable")
    return select_samples(ds, order, group[order])


def subsample(ds: Dataset, n: int, seed: int) -> Dataset:
    """At most ``n`` samples drawn uniformly, for the expensive CNN (sample mode).

    Args:
      ds: the :class:`~vin_jax.data.datasets.Dataset`.
      n: int, the samples to keep; 0: all.
      seed: int, the draw's seed.

    Returns:
      A :class:`~vin_jax.data.datasets.Dataset` of the drawn samples in their order (``ds`` itself
      when it has at most ``n``).
    """
    if not n or ds.num_samples <= n:
        return ds
    sel = np.sort(np.random.default_rng([seed, 3]).choice(ds.num_samples, n, replace=False))
    return select_samples(ds, sel)


def densify(ds: Dataset) -> Dataset:
    """One pair per (map, goal) of ``ds`` whose samples are every cell that can reach the goal.

    Labelled by our BFS expert (lowest-index optimal move) with the full optimal set.

    Args:
      ds: the :class:`~vin_jax.data.datasets.Dataset`; only its maps and pairs' maps and goals
        are read.

    Returns:
      A :class:`~vin_jax.data.datasets.Dataset` of NumPy arrays (``start``: the first pair's of
      each (map, goal)).
    """
    key = np.stack([np.asarray(ds.pair_map), *np.asarray(ds.goal).T], 1)
    uniq, first = np.unique(key, axis=0, return_index=True)
    dist, opt = bfs.goal_maps(np.asarray(ds.obstacles)[uniq[:, 0]], uniq[:, 1:])
    g, r, c = np.nonzero((dist > 0) & (dist < bfs.UNREACHABLE))
    optimal = opt[g, r, c]
    return Dataset(
        obstacles=np.asarray(ds.obstacles),
        pair_map=uniq[:, 0].astype(np.int32),
        start=np.asarray(ds.start)[first].astype(np.int32),
        goal=uniq[:, 1:].astype(np.int32),
        length=np.bincount(g, minlength=len(uniq)).astype(np.int32),
        sample_pair=g.astype(np.int32),
        position=np.stack([r, c], 1).astype(np.int32),
        label=np.argmax(optimal, -1).astype(np.int32),
        optimal=optimal,
        distance=dist[g, r, c].astype(np.int32),
    )


def goal_paths(ds: Dataset, starts: int, seed: int) -> Dataset:
    """One pair per (map, goal) of ``ds``: BFS expert paths to it from ``starts`` random cells.

    The starts are uniform (with replacement) among the cells that reach the goal, as the original
    files hold ~7 paths per goal: one VIN pass scores them all. Paths in order, states in path
    order. Only ``ds``'s maps and goals are read; a goal that no cell reaches is dropped.

    Args:
      ds: the :class:`~vin_jax.data.datasets.Dataset` (e.g. :func:`tiled_maps`'s).
      starts: int, the paths per (map, goal).
      seed: int, the draw's seed.

    Returns:
      A :class:`~vin_jax.data.datasets.Dataset` of NumPy arrays, ``start`` each pair's first path's.
    """
    key = np.stack([np.asarray(ds.pair_map), *np.asarray(ds.goal).T], 1)
    uniq = np.unique(key, axis=0)
    dist, opt = bfs.goal_maps(np.asarray(ds.obstacles)[uniq[:, 0]], uniq[:, 1:])
    reach = ((dist > 0) & (dist < bfs.UNREACHABLE)).reshape(len(uniq), -1)
    keep = reach.any(1)
    uniq, dist, opt, reach = uniq[keep], dist[keep], opt[keep], reach[keep]
    labels = np.argmax(opt, -1)
    n, h, w = dist.shape
    pick = (np.random.default_rng([seed, 5]).random((n, starts)) * reach.sum(1)[:, None]).astype(
        int
    )
    cum = np.cumsum(reach, 1)
    flat = np.array([np.searchsorted(cum[i], pick[i] + 1) for i in range(n)])  # k-th reachable cell
    group = np.repeat(np.arange(n), starts)
    r, c = (x.reshape(-1) for x in np.unravel_index(flat, (h, w)))
    rows = []  # (group, path, t, row, col)
    for t in range(int(dist[group, r, c].max())):
        d = dist[group, r, c]
        on = np.flatnonzero(d > 0)
        rows.append(np.stack([group[on], on, np.full(len(on), t), r[on], c[on]], 1))
        a = labels[group, r, c]
        r, c = np.where(d > 0, r + MOVES[a, 0], r), np.where(d > 0, c + MOVES[a, 1], c)
    rows = np.concatenate(rows)
    rows = rows[np.lexsort((rows[:, 2], rows[:, 1]))]  # path by path (paths are in group order)
    g, pr, pc = rows[:, 0], rows[:, 3], rows[:, 4]
    return Dataset(
        obstacles=np.asarray(ds.obstacles),
        pair_map=uniq[:, 0].astype(np.int32),
        start=np.stack(np.unravel_index(flat[:, 0], (h, w)), 1).astype(np.int32),
        goal=uniq[:, 1:].astype(np.int32),
        length=np.bincount(g, minlength=n).astype(np.int32),
        sample_pair=g.astype(np.int32),
        position=np.stack([pr, pc], 1).astype(np.int32),
        label=labels[g, pr, pc].astype(np.int32),
        optimal=opt[g, pr, pc],
        distance=dist[g, pr, pc].astype(np.int32),
    )


def tiled_maps(sources: np.ndarray, num_maps: int, size: int, seed: int) -> Dataset:
    """``num_maps`` size x size maps whose inside tiles random crops of ``sources``, in a wall ring.

    The inside is a 2 x 2 tiling of crops, each randomly rotated and flipped, and each map has one
    random free goal: maps with the original's blob obstacles at sizes it has no training file for.

    Args:
      sources: bool[M, n, n], maps with a wall ring (e.g. the original 16x16 training maps).
      num_maps: int, the maps to make.
      size: int, the side of the maps made (``(size - 1) // 2 <= n - 2``).
      seed: int, the draw's seed.

    Returns:
      A :class:`~vin_jax.data.datasets.Dataset` with only maps bool[num_maps, size, size],
      ``pair_map`` and ``goal`` (= ``start``) set, no samples: feed it to :func:`goal_paths`.
    """
    inner = size - 2
    tile = (inner + 1) // 2
    src = sources[:, 1:-1, 1:-1]
    if tile > src.shape[1]:
        raise ValueError(
            f"size: a {size}x{size} map needs {tile}x{tile} crops of {src.shape[1:]} insides"
        )
    rng = np.random.default_rng([seed, 6])
    maps = np.ones((num_maps, size, size), bool)
    for i in range(num_maps):
        quad = []
        for m, (r0, c0), k, flip in zip(
            rng.integers(0, len(src), 4),
            rng.integers(0, src.shape[1] - tile + 1, (4, 2)),
            rng.integers(0, 4, 4),
            rng.integers(0, 2, 4),
            strict=True,
        ):
            t = np.rot90(src[m, r0 : r0 + tile, c0 : c0 + tile], k)
            quad.append(t[:, ::-1] if flip else t)
        full = np.block([[quad[0], quad[1]], [quad[2], quad[3]]])
        maps[i, 1:-1, 1:-1] = full[:inner, :inner]
    free = ~maps.reshape(num_maps, -1)
    pick = (rng.random(num_maps) * free.sum(1)).astype(int)
    flat = np.array([np.searchsorted(np.cumsum(f), p + 1) for f, p in zip(free, pick, strict=True)])
    goal = np.stack(np.unravel_index(flat, (size, size)), 1).astype(np.int32)
    none = np.zeros(0, np.int32)
    return Dataset(
        obstacles=maps, pair_map=np.arange(num_maps, dtype=np.int32), start=goal, goal=goal,
        length=np.zeros(num_maps, np.int32), sample_pair=none, position=np.zeros((0, 2), np.int32),
        label=none, optimal=np.zeros((0, 8), bool), distance=none,
    )  # fmt: skip


def block_map_set(config: block_maps.BlockMapConfig, num_maps: int, seed: int) -> Dataset:
    """``num_maps`` maps of rectangle and disc obstacles in a wall ring.

    Made by :func:`vin_jax.domains.block_maps.generate_block_maps` (map ``i`` from
    ``fold_in(key(seed), i)``), each with the goal and start of
    :func:`vin_jax.domains.gridworld.sample_pair` (the goal has a legal move, so some cell reaches
    it).

    Args:
      config: the :class:`~vin_jax.domains.block_maps.BlockMapConfig`.
      num_maps: int, the maps to make.
      seed: int, the root seed.

    Returns:
      A :class:`~vin_jax.data.datasets.Dataset` with only maps, ``pair_map``, ``start`` and
      ``goal`` set, no samples: feed it to :func:`goal_paths` or :func:`densify`.
    """
    maps = block_maps.generate_block_maps(jax.random.key(seed), config, num_maps)
    none = np.zeros(0, np.int32)
    return Dataset(
        obstacles=np.asarray(maps.obstacles), pair_map=np.arange(num_maps, dtype=np.int32),
        start=np.asarray(maps.start, np.int32), goal=np.asarray(maps.goal, np.int32),
        length=np.zeros(num_maps, np.int32), sample_pair=none, position=np.zeros((0, 2), np.int32),
        label=none, optimal=np.zeros((0, 8), bool), distance=none,
    )  # fmt: skip


def test_dataset(test: od.TestSet) -> Dataset:
    """The test instances as a Dataset, for the per-state accuracy and prediction loss.

    Each demonstration's states, its moves as labels, our BFS optimal sets and distances.

    Args:
      test: a :class:`vin_jax.data.original.TestSet` (N instances).

    Returns:
      A :class:`~vin_jax.data.datasets.Dataset` of NumPy arrays, one pair per instance.
    """
    path, n = np.asarray(test.demo_path), np.asarray(test.demo_length)
    mask = np.arange(path.shape[1] - 1)[None] < n[:, None]
    pair, t = np.nonzero(mask)
    pos, delta = path[pair, t], path[pair, t + 1] - path[pair, t]
    label = np.argmax((MOVES[None] == delta[:, None]).all(-1), -1)
    dist, opt = bfs.goal_maps(np.asarray(test.obstacles), np.asarray(test.goal))
    return Dataset(
        obstacles=np.asarray(test.obstacles),
        pair_map=np.arange(len(n), dtype=np.int32),
        start=np.asarray(test.start),
        goal=np.asarray(test.goal),
        length=n.astype(np.int32),
        sample_pair=pair.astype(np.int32),
        position=pos.astype(np.int32),
        label=label.astype(np.int32),
        optimal=opt[pair, pos[:, 0], pos[:, 1]],
        distance=dist[pair, pos[:, 0], pos[:, 1]].astype(np.int32),
    )
