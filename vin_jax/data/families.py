"""Imitation datasets on given obstacle maps and on the structured map families
(:mod:`vin_jax.domains.families`), in the :class:`~vin_jax.data.datasets.Dataset` layout of the
grid world's (every state on the BFS expert's shortest path of each pair, its lowest-index
optimal move as the label, every optimal move, its distance to the goal), so training and
evaluation read them unchanged.

* :func:`dataset_from_pairs`: the samples of given (map, start, goal) pairs.
* :func:`dataset_from_obstacles`: random reachable pairs on given maps bool[M, H, W]
  (:func:`vin_jax.domains.gridworld.sample_pair`), then their samples.
* :func:`build_family_dataset`: maps and pairs of a family (map ``i`` from ``fold_in(key, i)``,
  its pairs placed as the family defines them), distinct layouts as
  :func:`vin_jax.data.building.build_dataset` keeps them; :func:`build_family_splits`: train and
  test splits that share no layout.

Distances and optimal moves come from :func:`vin_jax.domains.bfs.goal_maps` (jitted, vmapped, in
fixed chunks: one compile per grid size), the paths from following its labels on the host.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.core import checks
from vin_jax.core.moves import MOVES
from vin_jax.data.building import Splits, distinct_layouts
from vin_jax.data.datasets import FIELDS, Dataset, layout_key
from vin_jax.domains import bfs, families, gridworld, shortest_path
from vin_jax.domains.prng import check_key
from vin_jax.keys import SPLIT_TEST, SPLIT_TRAIN


def _follow(start: np.ndarray, length: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """The cells of each pair's expert path, before the goal: int32[sum(length), 2], pair by
    pair in path order (``labels`` int[P, H, W], the move taken at each cell)."""
    pos = start.astype(np.int64).copy()
    steps = []
    rows = np.arange(len(start))
    for t in range(int(length.max())):
        steps.append(pos.copy())
        a = labels[rows, pos[:, 0], pos[:, 1]]
        on = t < length
        pos = np.where(on[:, None], pos + MOVES[np.maximum(a, 0)], pos)
    path = np.stack(steps, 1)  # [P, L, 2]
    mask = np.arange(path.shape[1])[None, :] < length[:, None]
    return path[mask].astype(np.int32)


def _pad(x: np.ndarray, n: int) -> np.ndarray:
    return np.concatenate([x, np.repeat(x[:1], n - len(x), 0)]) if len(x) < n else x


def _check_maps(obstacles, name: str = "obstacles") -> np.ndarray:
    obstacles = np.asarray(obstacles)
    if obstacles.ndim != 3 or obstacles.dtype != np.bool_ or 0 in obstacles.shape:
        raise ValueError(
            f"{name}: expected bool[M, H, W] with M, H, W >= 1, got {obstacles.dtype}"
            f"{list(obstacles.shape)}"
        )
    return obstacles


def dataset_from_pairs(
    obstacles,
    pair_map,
    start,
    goal,
    *,
    corner_cutting: bool = True,
    move_cost: str = "unit",
    chunk: int = 4096,
) -> Dataset:
    """The Dataset of given pairs: every state on the expert's path from each start to its goal.

    Args:
      obstacles: bool[M, H, W].
      pair_map: int[P], each pair's map (sorted, as the Dataset layout has it).
      start, goal: int[P, 2], free cells; each start distinct from and reaching its goal.
      corner_cutting: the moves' corner rule.
      move_cost: ``"unit"`` (the BFS expert) or ``"octile"`` (the exact shortest-path expert of
        :mod:`vin_jax.domains.shortest_path`: ``optimal`` holds the moves of least octile cost,
        ``label`` the lowest-index one, ``length`` and ``distance`` count the moves of an
        octile-optimal path, the same for every one: two costs ``ones + roots sqrt 2`` are
        equal only when their counts are).
      chunk: pairs labelled at a time (memory only; the data does not depend on it).

    Returns:
      A :class:`~vin_jax.data.datasets.Dataset` of NumPy arrays.
    """
    obstacles = _check_maps(obstacles)
    pair_map, start, goal = (np.asarray(x) for x in (pair_map, start, goal))
    m, p = len(obstacles), len(pair_map)
    if pair_map.shape != (p,) or not np.issubdtype(pair_map.dtype, np.integer) or p == 0:
        raise ValueError(f"pair_map: expected int[P], P >= 1, got {pair_map.dtype}{pair_map.shape}")
    if pair_map.min() < 0 or pair_map.max() >= m or np.any(np.diff(pair_map) < 0):
        raise ValueError(f"pair_map: expected sorted map indices in [0, {m})")
    for name, a in (("start", start), ("goal", goal)):
        if a.shape != (p, 2) or not np.issubdtype(a.dtype, np.integer):
            raise ValueError(f"{name}: expected int[{p}, 2] (row, col), got {a.dtype}{a.shape}")
    checks.check_int(chunk, "chunk", 1)
    shortest_path.check_move_cost(move_cost)
    shortest_path.check_corner_cutting(corner_cutting)
    start, goal, pair_map = start.astype(np.int32), goal.astype(np.int32), pair_map.astype(np.int32)
    parts = []
    for i in range(0, p, chunk):
        sl = slice(i, min(i + chunk, p))
        maps = obstacles[pair_map[sl]]
        for name, a in (("start", start), ("goal", goal)):  # on the grid, off the obstacles
            try:
                bfs.check_cell(maps, a[sl], name)
            except ValueError as e:  # name the row in the whole batch
                raise ValueError(f"{e} (pairs from row {i})") from None
        dist, optimal = shortest_path.goal_maps(maps, goal[sl], corner_cutting, move_cost)
        rows = np.arange(sl.stop - sl.start)
        s = start[sl]
        length = dist[rows, s[:, 0], s[:, 1]]
        bad = (length < 1) | (length >= bfs.UNREACHABLE)
        if bad.any():
            j = int(np.argmax(bad))
            raise ValueError(
                f"start: row {j + i} {tuple(s[j].tolist())} "
                f"{'is its goal' if length[j] == 0 else 'cannot reach its goal'} "
                f"{tuple(goal[i + j].tolist())}"
            )
        labels = np.where(optimal.any(-1), optimal.argmax(-1), -1)  # bfs.expert_labels
        pos = _follow(s, length, labels)
        pair = np.repeat(rows, length)
        parts.append(
            dict(length=length, position=pos, label=labels[pair, pos[:, 0], pos[:, 1]],
                 optimal=optimal[pair, pos[:, 0], pos[:, 1]], distance=dist[pair, pos[:, 0], pos[:, 1]])
        )  # fmt: skip
    cat = {k: np.concatenate([q[k] for q in parts]) for k in parts[0]}
    cat.update(obstacles=obstacles, pair_map=pair_map, start=start, goal=goal)
    cat["sample_pair"] = np.repeat(np.arange(p, dtype=np.int32), cat["length"])
    return Dataset(
        **{
            k: cat[k].astype(np.bool_ if k in ("obstacles", "optimal") else np.int32)
            for k in FIELDS
        }
    )


def with_rule(ds: Dataset, corner_cutting: bool, move_cost: str) -> Dataset:
    """``ds``'s pairs relabelled by the expert of the rule ``(corner_cutting, move_cost)``.

    Relabelled by :func:`dataset_from_pairs`; pairs whose start cannot reach its goal under the rule
    (joined only through a cut corner) are dropped.

    Args:
      ds: the :class:`~vin_jax.data.datasets.Dataset` whose maps and pairs are relabelled.
      corner_cutting: the new rule's corner rule.
      move_cost: ``"unit"`` or ``"octile"``, the new rule's move costs.

    Returns:
      A :class:`~vin_jax.data.datasets.Dataset` of NumPy arrays (the same maps, P' <= P pairs).
    """
    obstacles = np.asarray(ds.obstacles)
    pair_map, start, goal = (np.asarray(x) for x in (ds.pair_map, ds.start, ds.goal))
    reach = np.asarray(
        jax.vmap(lambda o, g, s: bfs.distance_map(o, g, corner_cutting)[s[0], s[1]])(
            jnp.asarray(obstacles[pair_map]), jnp.asarray(goal), jnp.asarray(start)
        )
    )
    keep = (reach >= 1) & (reach < bfs.UNREACHABLE)
    return dataset_from_pairs(
        obstacles, pair_map[keep], start[keep], goal[keep],
        corner_cutting=corner_cutting, move_cost=move_cost,
    )  # fmt: skip


@functools.partial(jax.jit, static_argnames=("pairs_per_map", "corner_cutting"))
def _sample_pairs(key, indices, obstacles, pairs_per_map: int, corner_cutting: bool):
    def one(i, o):
        keys = jax.random.split(jax.random.fold_in(key, i), pairs_per_map)
        obs, start, goal = jax.vmap(lambda k: gridworld.sample_pair(k, o, corner_cutting))(keys)
        return obs[0], start, goal

    return jax.vmap(one)(indices, obstacles)


def sample_pairs(
    key: jax.Array,
    obstacles,
    pairs_per_map: int = 10,
    *,
    corner_cutting: bool = True,
    chunk: int = 256,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Random reachable pairs on given maps: map ``i``'s from ``fold_in(key, i)``.

    As :func:`vin_jax.domains.gridworld.sample_pair`: the goal uniform over free cells with a legal
    move, the start uniform over the cells that reach it.

    Args:
      key: a JAX PRNG key.
      obstacles: bool[M, H, W], the maps (at least 2 x 2).
      pairs_per_map: int >= 1, the pairs drawn on each map.
      corner_cutting: the moves' corner rule.
      chunk: maps sampled per jitted call (memory only; the pairs do not depend on it).

    Returns:
      ``(obstacles bool[M, H, W], pair_map int32[P], start int32[P, 2], goal int32[P, 2])``,
      P = M * pairs_per_map; a map with no free cell with a legal move gets a cell cleared
      (gridworld.sample_pair's fallback), which the returned obstacles show.
    """
    check_key(key)
    obstacles = _check_maps(obstacles)
    checks.check_int(pairs_per_map, "pairs_per_map", 1)
    if min(obstacles.shape[1:]) < 2:
        raise ValueError(f"obstacles: maps must be at least 2x2, got {obstacles.shape[1:]}")
    m = len(obstacles)
    chunk = min(chunk, m)
    outs = []
    for i in range(0, m, chunk):
        n = min(chunk, m - i)
        idx = jnp.arange(i, i + chunk, dtype=jnp.uint32)
        o = _pad(obstacles[i : i + chunk], chunk)
        out = jax.device_get(_sample_pairs(key, idx, o, pairs_per_map, corner_cutting))
        outs.append([np.asarray(x)[:n] for x in out])
    obs, start, goal = (np.concatenate([q[j] for q in outs]) for j in range(3))
    pair_map = np.repeat(np.arange(m, dtype=np.int32), pairs_per_map)
    return obs, pair_map, start.reshape(-1, 2), goal.reshape(-1, 2)


def dataset_from_obstacles(
    key: jax.Array, obstacles, pairs_per_map: int = 10, *, corner_cutting: bool = True
) -> Dataset:
    """A Dataset on given maps: :func:`sample_pairs`, then :func:`dataset_from_pairs`.

    Args:
      key: a JAX PRNG key (the pairs of map ``i`` from ``fold_in(key, i)``).
      obstacles: bool[M, H, W], the maps.
      pairs_per_map: int >= 1, the pairs per map.
      corner_cutting: the moves' corner rule (the BFS expert's, unit costs).

    Returns:
      A :class:`~vin_jax.data.datasets.Dataset` of NumPy arrays with P = M * pairs_per_map pairs.
    """
    obs, pair_map, start, goal = sample_pairs(
        key, obstacles, pairs_per_map, corner_cutting=corner_cutting
    )
    return dataset_from_pairs(obs, pair_map, start, goal, corner_cutting=corner_cutting)


@functools.partial(jax.jit, static_argnames=("config", "pairs_per_map"))
def _family_chunk(key, indices, config, pairs_per_map: int) -> families.FamilyPairs:
    return jax.vmap(
        lambda i: families.generate_pairs(jax.random.fold_in(key, i), config, pairs_per_map)
    )(indices)


def build_family_dataset(
    key: jax.Array,
    config: families.FamilyConfig,
    num_maps: int,
    pairs_per_map: int = 10,
    *,
    exclude: Iterable[bytes] | None = None,
    unique: bool = True,
    chunk_maps: int = 256,
) -> Dataset:
    """``num_maps`` layouts of ``config``'s family with ``pairs_per_map`` pairs each.

    Candidate map ``i`` is ``families.generate_pairs(fold_in(key, i), config, pairs_per_map)``;
    with ``unique`` a candidate equal to an earlier layout or to one in ``exclude``
    (:func:`vin_jax.data.datasets.layout_key`) is dropped and generation goes on with the next
    index, as :func:`vin_jax.data.building.build_dataset` does (the result does not depend on
    ``chunk_maps``). A ValueError if ``100 * num_maps + 10000`` candidates give too few layouts.

    Args:
      key: a JAX PRNG key.
      config: a family config of :mod:`vin_jax.domains.families` (its ``corner_cutting`` is the
        expert's rule).
      num_maps: int >= 1, the layouts to keep.
      pairs_per_map: int >= 1, the pairs per layout.
      exclude: layout keys that must not occur; None: none.
      unique: drop repeated (or excluded) layouts; False keeps every candidate.
      chunk_maps: int >= 1, candidates per jitted call (memory/speed only).

    Returns:
      A :class:`~vin_jax.data.datasets.Dataset` of NumPy arrays: ``obstacles`` bool[num_maps, H, W],
      ``num_maps * pairs_per_map`` pairs and their path samples.
    """
    return _build_family(key, config, num_maps, pairs_per_map, exclude, unique, chunk_maps)[0]


def _build_family(key, config, num_maps, pairs_per_map, exclude, unique, chunk_maps):
    """(:func:`build_family_dataset`'s Dataset, the number of candidate layouts dropped)."""
    check_key(key)
    if not isinstance(config, tuple(families.FAMILIES.values())):
        raise ValueError(f"config: expected a family config, got {type(config).__name__}")
    for name, v in (
        ("num_maps", num_maps),
        ("pairs_per_map", pairs_per_map),
        ("chunk_maps", chunk_maps),
    ):
        checks.check_int(v, name, 1)
    exclude = set() if exclude is None else set(exclude)
    chunk_maps = min(chunk_maps, num_maps)  # one shape for every chunk of this call
    chunks, candidates = distinct_layouts(
        lambda idx: jax.device_get(_family_chunk(key, idx, config, pairs_per_map)),
        lambda out: np.asarray(out.obstacles), num_maps, chunk_maps, exclude, unique, f"{config}",
    )  # fmt: skip
    obstacles = np.concatenate([np.asarray(out.obstacles)[sel] for out, sel in chunks])
    start = np.concatenate([np.asarray(out.start)[sel].reshape(-1, 2) for out, sel in chunks])
    goal = np.concatenate([np.asarray(out.goal)[sel].reshape(-1, 2) for out, sel in chunks])
    pair_map = np.repeat(np.arange(num_maps, dtype=np.int32), pairs_per_map)
    ds = dataset_from_pairs(obstacles, pair_map, start, goal, corner_cutting=config.corner_cutting)
    return ds, candidates - num_maps


def build_family_splits(
    config: families.FamilyConfig,
    num_maps: int,
    num_test_maps: int | None = None,
    pairs_per_map: int = 10,
    seed: int = 0,
) -> Splits:
    """Train and test splits of a family from ``seed``; no test layout equals a training one.

    Train from ``fold_in(key(seed), 0)``, test from ``fold_in(key(seed), 1)``, as
    :func:`vin_jax.data.building.build_train_test`.

    Args:
      config: a family config of :mod:`vin_jax.domains.families`.
      num_maps: int >= 1, the training layouts.
      num_test_maps: int >= 1, the test layouts; None: ``num_maps``.
      pairs_per_map: int >= 1, the pairs per layout.
      seed: int >= 0, the root seed.

    Returns:
      :class:`~vin_jax.data.building.Splits`: ``train`` and ``test`` datasets; ``dropped_train``
      and ``dropped_test`` count the duplicate candidates each split skipped.
    """
    checks.check_int(seed, "seed", 0)
    root = jax.random.key(seed)
    train, d_train = _build_family(
        jax.random.fold_in(root, SPLIT_TRAIN), config, num_maps, pairs_per_map, None, True, 256
    )
    test, d_test = _build_family(
        jax.random.fold_in(root, SPLIT_TEST), config, num_test_maps or num_maps, pairs_per_map,
        {layout_key(o) for o in train.obstacles}, True, 256,
    )  # fmt: skip
    return Splits(train, test, d_train, d_test)


__all__ = [
    "build_family_dataset",
    "build_family_splits",
    "dataset_from_obstacles",
    "dataset_from_pairs",
    "sample_pairs",
]
