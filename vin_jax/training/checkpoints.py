"""Orbax checkpoints of a training run, one per epoch, tied to the run's full config."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import jax
import orbax.checkpoint as ocp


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
            saved = json.loads(cfg_file.read_text())
            new = _strip_new_nones(self.config, saved)
            if new != saved:
                diff = _diff(saved, new)
                raise ValueError(
                    f"checkpoint: {self.directory} was written by another config ({diff}); "
                    f"use another run folder"
                )
        else:
            cfg_file.write_text(json.dumps(self.config, indent=2))
        self._mngr = ocp.CheckpointManager(
            self.directory, options=ocp.CheckpointManagerOptions(max_to_keep=max_to_keep)
        )

    def latest_epoch(self) -> int | None:
        return self._mngr.latest_step()

    def save(self, epoch: int, state: Any) -> None:
        self._mngr.save(epoch, args=ocp.args.StandardSave(_to_tree(state)))
        self._mngr.wait_until_finished()

    def restore(self, template: Any, epoch: int | None = None) -> tuple[Any, int]:
        """Restore into the structure of ``template`` (shapes and dtypes via ``jax.eval_shape``)."""
        epoch = self.latest_epoch() if epoch is None else epoch
        if epoch is None:
            raise ValueError(f"checkpoint: no checkpoint in {self.directory}")
        abstract = jax.eval_shape(lambda: _to_tree(template))
        tree = self._mngr.restore(epoch, args=ocp.args.StandardRestore(abstract))
        return _from_tree(template, tree), epoch

    def close(self) -> None:
        self._mngr.close()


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
