"""Orbax checkpoints of a training run, one per epoch, tied to the run's full config and verified
by a content checksum.

Every saved step gets a SHA-256 of its arrays (:func:`vin_jax.integrity.tree_digest`)
written beside it. A restore checks it: a step that cannot be read or whose arrays changed is
reported (logged with its path) and skipped, and the newest step that verifies is used, so a
corrupt or half-written latest checkpoint falls back to the previous good one.
"""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path
from typing import Any

import jax
import orbax.checkpoint as ocp

from vin_jax.integrity import read_json, tree_digest, write_json_atomic

log = logging.getLogger(__name__)

DIGEST_FILE = "vin_jax_digest.json"  # inside each step's folder, beside orbax's files


class CheckpointError(ValueError):
    """No checkpoint in a folder can be read and verified."""


class Manager:
    """Saves and restores ``TrainState``-like pytrees under ``directory``, one step per epoch.

    The run's config is written beside the checkpoints; restoring under a different config raises
    a ValueError that says what differs (instead of a shape error deep inside orbax). A key the
    saved config lacks whose new value is None (a field added later, at its "off" default) is not
    a difference, so runs written before it stay resumable."""

    def __init__(self, directory: str | Path, config: dict, max_to_keep: int = 2):
        self.directory = Path(directory).absolute()
        self.directory.mkdir(parents=True, exist_ok=True)
        self.config = json.loads(json.dumps(config))
        cfg_file = self.directory / "run_config.json"
        if cfg_file.exists():
            saved = read_json(cfg_file, "checkpoint config")
            new = _strip_new_nones(self.config, saved)
            if new != saved:
                diff = _diff(saved, new)
                raise ValueError(
                    f"checkpoint: {self.directory} was written by another config ({diff}); "
                    f"use another run folder"
                )
        else:
            write_json_atomic(cfg_file, self.config)
        self._mngr = ocp.CheckpointManager(
            self.directory, options=ocp.CheckpointManagerOptions(max_to_keep=max_to_keep)
        )

    def latest_epoch(self) -> int | None:
        return self._mngr.latest_step()

    def save(self, epoch: int, state: Any) -> None:
        """Save ``state`` as step ``epoch`` and its content checksum beside it."""
        tree = _to_tree(state)
        self._mngr.save(epoch, args=ocp.args.StandardSave(tree))
        self._mngr.wait_until_finished()
        if jax.process_index() == 0:
            digest = {"sha256": tree_digest(tree), "leaves": len(tree)}
            write_json_atomic(self.directory / str(epoch) / DIGEST_FILE, digest)

    def restore(self, template: Any, epoch: int | None = None) -> tuple[Any, int]:
        """Restore into the structure of ``template`` (shapes and dtypes via ``jax.eval_shape``).

        ``epoch`` None: the newest step that reads and verifies; steps after it (corrupt ones)
        are deleted so the run continues from the good one. Raises :class:`CheckpointError`
        when none does (each step's problem named)."""
        abstract = jax.eval_shape(lambda: _to_tree(template))
        tree, found = restore_verified(self.directory, abstract, epoch)
        for bad in [s for s in saved_steps(self.directory) if s > found]:
            try:
                self._mngr.delete(bad)
            except Exception:  # a step orbax does not list (e.g. an emptied folder)
                shutil.rmtree(self.directory / str(bad), ignore_errors=True)
        self._mngr.reload()
        return _from_tree(template, tree), found

    def close(self) -> None:
        self._mngr.close()


def saved_steps(directory: str | Path) -> list[int]:
    """The step folders under ``directory`` (finished or not), newest first."""
    directory = Path(directory)
    if not directory.is_dir():
        return []
    return sorted((int(p.name) for p in directory.iterdir() if p.name.isdigit()), reverse=True)


def restore_verified(
    directory: str | Path, abstract: Any = None, epoch: int | None = None
) -> tuple[dict, int]:
    """``(tree, epoch)``: the newest step under ``directory`` (or step ``epoch``) whose arrays
    read and match their saved checksum; ``abstract`` gives shapes and dtypes (None: as saved).
    Reads only (nothing is written). A folder written before checksums existed (no step has
    one) is read unverified, with a warning."""
    directory = Path(directory).absolute()
    steps = saved_steps(directory) if epoch is None else [epoch]
    if not steps:
        raise CheckpointError(f"checkpoint: no checkpoint in {directory}")
    any_digest = any((directory / str(s) / DIGEST_FILE).exists() for s in steps)
    failures = []
    for s in steps:
        where = directory / str(s)
        try:
            with ocp.StandardCheckpointer() as reader:
                tree = reader.restore(where / "default", abstract)
        except Exception as e:  # orbax/tensorstore raise many types for a damaged step
            first = str(e).strip().splitlines()[0][:200] if str(e).strip() else ""
            failures.append(f"{where}: unreadable ({type(e).__name__}: {first})")
            continue
        digest_file = where / DIGEST_FILE
        if digest_file.exists():
            try:
                saved = read_json(digest_file, "checkpoint checksum")["sha256"]
            except (ValueError, KeyError, TypeError) as e:
                failures.append(f"{where}: damaged checksum file ({e})")
                continue
            if tree_digest(tree) != saved:
                failures.append(f"{where}: content checksum mismatch (the arrays changed on disk)")
                continue
        elif any_digest:
            failures.append(f"{where}: no checksum file (an interrupted save)")
            continue
        else:
            log.warning("checkpoint %s: written without a checksum; read unverified", where)
        for f in failures:
            log.warning("checkpoint skipped: %s", f)
        if failures:
            log.warning("checkpoint: using epoch %d, the newest that verifies (%s)", s, where)
        return tree, s
    raise CheckpointError(
        f"checkpoint: no usable checkpoint in {directory}: "
        + "; ".join(failures)
        + ". Start the run again in a new folder (or without --resume)"
    )


def _to_tree(state):
    leaves, _ = jax.tree.flatten(state)
    return {f"{i:05d}": leaf for i, leaf in enumerate(leaves)}


def _from_tree(template, tree):
    treedef = jax.tree.structure(template)
    return jax.tree.unflatten(treedef, [tree[k] for k in sorted(tree)])


def _strip_new_nones(new: dict, saved: dict) -> dict:
    """``new`` without the keys that ``saved`` lacks and whose value is None (recursively)."""
    out = {}
    for k, v in new.items():
        if k not in saved and v is None:
            continue
        if isinstance(v, dict) and isinstance(saved.get(k), dict):
            v = _strip_new_nones(v, saved[k])
        out[k] = v
    return out


def _diff(a: dict, b: dict, prefix: str = "") -> str:
    for k in sorted(set(a) | set(b)):
        if a.get(k) != b.get(k):
            if isinstance(a.get(k), dict) and isinstance(b.get(k), dict):
                return _diff(a[k], b[k], f"{prefix}{k}.")
            return f"{prefix}{k}: {a.get(k)!r} != {b.get(k)!r}"
    return "no difference"
