"""What every pipeline writes beside its numbers: the run's metadata and ``results.json``."""

from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path
from typing import Any

import jax

from vin_jax.integrity import write_atomic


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


def write_results(workdir: str | Path, results: dict[str, Any]) -> Path:
    """``workdir/results.json``, written atomically (a killed run leaves the old one or none)."""
    path = Path(workdir) / "results.json"
    write_atomic(path, json.dumps(results, indent=2, default=float) + "\n")
    return path
