"""What every pipeline writes beside its numbers: the run's metadata and ``results.json``."""

from __future__ import annotations

import math
import os
import platform
import time
from pathlib import Path
from typing import Any

import jax

from vin_jax.integrity import dumps, write_atomic


def machine() -> str:
    """The machine, for results files: architecture, processor, device kind, cores, devices.

    Returns:
      str, e.g. ``"x86_64 x86_64 cpu, 16 cores, 1 device(s)"``.
    """
    parts = (platform.machine(), platform.processor(), jax.devices()[0].device_kind)
    return " ".join(x for x in parts if x) + (
        f", {os.cpu_count()} cores, {jax.device_count()} device(s)"
    )


def run_metadata(command: str = "") -> dict:
    """The metadata of a results file.

    Args:
      command: the command line that made the run (stored as given).

    Returns:
      dict with ``command``, ``machine`` (:func:`machine`), ``devices``, ``date`` (UTC, ``%Y-%m-%d
      %H:%M``), ``jax`` and ``vin_jax`` (versions).
    """
    from vin_jax import __version__  # the package's one version number

    return {
        "command": command,
        "machine": machine(),
        "devices": jax.device_count(),
        "date": time.strftime("%Y-%m-%d %H:%M", time.gmtime()),
        "jax": jax.__version__,
        "vin_jax": __version__,
    }


def _missing(x: Any) -> bool:
    return x is None or (isinstance(x, float) and math.isnan(x))


def pct(x: float | None, digits: int = 2) -> str:
    """A fraction as a percentage for a summary table; ``-`` for a missing value.

    Args:
      x: the fraction; None or NaN is missing (e.g. a length ratio over no successes, which
        ``results.json`` holds as null).
      digits: the decimals shown.

    Returns:
      str, e.g. ``"93.25%"``, or ``"-"``.
    """
    return "-" if _missing(x) else f"{100 * x:.{digits}f}%"


def num(x: float | None, spec: str = ".4f") -> str:
    """A number for a summary table (``format(x, spec)``); ``-`` for a missing value.

    Args:
      x: the number; None or NaN is missing (see :func:`pct`).
      spec: the format spec.

    Returns:
      str, the formatted number or ``"-"``.
    """
    return "-" if _missing(x) else format(x, spec)


def write_json(path: str | Path, obj: Any) -> Path:
    """``obj`` as standard JSON at ``path``, written atomically.

    Written by :func:`vin_jax.integrity.dumps` (NaN as null), indented by 2; a killed run leaves
    the old file or none.

    Args:
      path: the file to write.
      obj: JSON-serialisable data.

    Returns:
      The :class:`pathlib.Path` written.
    """
    write_atomic(path, dumps(obj, indent=2) + "\n")
    return Path(path)


def write_results(workdir: str | Path, results: dict[str, Any]) -> Path:
    """``workdir/results.json`` (:func:`write_json`).

    Args:
      workdir: the run's folder.
      results: the results, JSON-serialisable.

    Returns:
      The :class:`pathlib.Path` of ``results.json``.
    """
    return write_json(Path(workdir) / "results.json", results)


def grid_data(exp: Any):
    """The random grid-world datasets of an experiment config (built once, then read from cache).

    Args:
      exp: an experiment config with ``size``, ``max_obstacles``, ``maps``, ``pairs``, ``seed``,
        ``cache_dir``, ``test_maps`` and ``val_maps`` (0 or None: no validation split).

    Returns:
      ``(data_config, train, test, validation)``: the
      :class:`~vin_jax.data.datasets.DatasetConfig` and three
      :class:`~vin_jax.data.datasets.Dataset` s, the validation one None without ``val_maps``.
    """
    from vin_jax.data import datasets
    from vin_jax.data import io as data_io
    from vin_jax.domains import gridworld

    grid = gridworld.GridWorldConfig(exp.size, exp.size, exp.max_obstacles)
    data_cfg = datasets.DatasetConfig(
        grid=grid, num_maps=exp.maps, pairs_per_map=exp.pairs, seed=exp.seed
    )
    train, test = data_io.load_or_build(
        data_cfg, exp.cache_dir, num_test_maps=exp.test_maps, progress=True
    )
    val = None
    if exp.val_maps:
        val = data_io.load_or_build_validation(
            data_cfg, exp.val_maps, exp.cache_dir, num_test_maps=exp.test_maps, progress=True
        )
    return data_cfg, train, test, val


def score_row(planner: str, test: str, t: dict, bins: list[str]) -> str:
    """A summary table row of one planner's scores on one test set, without its closing cell.

    Args:
      planner: the planner's name (the first cell).
      test: the test set's name (the second cell).
      t: the test set's scores: ``pairs``, ``mean_length``, ``max_length``, ``strict_success`` and
        ``strict_by_length`` (a dict of ``{"strict_success", "pairs"}`` per bin).
      bins: the bins of ``strict_by_length`` to show, in order.

    Returns:
      str, ``| planner | test | pairs | mean / max | strict | per bin...``.
    """
    cells = []
    for b in bins:
        v = t["strict_by_length"][b]
        cells.append(f"{v['strict_success']:.1%} ({v['pairs']})" if v["pairs"] else "-")
    return (
        f"| {planner} | {test} | {t['pairs']} | {t['mean_length']:.1f} / {t['max_length']} | "
        f"{t['strict_success']:.2%} | " + " | ".join(cells)
    )
