"""Readers for the original VIN grid-world data (Tamar et al. 2016, avivt/VIN ``data/*.mat``).

The files use other conventions than this library; the readers map them explicitly:

- training files (``gridworld_{n}.mat``): maps row-major (C order), states ``(row, col)`` 0-based,
  labels already in our move order N, S, E, W, NE, NW, SE, SW;
- test files (``gridworld_{n}_test.mat``): maps column-major (Fortran order), path cells
  ``(row, col)`` 1-based;
- in both, 1 = free (we store ``obstacles`` True = blocked) and the goal is the cell holding 10 in
  the value ("goal prior") channel; we keep only its ``(row, col)`` (see ``gridworld.observation``).

The original expert was Dijkstra with diagonal steps costing sqrt(2), so a few of its labels are not
optimal under our unit-cost BFS. We keep its labels and add our own BFS ``optimal`` and ``distance``
(``corner_cutting=True``: the data allows diagonal moves past a blocked corner).

Where the files are, and their download: :mod:`vin_jax.data.original_files` (:func:`locate`).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import scipy.io
from flax import struct

from vin_jax.core.moves import MOVES, NUM_MOVES
from vin_jax.data.datasets import Dataset
from vin_jax.data.original_files import ORIGINAL_REPOSITORY, locate
from vin_jax.domains import bfs
from vin_jax.integrity import atomic_open

GOAL_VALUE: int = 10

TRAIN_KEYS: tuple[str, ...] = ("im_data", "value_data", "state_xy_data", "label_data")
TEST_KEYS: tuple[str, ...] = ("all_im_data", "all_value_data", "all_states_xy")


@struct.dataclass
class TestSet:
    """The original test maps, one demonstrated path each.

    Attributes:
      obstacles: bool[N, H, W], True where blocked.
      start: int32[N, 2], ``(row, col)``, the first cell of the demonstration.
      goal: int32[N, 2], ``(row, col)``, the cell marked in the value channel (= the last cell).
      demo_length: int32[N], the number of moves of the demonstration (>= 1).
      demo_path: int32[N, L + 1, 2], ``L = max(demo_length)``: the demonstrated cells, then the goal
        repeated.
      bfs_length: int32[N], our unit-cost BFS distance start -> goal (-1 if unreachable).
    """

    __test__ = False  # not a pytest test class

    obstacles: jax.Array
    start: jax.Array
    goal: jax.Array
    demo_length: jax.Array
    demo_path: jax.Array
    bfs_length: jax.Array

    @property
    def num_instances(self) -> int:
        return int(self.obstacles.shape[0])


class Overlap(NamedTuple):
    """How many test instances also occur in a training set (see :func:`overlap`)."""

    maps: int  # the obstacle layout is one of the training maps
    map_goal: int  # ... with the same goal among the training pairs
    map_start_goal: int  # ... with the same start and goal: the very same problem


def _resolve(path_or_size, data_dir, split: str, url: str | None) -> tuple[Path, int | None]:
    if isinstance(path_or_size, int) and not isinstance(path_or_size, bool):
        return locate(path_or_size, split, data_dir, url=url), path_or_size
    if isinstance(path_or_size, str | os.PathLike):
        path = Path(path_or_size)
        if path.is_dir():
            raise ValueError(
                f"path_or_size: {path} is a folder, not a .mat file; pass a .mat file in it, "
                f"or a grid size (8 or 16) with data_dir={str(path)!r}"
            )
        if not path.is_file():
            raise FileNotFoundError(
                f"{path}: no such file. Pass a grid size to use the original VIN data "
                f"({ORIGINAL_REPOSITORY} data/), found or downloaded as vin_jax.data.original_files.locate does."
            )
        return path, None
    raise ValueError(
        f"path_or_size: expected a grid size (int) or a .mat file path, got {path_or_size!r}"
    )


def _read_mat(path: Path, keys: tuple[str, ...], other_keys: tuple[str, ...], other: str) -> dict:
    try:
        raw = scipy.io.loadmat(path, variable_names=keys + other_keys)
    except Exception as e:  # scipy raises many types (MatReadError, OSError, TypeError, ...)
        raise ValueError(
            f"{path}: cannot be read as a MATLAB .mat file ({type(e).__name__}: {e}); "
            "is it truncated or corrupt?"
        ) from e
    missing = [k for k in keys if k not in raw]
    if missing:
        found = sorted(k for k in raw if not k.startswith("__"))
        hint = (
            f" It looks like a {other} file: use load_{other}."
            if all(k in raw for k in other_keys)
            else " Is the file truncated, or not from the original VIN data?"
        )
        raise ValueError(f"{path}: missing key(s) {missing}; found {found}.{hint}")
    return raw


def _int_array(path: Path, name: str, x, shape: tuple) -> np.ndarray:
    """Check that ``x`` is an integer array of ``shape`` (None = any size) and return it."""
    if not isinstance(x, np.ndarray) or x.dtype.kind not in "biu":
        raise ValueError(f"{path}: {name}: expected an integer array, got {getattr(x, 'dtype', x)}")
    if x.ndim != len(shape) or any(
        s is not None and s != d for s, d in zip(shape, x.shape, strict=True)
    ):
        want = tuple("*" if s is None else s for s in shape)
        raise ValueError(f"{path}: {name}: expected shape {want}, got {x.shape}")
    return x


def _image(path: Path, name: str, im, size: int | None) -> tuple[np.ndarray, int]:
    """The [N, n*n] map image and its grid size n (checked against ``size`` if given)."""
    im = _int_array(path, name, im, (None, None))
    n = math.isqrt(im.shape[1])
    if n * n != im.shape[1] or n < 3 or im.shape[0] < 1:
        raise ValueError(f"{path}: {name}: expected shape (N >= 1, n*n), n >= 3, got {im.shape}")
    if size is not None and n != size:
        raise ValueError(f"{path}: {name}: expected {size}x{size} maps, got {n}x{n}")
    return im, n


def _goals(path: Path, im, value, n: int, order: str, background: tuple[int, ...]) -> np.ndarray:
    """Check the image (1 free, 0 obstacle) and value channels (one goal a row); int64[N, 2] goals.

    ``im`` and ``value`` are [N, n*n] in the file's ``order`` ("C" or "F")."""
    if im.min() < 0 or im.max() > 1:
        raise ValueError(f"{path}: map image: expected values 0 (obstacle) / 1 (free)")
    is_goal = value == GOAL_VALUE
    ok = is_goal.copy()
    for b in background:
        ok |= value == b
    if not ok.all() or not (is_goal.sum(1) == 1).all():
        raise ValueError(
            f"{path}: value channel: expected one {GOAL_VALUE} a row (the goal), "
            f"{background} elsewhere"
        )
    flat = is_goal.argmax(1)
    on_obstacle = im[np.arange(len(flat)), flat] == 0
    if on_obstacle.any():
        raise ValueError(f"{path}: row {int(np.argmax(on_obstacle))}: the goal is on an obstacle")
    rc = np.unravel_index(flat, (n, n), order=order)
    return np.stack(rc, axis=1).astype(np.int64)


def _distinct_maps(im: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distinct rows of ``im`` [N, cells] in order of first appearance, and each row's index."""
    change = np.r_[True, (im[1:] != im[:-1]).any(1)]  # rows come in runs: dedupe runs first
    runs = np.ascontiguousarray(im[change])
    keys = runs.view(np.dtype((np.void, runs.shape[1] * runs.itemsize)))[:, 0]
    _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    rank = np.empty(len(first), np.int64)
    rank[np.argsort(first)] = np.arange(len(first))
    return runs[np.sort(first)], rank[inverse.reshape(-1)][np.cumsum(change) - 1]


def load_train(
    path_or_size: int | str | os.PathLike,
    data_dir: str | os.PathLike | None = None,
    *,
    url: str | None = None,
) -> Dataset:
    """Read a training file as a :class:`vin_jax.data.datasets.Dataset`.

    The file's rows are states, grouped by map and goal, each demonstrated path's states in order
    (the goal itself is never a row). A path ends where the labelled move reaches the goal; every
    other labelled move leads to the next row, so the paths are recovered exactly (a file where
    this fails raises ValueError). A pair is one demonstrated path. The fields, for this data:

      obstacles  bool[M, n, n]  the distinct maps, in order of first appearance (maps recur)
      pair_map   int32[P]       the map of each path; pairs are sorted by map (stably, so file
                                order within a map), as vin_jax.data.io expects
      start, goal int32[P, 2]   the path's first state and its goal
      length     int32[P]       the DEMONSTRATION's number of moves (= its number of samples, as
                                the layout requires); a few are longer than our BFS distance,
                                which is :func:`bfs_length`
      sample_pair int32[S]      the path of each sample (contiguous, in path order)
      position   int32[S, 2]    the sample's state
      label      int32[S]       the ORIGINAL expert's move (Dijkstra, diagonals cost sqrt(2)), not
                                the lowest-index unit-cost optimal move; see non_optimal_labels
      optimal    bool[S, 8]     the moves optimal under our unit-cost BFS
      distance   int32[S]       our BFS distance from the state to the goal (>= 1)

    Args:
      path_or_size: a grid size (8 or 16: ``gridworld_{n}.mat``) or a path.
      data_dir: the only folder to look in; by default :func:`locate` finds the file (and
        downloads it into the cache if it is nowhere).
      url: the base URL of that download; see :func:`base_url`.

    Returns:
      The :class:`~vin_jax.data.datasets.Dataset` (JAX arrays) with the fields above.
    """
    path, size = _resolve(path_or_size, data_dir, "train", url)
    raw = _read_mat(path, TRAIN_KEYS, TEST_KEYS, "test")
    im, n = _image(path, "im_data", raw["im_data"], size)
    num, cells = im.shape
    value = _int_array(path, "value_data", raw["value_data"], (num, cells))
    xy = _int_array(path, "state_xy_data", raw["state_xy_data"], (num, 2)).astype(np.int64)
    label = _int_array(path, "label_data", raw["label_data"], (num, 1))[:, 0].astype(np.int64)
    if not ((xy >= 0) & (xy < n)).all():
        raise ValueError(f"{path}: state_xy_data: expected 0-based (row, col) in [0, {n})")
    if not ((label >= 0) & (label < NUM_MOVES)).all():
        raise ValueError(f"{path}: label_data: expected moves in [0, {NUM_MOVES})")
    goal = _goals(path, im, value, n, "C", (0,))
    bad = (im[np.arange(num), xy[:, 0] * n + xy[:, 1]] == 0) | (xy == goal).all(1)
    if bad.any():
        raise ValueError(
            f"{path}: state_xy_data[{int(np.argmax(bad))}]: on an obstacle or the goal"
        )
    maps, map_id = _distinct_maps(im)
    maps = maps.reshape(-1, n, n) == 0

    nxt = xy + MOVES[label]
    at_goal = (nxt == goal).all(1)
    same_group = (map_id[1:] == map_id[:-1]) & (goal[1:] == goal[:-1]).all(1)
    chains = np.r_[same_group & (nxt[:-1] == xy[1:]).all(1), False]
    broken = ~at_goal & ~chains
    if broken.any():
        i = int(np.argmax(broken))
        raise ValueError(
            f"{path}: row {i}: the labelled move neither reaches the goal nor leads to the next "
            "row, so the paths cannot be recovered (wrong move order or coordinates?)"
        )
    pair_of_row = np.r_[0, np.cumsum(at_goal[:-1])]
    first = np.r_[0, np.nonzero(at_goal[:-1])[0] + 1]
    new_rank = np.empty(len(first), np.int64)  # pairs sorted by map, stably
    new_rank[np.argsort(map_id[first], kind="stable")] = np.arange(len(first))
    order = np.argsort(new_rank[pair_of_row], kind="stable")  # keeps each path's row order
    xy, label, goal, map_id = xy[order], label[order], goal[order], map_id[order]
    sample_pair = new_rank[pair_of_row][order]
    starts = np.r_[0, np.nonzero(np.diff(sample_pair))[0] + 1]

    combos, combo_of_row = np.unique(
        np.stack([map_id, goal[:, 0], goal[:, 1]], 1), axis=0, return_inverse=True
    )
    combo_of_row = combo_of_row.reshape(-1)
    dist, opt = bfs.goal_maps(maps[combos[:, 0]], combos[:, 1:], corner_cutting=True)
    distance = dist[combo_of_row, xy[:, 0], xy[:, 1]]
    return Dataset(
        obstacles=jnp.asarray(maps),
        pair_map=jnp.asarray(map_id[starts], jnp.int32),
        start=jnp.asarray(xy[starts], jnp.int32),
        goal=jnp.asarray(goal[starts], jnp.int32),
        length=jnp.asarray(np.bincount(sample_pair), jnp.int32),
        sample_pair=jnp.asarray(sample_pair, jnp.int32),
        position=jnp.asarray(xy, jnp.int32),
        label=jnp.asarray(label, jnp.int32),
        optimal=jnp.asarray(opt[combo_of_row, xy[:, 0], xy[:, 1]]),
        distance=jnp.asarray(distance, jnp.int32),
    )


def load_test(
    path_or_size: int | str | os.PathLike,
    data_dir: str | os.PathLike | None = None,
    *,
    url: str | None = None,
) -> TestSet:
    """Read a test file (Fortran-order maps, 1-based paths) as a :class:`TestSet`.

    Args:
      path_or_size: a grid size (8, 16 or 28: ``gridworld_{n}_test.mat``) or a path.
      data_dir: the only folder to look in; by default ``$VIN_JAX_TAMAR_DATA`` if it holds the
        file, else the copy shipped with the package.
      url: unused unless the shipped copy is missing; see :func:`base_url`.

    Returns:
      The :class:`TestSet` (JAX arrays): ``obstacles`` bool[N, n, n], ``start``/``goal``
      int32[N, 2], ``demo_length`` int32[N], ``demo_path`` int32[N, L + 1, 2], ``bfs_length``
      int32[N].
    """
    path, size = _resolve(path_or_size, data_dir, "test", url)
    raw = _read_mat(path, TEST_KEYS, TRAIN_KEYS, "train")
    im, n = _image(path, "all_im_data", raw["all_im_data"], size)
    num, cells = im.shape
    value = _int_array(path, "all_value_data", raw["all_value_data"], (num, cells))
    goal = _goals(path, im, value, n, "F", (-1, 0))
    obstacles = im.reshape(num, n, n, order="F") == 0
    states = raw["all_states_xy"]
    if not isinstance(states, np.ndarray) or states.dtype != object or states.shape != (num, 1):
        raise ValueError(
            f"{path}: all_states_xy: expected an object (cell) array of shape ({num}, 1), got "
            f"{getattr(states, 'dtype', type(states))}{np.shape(states)}"
        )
    paths = []
    for i, s in enumerate(states[:, 0]):
        p = _int_array(path, f"all_states_xy[{i}]", s, (None, 2)).astype(np.int64) - 1
        if len(p) < 2 or not ((p >= 0) & (p < n)).all():
            raise ValueError(
                f"{path}: all_states_xy[{i}]: expected >= 2 cells in [1, {n}], 1-based"
            )
        if (p[-1] != goal[i]).any():
            raise ValueError(f"{path}: all_states_xy[{i}]: ends at {p[-1]}, not the goal {goal[i]}")
        is_move = np.abs(np.diff(p, axis=0)).max(1) == 1  # one of the 8 moves
        if not is_move.all():
            j = int(np.argmin(is_move))
            raise ValueError(
                f"{path}: all_states_xy[{i}]: step {j} goes from {p[j]} to {p[j + 1]}, not one of "
                "the 8 moves (wrong order or base of the coordinates?)"
            )
        blocked = obstacles[i, p[:, 0], p[:, 1]]
        if blocked.any():
            j = int(np.argmax(blocked))
            raise ValueError(
                f"{path}: all_states_xy[{i}]: cell {j} {p[j]} is an obstacle "
                "(wrong order or base of the coordinates?)"
            )
        paths.append(p)
    demo_length = np.array([len(p) - 1 for p in paths])
    demo_path = np.repeat(goal[:, None, :], demo_length.max() + 1, axis=1)
    for i, p in enumerate(paths):
        demo_path[i, : len(p)] = p
    start = demo_path[:, 0]
    dist, _ = bfs.goal_maps(obstacles, goal, corner_cutting=True)
    d = dist[np.arange(num), start[:, 0], start[:, 1]]
    return TestSet(
        obstacles=jnp.asarray(obstacles),
        start=jnp.asarray(start, jnp.int32),
        goal=jnp.asarray(goal, jnp.int32),
        demo_length=jnp.asarray(demo_length, jnp.int32),
        demo_path=jnp.asarray(demo_path, jnp.int32),
        bfs_length=jnp.asarray(np.where(d < bfs.UNREACHABLE, d, -1), jnp.int32),
    )


def write_train(
    path: str | os.PathLike, obstacles: np.ndarray | jax.Array, paths: list[np.ndarray]
) -> Path:
    """Write demonstrations as an original training file (what :func:`load_train` reads).

    The file holds ``im_data``, ``value_data``, ``state_xy_data`` and ``label_data`` (uint8, maps
    in C order, 0-based cells; see the module docstring), one row a state of each path but its
    last cell (the goal), in the given order; it is compressed and written atomically.

    Args:
      path: the ``.mat`` file to write.
      obstacles: bool[P, n, n], the map of each path (a map used by several paths is repeated).
      paths: P int arrays [L + 1, 2], L >= 1: a path's ``(row, col)`` cells, free, each one move
        (of the 8) from the previous; the last is the goal.

    Returns:
      The :class:`pathlib.Path` written.
    """
    obstacles = np.asarray(obstacles, bool)
    if obstacles.ndim != 3 or obstacles.shape[1] != obstacles.shape[2] or len(paths) < 1:
        raise ValueError(
            f"obstacles: expected bool[P >= 1, n, n], got {obstacles.shape}; "
            f"paths: expected P arrays, got {len(paths)}"
        )
    if len(paths) != len(obstacles):
        raise ValueError(f"paths: expected {len(obstacles)} (one per map), got {len(paths)}")
    n = obstacles.shape[1]
    if n > 256:
        raise ValueError(f"obstacles: {n}x{n} maps do not fit the file's uint8 cells (n <= 256)")
    im, value, xy, label = [], [], [], []
    for i, (free, p) in enumerate(zip(~obstacles, paths, strict=True)):
        p = np.asarray(p, np.int64)
        if p.ndim != 2 or p.shape[1] != 2 or len(p) < 2 or not ((p >= 0) & (p < n)).all():
            raise ValueError(f"paths[{i}]: expected [L + 1 >= 2, 2] cells in [0, {n}), got {p}")
        match = (np.diff(p, axis=0)[:, None, :] == MOVES[None]).all(-1)
        if not match.any(1).all() or not free[p[:, 0], p[:, 1]].all():
            raise ValueError(f"paths[{i}]: a step is not one of the 8 moves, or a cell is blocked")
        goal = np.zeros((n, n), np.uint8)
        goal[p[-1, 0], p[-1, 1]] = GOAL_VALUE
        im.append(np.repeat(free.reshape(1, -1), len(p) - 1, 0))
        value.append(np.repeat(goal.reshape(1, -1), len(p) - 1, 0))
        xy.append(p[:-1])
        label.append(match.argmax(1))
    data = {
        "im_data": np.concatenate(im).astype(np.uint8),
        "value_data": np.concatenate(value),
        "state_xy_data": np.concatenate(xy).astype(np.uint8),
        "label_data": np.concatenate(label).astype(np.uint8)[:, None],
    }
    path = Path(path)
    with atomic_open(path, "wb") as f:
        scipy.io.savemat(f, data, do_compression=True)  # as the original files are
    return path


def bfs_length(dataset: Dataset) -> np.ndarray:
    """Our unit-cost BFS distance from each pair's start (its first sample's distance).

    Args:
      dataset: a :class:`~vin_jax.data.datasets.Dataset` (e.g. :func:`load_train`'s).

    Returns:
      int32[P], each pair's BFS distance start -> goal.
    """
    sp = np.asarray(dataset.sample_pair)
    return np.asarray(dataset.distance)[np.searchsorted(sp, np.arange(dataset.num_pairs))]


def non_optimal_labels(dataset: Dataset) -> int:
    """How many samples' ``label`` is not among their unit-cost ``optimal`` moves.

    Args:
      dataset: a :class:`~vin_jax.data.datasets.Dataset` (e.g. :func:`load_train`'s).

    Returns:
      int, the number of such samples.
    """
    opt = np.asarray(dataset.optimal)
    return int((~opt[np.arange(len(opt)), np.asarray(dataset.label)]).sum())


def overlap(train: Dataset, test: TestSet) -> Overlap:
    """Count the test instances whose map, (map, goal) or (map, start, goal) occur in ``train``.

    Args:
      train: a training :class:`~vin_jax.data.datasets.Dataset` with maps bool[M, H, W].
      test: a :class:`TestSet` with maps of the same [H, W].

    Returns:
      :class:`Overlap`: ``maps``, ``map_goal`` and ``map_start_goal``, counts of test instances.
    """
    if train.obstacles.shape[1:] != test.obstacles.shape[1:]:
        raise ValueError(
            f"test: expected maps of shape {train.obstacles.shape[1:]} like train, "
            f"got {test.obstacles.shape[1:]}"
        )
    train_maps = np.asarray(train.obstacles).reshape(train.num_maps, -1)
    test_maps = np.asarray(test.obstacles).reshape(test.num_instances, -1)
    pm, s, g = (np.asarray(x) for x in (train.pair_map, train.start, train.goal))
    ts, tg = np.asarray(test.start), np.asarray(test.goal)

    def key(m, *cells) -> bytes:
        return m.tobytes() + b"".join(np.asarray(c, np.int32).tobytes() for c in cells)

    def count(train_keys: set, test_keys) -> int:
        return sum(k in train_keys for k in test_keys)

    rows = range(test.num_instances)
    return Overlap(
        maps=count({key(m) for m in train_maps}, (key(m) for m in test_maps)),
        map_goal=count(
            {key(train_maps[m], x) for m, x in zip(pm, g, strict=True)},
            (key(test_maps[i], tg[i]) for i in rows),
        ),
        map_start_goal=count(
            {key(train_maps[m], a, b) for m, a, b in zip(pm, s, g, strict=True)},
            (key(test_maps[i], ts[i], tg[i]) for i in rows),
        ),
    )
