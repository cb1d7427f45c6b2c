"""Data for the four-rooms hierarchy (paper sections 2.5.2, 2.7-2.8): windows and three datasets.

Sub-controller windows. Option o plans inside its room (``four_rooms_options``: its region is the
room's cells plus the gaps of the room's two segments). Its VIN sees a ``w x w`` window, ``w = m + 3``
(``m = size // 2``; 19 for size 33): the room's bounding box with its walls and one more ring. Input
channels (goal first, as in ``gridworld.observation`` without the agent):

    goal channel      the option's target cells (its segment's gaps; goal option: the goal)
    obstacle channel  every window cell outside the option's region (walls, the other rooms, the
                      grid's outside): the sub-controller can only plan inside its room

A translation-equivariant conv cannot tell one wall segment from another from the obstacles
alone, so the targets are marked; the sub-controller still has to find the nearest one. The window
of room r has the same origin for every map (``window_origins``); the goal option's window is the
goal's room. Cropping makes the sub-controllers ~3x cheaper than full-grid inputs and changes
nothing they can see: every other cell would be marked an obstacle anyway.

Three datasets (each a :class:`vin_jax.datasets.Dataset`), built from the same maps:

- sub-controllers, one Dataset per option, in window coordinates: ``obstacles`` bool[N, w, w] is
  the obstacle channel of map n; a pair is a start drawn uniformly from the option's available
  cells (``sub_starts`` per map) and the target its BFS path ends on (``goal``); samples are the
  states along the option's multi-source BFS path (``option_model`` labels / optimal / distance).
  The goal channels are :attr:`SubData.targets`.
- metacontroller: full-grid pairs (``pairs_per_map`` per map); samples are the decision states of
  the SMDP expert's option path, ``label`` its option, ``optimal`` bool[S, 9] every option whose Q
  equals the option-level optimum there, ``distance`` the option-level cost-to-go.
- flat: the same pairs with the primitive BFS expert (``length`` = BFS length), for a flat VIN.

Map ``i`` of a split uses ``fold_in(key, i)``; the test split skips layouts that are in the
training split (paper: "without overlap").
"""

from __future__ import annotations

import dataclasses
import functools
import sys
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax import bfs, datasets
from vin_jax import four_rooms as fr
from vin_jax import four_rooms_options as fo
from vin_jax.datasets import Dataset

NUM_OPTIONS = fo.NUM_OPTIONS


@dataclasses.dataclass(frozen=True)
class DataConfig:
    """What to generate.

    Attributes:
      rooms: the four-rooms generator (paper: 33 x 33, 0-5 gaps per wall segment).
      num_maps: wall layouts in the training split (paper: 5000).
      test_maps: layouts in the test split (never equal to a training layout).
      pairs_per_map: (start, goal) pairs per layout for the metacontroller and the flat VIN (paper: 10).
      sub_starts: starts per (layout, option) for the sub-controllers.
      seed: train uses ``fold_in(key(seed), 0)``, test ``fold_in(key(seed), 1)``.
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
# Windows.


def window_size(size: int) -> int:
    """w = size // 2 + 3: a room's bounding box (walls included) plus one ring."""
    return size // 2 + 3


def window_origins(size: int) -> np.ndarray:
    """int32[5, 2]: full-grid (row, col) of window cell (0, 0) for room r at row r (row 0 unused)."""
    m = size // 2
    return np.array([[-1, -1], [-1, -1], [-1, m - 1], [m - 1, m - 1], [m - 1, -1]], np.int32)


def option_rooms(fmap: fr.FourRoomsMap) -> jax.Array:
    """int32[9]: the room each option plans in (the goal option: the goal's room)."""
    goal_room = jnp.maximum(fmap.room[fmap.goal[0], fmap.goal[1]], 1)
    return jnp.append(jnp.asarray(fo.OPTION_ROOM[:-1]), goal_room).astype(jnp.int32)


def crop(image: jax.Array, origin: jax.Array, w: int, fill) -> jax.Array:
    """``image[origin + (i, j)]`` for i, j < w (image [H, W, ...]); ``fill`` one cell off the grid."""
    pad = [(1, 1), (1, 1)] + [(0, 0)] * (image.ndim - 2)
    padded = jnp.pad(image, pad, constant_values=fill)
    start = (origin[0] + 1, origin[1] + 1) + (0,) * (image.ndim - 2)
    return jax.lax.dynamic_slice(padded, start, (w, w) + image.shape[2:])


def paste(window: jax.Array, origin: jax.Array, size: int, fill) -> jax.Array:
    """The inverse of :func:`crop`: a [size, size, ...] image holding ``window`` at ``origin``."""
    canvas = jnp.full((size + 2, size + 2) + window.shape[2:], fill, window.dtype)
    start = (origin[0] + 1, origin[1] + 1) + (0,) * (window.ndim - 2)
    return jax.lax.dynamic_update_slice(canvas, window, start)[1:-1, 1:-1]


class OptionWindows(NamedTuple):
    """The 9 sub-controllers' inputs on one map (w = window size).

    Attributes:
      obstacles: bool[9, w, w], True outside the option's region.
      targets: bool[9, w, w], the option's target cells.
      origin: int32[9, 2], full-grid (row, col) of each window's cell (0, 0).
    """

    obstacles: jax.Array
    targets: jax.Array
    origin: jax.Array


def option_windows(fmap: fr.FourRoomsMap, model: fo.OptionModel | None = None) -> OptionWindows:
    """The sub-controllers' windows on ``fmap`` (``model``: a precomputed ``option_model``)."""
    fr.check_map(fmap)
    size = fmap.size
    regions = fo.option_regions(fmap) if model is None else model.regions
    targets = fo.option_targets(fmap) if model is None else model.targets
    origin = jnp.asarray(window_origins(size))[option_rooms(fmap)]
    w = window_size(size)
    win = jax.vmap(lambda img, o, f: crop(img, o, w, f), in_axes=(0, 0, None))
    return OptionWindows(win(~regions, origin, True), win(targets, origin, False), origin)


def sub_observation(obstacles: jax.Array, targets: jax.Array) -> jax.Array:
    """float32[..., w, w, 2]: (goal channel = targets, obstacle channel) from bool[..., w, w]."""
    return jnp.stack([targets, obstacles], axis=-1).astype(jnp.float32)


def maps_from_obstacles(obstacles: jax.Array, start: jax.Array, goal: jax.Array) -> fr.FourRoomsMap:
    """The FourRoomsMap of a four-rooms obstacle image (bool[H, W]; gaps are its free wall cells)."""
    cells = fr.segment_cells(obstacles.shape[-1])
    gaps = ~obstacles[cells[..., 0], cells[..., 1]]
    return fr.make_map(gaps, start, goal)


# ---------------------------------------------------------------------------------------------
# Generation (jitted, vmapped over a chunk of maps).


def _uniform_cell(key: jax.Array, mask: jax.Array) -> jax.Array:
    w = mask.shape[-1]
    flat = jnp.argmax(jnp.where(mask, jax.random.uniform(key, mask.shape), -1.0).reshape(-1))
    return jnp.stack([flat // w, flat % w]).astype(jnp.int32)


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


@functools.partial(jax.jit, static_argnames=("config", "pairs", "sub_starts"))
def _solve_chunk(key, indices, config: fr.FourRoomsConfig, pairs: int, sub_starts: int):
    cc = config.corner_cutting
    size = config.size
    max_flat = 4 * size  # longer than any four-rooms BFS path (checked on the host)
    max_sub = size  # longer than any in-room path (checked on the host)

    def one_map(i):
        k_gaps, k_pairs, k_sub = jax.random.split(jax.random.fold_in(key, i), 3)
        obstacles, room, gap_segment, num_gaps = fr.wall_layout(fr.sample_gaps(k_gaps, config))

        def one_pair(k):
            start, goal = fr.sample_pair(k, obstacles, room, cc)
            fmap = fr.FourRoomsMap(obstacles, start, goal, room, gap_segment, num_gaps)
            model = fo.option_model(fmap, cc)
            values = fo.smdp_values(fmap, cc, model)
            path = _expert_path(values, model, start, 4 * config.segment_length + 1)
            cells = path.cells[:-1]
            r, c = cells[:, 0], cells[:, 1]
            q, v = values.q[:, r, c].T, values.value[r, c]
            available = model.available[:, r, c].T
            meta = dict(
                position=cells,
                label=path.options,
                optimal=(q == v[:, None]) & (q < fo.UNREACHABLE) & available,
                available=available,
                distance=v,
                smdp_cost=path.cost,
                decisions=path.length,
            )
            dist = bfs.distance_map(obstacles, goal, cc)
            optimal = bfs.optimal_actions(obstacles, dist, cc)
            fpath = bfs.shortest_path(bfs.expert_labels(optimal), dist, start, max_flat)
            fpos = fpath.positions[:-1]
            flat = dict(position=fpos, label=fpath.actions, length=dist[start[0], start[1]])
            flat["optimal"], flat["distance"] = _along(fpos, optimal, dist)
            return dict(start=start, goal=goal, meta=meta, flat=flat), (fmap, model)

        out, (fmaps, models) = jax.vmap(one_pair)(jax.random.split(k_pairs, pairs))
        fmap0, model0 = jax.tree.map(lambda x: x[0], (fmaps, models))
        windows = option_windows(fmap0, model0)

        def one_option(k, o):
            def one_start(ks):
                start = _uniform_cell(ks, model0.available[o])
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

            return jax.vmap(one_start)(jax.random.split(k, sub_starts))

        sub = jax.vmap(one_option)(jax.random.split(k_sub, NUM_OPTIONS), jnp.arange(NUM_OPTIONS))
        sub = dict(sub, windows=windows.obstacles, targets=windows.targets, origin=windows.origin)
        return dict(obstacles=obstacles, sub=sub, **out)

    return jax.vmap(one_map)(indices)


# ---------------------------------------------------------------------------------------------
# Host-side assembly.


def _flat_rows(lengths: np.ndarray, rows: dict[str, np.ndarray], max_len: int) -> dict:
    """Keep the first ``lengths[p]`` entries of each pair's padded [P, max_len, ...] rows."""
    if len(lengths) and int(lengths.max()) > max_len:
        raise AssertionError(f"a path of {int(lengths.max())} steps exceeds the bound {max_len}")
    mask = np.arange(max_len)[None, :] < lengths[:, None]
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
      datasets: 9 Datasets (``obstacles`` = ``obstacles[o]``; ``goal`` = the target the path
        reaches; ``length`` = its BFS distance; no pair where the option is unavailable).
    """

    obstacles: np.ndarray
    targets: np.ndarray
    origin: np.ndarray
    datasets: tuple[Dataset, ...]


class MetaData(NamedTuple):
    """The metacontroller's data: ``dataset`` (optimal bool[S, 9]; ``length``: the BFS length),
    ``available`` bool[S, 9] (options available at each sample), ``smdp_cost`` int32[P] (the
    option-level optimal cost of each pair) and ``maps`` (a batched FourRoomsMap, one per pair)."""

    dataset: Dataset
    available: np.ndarray
    smdp_cost: np.ndarray
    maps: fr.FourRoomsMap


class Split(NamedTuple):
    sub: SubData
    meta: MetaData
    flat: Dataset


def _assemble(parts: list[dict], size: int) -> Split:
    cat = {}
    for key in ("obstacles", "start", "goal"):
        cat[key] = np.concatenate([p[key] for p in parts])
    meta = {k: np.concatenate([p["meta"][k] for p in parts]) for k in parts[0]["meta"]}
    flat = {k: np.concatenate([p["flat"][k] for p in parts]) for k in parts[0]["flat"]}
    sub = {k: np.concatenate([p["sub"][k] for p in parts]) for k in parts[0]["sub"]}
    n, pairs = cat["start"].shape[:2]
    pair_map = np.repeat(np.arange(n), pairs)
    start, goal = cat["start"].reshape(-1, 2), cat["goal"].reshape(-1, 2)
    flat = {k: v.reshape(n * pairs, *v.shape[2:]) for k, v in flat.items()}
    meta = {k: v.reshape(n * pairs, *v.shape[2:]) for k, v in meta.items()}

    f_len = flat.pop("length")
    flat_ds = _dataset(
        cat["obstacles"], pair_map, start, goal, f_len, f_len,
        _flat_rows(f_len, flat, flat["position"].shape[1]),
    )  # fmt: skip
    decisions = meta.pop("decisions")
    if (decisions < 1).any():
        raise AssertionError("a pair without an option path (start and goal are connected)")
    smdp_cost = meta.pop("smdp_cost")
    rows = _flat_rows(decisions, meta, meta["position"].shape[1])
    available = rows.pop("available")
    meta_ds = _dataset(cat["obstacles"], pair_map, start, goal, f_len, decisions, rows)
    maps = jax.vmap(maps_from_obstacles)(
        jnp.asarray(cat["obstacles"][pair_map]), jnp.asarray(start), jnp.asarray(goal)
    )
    meta_data = MetaData(meta_ds, available, smdp_cost, jax.tree.map(np.asarray, maps))

    per_option = []
    for o in range(NUM_OPTIONS):
        s = {k: v[:, o] for k, v in sub.items()}  # [N, starts, ...]
        origin = s["origin"][:, None, :]  # [N, 1, 2]: to window coordinates
        s["position"] = s["position"] - origin[:, :, None, :]
        keep = s["valid"].reshape(-1)
        rows = {
            k: s[k].reshape(-1, *s[k].shape[2:])[keep]
            for k in ("position", "label", "optimal", "distance")
        }
        length = s["length"].reshape(-1)[keep]
        rows = _flat_rows(length, rows, rows["position"].shape[1])
        pair_map_o = np.repeat(np.arange(n), s["valid"].shape[1])[keep]
        start_o = (s["start"] - origin).reshape(-1, 2)[keep]
        end_o = (s["end"] - origin).reshape(-1, 2)[keep]
        per_option.append(_dataset(s["windows"], pair_map_o, start_o, end_o, length, length, rows))
    sub_data = SubData(
        np.moveaxis(sub["windows"], 1, 0),
        np.moveaxis(sub["targets"], 1, 0),
        np.moveaxis(sub["origin"], 1, 0),
        tuple(per_option),
    )
    return Split(sub_data, meta_data, flat_ds)


def _generate(key, config: DataConfig, num_maps: int, exclude: set | None, chunk: int, name: str):
    parts, seen, kept, candidates = [], set(), 0, 0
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
        sys.stderr.write(f"\r{name}: {kept}/{num_maps} maps")
    sys.stderr.write("\n")
    return _assemble(parts, config.rooms.size), seen


class HierarchyData(NamedTuple):
    train: Split
    test: Split


def build(config: DataConfig, chunk: int = 64) -> HierarchyData:
    """Train and test splits (NumPy); no test layout equals a training layout."""
    if not isinstance(config, DataConfig):
        raise ValueError(f"config: expected a DataConfig, got {type(config).__name__}")
    if not isinstance(chunk, int) or chunk < 1:
        raise ValueError(f"chunk: expected an int >= 1, got {chunk!r}")
    root = jax.random.key(config.seed)
    chunk_train = min(chunk, config.num_maps)
    train, seen = _generate(
        jax.random.fold_in(root, 0), config, config.num_maps, None, chunk_train, "train"
    )
    chunk_test = min(chunk, config.test_maps)
    test, _ = _generate(
        jax.random.fold_in(root, 1), config, config.test_maps, seen, chunk_test, "test"
    )
    return HierarchyData(train, test)
