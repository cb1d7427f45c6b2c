"""Trained planners shipped in the package, each with its config, the command that trained it, its
date and its measured held-out figure.

    import vin_jax
    vin_jax.pretrained.names()                    # ['vin20_2ch', ...]
    planner = vin_jax.pretrained.load("vin20_2ch")
    planner.metadata["heldout"]                   # the figure measured when it was exported
    vin_jax.plan(planner, obstacles, goal, start)

A planner is two files in this folder: ``NAME.npz`` (the parameters, one array per leaf, keyed by
its path in the parameter tree) and ``NAME.json`` (the model config, the options flag, the grid
size it was trained on, the metadata, and the SHA-256 of the ``.npz``). :func:`save` writes them
(``python -m experiments.export_pretrained`` exports a finished run and measures its figure).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import jax
import numpy as np

from vin_jax import models
from vin_jax.integrity import atomic_open, write_json_atomic
from vin_jax.planning import Planner

FOLDER = Path(__file__).resolve().parent
FORMAT = 1


def names() -> list[str]:
    """The shipped planners, sorted."""
    return sorted(p.stem for p in FOLDER.glob("*.json"))


def _flat(params: Any) -> dict[str, np.ndarray]:
    return {
        jax.tree_util.keystr(path): np.asarray(leaf)
        for path, leaf in jax.tree_util.tree_flatten_with_path(params)[0]
    }


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def save(
    planner: Planner, name: str, grid_shape: tuple[int, int], metadata: dict, folder: Path = FOLDER
) -> Path:
    """Write ``planner`` as ``folder/name.npz`` + ``folder/name.json``; returns the json path."""
    if not name.replace("_", "").isalnum():
        raise ValueError(f"name: expected letters, digits and underscores, got {name!r}")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    npz = folder / f"{name}.npz"
    with atomic_open(npz, "wb") as f:
        np.savez_compressed(f, **_flat(planner.params))
    spec = {
        "format": FORMAT,
        "model": models.config_to_dict(planner.model_config),
        "options": planner.options,
        "grid_shape": list(grid_shape),
        "sha256": _sha256(npz),
        "metadata": metadata,
    }
    out = folder / f"{name}.json"
    write_json_atomic(out, spec)
    return out


def load(name: str, folder: Path = FOLDER) -> Planner:
    """The shipped planner ``name`` (see :func:`names`) as a :class:`~vin_jax.planning.Planner`
    whose ``metadata`` says how it was trained and what it scored."""
    folder = Path(folder)
    spec_path, npz = folder / f"{name}.json", folder / f"{name}.npz"
    if not spec_path.is_file():
        raise ValueError(f"name: no pretrained planner {name!r}; expected one of {names()}")
    spec = json.loads(spec_path.read_text())
    if spec.get("format") != FORMAT:
        raise ValueError(f"{spec_path}: format {spec.get('format')!r}, this code reads {FORMAT}")
    if not npz.is_file() or _sha256(npz) != spec["sha256"]:
        raise ValueError(f"{npz}: missing or changed (its SHA-256 differs from {spec_path})")
    config = models.config_from_dict(spec["model"])
    template = jax.eval_shape(
        lambda: models.init(jax.random.key(0), config, tuple(spec["grid_shape"]))
    )
    with np.load(npz, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    paths = [jax.tree_util.keystr(p) for p, _ in jax.tree_util.tree_flatten_with_path(template)[0]]
    if sorted(paths) != sorted(arrays):
        raise ValueError(f"{npz}: parameter names do not match the model config in {spec_path}")
    leaves = []
    for p, t in zip(paths, jax.tree.leaves(template), strict=True):
        a = arrays[p]
        if a.shape != t.shape or a.dtype != t.dtype:
            raise ValueError(f"{npz}: {p} is {a.dtype}{a.shape}, expected {t.dtype}{t.shape}")
        leaves.append(a)
    params = jax.tree.unflatten(jax.tree.structure(template), leaves)
    metadata = {**spec["metadata"], "grid_shape": tuple(spec["grid_shape"])}
    return Planner(config, params, bool(spec["options"]), metadata)


__all__ = ["FOLDER", "load", "names", "save"]
