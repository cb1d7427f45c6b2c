"""Saving, loading and caching datasets (the ``.npz`` layout of :mod:`vin_jax.data.datasets`).

A file holds the ten arrays of the layout plus ``format_version`` (int64[]) and ``meta`` (a JSON
string: the generating :class:`~vin_jax.data.datasets.DatasetConfig` under ``"config"``, the split name
and the number of dropped duplicate layouts). :func:`load_dataset` checks every key, dtype and
shape, the consistency of the index arrays, and the config, then verifies the content (see
:func:`verify_dataset`: every path follows its labels to its goal with legal moves, and the stored
distances, optimal moves and expert labels are the BFS's on the stored maps), and raises a
ValueError that names the file, the row and what is wrong: a tampered file is refused whatever
digest accompanies it. The check costs one bit-parallel BFS per distinct (map, goal), a few
percent of building the data. Bump ``FORMAT_VERSION`` whenever the layout or the generated data change:
old cache entries then stop matching.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import zipfile

import numpy as np

from vin_jax.core.moves import MOVE_NAMES, MOVES
from vin_jax.data.building import build_train_test, build_validation, held_out_config
from vin_jax.data.datasets import FIELDS, Dataset, DatasetConfig, layout_key
from vin_jax.domains import bfs
from vin_jax.domains import shortest_path as sp
from vin_jax.integrity import atomic_open, remove_stale_temporaries, write_json_atomic

log = logging.getLogger(__name__)

FORMAT_VERSION: int = 1

CACHE_ENV = "VIN_JAX_CACHE_DIR"  # the dataset cache's folder, when set
DEFAULT_CACHE_DIR = ".cache/datasets"  # under the working directory otherwise
_STALE_TMP_SECONDS = 600.0  # a temporary file this old was left by a killed write

# field -> (dtype, shape with "N", "P", "S", "H", "W" or ints).
_SPEC: dict[str, tuple[type, tuple]] = {
    "obstacles": (np.bool_, ("N", "H", "W")),
    "pair_map": (np.int32, ("P",)),
    "start": (np.int32, ("P", 2)),
    "goal": (np.int32, ("P", 2)),
    "length": (np.int32, ("P",)),
    "sample_pair": (np.int32, ("S",)),
    "position": (np.int32, ("S", 2)),
    "label": (np.int32, ("S",)),
    "optimal": (np.bool_, ("S", 8)),
    "distance": (np.int32, ("S",)),
}


LABEL_KINDS = ("expert", "demonstration")  # meta "labels": see verify_dataset


def save_dataset(
    path: str | os.PathLike,
    ds: Dataset,
    config: DatasetConfig | None = None,
    split: str = "",
    dropped: int = 0,
    *,
    corner_cutting: bool | None = None,
    labels: str = "expert",
    move_cost: str | None = None,
) -> None:
    """Write ``ds`` to ``path`` (``.npz``, uncompressed), atomically, after :func:`verify_dataset`.

    Written to a temp file, then renamed. ``corner_cutting``, ``labels`` and ``move_cost`` are
    stored in the meta and checked again at every load.

    Args:
      path: the file to write (its folder is made if absent).
      ds: the :class:`~vin_jax.data.datasets.Dataset` to save.
      config: the generating :class:`~vin_jax.data.datasets.DatasetConfig` (stored as JSON;
        ``load_dataset`` can check it); None: not recorded.
      split: the split's name stored in the meta (``"train"``, ``"test"``, ...).
      dropped: the number of duplicate candidate layouts dropped, stored in the meta.
      corner_cutting: the move rule of the data; None: ``config.grid.corner_cutting``, or True
        without a config.
      labels: ``"expert"`` (the BFS expert's lowest-index optimal move) or ``"demonstration"``
        (another expert's legal moves, e.g. the original VIN data's).
      move_cost: the costs its expert was exact for; None: ``config.move_cost``, or ``"unit"``
        (``"octile"`` data comes from :func:`vin_jax.data.families.with_rule` or a config's
        ``move_cost``).
    """
    if not isinstance(ds, Dataset):
        raise ValueError(f"ds: expected a Dataset, got {type(ds).__name__}")
    if config is not None and not isinstance(config, DatasetConfig):
        raise ValueError(f"config: expected a DatasetConfig or None, got {type(config).__name__}")
    if labels not in LABEL_KINDS:
        raise ValueError(f"labels: expected one of {LABEL_KINDS}, got {labels!r}")
    if corner_cutting is not None and not isinstance(corner_cutting, bool):
        raise ValueError(f"corner_cutting: expected a bool or None, got {corner_cutting!r}")
    if config is not None and corner_cutting not in (None, config.grid.corner_cutting):
        raise ValueError(
            f"corner_cutting: {corner_cutting}, but config.grid.corner_cutting is "
            f"{config.grid.corner_cutting}"
        )
    if corner_cutting is None:
        corner_cutting = True if config is None else config.grid.corner_cutting
    if move_cost is not None:
        sp.check_move_cost(move_cost)
    if config is not None and move_cost not in (None, config.move_cost):
        raise ValueError(f"move_cost: {move_cost!r}, but config.move_cost is {config.move_cost!r}")
    if move_cost is None:
        move_cost = "unit" if config is None else config.move_cost
    arrays = {f: np.asarray(getattr(ds, f)) for f in FIELDS}
    _check_arrays(arrays, "ds")
    verify_dataset(arrays, corner_cutting, labels, "ds", move_cost=move_cost)
    meta = {
        "move_cost": move_cost,
        "config": None if config is None else config.to_dict(),
        "split": split,
        "dropped": int(dropped),
        "corner_cutting": corner_cutting,
        "labels": labels,
    }
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    with atomic_open(path, "wb") as f:
        np.savez(
            f,
            format_version=np.int64(FORMAT_VERSION),
            meta=np.array(json.dumps(meta, sort_keys=True)),
            **arrays,
        )


def read_meta(path: str | os.PathLike) -> dict:
    """The ``meta`` JSON of a dataset file (after the same checks as :func:`load_dataset`).

    Args:
      path: a file written by :func:`save_dataset`.

    Returns:
      dict: ``config`` (a DatasetConfig dict or None), ``split``, ``dropped``, ``corner_cutting``,
      ``labels`` and (in newer files) ``move_cost``.
    """
    return _read(path, None)[1]


def load_dataset(path: str | os.PathLike, expected_config: DatasetConfig | None = None) -> Dataset:
    """Read a dataset written by :func:`save_dataset` (NumPy arrays).

    Raises ValueError if the file is missing, unreadable or truncated, has another format
    version, lacks or adds keys, has a wrong dtype or shape, inconsistent index arrays, content
    that fails :func:`verify_dataset`, or (with ``expected_config``) was generated by another
    config.

    Args:
      path: the ``.npz`` file.
      expected_config: the :class:`~vin_jax.data.datasets.DatasetConfig` the file must have been
        generated by (and whose sizes it must have); None: not checked.

    Returns:
      The :class:`~vin_jax.data.datasets.Dataset` of NumPy arrays.
    """
    return _read(path, expected_config)[0]


def _read(path, expected_config) -> tuple[Dataset, dict]:
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ValueError(f"{path}: no such dataset file")
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, EOFError, ValueError, zipfile.BadZipFile, KeyError) as e:
        raise ValueError(
            f"{path}: not a readable .npz dataset (truncated or corrupt?): {type(e).__name__}: {e}"
        ) from None
    expected = {*FIELDS, "format_version", "meta"}
    missing, extra = sorted(expected - data.keys()), sorted(data.keys() - expected)
    if missing or extra:
        raise ValueError(f"{path}: wrong keys; missing {missing}, unexpected {extra}")
    version = data.pop("format_version")
    if version.shape != () or int(version) != FORMAT_VERSION:
        raise ValueError(
            f"{path}: format_version {version.tolist()} but this code reads {FORMAT_VERSION} "
            "(a stale file: rebuild it)"
        )
    try:
        meta = json.loads(str(data.pop("meta")))
        stored = None if meta["config"] is None else DatasetConfig.from_dict(meta["config"])
    except (ValueError, KeyError, TypeError) as e:
        raise ValueError(f"{path}: bad meta JSON: {e}") from None
    _check_arrays(data, path)
    corner_cutting, labels = _data_rules(meta, stored, path)
    move_cost = meta.get("move_cost", "unit" if stored is None else stored.move_cost)
    if move_cost not in sp.MOVE_COSTS or (stored is not None and move_cost != stored.move_cost):
        raise ValueError(f"{path}: bad meta: move_cost {move_cost!r} (or not its config's)")
    verify_dataset(data, corner_cutting, labels, path, move_cost=move_cost)
    if expected_config is not None:
        if stored != expected_config:
            raise ValueError(
                f"{path}: generated with config {stored} but expected {expected_config} "
                "(a stale file: rebuild it)"
            )
        n = data["obstacles"].shape
        want = (expected_config.num_maps, expected_config.grid.height, expected_config.grid.width)
        if n != want or len(data["pair_map"]) != want[0] * expected_config.pairs_per_map:
            raise ValueError(
                f"{path}: {n[0]} maps of {n[1:]} with {len(data['pair_map'])} pairs does not "
                f"match the config ({want[0]} maps of {want[1:]}, "
                f"{want[0] * expected_config.pairs_per_map} pairs)"
            )
    return Dataset(**data), meta


def _check_arrays(arrays: dict[str, np.ndarray], where: str) -> None:
    sizes: dict[str, int] = {}
    for name, (dtype, shape) in _SPEC.items():
        a = arrays[name]
        if a.dtype != dtype:
            raise ValueError(f"{where}: {name}: expected dtype {np.dtype(dtype)}, got {a.dtype}")
        if a.ndim != len(shape):
            raise ValueError(f"{where}: {name}: expected shape {shape}, got {a.shape}")
        for dim, size in zip(shape, a.shape, strict=True):
            if isinstance(dim, int) and size != dim:
                raise ValueError(f"{where}: {name}: expected shape {shape}, got {a.shape}")
            if isinstance(dim, str) and sizes.setdefault(dim, size) != size:
                raise ValueError(
                    f"{where}: {name}: dimension {dim} is {size} but other fields have "
                    f"{sizes[dim]} (shape {a.shape})"
                )
    n, p = sizes["N"], sizes["P"]
    pair_map, length = arrays["pair_map"], arrays["length"]
    if p and (pair_map.min() < 0 or pair_map.max() >= n or np.any(np.diff(pair_map) < 0)):
        raise ValueError(f"{where}: pair_map: expected sorted map indices in [0, {n})")
    if p and length.min() < 1:
        raise ValueError(f"{where}: length: expected path lengths >= 1")
    if int(length.sum()) != sizes["S"] or not np.array_equal(
        arrays["sample_pair"], np.repeat(np.arange(p, dtype=np.int32), length)
    ):
        raise ValueError(
            f"{where}: sample_pair: expected each pair's samples contiguous, as many as its length"
        )
    label = arrays["label"]
    if sizes["S"] and (label.min() < 0 or label.max() >= 8):
        raise ValueError(f"{where}: label: expected moves in [0, 8)")


def _data_rules(meta: dict, stored: DatasetConfig | None, path: str) -> tuple[bool, str]:
    """``(corner_cutting, labels)`` of a file's meta (files written before they were recorded:
    the config's rule, or True, and expert labels)."""
    default_cc = True if stored is None else stored.grid.corner_cutting
    cc, labels = meta.get("corner_cutting", default_cc), meta.get("labels", "expert")
    if not isinstance(cc, bool) or labels not in LABEL_KINDS:
        raise ValueError(
            f"{path}: bad meta: corner_cutting {cc!r} (expected a bool), labels {labels!r} "
            f"(expected one of {LABEL_KINDS})"
        )
    if stored is not None and cc != stored.grid.corner_cutting:
        raise ValueError(f"{path}: meta corner_cutting {cc} differs from its config's")
    return cc, labels


_VERIFY_PAIRS = 4096  # (map, goal) BFS maps held at once by verify_dataset


def verify_dataset(
    ds: Dataset | dict[str, np.ndarray],
    corner_cutting: bool = True,
    labels: str = "expert",
    where: str = "ds",
    *,
    move_cost: str = "unit",
) -> None:
    """Check a dataset's content against its maps; ValueError naming ``where``, the field and row.

    Every path starts at its pair's start and follows its labels, with legal moves (under
    ``corner_cutting``), through its samples' positions to the goal; every sample's ``distance``
    and ``optimal`` moves are the BFS's (one bit-parallel BFS per distinct (map, goal), in
    chunks); with ``labels="expert"`` every label is the lowest-index optimal move, and so each
    ``length`` is the BFS distance. ``"demonstration"`` labels (another expert's) need only be
    legal. Vectorised: a few percent of the time building the data takes.

    Args:
      ds: a :class:`~vin_jax.data.datasets.Dataset`, or a dict of its ten NumPy arrays.
      corner_cutting: the moves' corner rule the data follows.
      labels: ``"expert"`` or ``"demonstration"``, as above.
      where: names the dataset (a path) in the error message.
      move_cost: the costs the expert was exact for (``"octile"``: ``distance`` and ``length``
        count the moves of an octile-optimal path, ``optimal`` its optimal moves,
        :func:`vin_jax.domains.shortest_path.goal_maps`).
    """
    a = ds if isinstance(ds, dict) else {f: np.asarray(getattr(ds, f)) for f in FIELDS}
    if labels not in LABEL_KINDS:
        raise ValueError(f"labels: expected one of {LABEL_KINDS}, got {labels!r}")
    obstacles, pair_map = a["obstacles"], a["pair_map"].astype(np.int64)
    start, goal, length = a["start"], a["goal"], a["length"]
    position, label, sample_pair = a["position"], a["label"].astype(np.int64), a["sample_pair"]
    if not len(pair_map):
        return
    _, h, w = obstacles.shape
    for name, cells in (("start", start), ("goal", goal), ("position", position)):
        off = (cells[:, 0] < 0) | (cells[:, 0] >= h) | (cells[:, 1] < 0) | (cells[:, 1] >= w)
        if off.any():
            i = int(np.argmax(off))
            raise ValueError(
                f"{where}: {name}[{i}] = {tuple(cells[i].tolist())} is off the {h}x{w} grid"
            )
    sample_map = pair_map[sample_pair]
    ends = np.cumsum(length)
    first, last = ends - length, ends - 1
    bad = (position[first] != start).any(1)
    if bad.any():
        p = int(np.argmax(bad))
        raise ValueError(
            f"{where}: start[{p}] = {tuple(start[p].tolist())} is not its path's first position "
            f"{tuple(position[first[p]].tolist())}"
        )
    want = np.empty_like(position)
    want[:-1] = position[1:]
    want[last] = goal
    nxt = position + MOVES[label]
    bad = (nxt != want).any(1)
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(
            f"{where}: label[{i}] = {label[i]} ({MOVE_NAMES[label[i]]}) moves from "
            f"{tuple(position[i].tolist())} to {tuple(nxt[i].tolist())}, not to the next cell of its path "
            f"{tuple(want[i].tolist())} (pair {sample_pair[i]})"
        )
    blocked = obstacles[sample_map, want[:, 0], want[:, 1]]
    dr, dc = MOVES[label, 0], MOVES[label, 1]
    if not corner_cutting:
        diagonal = (dr != 0) & (dc != 0)
        side_r = obstacles[sample_map, position[:, 0] + dr, position[:, 1]]
        side_c = obstacles[sample_map, position[:, 0], position[:, 1] + dc]
        blocked |= diagonal & (side_r | side_c)
    blocked |= obstacles[sample_map, position[:, 0], position[:, 1]]
    if blocked.any():
        i = int(np.argmax(blocked))
        raise ValueError(
            f"{where}: label[{i}] = {label[i]} ({MOVE_NAMES[label[i]]}) from "
            f"{tuple(position[i].tolist())} is not a legal move on map {sample_map[i]} "
            f"(corner_cutting={corner_cutting})"
        )
    # One BFS per distinct (map, goal), in chunks; each sample reads its cell of its pair's.
    combos, pair_combo = np.unique(np.column_stack([pair_map, goal]), axis=0, return_inverse=True)
    pair_combo = pair_combo.reshape(-1)
    sample_combo = pair_combo[sample_pair]
    order = np.argsort(sample_combo, kind="stable")
    sorted_combo = sample_combo[order]
    true_dist = np.empty(len(label), np.int64)
    true_opt = np.empty(a["optimal"].shape, bool)
    for c0 in range(0, len(combos), _VERIFY_PAIRS):
        chunk = combos[c0 : c0 + _VERIFY_PAIRS]
        dist, opt = sp.goal_maps(obstacles[chunk[:, 0]], chunk[:, 1:], corner_cutting, move_cost)
        lo, hi = np.searchsorted(sorted_combo, [c0, c0 + len(chunk)])
        rows = order[lo:hi]
        local, pos = sample_combo[rows] - c0, position[rows]
        true_dist[rows] = dist[local, pos[:, 0], pos[:, 1]]
        true_opt[rows] = opt[local, pos[:, 0], pos[:, 1]]
    bad = a["distance"] != true_dist
    if bad.any():
        i = int(np.argmax(bad))
        shown = "unreachable" if true_dist[i] >= bfs.UNREACHABLE else str(true_dist[i])
        raise ValueError(
            f"{where}: distance[{i}] = {a['distance'][i]}, but the BFS distance from "
            f"{tuple(position[i].tolist())} to the goal {tuple(goal[sample_pair[i]].tolist())} on map "
            f"{sample_map[i]} is {shown}"
        )
    bad = (a["optimal"] != true_opt).any(1)
    if bad.any():
        i = int(np.argmax(bad))
        names = lambda m: [MOVE_NAMES[k] for k in np.flatnonzero(m)]  # noqa: E731
        raise ValueError(
            f"{where}: optimal[{i}] = {names(a['optimal'][i])}, but the BFS's optimal moves "
            f"at {tuple(position[i].tolist())} are {names(true_opt[i])}"
        )
    if labels == "expert":
        expert = np.argmax(true_opt, axis=1)
        bad = label != expert
        if bad.any():
            i = int(np.argmax(bad))
            raise ValueError(
                f"{where}: label[{i}] = {label[i]} ({MOVE_NAMES[label[i]]}), but the expert's "
                f"move at {tuple(position[i].tolist())} is {expert[i]} ({MOVE_NAMES[expert[i]]}), the "
                f"lowest-index optimal move"
            )
        bad = length != true_dist[first]
        if bad.any():
            p = int(np.argmax(bad))
            raise ValueError(
                f"{where}: length[{p}] = {length[p]}, but the BFS distance from start to goal "
                f"is {true_dist[first[p]]}"
            )


def cache_key(config: DatasetConfig, num_test_maps: int | None = None) -> str:
    """A short hash of everything that determines the cached data (config, test size, format).

    Args:
      config: the :class:`~vin_jax.data.datasets.DatasetConfig`.
      num_test_maps: the test split's maps; None: ``config.num_maps``.

    Returns:
      str, 16 hex digits of a SHA-256.
    """
    desc = {
        "format_version": FORMAT_VERSION,
        "config": config.to_dict(),
        "num_test_maps": held_out_config(config, num_test_maps).num_maps,
    }
    return hashlib.sha256(json.dumps(desc, sort_keys=True).encode()).hexdigest()[:16]


def default_cache_dir() -> str:
    """The dataset cache's folder: ``$VIN_JAX_CACHE_DIR`` if set, else ``.cache/datasets``.

    Returns:
      str, the folder (relative to the working directory by default).
    """
    return os.environ.get(CACHE_ENV) or DEFAULT_CACHE_DIR


def cache_paths(
    config: DatasetConfig, num_test_maps: int | None = None, cache_dir: str | None = None
) -> tuple[str, str]:
    """``(train_path, test_path)`` of the cache entry for ``config``.

    Args:
      config: the :class:`~vin_jax.data.datasets.DatasetConfig`.
      num_test_maps: the test split's maps; None: ``config.num_maps``.
      cache_dir: the cache's folder; None: :func:`default_cache_dir`.

    Returns:
      ``(train_path, test_path)``, two str paths ending in ``-train.npz`` and ``-test.npz``.
    """
    g = config.grid
    cache_dir = default_cache_dir() if cache_dir is None else os.fspath(cache_dir)
    stem = os.path.join(cache_dir, f"grid{g.height}x{g.width}-{cache_key(config, num_test_maps)}")
    return stem + "-train.npz", stem + "-test.npz"


def file_digest(path: str | os.PathLike) -> str:
    """SHA-256 of a file's bytes (hex).

    Args:
      path: the file to hash.

    Returns:
      str, 64 hex digits.
    """
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _manifest_path(train_path: str) -> str:
    return train_path[: -len("-train.npz")] + ".sha256.json"


def load_or_build(
    config: DatasetConfig,
    cache_dir: str | os.PathLike | None = None,
    num_test_maps: int | None = None,
    *,
    progress: bool = True,
    chunk_maps: int = 500,
) -> tuple[Dataset, Dataset]:
    """``(train, test)`` for ``config`` from the cache, built (and cached) if absent or unusable.

    The entry's two files are checked against the SHA-256 digests written when it was built (a file
    changed since, even a well-formed re-save, does not match); an unusable entry is logged as
    a warning and rebuilt. Temporary files of killed writes are removed.

    Args:
      config: the :class:`~vin_jax.data.datasets.DatasetConfig` to build.
      cache_dir: the cache's folder; None: :func:`default_cache_dir` (``$VIN_JAX_CACHE_DIR`` or
        ``.cache/datasets``).
      num_test_maps: the test split's maps; None: ``config.num_maps``.
      progress: log the build's progress (``logging.INFO``, see
        :func:`vin_jax.data.building.build_dataset`).
      chunk_maps: maps per jitted call when building (memory/speed only).

    Returns:
      ``(train, test)``, two :class:`~vin_jax.data.datasets.Dataset` s of NumPy arrays.
    """
    if not isinstance(config, DatasetConfig):
        raise ValueError(f"config: expected a DatasetConfig, got {type(config).__name__}")
    test_cfg = held_out_config(config, num_test_maps)
    train_path, test_path = cache_paths(config, num_test_maps, cache_dir)
    manifest = _manifest_path(train_path)
    for path in (train_path, test_path, manifest):
        remove_stale_temporaries(path, _STALE_TMP_SECONDS)
    try:
        (train, train_meta), (test, test_meta) = (
            _read(train_path, config),
            _read(test_path, test_cfg),
        )
        if (train_meta["split"], test_meta["split"]) != ("train", "test"):
            raise ValueError(f"{train_path}, {test_path}: split names are not train, test")
        _check_manifest(manifest, train_path, test_path)
        return train, test
    except ValueError as e:
        if os.path.exists(train_path) or os.path.exists(test_path):
            log.warning("dataset cache unusable, rebuilding: %s", e)
    splits = build_train_test(config, num_test_maps, chunk_maps=chunk_maps, progress=progress)
    save_dataset(train_path, splits.train, config, "train", splits.dropped_train)
    save_dataset(test_path, splits.test, test_cfg, "test", splits.dropped_test)
    digests = {"train": file_digest(train_path), "test": file_digest(test_path)}
    write_json_atomic(manifest, digests)
    return splits.train, splits.test


def load_or_build_validation(
    config: DatasetConfig,
    num_maps: int,
    cache_dir: str | os.PathLike | None = None,
    num_test_maps: int | None = None,
    *,
    progress: bool = True,
    chunk_maps: int = 500,
) -> Dataset:
    """The validation split of the cache entry that :func:`load_or_build` makes for ``config``.

    Built by :func:`vin_jax.data.building.build_validation`, with ``num_maps`` layouts distinct from
    the entry's training and test layouts; cached beside it and checked the same way.

    Args:
      config: the :class:`~vin_jax.data.datasets.DatasetConfig` of the entry.
      num_maps: int >= 1, the validation layouts.
      cache_dir: the cache's folder; None: :func:`default_cache_dir`.
      num_test_maps: the entry's test maps; None: ``config.num_maps``.
      progress: log the build's progress (``logging.INFO``).
      chunk_maps: maps per jitted call when building (memory/speed only).

    Returns:
      The validation :class:`~vin_jax.data.datasets.Dataset` of NumPy arrays.
    """
    val_cfg = held_out_config(config, num_maps)
    train_path, _ = cache_paths(config, num_test_maps, cache_dir)
    stem = train_path[: -len("-train.npz")]
    path, manifest = f"{stem}-val{num_maps}.npz", f"{stem}-val{num_maps}.sha256.json"
    for p in (path, manifest):
        remove_stale_temporaries(p, _STALE_TMP_SECONDS)
    try:
        val, meta = _read(path, val_cfg)
        if meta["split"] != "validation":
            raise ValueError(f"{path}: split name is not validation")
        _check_digests(manifest, {"validation": path})
        return val
    except ValueError as e:
        if os.path.exists(path):
            log.warning("dataset cache unusable, rebuilding: %s", e)
    train, test = load_or_build(
        config, cache_dir, num_test_maps, progress=progress, chunk_maps=chunk_maps
    )
    exclude = {layout_key(o) for o in (*train.obstacles, *test.obstacles)}
    val = build_validation(config, num_maps, exclude, chunk_maps=chunk_maps, progress=progress)
    save_dataset(path, val, val_cfg, "validation")
    write_json_atomic(manifest, {"validation": file_digest(path)})
    return val


def _check_manifest(manifest: str, train_path: str, test_path: str) -> None:
    _check_digests(manifest, {"train": train_path, "test": test_path})


def _check_digests(manifest: str, paths: dict[str, str]) -> None:
    try:
        with open(manifest) as f:
            digests = json.load(f)
        want = {split: digests[split] for split in paths}
    except FileNotFoundError:
        raise ValueError(f"{manifest}: no digest file for the cache entry") from None
    except (json.JSONDecodeError, KeyError, TypeError) as e:
        raise ValueError(f"{manifest}: damaged digest file ({e})") from None
    for split, path in paths.items():
        if file_digest(path) != want[split]:
            raise ValueError(f"{path}: content differs from the digest written when it was built")
