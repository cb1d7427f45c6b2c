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
    """The machine, for results files: architecture, processor, device kind, cores, devices."""
    parts = (platform.machine(), platform.processor(), jax.devices()[0].device_kind)
    return " ".join(x for x in parts if x) + (
        f", {os.cpu_count()} cores, {jax.device_count()} device(s)"
    )


def run_metadata(command: str = "") -> dict:
    """``command``, ``machine``, ``devices``, ``date`` (UTC), ``jax`` and ``vin_jax`` (versions)
    of a results file."""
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
    """A fraction as a percentage for a summary table; ``-`` for a missing value (None or NaN:
    e.g. a length ratio over no successes, which ``results.json`` holds as null)."""
    return "-" if _missing(x) else f"{100 * x:.{digits}f}%"


def num(x: float | None, spec: str = ".4f") -> str:
    """A number for a summary table (``format(x, spec)``); ``-`` for a missing value (see
    :func:`pct`)."""
    return "-" if _missing(x) else format(x, spec)


def write_json(path: str | Path, obj: Any) -> Path:
    """``obj`` as standard JSON (:func:`vin_jax.integrity.dumps`: NaN as null) at ``path``,
    written atomically (a killed run leaves the old file or none)."""
    write_atomic(path, dumps(obj, indent=2) + "\n")
    return Path(path)


def write_results(workdir: str | Path, results: dict[str, Any]) -> Path:
    """``workdir/results.json`` (:func:`write_json`)."""
    return write_json(Path(workdir) / "results.json", results)


def grid_data(exp: Any):
    """``(data_config, train, test, validation or None)``: the random grid-world datasets of an
    experiment config with ``size``, ``max_obstacles``, ``maps``, ``pairs``, ``seed``,
    ``cache_dir``, ``test_maps`` and ``val_maps`` (built once, then read from the cache)."""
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
    """A summary table row of one planner's scores on one test set ``t`` (``pairs``,
    ``mean_length``, ``max_length``, ``strict_success`` and ``strict_by_length`` over ``bins``),
    without its closing cell: ``| planner | test | pairs | mean / max | strict | per bin...``."""
    cells = []
    for b in bins:
        v = t["strict_by_length"][b]
        cells.append(f"{v['strict_success']:.1%} ({v['pairs']})" if v["pairs"] else "-")
    return (
        f"| {planner} | {test} | {t['pairs']} | {t['mean_length']:.1f} / {t['max_length']} | "
        f"{t['strict_success']:.2%} | " + " | ".join(cells)
    )
