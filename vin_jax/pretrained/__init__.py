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

A four-rooms hierarchy (:class:`~vin_jax.HierarchyPlanner`) is the same two files: the
``.npz`` holds the sub-controllers' stacked parameters under ``sub/`` and the metacontroller's
under ``meta/``; the ``.json`` says ``"kind": "hierarchy"`` and holds both model configs (null for
an exact level), the map size and the option cap (``python -m experiments.export_hierarchy``).
:func:`load` returns a HierarchyPlanner for such a file and a Planner for any other.
"""

from __future__ import annotations

import functools
import hashlib
import json
from pathlib import Path
from typing import Any

import jax
import numpy as np

from vin_jax import models
from vin_jax.hierarchy import controllers as hier
from vin_jax.hierarchy import rooms_controller
from vin_jax.hierarchy.clusters import ClusterConfig
from vin_jax.integrity import atomic_open, write_json_atomic
from vin_jax.planners.any_map import ClusterOptions
from vin_jax.planners.flat import Planner
from vin_jax.planners.hierarchy import HierarchyPlanner
from vin_jax.planners.rooms import FourRoomsOptions, RoomOptions

FOLDER = Path(__file__).resolve().parent
FORMAT = 1
HIERARCHY = "hierarchy"  # the json's "kind" of a four-rooms HierarchyPlanner (absent: a Planner)
ROOMS = "rooms"  # the json's "kind" of a rooms-world HierarchyPlanner (RoomOptions)
ANY_MAP = "any_map"  # the json's "kind" of an any-map HierarchyPlanner (ClusterOptions)
LEVELS = ("sub", "meta")  # the hierarchy's parameter trees, each under "LEVEL/" in the npz


def names() -> list[str]:
    """The shipped planners, sorted.

    Returns:
      list[str], the names of the ``.json`` files in :data:`FOLDER`.
    """
    return sorted(p.stem for p in FOLDER.glob("*.json"))


def _flat(params: Any, prefix: str = "") -> dict[str, np.ndarray]:
    return {
        prefix + jax.tree_util.keystr(path): np.asarray(leaf)
        for path, leaf in jax.tree_util.tree_flatten_with_path(params)[0]
    }


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def save(
    planner: Planner | HierarchyPlanner,
    name: str,
    grid_shape: tuple[int, int] | None,
    metadata: dict,
    folder: Path = FOLDER,
) -> Path:
    """Write ``planner`` as ``folder/name.npz`` + ``folder/name.json``.

    Args:
      planner: a :class:`~vin_jax.Planner` or a :class:`~vin_jax.HierarchyPlanner` (of any
        decomposition).
      name: the files' stem: letters, digits and underscores.
      grid_shape: (height, width), the grid a Planner (or the clusters' sub-controller) was
        trained on; for four rooms None or its ``(size, size)``; ignored for rooms worlds (the
        sub-controller's window is written).
      metadata: a JSON-ready dict: how it was trained and what it scored.
      folder: where to write (created if needed); default :data:`FOLDER`, the package's.

    Returns:
      The json file's :class:`~pathlib.Path`.
    """
    if not name.replace("_", "").isalnum():
        raise ValueError(f"name: expected letters, digits and underscores, got {name!r}")
    options = getattr(planner, "options", None) if isinstance(planner, HierarchyPlanner) else None
    if isinstance(options, FourRoomsOptions):
        size = options.size
        if grid_shape is not None and tuple(grid_shape) != (size, size):
            raise ValueError(f"grid_shape: a {size}x{size} hierarchy, got {tuple(grid_shape)}")
        grid_shape = (size, size)
        arrays = {
            **_flat(planner.sub_params, "sub/"),  # an exact level (None) has no arrays
            **_flat(planner.meta_params, "meta/"),
        }
        cfg = lambda c: None if c is None else models.config_to_dict(c)  # noqa: E731
        head = {
            "kind": HIERARCHY,
            "sub_model": cfg(planner.sub_config),
            "meta_model": cfg(planner.meta_config),
            "size": size,
            "option_cap": planner.option_cap,
        }
    elif isinstance(options, RoomOptions):
        w = options.room_size + 4
        grid_shape = (w, w)  # the sub-controller's window; it plans rooms worlds of any size
        arrays = _flat(planner.sub_params, "sub/")
        head = {
            "kind": ROOMS,
            "sub_model": None
            if planner.sub_config is None
            else models.config_to_dict(planner.sub_config),
            "room_size": options.room_size,
            "mode": options.mode,
            "door_slots": options.door_slots,
            "option_cap": planner.option_cap,
        }
    elif isinstance(options, ClusterOptions):  # the sub-controller's params + the clusters
        if grid_shape is None:
            raise ValueError("grid_shape: expected the grid its sub-controller was trained on")
        arrays = _flat(planner.sub_params)
        cl = options.clusters
        head = {
            "kind": ANY_MAP,
            "model": models.config_to_dict(planner.sub_config),
            "clusters": {
                "size": cl.size,
                "slots": cl.slots,
                "piece": cl.piece,
                "margin": cl.margin,
            },
        }
    elif isinstance(planner, Planner):
        if grid_shape is None:
            raise ValueError("grid_shape: expected the (height, width) the planner was trained on")
        arrays = _flat(planner.params)
        head = {"model": models.config_to_dict(planner.model_config), "options": planner.options}
    else:
        raise ValueError(
            f"planner: expected a Planner or a HierarchyPlanner, got {type(planner).__name__}"
        )
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    npz = folder / f"{name}.npz"
    with atomic_open(npz, "wb") as f:
        np.savez_compressed(f, **arrays)
    spec = {
        "format": FORMAT,
        **head,
        "grid_shape": list(grid_shape),
        "sha256": _sha256(npz),
        "metadata": metadata,
    }
    out = folder / f"{name}.json"
    write_json_atomic(out, spec)
    return out


def _unflatten(template: Any, arrays: dict[str, np.ndarray], prefix: str, npz, spec_path) -> Any:
    """The arrays named ``prefix + keystr(path)`` in the structure of ``template`` (shapes and
    dtypes checked); ValueError naming the files when they do not fit."""
    paths = [
        prefix + jax.tree_util.keystr(p)
        for p, _ in jax.tree_util.tree_flatten_with_path(template)[0]
    ]
    mine = sorted(k for k in arrays if k.startswith(prefix))
    if sorted(paths) != mine:
        raise ValueError(f"{npz}: parameter names do not match the model config in {spec_path}")
    leaves = []
    for p, t in zip(paths, jax.tree.leaves(template), strict=True):
        a = arrays[p]
        if a.shape != t.shape or a.dtype != t.dtype:
            raise ValueError(f"{npz}: {p} is {a.dtype}{a.shape}, expected {t.dtype}{t.shape}")
        leaves.append(a)
    return jax.tree.unflatten(jax.tree.structure(template), leaves)


def load(name: str, folder: Path = FOLDER) -> Planner | HierarchyPlanner:
    """The shipped planner ``name``, its ``metadata`` saying how it was trained and what it scored.

    Args:
      name: one of :func:`names` (letters, digits and underscores; not a path).
      folder: the folder holding ``name.json`` and ``name.npz``; default :data:`FOLDER`.

    Returns:
      A :class:`~vin_jax.Planner`, or a :class:`~vin_jax.HierarchyPlanner` for a hierarchy (its
      ``options`` the four rooms, rooms worlds or clusters, as the json's ``kind`` says);
      ``metadata`` also holds ``grid_shape`` and ``pretrained`` (the name).
    """
    if not isinstance(name, str) or not name.replace("_", "").isalnum():
        hint = (
            "; to load from another folder pass its name and folder=..."
            if isinstance(name, str | Path) and ("/" in str(name) or "\\" in str(name))
            else ""
        )
        raise ValueError(
            f"name: expected a planner's name (letters, digits and underscores, one of "
            f"{names()}), got {name!r}{hint}"
        )
    folder = Path(folder)
    spec_path, npz = folder / f"{name}.json", folder / f"{name}.npz"
    if not spec_path.is_file():
        raise ValueError(f"name: no pretrained planner {name!r}; expected one of {names()}")
    spec = json.loads(spec_path.read_text())
    if spec.get("format") != FORMAT:
        raise ValueError(f"{spec_path}: format {spec.get('format')!r}, this code reads {FORMAT}")
    if not npz.is_file() or _sha256(npz) != spec["sha256"]:
        raise ValueError(f"{npz}: missing or changed (its SHA-256 differs from {spec_path})")
    with np.load(npz, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    metadata = {**spec["metadata"], "grid_shape": tuple(spec["grid_shape"]), "pretrained": name}
    kind = spec.get("kind", "planner")
    if kind not in ("planner", HIERARCHY, ROOMS, ANY_MAP):
        raise ValueError(
            f"{spec_path}: kind {kind!r}; this code reads 'planner', {HIERARCHY!r}, {ROOMS!r} "
            f"and {ANY_MAP!r}"
        )
    if kind == ROOMS:
        return _load_rooms(spec, arrays, metadata, npz, spec_path)
    if kind == HIERARCHY:
        return _load_hierarchy(spec, arrays, metadata, npz, spec_path)
    config = models.config_from_dict(spec["model"])
    template = jax.eval_shape(
        lambda: models.make(config).init(jax.random.key(0), tuple(spec["grid_shape"]))
    )
    params = _unflatten(template, arrays, "", npz, spec_path)
    if kind == ANY_MAP:
        options = ClusterOptions(ClusterConfig(**spec["clusters"]))
        return HierarchyPlanner(options, config, params, metadata=metadata)
    return Planner(config, params, bool(spec["options"]), metadata)


def _load_hierarchy(spec: dict, arrays: dict, metadata: dict, npz, spec_path) -> HierarchyPlanner:
    """A four-rooms HierarchyPlanner from its json ``spec`` and its npz ``arrays``."""
    size = int(spec["size"])
    if any(not k.startswith(tuple(f"{lv}/" for lv in LEVELS)) for k in arrays):
        raise ValueError(f"{npz}: expected only sub/ and meta/ arrays (a hierarchy)")
    levels = {}
    for level in LEVELS:
        d = spec[f"{level}_model"]
        if d is None:  # the exact level
            if any(k.startswith(f"{level}/") for k in arrays):
                raise ValueError(f"{npz}: {level}/ arrays, but {spec_path} says an exact {level}")
            levels[level] = (None, None)
            continue
        config = models.config_from_dict(d)
        if level == "sub":  # the 9 stacked parameter sets
            init = functools.partial(
                hier.init_subcontrollers, config=config, size=size, init="random"
            )
        else:
            init = functools.partial(models.make(config).init, grid_shape=(size, size))
        template = jax.eval_shape(lambda init=init: init(jax.random.key(0)))
        params = _unflatten(template, arrays, f"{level}/", npz, spec_path)
        levels[level] = (config, params)
    return HierarchyPlanner.four_rooms(
        *levels["sub"], *levels["meta"], size=size, option_cap=int(spec["option_cap"]),
        metadata=metadata,
    )  # fmt: skip


def _load_rooms(spec: dict, arrays: dict, metadata: dict, npz, spec_path) -> HierarchyPlanner:
    """A rooms-world HierarchyPlanner from its json ``spec`` and its npz ``arrays`` (``sub/``)."""
    n = int(spec["room_size"])
    config, params = None, None
    if spec["sub_model"] is not None:
        config = models.config_from_dict(spec["sub_model"])
        template = jax.eval_shape(
            lambda: rooms_controller.init_subcontroller(jax.random.key(0), config, n)
        )
        params = _unflatten(template, arrays, "sub/", npz, spec_path)
    return HierarchyPlanner.rooms(
        config, params, room_size=n, mode=spec["mode"], door_slots=int(spec["door_slots"]),
        option_cap=int(spec["option_cap"]), metadata=metadata,
    )  # fmt: skip


__all__ = ["ANY_MAP", "FOLDER", "HIERARCHY", "LEVELS", "ROOMS", "load", "names", "save"]
