"""The grid path-planning benchmark's files (Sturtevant 2012, the MovingAI / MAPF benchmark maps):
``.map`` layouts and ``.scen`` scenario lists, read and written.

A ``.map`` file::

    type octile
    height H
    width W
    map
    <H rows of W characters>

``.``, ``G`` and ``S`` are passable; ``@``, ``O``, ``T`` and ``W`` are blocked (out of bounds,
trees, water: the benchmark's 8-move rule treats them all as obstacles). Any other character is
refused with the file, line and column named.

A ``.scen`` file: a first line ``version 1`` (or ``version 1.0``), then one problem per line of
nine tab- (or space-) separated fields: bucket, map name, map width, map height, start x, start
y, goal x, goal y, optimal length. ``x`` is the column and ``y`` the row; :func:`read_scen` returns
(row, col) cells, as every array of vin_jax.

The benchmark's optimal lengths are octile costs (a diagonal move costs sqrt 2) under the rule
that a diagonal move needs both orthogonal neighbours free (no corner cutting):
:mod:`vin_jax.domains.shortest_path` computes them.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

PASSABLE: frozenset[str] = frozenset(".GS")
BLOCKED: frozenset[str] = frozenset("@OTW")


def _lines(path: Path) -> list[str]:
    try:
        text = path.read_text(encoding="ascii")
    except UnicodeDecodeError as e:
        raise ValueError(f"{path}: not an ASCII text file ({e.reason} at byte {e.start})") from e
    return text.splitlines()


def read_map(path: str | Path) -> np.ndarray:
    """Read a ``.map`` file.

    Args:
      path: the file.

    Returns:
      bool[H, W] obstacles (True where blocked; row 0 is the file's first map row).

    Raises:
      ValueError: naming the file and line (and the column of a bad character) for a bad
        header, a character outside ``.GS@OTW``, a row of the wrong width or the wrong number of
        rows.
    """
    path = Path(path)
    lines = _lines(path)
    header = {}
    expected = ("type", "height", "width")
    for i, key in enumerate(expected):
        if i >= len(lines):
            raise ValueError(f"{path}: line {i + 1}: expected '{key} ...', the file ends")
        parts = lines[i].split()
        if len(parts) != 2 or parts[0] != key:
            raise ValueError(f"{path}: line {i + 1}: expected '{key} <value>', got {lines[i]!r}")
        header[key] = parts[1]
    if header["type"] != "octile":
        raise ValueError(f"{path}: line 1: expected 'type octile', got {lines[0]!r}")
    dims = {}
    for i, key in ((1, "height"), (2, "width")):
        value = header[key]
        if not value.isdigit() or int(value) < 1:
            raise ValueError(f"{path}: line {i + 1}: {key}: expected an int >= 1, got {value!r}")
        dims[key] = int(value)
    h, w = dims["height"], dims["width"]
    if len(lines) < 4 or lines[3].strip() != "map":
        got = lines[3] if len(lines) > 3 else "the end of the file"
        raise ValueError(f"{path}: line 4: expected 'map', got {got!r}")
    rows = lines[4:]
    while rows and not rows[-1].strip():  # trailing blank lines
        rows.pop()
    if len(rows) != h:
        raise ValueError(
            f"{path}: line {5 + min(len(rows), h)}: expected {h} map rows (height {h}), "
            f"got {len(rows)}"
        )
    out = np.zeros((h, w), bool)
    for r, row in enumerate(rows):
        line = 5 + r
        if len(row) != w:
            raise ValueError(
                f"{path}: line {line}: expected {w} characters (width {w}), got {len(row)}"
            )
        for c, ch in enumerate(row):
            if ch in BLOCKED:
                out[r, c] = True
            elif ch not in PASSABLE:
                raise ValueError(
                    f"{path}: line {line}, column {c + 1}: unknown map character {ch!r} "
                    f"(passable: '.', 'G', 'S'; blocked: '@', 'O', 'T', 'W')"
                )
    return out


def write_map(path: str | Path, obstacles: np.ndarray) -> Path:
    """Write ``obstacles`` as a ``.map`` file (``@`` blocked, ``.`` free).

    :func:`read_map` reads it back equal.

    Args:
      path: the file to write.
      obstacles: bool[H, W], True where a cell is blocked.

    Returns:
      The :class:`pathlib.Path` written.
    """
    obstacles = np.asarray(obstacles)
    if obstacles.ndim != 2 or obstacles.dtype != bool or min(obstacles.shape) < 1:
        raise ValueError(f"obstacles: expected bool[H, W], got {obstacles.dtype}{obstacles.shape}")
    h, w = obstacles.shape
    rows = ["".join("@" if b else "." for b in row) for row in obstacles]
    path = Path(path)
    path.write_text("\n".join(["type octile", f"height {h}", f"width {w}", "map", *rows]) + "\n")
    return path


@dataclasses.dataclass(frozen=True)
class Scenario:
    """The problems of a ``.scen`` file (N rows).

    Attributes:
      bucket: int32[N], each problem's bucket (the benchmark groups problems by optimal length:
        bucket = floor(optimal / 4)).
      map_name: the map file each problem is on (as written in the file), N strings.
      map_shape: int32[N, 2], the (height, width) each row gives its map.
      start: int32[N, 2], (row, col) of each start (the file's (y, x)).
      goal: int32[N, 2], (row, col) of each goal.
      optimal: float64[N], the file's optimal path cost.
    """

    bucket: np.ndarray
    map_name: tuple[str, ...]
    map_shape: np.ndarray
    start: np.ndarray
    goal: np.ndarray
    optimal: np.ndarray

    def __len__(self) -> int:
        return len(self.bucket)


def _int(path: Path, line: int, name: str, s: str) -> int:
    try:
        return int(s)
    except ValueError:
        raise ValueError(f"{path}: line {line}: {name}: expected an integer, got {s!r}") from None


def read_scen(path: str | Path) -> Scenario:
    """Read a ``.scen`` file.

    Args:
      path: the file.

    Returns:
      Its :class:`Scenario` (cells as (row, col), the file's (y, x)).

    Raises:
      ValueError: naming the file and line for a first line other than ``version 1`` /
        ``version 1.0``, a row without 9 fields, a field that is not a number, a cell off its
        row's map or a negative optimal length.
    """
    path = Path(path)
    lines = _lines(path)
    if not lines or lines[0].split() not in (["version", "1"], ["version", "1.0"]):
        got = lines[0] if lines else "an empty file"
        raise ValueError(f"{path}: line 1: expected 'version 1' or 'version 1.0', got {got!r}")
    bucket, names, shapes, starts, goals, optimal = [], [], [], [], [], []
    for i, text in enumerate(lines[1:], start=2):
        if not text.strip():
            continue
        parts = text.split("\t") if "\t" in text else text.split()
        parts = [p.strip() for p in parts]
        if len(parts) != 9:
            raise ValueError(
                f"{path}: line {i}: expected 9 fields (bucket, map, width, height, start x, "
                f"start y, goal x, goal y, optimal length), got {len(parts)}"
            )
        b = _int(path, i, "bucket", parts[0])
        w, h = _int(path, i, "map width", parts[2]), _int(path, i, "map height", parts[3])
        sx, sy = _int(path, i, "start x", parts[4]), _int(path, i, "start y", parts[5])
        gx, gy = _int(path, i, "goal x", parts[6]), _int(path, i, "goal y", parts[7])
        try:
            opt = float(parts[8])
        except ValueError:
            raise ValueError(
                f"{path}: line {i}: optimal length: expected a number, got {parts[8]!r}"
            ) from None
        if not math.isfinite(opt) or opt < 0:
            raise ValueError(f"{path}: line {i}: optimal length: expected >= 0, got {parts[8]!r}")
        if w < 1 or h < 1:
            raise ValueError(f"{path}: line {i}: map width, height: expected >= 1, got {w}, {h}")
        for name, x, y in (("start", sx, sy), ("goal", gx, gy)):
            if not (0 <= x < w and 0 <= y < h):
                raise ValueError(
                    f"{path}: line {i}: {name} (x {x}, y {y}) is off the {w}-wide, {h}-high map"
                )
        if not parts[1]:
            raise ValueError(f"{path}: line {i}: map name: empty")
        bucket.append(b)
        names.append(parts[1])
        shapes.append((h, w))
        starts.append((sy, sx))
        goals.append((gy, gx))
        optimal.append(opt)
    i32 = lambda x: np.asarray(x, np.int32).reshape(-1, 2)  # noqa: E731
    return Scenario(
        np.asarray(bucket, np.int32), tuple(names), i32(shapes), i32(starts), i32(goals),
        np.asarray(optimal, np.float64),
    )  # fmt: skip


def write_scen(path: str | Path, scen: Scenario) -> Path:
    """Write ``scen`` as a ``.scen`` file (``version 1``, tab-separated, as the benchmark's files).

    Optimal lengths are written with 8 decimals; :func:`read_scen` reads it back equal (optimal
    lengths to 1e-8).

    Args:
      path: the file to write.
      scen: the :class:`Scenario` (N problems).

    Returns:
      The :class:`pathlib.Path` written.
    """
    rows = ["version 1"]
    for k in range(len(scen)):
        (h, w), (sr, sc), (gr, gc) = scen.map_shape[k], scen.start[k], scen.goal[k]
        rows.append(
            "\t".join(
                str(x)
                for x in (
                    int(scen.bucket[k]),
                    scen.map_name[k],
                    int(w),
                    int(h),
                    int(sc),
                    int(sr),
                    int(gc),
                    int(gr),
                    f"{float(scen.optimal[k]):.8f}",
                )  # fmt: skip
            )
        )
    path = Path(path)
    path.write_text("\n".join(rows) + "\n")
    return path


__all__ = ["BLOCKED", "PASSABLE", "Scenario", "read_map", "read_scen", "write_map", "write_scen"]
