"""Building imitation datasets (paper, section 2.8): ``num_maps`` unique obstacle layouts,
``pairs_per_map`` (start, goal) pairs on each, one BFS from each goal, every state of the expert's
path a sample (the layout: :mod:`vin_jax.data.datasets`); the train / test / validation splits,
none repeating another's layout."""

from __future__ import annotations

import dataclasses
import functools
import logging
import time
from collections.abc import Callable, Iterable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.data.datasets import FIELDS, Dataset, DatasetConfig, layout_key
from vin_jax.domains import bfs, gridworld, shortest_path
from vin_jax.domains.gridworld import GridWorldConfig
from vin_jax.domains.prng import check_key
from vin_jax.keys import SPLIT_TEST, SPLIT_TRAIN, SPLIT_VALIDATION
from vin_jax.progress import status as progress_status

log = logging.getLogger(__name__)


# ---------------------------------------------------------------------------------------------
# Jitted stages. Phase 1 (per chunk of maps): layouts, pairs, BFS, optimal actions. Phase 2: the
# paths, with a static length bound taken from the chunk's longest path (rounded up to a multiple
# of 16 so that only a few shapes compile).


@functools.partial(jax.jit, static_argnames=("grid", "pairs_per_map", "move_cost"))
def _phase1(key, indices, grid: GridWorldConfig, pairs_per_map: int, move_cost: str = "unit"):
    def one_map(i):
        keys = jax.random.split(jax.random.fold_in(key, i), pairs_per_map + 1)
        obstacles = gridworld.generate_obstacles(keys[0], grid)
        pair_keys = keys[1:]
        # The fallback in sample_pair depends on the layout only, so every pair of a map returns
        # the same obstacles; the first is the map's layout.
        obs, start, goal, dist = jax.vmap(
            lambda k: gridworld.sample_pair_with_distance(k, obstacles, grid.corner_cutting)
        )(pair_keys)
        if move_cost == "unit":
            optimal = jax.vmap(lambda o, d: bfs.optimal_actions(o, d, grid.corner_cutting))(
                obs, dist
            )
        else:  # the exact octile expert; dist: the moves of an octile-optimal path

            def exact(o, g):
                cost = shortest_path.cost_map(o, g, grid.corner_cutting, move_cost)
                moves = jnp.where(
                    cost.ones < bfs.UNREACHABLE, cost.ones + cost.roots, bfs.UNREACHABLE
                )
                return moves, shortest_path.optimal_actions(o, cost, grid.corner_cutting, move_cost)

            dist, optimal = jax.vmap(exact)(obs, goal)
        labels = bfs.expert_labels(optimal)
        length = jax.vmap(lambda d, s: d[s[0], s[1]])(dist, start)
        return obs[0], start, goal, length, dist, labels, optimal

    return jax.vmap(one_map)(indices)


@functools.partial(jax.jit, static_argnames=("max_len",))
def _phase2(start, dist, labels, optimal, max_len: int):
    """The paths of every pair of a chunk (arrays [C, M, ...]): positions, labels, optimal
    moves and distances along each path, [C, M, max_len, ...]."""

    def one_pair(s, d, lab, opt):
        path = bfs.shortest_path(lab, d, s, max_len)
        pos = path.positions[:-1]
        return pos, path.actions, opt[pos[:, 0], pos[:, 1]], d[pos[:, 0], pos[:, 1]]

    return jax.vmap(jax.vmap(one_pair))(start, dist, labels, optimal)


def _extract(sel: np.ndarray, phase1_out) -> dict[str, np.ndarray]:
    """Flat NumPy rows of the selected maps of one chunk (see the module docstring)."""
    obs, start, goal, length, dist, labels, optimal = phase1_out
    length_np = np.asarray(length)
    # One static bound per chunk (rounded up: few distinct shapes compile); every pair of the
    # chunk is traced, so the shapes do not depend on how many maps were kept.
    max_len = max(16, -(-int(length_np.max()) // 16) * 16)
    paths = _phase2(start, dist, labels, optimal, max_len)
    pos, act, opt, dst = (np.asarray(x)[sel].reshape(-1, *x.shape[2:]) for x in paths)
    length_np = length_np[sel].reshape(-1)
    mask = np.arange(max_len)[None, :] < length_np[:, None]
    return dict(
        obstacles=np.asarray(obs)[sel],
        start=np.asarray(start)[sel].reshape(-1, 2),
        goal=np.asarray(goal)[sel].reshape(-1, 2),
        length=length_np,
        position=pos[mask],
        label=act[mask],
        optimal=opt[mask],
        distance=dst[mask],
    )


class _Built(NamedTuple):
    dataset: Dataset
    dropped: int


def distinct_layouts(
    draw: Callable[[jax.Array], Any],
    layouts: Callable[[Any], np.ndarray],
    num_maps: int,
    chunk_maps: int,
    exclude: set[bytes] | None,
    unique: bool,
    what: str,
    on_chunk: Callable[[int, int], None] | None = None,
) -> tuple[list[tuple[Any, np.ndarray]], int]:
    """Draw candidate maps in chunks until ``num_maps`` are kept: every builder's one dedup loop.

    With ``unique``, a layout seen before or in ``exclude`` is dropped. Map ``i`` comes from its own
    key, so the result does not depend on ``chunk_maps``.

    Args:
      draw: ``draw(indices uint32[C]) -> chunk``, makes the candidates ``indices``.
      layouts: ``layouts(chunk) -> bool[C, H, W]``, reads a chunk's obstacles.
      num_maps: int, the layouts to keep.
      chunk_maps: int, the candidates ``C`` per ``draw`` call.
      exclude: layout keys (:func:`~vin_jax.data.datasets.layout_key`) to drop; None: none.
      unique: drop a repeated (or excluded) layout; False keeps every candidate.
      what: names the source in the error message.
      on_chunk: ``on_chunk(kept, candidates)``, called after each chunk; None: not called.

    Returns:
      ``(chunks, candidates)``: a list of ``(chunk, kept int64[K])``, each chunk with the indices
      kept in it (in order), and the number of candidates drawn. Raises ValueError (``what`` has
      too few distinct layouts) after ``100 * num_maps + 10000`` candidates.
    """
    seen: set[bytes] = set()
    parts: list[tuple[Any, np.ndarray]] = []
    kept = candidates = 0
    max_candidates = 100 * num_maps + 10_000
    while kept < num_maps:
        if candidates >= max_candidates:
            raise ValueError(
                f"config: found only {kept} distinct layouts in {candidates} candidates, "
                f"{num_maps} wanted ({what} has too few distinct layouts)"
            )
        out = draw(jnp.arange(candidates, candidates + chunk_maps, dtype=jnp.uint32))
        obstacles = layouts(out)
        sel = []
        for j in range(chunk_maps):
            if kept + len(sel) == num_maps:
                break
            candidates += 1
            k = layout_key(obstacles[j])
            if unique and (k in seen or (exclude is not None and k in exclude)):
                continue
            seen.add(k)
            sel.append(j)
        if sel:
            parts.append((out, np.asarray(sel, np.int64)))
            kept += len(sel)
        if on_chunk is not None:
            on_chunk(kept, candidates)
    return parts, candidates


def _build(
    key: jax.Array,
    config: DatasetConfig,
    exclude: set[bytes] | None,
    unique: bool,
    chunk_maps: int,
    progress: bool,
    name: str,
) -> _Built:
    grid, m = config.grid, config.pairs_per_map
    t0 = time.perf_counter()

    def report(kept: int, candidates: int) -> None:
        if progress:
            log.info(
                "%s: %s, %d duplicates dropped",
                name, progress_status(kept, config.num_maps, time.perf_counter() - t0, "maps"),
                candidates - kept,
            )  # fmt: skip

    chunks, candidates = distinct_layouts(
        lambda idx: _phase1(key, idx, grid, m, config.move_cost), lambda out: np.asarray(out[0]),
        config.num_maps, chunk_maps, exclude, unique, f"grid {config.grid}", report,
    )  # fmt: skip
    parts = [_extract(sel, out) for out, sel in chunks]
    cat = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    num_pairs = config.num_maps * m
    cat["pair_map"] = np.repeat(np.arange(config.num_maps, dtype=np.int32), m)
    cat["sample_pair"] = np.repeat(np.arange(num_pairs, dtype=np.int32), cat["length"])
    ds = Dataset(
        **{
            k: cat[k].astype(np.bool_ if k in ("obstacles", "optimal") else np.int32)
            for k in FIELDS
        }
    )
    return _Built(ds, candidates - config.num_maps)


def build_dataset(
    key: jax.Array,
    config: DatasetConfig,
    *,
    exclude: Iterable[bytes] | None = None,
    unique: bool = True,
    chunk_maps: int = 500,
    progress: bool = False,
) -> Dataset:
    """Generate ``config.num_maps`` maps with ``config.pairs_per_map`` pairs each (NumPy arrays).

    Args:
      key: the PRNG key (``config.seed`` is not used here; see :func:`build_train_test`).
      config: what to generate.
      exclude: layout keys (:func:`layout_key`) that must not occur (the training layouts, for a
        test split); None: none.
      unique: drop a candidate layout equal to an earlier one (or to one in ``exclude``).
      chunk_maps: maps per jitted call (memory/speed only; the data does not depend on it).
      progress: log a progress line (``logging.INFO`` on this module's logger) per chunk.

    Returns:
      The :class:`~vin_jax.data.datasets.Dataset` (NumPy arrays): ``obstacles`` bool[N, H, W],
      ``start``/``goal`` int32[P, 2] with ``P = N * pairs_per_map``, and the S path samples.
    """
    return _build_checked(key, config, exclude, unique, chunk_maps, progress, "build").dataset


def _build_checked(key, config, exclude, unique, chunk_maps, progress, name) -> _Built:
    check_key(key)
    if not isinstance(config, DatasetConfig):
        raise ValueError(f"config: expected a DatasetConfig, got {type(config).__name__}")
    if not isinstance(chunk_maps, int) or chunk_maps < 1:
        raise ValueError(f"chunk_maps: expected an int >= 1, got {chunk_maps!r}")
    exclude = None if exclude is None else set(exclude)
    return _build(key, config, exclude, unique, chunk_maps, progress, name)


class Splits(NamedTuple):
    """Train and test datasets, and how many duplicate candidate layouts each split dropped."""

    train: Dataset
    test: Dataset
    dropped_train: int
    dropped_test: int


def held_out_config(config: DatasetConfig, num_test_maps: int | None = None) -> DatasetConfig:
    """The config of the test split: ``config`` with ``num_test_maps`` maps.

    Args:
      config: the training split's :class:`~vin_jax.data.datasets.DatasetConfig`.
      num_test_maps: int >= 1, the test split's maps; None: the same as ``config.num_maps``.

    Returns:
      The test split's :class:`~vin_jax.data.datasets.DatasetConfig` (``config`` itself for None).
    """
    if num_test_maps is not None and (
        not isinstance(num_test_maps, int) or isinstance(num_test_maps, bool) or num_test_maps < 1
    ):
        raise ValueError(f"num_test_maps: expected None or an int >= 1, got {num_test_maps!r}")
    return config if num_test_maps is None else dataclasses.replace(config, num_maps=num_test_maps)


def build_train_test(
    config: DatasetConfig,
    num_test_maps: int | None = None,
    *,
    chunk_maps: int = 500,
    progress: bool = False,
) -> Splits:
    """Train and test splits from ``config.seed``; no test layout equals a training layout.

    Args:
      config: the :class:`~vin_jax.data.datasets.DatasetConfig` of both splits.
      num_test_maps: int >= 1, the test split's maps; None: ``config.num_maps``.
      chunk_maps: maps per jitted call (memory/speed only), see :func:`build_dataset`.
      progress: log progress lines (``logging.INFO``), see :func:`build_dataset`.

    Returns:
      :class:`Splits`: ``train`` and ``test`` datasets, and ``dropped_train`` / ``dropped_test``,
      the duplicate candidate layouts each split dropped.
    """
    if not isinstance(config, DatasetConfig):
        raise ValueError(f"config: expected a DatasetConfig, got {type(config).__name__}")
    root = jax.random.key(config.seed)
    test_cfg = held_out_config(config, num_test_maps)
    train = _build_checked(
        jax.random.fold_in(root, SPLIT_TRAIN), config, None, True, chunk_maps, progress, "train"
    )
    exclude = {layout_key(o) for o in train.dataset.obstacles}
    test = _build_checked(
        jax.random.fold_in(root, SPLIT_TEST), test_cfg, exclude, True, chunk_maps, progress, "test"
    )
    if progress:
        log.info(
            "dropped duplicate layouts: train %d, test %d (within the split or equal to a "
            "training layout)", train.dropped, test.dropped,
        )  # fmt: skip
    return Splits(train.dataset, test.dataset, train.dropped, test.dropped)


def build_validation(
    config: DatasetConfig,
    num_maps: int,
    exclude: Iterable[bytes],
    *,
    chunk_maps: int = 500,
    progress: bool = False,
) -> Dataset:
    """The validation split of ``config``, none of its layouts in ``exclude``.

    Drawn like the others (from ``config.seed``, a stream of its own), used to choose settings and
    epochs so that the test split is read once per final model.

    Args:
      config: the :class:`~vin_jax.data.datasets.DatasetConfig` of the splits.
      num_maps: int >= 1, the validation layouts.
      exclude: layout keys to avoid (the training and test layouts' :func:`layout_key`).
      chunk_maps: maps per jitted call (memory/speed only), see :func:`build_dataset`.
      progress: log progress lines (``logging.INFO``), see :func:`build_dataset`.

    Returns:
      The validation :class:`~vin_jax.data.datasets.Dataset` (NumPy arrays).
    """
    if not isinstance(config, DatasetConfig):
        raise ValueError(f"config: expected a DatasetConfig, got {type(config).__name__}")
    val_cfg = held_out_config(config, num_maps)
    key = jax.random.fold_in(jax.random.key(config.seed), SPLIT_VALIDATION)
    built = _build_checked(key, val_cfg, exclude, True, chunk_maps, progress, "validation")
    if progress:
        log.info("validation: dropped %d duplicate layouts", built.dropped)
    return built.dataset


__all__ = [
    "Splits",
    "build_dataset",
    "build_train_test",
    "build_validation",
    "distinct_layouts",
    "held_out_config",
]
