"""Data for the four-rooms hierarchy (paper sections 2.5.2, 2.7-2.8), built from the same maps.

Sub-controllers (window coordinates, see :mod:`vin_jax.hierarchy.windows`), one Dataset per
option: ``obstacles`` bool[N, w, w] is the obstacle channel of map n; a pair is a start drawn
uniformly from the option's available cells (``sub_starts`` per map) and the target its path ends
on (``goal``); its samples are the states along the option's multi-source BFS path (the
``option_model`` labels, optimal moves and distances). :class:`SubData` also holds the goal
channels and, per (option, map), the expert's move at every cell of the window, so that one
forward pass per window can score all of its paths (or all of its cells).

Metacontroller: full-grid (start, goal) pairs (``pairs_per_map`` per map). ``path``: the samples
are the decision states of the SMDP expert's option path, ``label`` its option, ``optimal``
bool[S, 9] every option whose Q equals the option-level optimum there, ``distance`` the
option-level cost-to-go. ``states``: the same for every decision state of the pair (the start and
every open gap), not only those on the path.

Flat: the same pairs with the primitive BFS expert, for a flat 8-move VIN.

Map ``i`` of a split uses ``fold_in(key, i)``; the test split skips layouts of the training split
(paper: "without overlap"); the optional validation split (:func:`build_validation`, for the learning
curves and every choice of settings) skips those of both.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.data import datasets
from vin_jax.data.datasets import Dataset
from vin_jax.domains import bfs
from vin_jax.domains import cells as sampler
from vin_jax.domains import four_rooms as fr
from vin_jax.hierarchy import options as fo
from vin_jax.hierarchy import windows as hw
from vin_jax.keys import SPLIT_TEST, SPLIT_TRAIN, SPLIT_VALIDATION
from vin_jax.progress import status as progress_status

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class DataConfig:
    """What to generate.

    Attributes:
      rooms: the four-rooms generator (paper: 33 x 33, 0-5 gaps per wall segment).
      num_maps: wall layouts in the training split (paper: 5000).
      test_maps: layouts in the test split (never equal to a training layout).
      pairs_per_map: (start, goal) pairs per layout for the metacontroller and the flat VIN (paper: 10).
      sub_starts: starts per (layout, option) for the sub-controllers.
      seed: train uses ``fold_in(key(seed), 0)``, test ``fold_in(key(seed), 1)``, validation
        ``fold_in(key(seed), 2)``.
    """

    rooms: fr.FourRoomsConfig = fr.FourRoomsConfig()
    num_maps: int = 5000
    test_maps: int = 1000
    pairs_per_map: int = 10
    sub_starts: int = 10
    seed: int = 0

    def __post_init__(self):
        if not isinstance(self.rooms, fr.FourRoomsConfig):
            raise ValueError(f"rooms: expected a FourRoomsConfig, got {type(self.rooms).__name__}")
        for name in ("num_maps", "test_maps", "pairs_per_map", "sub_starts"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ValueError(f"{name}: expected an int >= 1, got {v!r}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed: expected an int >= 0, got {self.seed!r}")


# ---------------------------------------------------------------------------------------------
# Generation (jitted, vmapped over a chunk of maps).


def _expert_path(values: fo.SMDPValues, model: fo.OptionModel, start, max_options: int):
    """``four_rooms_options.smdp_expert`` from precomputed values (one SMDP solve, not two)."""

    def body(pos, _):
        o = values.label[pos[0], pos[1]]
        oc = jnp.maximum(o, 0)
        nxt = jnp.where(o >= 0, model.end[oc, pos[0], pos[1]], pos)
        cost = jnp.where(o >= 0, model.cost[oc, pos[0], pos[1]], 0)
        return nxt, (pos, jnp.where(o >= 0, o, -1), cost)

    last, (cells, options, costs) = jax.lax.scan(body, start, None, length=max_options)
    total = values.value[start[0], start[1]]
    length = jnp.where(total < fo.UNREACHABLE, (options >= 0).sum(), -1).astype(jnp.int32)
    return fo.OptionPath(jnp.concatenate([cells, last[None]]), options, costs, length, total)


def _along(path_pos: jax.Array, *images: jax.Array) -> list[jax.Array]:
    return [img[path_pos[:, 0], path_pos[:, 1]] for img in images]


def _meta_rows(values: fo.SMDPValues, model: fo.OptionModel, cells: jax.Array) -> dict:
    """The metacontroller's samples at ``cells`` (int32[D, 2])."""
    r, c = cells[:, 0], cells[:, 1]
    q, v = values.q[:, r, c].T, values.value[r, c]
    available = model.available[:, r, c].T
    return dict(
        position=cells,
        label=values.label[r, c],
        optimal=(q == v[:, None]) & (q < fo.UNREACHABLE) & available,
        available=available,
        distance=v,
    )


def _map_keys(key: jax.Array, i) -> jax.Array:
    """Map ``i``'s keys (its gaps, its pairs, its sub-controller starts)."""
    return jax.random.split(jax.random.fold_in(key, i), 3)


@functools.partial(jax.jit, static_argnames=("config",))
def _layout_chunk(key, indices, config: fr.FourRoomsConfig) -> jax.Array:
    """The obstacles bool[C, S, S] of maps ``indices``, without solving their pairs."""
    return jax.vmap(lambda i: fr.wall_layout(fr.sample_gaps(_map_keys(key, i)[0], config))[0])(
        indices
    )


@functools.partial(jax.jit, static_argnames=("config", "pairs", "sub_starts"))
def _solve_chunk(key, indices, config: fr.FourRoomsConfig, pairs: int, sub_starts: int):
    cc = config.corner_cutting
    size = config.size
    max_flat = 4 * size  # longer than any four-rooms BFS path (checked on the host)
    max_sub = size  # longer than any in-room path (checked on the host)
    gap_cells = jnp.asarray(fr.segment_cells(size).reshape(-1, 2))
    w = hw.window_size(size)

    def one_map(i):
        k_gaps, k_pairs, k_sub = _map_keys(key, i)
        obstacles, room, gap_segment, num_gaps = fr.wall_layout(fr.sample_gaps(k_gaps, config))

        def one_pair(k):
            start, goal = fr.sample_pair(k, obstacles, room, cc)
            fmap = fr.FourRoomsMap(obstacles, start, goal, room, gap_segment, num_gaps)
            model = fo.option_model(fmap, cc)
            values = fo.smdp_values(fmap, cc, model)
            path = _expert_path(values, model, start, 4 * config.segment_length + 1)
            meta = dict(
                _meta_rows(values, model, path.cells[:-1]),
                smdp_cost=path.cost,
                decisions=path.length,
            )
            cells = jnp.concatenate([start[None], gap_cells])
            states = _meta_rows(values, model, cells)
            is_gap = gap_segment[cells[:, 0], cells[:, 1]] > 0
            states["valid"] = (is_gap.at[0].set(True)) & (states["label"] >= 0)
            dist = bfs.distance_map(obstacles, goal, cc)
            optimal = bfs.optimal_actions(obstacles, dist, cc)
            fpath = bfs.shortest_path(bfs.expert_labels(optimal), dist, start, max_flat)
            fpos = fpath.positions[:-1]
            flat = dict(position=fpos, label=fpath.actions, length=dist[start[0], start[1]])
            flat["optimal"], flat["distance"] = _along(fpos, optimal, dist)
            out = dict(start=start, goal=goal, meta=meta, states=states, flat=flat)
            return out, (fmap, model)

        out, (fmaps, models) = jax.vmap(one_pair)(jax.random.split(k_pairs, pairs))
        fmap0, model0 = jax.tree.map(lambda x: x[0], (fmaps, models))
        win = hw.option_windows(fmap0, model0)

        def one_option(k, o):
            def one_start(ks):
                start = sampler.uniform_cell_from_key(ks, model0.available[o])
                p = bfs.shortest_path(model0.labels[o], model0.distance[o], start, max_sub)
                pos = p.positions[:-1]
                opt, dst = _along(pos, model0.optimal[o], model0.distance[o])
                return dict(
                    start=start,
                    end=p.positions[-1],
                    valid=model0.available[o, start[0], start[1]],
                    length=model0.distance[o, start[0], start[1]],
                    position=pos,
                    label=p.actions,
                    optimal=opt,
                    distance=dst,
                )

            paths = jax.vmap(one_start)(jax.random.split(k, sub_starts))
            origin = win.origin[o]
            cells = dict(
                cell_labels=hw.crop(model0.labels[o], origin, w, -1),
                cell_optimal=hw.crop(model0.optimal[o], origin, w, False),
                cell_available=hw.crop(model0.available[o], origin, w, False),
            )
            return dict(paths, **cells)

        sub = jax.vmap(one_option)(
            jax.random.split(k_sub, fo.NUM_FOUR_ROOMS_OPTIONS),
            jnp.arange(fo.NUM_FOUR_ROOMS_OPTIONS),
        )
        sub = dict(sub, windows=win.obstacles, targets=win.targets, origin=win.origin)
        return dict(obstacles=obstacles, sub=sub, **out)

    return jax.vmap(one_map)(indices)


# ---------------------------------------------------------------------------------------------
# Host-side assembly.


def _flat_rows(counts: np.ndarray, rows: dict[str, np.ndarray], mask=None) -> dict:
    """Keep the first ``counts[p]`` entries (or those of ``mask``) of each pair's [P, D, ...] rows."""
    d = next(iter(rows.values())).shape[1]
    if mask is None:
        if len(counts) and int(counts.max()) > d:
            raise AssertionError(f"a path of {int(counts.max())} steps exceeds the bound {d}")
        mask = np.arange(d)[None, :] < counts[:, None]
    return {k: v[mask] for k, v in rows.items()}


def _dataset(obstacles, pair_map, start, goal, length, counts, samples) -> Dataset:
    i32 = np.int32
    return Dataset(
        obstacles=np.asarray(obstacles, bool),
        pair_map=np.asarray(pair_map, i32),
        start=np.asarray(start, i32),
        goal=np.asarray(goal, i32),
        length=np.asarray(length, i32),
        sample_pair=np.repeat(np.arange(len(counts), dtype=i32), counts),
        position=samples["position"].astype(i32),
        label=samples["label"].astype(i32),
        optimal=samples["optimal"].astype(bool),
        distance=samples["distance"].astype(i32),
    )


class SubData(NamedTuple):
    """The sub-controllers' data (window coordinates), stacked over the 9 options.

    Attributes:
      obstacles: bool[9, N, w, w], the obstacle channel of each (option, map).
      targets: bool[9, N, w, w], the goal channel (the option's target cells).
      origin: int32[9, N, 2], the window's full-grid origin.
      labels: int32[9, N, w, w], the expert's move at every cell (-1 off the region, on targets).
      optimal: bool[9, N, w, w, 8], every optimal move at every cell.
      initiation: bool[9, N, w, w], the cells where the option can be started.
      datasets: 9 Datasets (``obstacles`` = ``obstacles[o]``; ``goal`` = the target the path
        reaches; ``length`` = its BFS distance; no pair where the option is unavailable).
    """

    obstacles: np.ndarray
    targets: np.ndarray
    origin: np.ndarray
    labels: np.ndarray
    optimal: np.ndarray
    initiation: np.ndarray
    datasets: tuple[Dataset, ...]


class MetaData(NamedTuple):
    """The metacontroller's data.

    Attributes:
      path: Dataset of the SMDP expert's decision states (optimal bool[S, 9]; ``length`` the BFS
        length; ``distance`` the option-level cost-to-go).
      path_available: bool[S, 9], the options available at each of its samples.
      states: Dataset of every decision state of each pair (the start and every open gap).
      states_available: bool[S', 9].
      smdp_cost: int32[P], the option-level optimal cost of each pair.
      maps: a batched FourRoomsMap, one per pair.
    """

    path: Dataset
    path_available: np.ndarray
    states: Dataset
    states_available: np.ndarray
    smdp_cost: np.ndarray
    maps: fr.FourRoomsMap


class Split(NamedTuple):
    sub: SubData
    meta: MetaData
    flat: Dataset


def _assemble(parts: list[dict]) -> Split:
    def cat(key):
        return jax.tree.map(lambda *x: np.concatenate(x), *[p[key] for p in parts])

    obstacles, start, goal = cat("obstacles"), cat("start"), cat("goal")
    n, pairs = start.shape[:2]

    def per_pair(tree):
        return jax.tree.map(lambda v: v.reshape(n * pairs, *v.shape[2:]), tree)

    meta, states, flat = per_pair(cat("meta")), per_pair(cat("states")), per_pair(cat("flat"))
    pair_map = np.repeat(np.arange(n), pairs)
    start, goal = start.reshape(-1, 2), goal.reshape(-1, 2)

    length = flat.pop("length")
    flat_ds = _dataset(obstacles, pair_map, start, goal, length, length, _flat_rows(length, flat))
    decisions = meta.pop("decisions")
    if (decisions < 1).any():
        raise AssertionError("a pair without an option path (start and goal are connected)")
    smdp_cost = meta.pop("smdp_cost")
    rows = _flat_rows(decisions, meta)
    path_avail = rows.pop("available")
    path_ds = _dataset(obstacles, pair_map, start, goal, length, decisions, rows)
    valid = states.pop("valid")
    rows = _flat_rows(None, states, valid)
    states_avail = rows.pop("available")
    states_ds = _dataset(obstacles, pair_map, start, goal, length, valid.sum(1), rows)
    maps = jax.vmap(hw.maps_from_obstacles)(
        jnp.asarray(obstacles[pair_map]), jnp.asarray(start), jnp.asarray(goal)
    )
    maps = jax.tree.map(np.asarray, maps)
    meta_data = MetaData(path_ds, path_avail, states_ds, states_avail, smdp_cost, maps)

    sub = cat("sub")
    per_option = []
    for o in range(fo.NUM_FOUR_ROOMS_OPTIONS):
        s = {k: v[:, o] for k, v in sub.items()}  # [N, starts, ...]
        origin = s["origin"][:, None, :]  # [N, 1, 2]: to window coordinates
        s["position"] = s["position"] - origin[:, :, None, :]
        keep = s["valid"].reshape(-1)
        rows = {
            k: s[k].reshape(-1, *s[k].shape[2:])[keep]
            for k in ("position", "label", "optimal", "distance")
        }
        length_o = s["length"].reshape(-1)[keep]
        rows = _flat_rows(length_o, rows)
        pair_map_o = np.repeat(np.arange(n), s["valid"].shape[1])[keep]
        start_o = (s["start"] - origin).reshape(-1, 2)[keep]
        end_o = (s["end"] - origin).reshape(-1, 2)[keep]
        per_option.append(
            _dataset(s["windows"], pair_map_o, start_o, end_o, length_o, length_o, rows)
        )
    move = lambda k: np.moveaxis(sub[k], 1, 0)  # noqa: E731 ([N, 9, ...] -> [9, N, ...])
    sub_data = SubData(
        move("windows"),
        move("targets"),
        move("origin"),
        move("cell_labels"),
        move("cell_optimal"),
        move("cell_available"),
        tuple(per_option),
    )
    return Split(sub_data, meta_data, flat_ds)


def _generate(key, config: DataConfig, num_maps: int, exclude: set | None, chunk: int, name: str):
    parts, seen, kept, candidates = [], set(), 0, 0
    t0 = time.perf_counter()
    while kept < num_maps:
        if candidates > 100 * num_maps + 1000:
            raise ValueError(f"config: too few distinct layouts for {num_maps} {name} maps")
        idx = jnp.arange(candidates, candidates + chunk, dtype=jnp.uint32)
        out = jax.tree.map(
            np.asarray,
            _solve_chunk(key, idx, config.rooms, config.pairs_per_map, config.sub_starts),
        )
        sel = []
        for j in range(chunk):
            if kept + len(sel) == num_maps:
                break
            candidates += 1
            k = datasets.layout_key(out["obstacles"][j])
            if exclude is not None and k in exclude:
                continue
            seen.add(k)
            sel.append(j)
        keep = np.asarray(sel, int)
        parts.append(jax.tree.map(lambda x: x[keep], out))  # noqa: B023 (used at once)
        kept += len(sel)
        log.info("%s: %s", name, progress_status(kept, num_maps, time.perf_counter() - t0, "maps"))
    return _assemble(parts), seen


def training_layouts(config: DataConfig, chunk: int = 256) -> set[bytes]:
    """The :func:`layouts` of :func:`build`'s training split for ``config``, without solving its
    pairs (cheap): that split keeps candidates ``0 .. num_maps - 1`` (it drops none), and a map's
    walls depend only on its index and the seed.

    Args:
      config: the :class:`DataConfig` of the training split.
      chunk: int, the maps per jitted call.

    Returns:
      set of bytes, the :func:`vin_jax.data.datasets.layout_key` of every training layout.
    """
    key = jax.random.fold_in(jax.random.key(config.seed), SPLIT_TRAIN)
    out: set[bytes] = set()
    for lo in range(0, config.num_maps, chunk):
        idx = jnp.arange(lo, min(lo + chunk, config.num_maps), dtype=jnp.uint32)
        out |= {datasets.layout_key(o) for o in np.asarray(_layout_chunk(key, idx, config.rooms))}
    return out


def heldout_split(
    config: DataConfig, num_maps: int, seed: int, exclude: set[bytes], chunk: int = 64
) -> Split:
    """Fresh held-out pairs for a trained hierarchy: ``num_maps`` layouts with their pairs from
    ``fold_in(key(seed), 1)`` (the test stream of :func:`build` under ``test_seed=seed``).

    Args:
      config: the :class:`DataConfig` (its generator, ``pairs_per_map`` and ``sub_starts``).
      num_maps: int >= 1, the layouts to draw.
      seed: int, the seed of the test stream.
      exclude: set of :func:`vin_jax.data.datasets.layout_key` bytes no layout may equal (e.g.
        :func:`training_layouts`).
      chunk: int, the maps per jitted call (at most ``num_maps``).

    Returns:
      A ``Split`` (NamedTuple): ``sub`` (:class:`SubData`), ``meta`` (:class:`MetaData`) and
      ``flat`` (a :class:`~vin_jax.data.datasets.Dataset` of the primitive BFS expert).
    """
    key = jax.random.fold_in(jax.random.key(seed), SPLIT_TEST)
    split, _ = _generate(key, config, num_maps, set(exclude), min(chunk, num_maps), "held-out")
    return split


class HierarchyData(NamedTuple):
    train: Split
    test: Split
    validation: Split | None = None  # with ``val_maps`` (see :func:`build`)


def layouts(split: Split) -> set[bytes]:
    """The wall layouts of ``split``.

    Args:
      split: a ``Split`` of :func:`build`, :func:`build_validation` or :func:`heldout_split`.

    Returns:
      set of bytes, the :func:`vin_jax.data.datasets.layout_key` of every layout.
    """
    return {datasets.layout_key(o) for o in np.asarray(split.meta.path.obstacles)}


def build_validation(
    config: DataConfig, num_maps: int, exclude: set[bytes], chunk: int = 64
) -> Split:
    """The validation split, drawn by the same code as the others from ``fold_in(key(config.seed),
    2)`` (a stream of its own), with its pairs and sub-controller starts. It serves the learning
    curves and every choice of settings, so the test split is read once per final model. The
    chunk is the training split's (``min(chunk, config.num_maps)``): one compiled generator for
    both.

    Args:
      config: the :class:`DataConfig`.
      num_maps: int >= 1, the layouts of the split.
      exclude: set of :func:`vin_jax.data.datasets.layout_key` bytes no layout may equal (the
        training and test layouts' :func:`layouts`).
      chunk: int >= 1, the maps per jitted call (capped at ``config.num_maps``).

    Returns:
      A ``Split`` (NamedTuple): ``sub`` (:class:`SubData`), ``meta`` (:class:`MetaData`) and
      ``flat`` (a :class:`~vin_jax.data.datasets.Dataset`).
    """
    if not isinstance(config, DataConfig):
        raise ValueError(f"config: expected a DataConfig, got {type(config).__name__}")
    if not isinstance(num_maps, int) or isinstance(num_maps, bool) or num_maps < 1:
        raise ValueError(f"num_maps: expected an int >= 1, got {num_maps!r}")
    if not isinstance(chunk, int) or chunk < 1:
        raise ValueError(f"chunk: expected an int >= 1, got {chunk!r}")
    key = jax.random.fold_in(jax.random.key(config.seed), SPLIT_VALIDATION)
    chunk_val = min(chunk, config.num_maps)
    val, _ = _generate(key, config, num_maps, set(exclude), chunk_val, "validation")
    return val


def build(
    config: DataConfig,
    chunk: int = 64,
    test_seed: int | None = None,
    val_maps: int | None = None,
) -> HierarchyData:
    """Train and test splits (NumPy); no test layout equals a training layout. Progress is
    logged per chunk (``logging.INFO`` on this module's logger).

    Args:
      config: the :class:`DataConfig`.
      chunk: int >= 1, the maps per jitted call (capped at each split's size).
      test_seed: int >= 0, draw the test split from ``fold_in(key(test_seed), 1)`` instead of
        the config's seed (fresh held-out layouts and pairs for a model already trained on the
        config's training split; still none equal to a training layout); None: the config's
        seed.
      val_maps: int >= 1, also a validation split of that many layouts (:func:`build_validation`:
        none equal to a training or test layout); None: none.

    Returns:
      A ``HierarchyData`` (NamedTuple): ``train``, ``test`` and ``validation`` (None without
      ``val_maps``), each a ``Split`` of ``sub`` (:class:`SubData`), ``meta``
      (:class:`MetaData`) and ``flat`` (a :class:`~vin_jax.data.datasets.Dataset`).
    """
    if not isinstance(config, DataConfig):
        raise ValueError(f"config: expected a DataConfig, got {type(config).__name__}")
    if not isinstance(chunk, int) or chunk < 1:
        raise ValueError(f"chunk: expected an int >= 1, got {chunk!r}")
    if test_seed is not None and (not isinstance(test_seed, int) or test_seed < 0):
        raise ValueError(f"test_seed: expected an int >= 0 or None, got {test_seed!r}")
    if val_maps is not None and (
        not isinstance(val_maps, int) or isinstance(val_maps, bool) or val_maps < 1
    ):
        raise ValueError(f"val_maps: expected an int >= 1 or None, got {val_maps!r}")
    root = jax.random.key(config.seed)
    chunk_train = min(chunk, config.num_maps)
    train, seen = _generate(
        jax.random.fold_in(root, SPLIT_TRAIN), config, config.num_maps, None, chunk_train, "train"
    )
    chunk_test = min(chunk, config.test_maps)
    test_root = root if test_seed is None else jax.random.key(test_seed)
    test, test_seen = _generate(
        jax.random.fold_in(test_root, SPLIT_TEST),
        config,
        config.test_maps,
        seen,
        chunk_test,
        "test",
    )
    val = None
    if val_maps is not None:
        val = build_validation(config, val_maps, seen | test_seen, chunk)
    return HierarchyData(train, test, val)
