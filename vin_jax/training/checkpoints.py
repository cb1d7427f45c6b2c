"""Orbax checkpoints of a training run, one per epoch, tied to the run's full config and verified
by a content checksum.

A step holds the training state as a nested dict named by the state's pytree paths
(:func:`named_tree`), e.g. ``{"params": {"h": {"kernel": ...}, ...}, "opt_state": {"1": {"0":
{"count": ..., "mu": {...}, "nu": {...}}}}, "step": ...}``, so plain orbax reads it by name
without a template. Beside it, ``DIGEST_FILE`` records the layout's version (``"format"``) and a
SHA-256 of its arrays (:func:`vin_jax.integrity.tree_digest`). A restore checks the checksum: a
step that cannot be read or whose arrays changed is reported (logged with its path) and skipped,
and the newest step that verifies is used, so a corrupt or half-written latest checkpoint falls
back to the previous good one.

Format 1 (vin_jax before named checkpoints) stored the state's leaves under positional keys
``"00000"``, ``"00001"``, ...; such steps are still read (by the order of their arrays, with a
warning), a step in a format newer than :data:`FORMAT` is refused.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import re
import shutil
import sys
from pathlib import Path
from typing import Any, NamedTuple

import jax
import numpy as np
import orbax.checkpoint as ocp

from vin_jax.integrity import read_json, tree_digest, write_json_atomic

log = logging.getLogger(__name__)

RUN_CONFIG = "run_config.json"  # the run's config, beside the step folders
DIVERGED_FILE = "diverged.json"  # a stopped run's divergences (see Manager.record_divergence)
DIGEST_FILE = "vin_jax_digest.json"  # inside each step's folder, beside orbax's files
FORMAT = 2  # the layout this version writes: 2 named trees; 1 positional keys "00000", ...
LEGACY = 1
_POSITIONAL = re.compile(r"\d{5}")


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
        cfg_file = self.directory / RUN_CONFIG
        if cfg_file.exists():
            saved = read_json(cfg_file, "checkpoint config")
            diff = config_difference(saved, self.config)
            if diff is not None:
                self._rerun_after_divergence(saved, diff)
        else:
            write_json_atomic(cfg_file, self.config)
        with _quiet_orbax_metadata_errors():
            self._mngr = ocp.CheckpointManager(
                self.directory, options=ocp.CheckpointManagerOptions(max_to_keep=max_to_keep)
            )

    def _rerun_after_divergence(self, saved: dict, diff: str) -> None:
        """Accept a config that differs from the saved one only by a lower
        ``train.learning_rate`` when the saved run diverged (:meth:`record_divergence`): the
        diverged attempt's steps are deleted, the new config replaces the saved one, and the
        run starts over. Any other difference is a ValueError saying what differs."""
        record_file = self.directory / DIVERGED_FILE
        old_lr, new_lr = _learning_rate(saved), _learning_rate(self.config)
        same_otherwise = (
            old_lr is not None
            and new_lr is not None
            and config_difference(_with_learning_rate(saved, new_lr), self.config) is None
        )
        if not record_file.exists() or not same_otherwise:
            raise ValueError(
                f"checkpoint: {self.directory} was written by another config ({diff}); "
                f"use another run folder (--out), or delete {self.directory.parent} to start it "
                f"again"
            )
        if not new_lr < old_lr:
            raise ValueError(
                f"checkpoint: the run in {self.directory} diverged with learning_rate {old_lr:g} "
                f"(see {record_file}); rerun it with a learning rate below {old_lr:g}, not "
                f"{new_lr:g}"
            )
        log.warning(
            "checkpoint: %s diverged with learning_rate %g (recorded in %s); starting it again "
            "from scratch with learning_rate %g",
            self.directory, old_lr, record_file, new_lr,
        )  # fmt: skip
        for step in saved_steps(self.directory):
            shutil.rmtree(self.directory / str(step), ignore_errors=True)
        if jax.process_index() == 0:
            write_json_atomic(self.directory / RUN_CONFIG, self.config)

    def record_divergence(self, what: str, epoch: int) -> Path:
        """Append ``what`` (the stop's message) and the learning rate to :data:`DIVERGED_FILE`.

        The folder then accepts a rerun with a lower one. Only process 0 writes.

        Args:
          what: the stop's message.
          epoch: the epoch (1-based) the run stopped in.

        Returns:
          Path of the divergence record (:data:`DIVERGED_FILE` in the checkpoints folder).
        """
        path = self.directory / DIVERGED_FILE
        if jax.process_index() == 0:
            events = read_json(path, "divergence record") if path.exists() else []
            events = events if isinstance(events, list) else [events]
            events.append(
                {"what": what, "epoch": epoch, "learning_rate": _learning_rate(self.config)}
            )
            write_json_atomic(path, events)
        return path

    def latest_epoch(self) -> int | None:
        """The newest saved step orbax lists, or None if there is none.

        Returns:
          int (an epoch, 1-based) or None.
        """
        return self._mngr.latest_step()

    def save(self, epoch: int, state: Any) -> None:
        """Save ``state`` as step ``epoch`` (a :func:`named_tree`), with its format and checksum.

        Args:
          epoch: the step's number, the epochs done (1-based).
          state: the pytree to save (a ``TrainState``).
        """
        tree = named_tree(state)
        self._mngr.save(epoch, args=ocp.args.StandardSave(tree))
        self._mngr.wait_until_finished()
        if jax.process_index() == 0:
            digest = {
                "format": FORMAT,
                "sha256": tree_digest(tree),
                "leaves": len(jax.tree.leaves(tree)),
            }
            write_json_atomic(self.directory / str(epoch) / DIGEST_FILE, digest)

    def restore(self, template: Any, epoch: int | None = None) -> tuple[Any, int]:
        """Restore into the structure of ``template`` (shapes and dtypes via ``jax.eval_shape``).

        Steps after the one restored (corrupt ones) are deleted so the run continues from the good
        one. A format-1 step (positional keys) is read by the order of its arrays; the run's next
        steps are saved named.

        Args:
          template: a pytree of the saved state's structure (e.g. the initial ``TrainState``).
          epoch: the step to restore; None: the newest step that reads and verifies.

        Returns:
          ``(state, epoch)``: ``template``'s structure with host (NumPy) leaves, and the restored
          step's epoch.

        Raises:
          CheckpointError: no step reads and verifies (each step's problem named).
        """
        saved = restore_verified(self.directory, jax.eval_shape(lambda: template), epoch)
        # Host arrays: the caller places them on its own mesh, whatever topology saved them.
        saved = saved._replace(tree=jax.tree.map(np.asarray, saved.tree))
        for bad in [s for s in saved_steps(self.directory) if s > saved.epoch]:
            try:
                self._mngr.delete(bad)
            except Exception:  # a step orbax does not list (e.g. an emptied folder)
                shutil.rmtree(self.directory / str(bad), ignore_errors=True)
        with _quiet_orbax_metadata_errors():
            self._mngr.reload()
        if saved.format == LEGACY:
            log.warning(
                "checkpoint %s: written by an older vin_jax with positional keys; read by the "
                "order of its arrays (the run's next checkpoints are saved with names)",
                self.directory / str(saved.epoch),
            )
            return from_positional_tree(template, saved.tree), saved.epoch
        return from_named_tree(template, saved.tree), saved.epoch

    def close(self) -> None:
        self._mngr.close()


class Saved(NamedTuple):
    """A verified step: its tree as saved, its epoch and its :data:`FORMAT` version."""

    tree: dict
    epoch: int
    format: int


class _Skip(Exception):
    """A step that cannot be used (the message names it and why). ``damage``: the step is
    damaged or half-written (training again fixes it), not a step of another state."""

    def __init__(self, message: str, damage: bool = True):
        super().__init__(message)
        self.damage = damage


def saved_steps(directory: str | Path) -> list[int]:
    """The step folders under ``directory`` (finished or not), newest first.

    Args:
      directory: the checkpoints folder.

    Returns:
      list of int step numbers, descending (empty if ``directory`` is not a folder).
    """
    directory = Path(directory)
    if not directory.is_dir():
        return []
    return sorted((int(p.name) for p in directory.iterdir() if p.name.isdigit()), reverse=True)


def restore_verified(
    directory: str | Path, abstract: Any = None, epoch: int | None = None
) -> Saved:
    """The newest step under ``directory`` (or step ``epoch``) whose arrays match their checksum.

    Reads only (nothing is written). A folder written before checksums existed (no step has one)
    is read unverified, with a warning.

    Args:
      directory: the checkpoints folder.
      abstract: the live state's structure with shapes and dtypes (e.g. from ``jax.eval_shape``);
        None: read as saved.
      epoch: the step to read (a saved epoch); None: the newest that verifies.

    Returns:
      :class:`Saved`: ``tree`` as saved (a :func:`named_tree` for format 2, a dict of positional
      keys for format 1), ``epoch`` and ``format``.

    Raises:
      CheckpointError: no step is usable, ``epoch`` is not a saved one, or a step is in a newer
        format.
    """
    directory = Path(directory).absolute()
    existing = saved_steps(directory)
    if epoch is not None:
        check_epoch(epoch, existing, directory)
    steps = existing if epoch is None else [int(epoch)]
    if not steps:
        raise CheckpointError(f"checkpoint: no checkpoint in {directory}")
    any_digest = any((directory / str(s) / DIGEST_FILE).exists() for s in existing)
    failures: list[_Skip] = []
    for s in steps:
        where = directory / str(s)
        try:
            tree, fmt = _read_step(where, abstract, any_digest)
        except _Skip as e:
            failures.append(e)
            continue
        for f in failures:
            log.warning("checkpoint skipped: %s", f)
        if failures:
            log.warning("checkpoint: using epoch %d, the newest that verifies (%s)", s, where)
        return Saved(tree, s, fmt)
    reasons = "; ".join(str(f) for f in failures)
    if epoch is not None:
        others = [s for s in existing if s != epoch]
        raise CheckpointError(
            f"checkpoint: epoch {epoch} in {directory} cannot be used: {reasons}; the other "
            f"saved epochs: {sorted(others) or 'none'} (epoch=None: the newest that verifies)"
        )
    if all(f.damage for f in failures):  # damaged or half-written: training again fixes it
        raise CheckpointError(
            f"checkpoint: no usable checkpoint in {directory}: {reasons}. To train the run "
            f"again from scratch, delete {directory} (rm -r {directory}); or use another run "
            "folder (--out)"
        )
    raise CheckpointError(
        f"checkpoint: no checkpoint in {directory} fits: {reasons}. The checkpoints are not "
        "damaged (keep them): read them with the vin_jax version and config that wrote them, "
        "or train in another run folder (--out)"
    )


def check_epoch(epoch: Any, existing: list[int], directory: Path) -> None:
    """Refuse ``epoch`` unless it is an int (not a bool, str or float) among the saved epochs.

    Args:
      epoch: the epoch asked for.
      existing: the saved epochs (:func:`saved_steps`).
      directory: the checkpoints folder, named in the message.

    Raises:
      CheckpointError: (a ValueError) naming ``epoch`` and listing the saved epochs.
    """
    if isinstance(epoch, bool) or not isinstance(epoch, int | np.integer):
        raise CheckpointError(
            f"epoch: expected an int (a saved epoch) or None (the newest), got {epoch!r} "
            f"({type(epoch).__name__})"
        )
    if int(epoch) not in existing:
        saved = sorted(existing)
        raise CheckpointError(
            f"epoch: no checkpoint of epoch {int(epoch)} in {directory}; "
            + (f"the saved epochs are {saved}" if saved else "it holds no checkpoint")
        )


def _read_step(where: Path, abstract: Any, any_digest: bool) -> tuple[dict, int]:
    """``(tree, format)`` of the step folder ``where``, verified; raises :class:`_Skip`."""
    digest = None
    digest_file = where / DIGEST_FILE
    if digest_file.exists():
        try:
            digest = read_json(digest_file, "checkpoint checksum")
            recorded = int(digest.get("format", LEGACY))  # written before formats: 1
            if not isinstance(digest["sha256"], str):
                raise TypeError(f"sha256 is {digest['sha256']!r}")
        except (ValueError, KeyError, TypeError, AttributeError) as e:
            raise _Skip(f"{where}: damaged checksum file ({e})") from None
    elif any_digest:
        raise _Skip(f"{where}: no checksum file (an interrupted save)")
    else:
        recorded = FORMAT
    try:
        with _lenient_event_loops():
            saved_meta = _saved_metadata(where / "default")
    except Exception as e:  # orbax/tensorstore raise many types for a damaged step
        raise _Skip(f"{where}: unreadable ({_first_line(e)})") from None
    names = _flat_names(saved_meta)
    fmt = LEGACY if names and all(_POSITIONAL.fullmatch(n) for n in names) else recorded
    if fmt > FORMAT:
        raise CheckpointError(
            f"checkpoint: {where} was written by a newer vin_jax (checkpoint format {fmt}; this "
            f"one reads formats up to {FORMAT}); read it with that version"
        )
    if abstract is not None:
        target = positional_tree(abstract) if fmt == LEGACY else named_tree(abstract)
        _check_names(where, fmt, names, _flat_names(target))
    else:
        target = saved_meta  # read as saved: the arrays' shapes and dtypes from the step
    target = _on_this_process(target)
    _quiet_dead_loop_callbacks()
    try:
        with (
            _lenient_event_loops(),
            ocp.StandardCheckpointer() as reader,
            _quiet_orbax_metadata_errors(),
        ):
            tree = reader.restore(where / "default", target)
    except Exception as e:  # orbax/tensorstore raise many types for a damaged step
        raise _Skip(f"{where}: unreadable ({_first_line(e)})") from None
    if digest is not None:
        if tree_digest(tree) != digest["sha256"]:
            raise _Skip(f"{where}: content checksum mismatch (the arrays changed on disk)")
    else:
        log.warning("checkpoint %s: written without a checksum; read unverified", where)
    return tree, fmt


# A damaged step makes orbax's restore fail on its first unreadable array while tensorstore still
# reads the others; orbax then closes its event loop, and each of those reads, finishing, calls
# back into the closed loop. Python reports every such callback as an unraisable
# "RuntimeError: Event loop is closed" traceback (17 for a VIN's state), after the step was
# already reported and skipped. Only that exact exception, raised by asyncio's closed-loop check,
# is dropped (logged at DEBUG); every other unraisable exception goes to the previous hook.
def _is_dead_loop_callback(unraisable) -> bool:
    return _is_dead_loop_error(unraisable.exc_type, unraisable.exc_value, unraisable.exc_traceback)


def _is_dead_loop_error(exc_type, exc_value, tb) -> bool:
    if exc_type is not RuntimeError or str(exc_value) != "Event loop is closed":
        return False
    while tb is not None and tb.tb_next is not None:
        tb = tb.tb_next
    return tb is not None and tb.tb_frame.f_code.co_name == "_check_closed"


def _quiet_dead_loop_callbacks() -> None:
    """Install (once) the ``sys.unraisablehook`` filter described above, and the same filter on
    ``sys.excepthook``: tensorstore's callback threads print such an error with ``PyErr_Print``
    (which calls ``sys.excepthook``) when the read of a restored step that was skipped ends
    after orbax closed its loop (about 15 tracebacks for a VIN's parameters read alone by
    :func:`vin_jax.restore_run`)."""
    previous = sys.unraisablehook
    if not getattr(previous, "_vin_jax_dead_loop_filter", False):

        def hook(unraisable):
            if _is_dead_loop_callback(unraisable):
                log.debug("dropped a tensorstore callback into orbax's closed event loop")
                return
            previous(unraisable)

        hook._vin_jax_dead_loop_filter = True  # type: ignore[attr-defined]
        sys.unraisablehook = hook
    previous_except = sys.excepthook
    if not getattr(previous_except, "_vin_jax_dead_loop_filter", False):

        def excepthook(exc_type, exc_value, tb):
            if _is_dead_loop_error(exc_type, exc_value, tb):
                log.debug("dropped a tensorstore callback into orbax's closed event loop")
                return
            previous_except(exc_type, exc_value, tb)

        excepthook._vin_jax_dead_loop_filter = True  # type: ignore[attr-defined]
        sys.excepthook = excepthook


class _LenientLoop(asyncio.SelectorEventLoop):
    """An event loop that drops a thread's callback once it is closed: tensorstore's reads of a
    damaged step still in flight when orbax's restore fails and closes its loop call back into
    it from C++ threads, which print each ``RuntimeError("Event loop is closed")`` themselves
    (no Python hook sees them)."""

    def call_soon_threadsafe(self, callback, *args, context=None):
        if self.is_closed():
            log.debug("dropped a tensorstore callback into orbax's closed event loop")
            return None
        return super().call_soon_threadsafe(callback, *args, context=context)


class _LenientPolicy(asyncio.DefaultEventLoopPolicy):
    def new_event_loop(self) -> asyncio.AbstractEventLoop:
        return _LenientLoop()


@contextlib.contextmanager
def _lenient_event_loops():
    r"""The loops orbax makes while the block runs are :class:`_LenientLoop`\ s."""
    previous = asyncio.get_event_loop_policy()
    asyncio.set_event_loop_policy(_LenientPolicy())
    try:
        yield
    finally:
        asyncio.set_event_loop_policy(previous)


class _DropOrbaxMetadataErrors(logging.Filter):
    """Orbax logs ERROR "Failed to read Metadata file" for a step whose metadata is damaged; the
    step is reported by vin_jax's own warning (one line per skipped step)."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not record.getMessage().startswith("Failed to read Metadata file")


@contextlib.contextmanager
def _quiet_orbax_metadata_errors():
    absl_log, f = logging.getLogger("absl"), _DropOrbaxMetadataErrors()
    absl_log.addFilter(f)
    try:
        yield
    finally:
        absl_log.removeFilter(f)


def _saved_metadata(item_dir: Path) -> Any:
    """The tree of array metadata (shapes, dtypes) saved in an orbax item folder."""
    handler = ocp.StandardCheckpointHandler()
    try:
        with _quiet_orbax_metadata_errors():
            meta = handler.metadata(item_dir)
    finally:
        handler.close()
    return getattr(meta, "tree", meta)


def _saved_names(item_dir: Path) -> list[str]:
    """The ``/``-joined names of the arrays saved in an orbax item folder (its metadata only)."""
    return _flat_names(_saved_metadata(item_dir))


def _on_this_process(tree: Any) -> Any:
    """``tree``'s leaves (anything with ``shape`` and ``dtype``) as restore targets on this
    process's first local device. A step keeps the shardings it was saved with (e.g. replicated
    over the 2 devices of a 2-process job), which orbax refuses to read under another topology;
    with explicit single-device targets a step saved by N processes restores in M (the training
    loop then places the state on its own mesh), as orbax's restore-with-an-abstract-target
    examples do."""
    device = jax.sharding.SingleDeviceSharding(jax.local_devices()[0])
    return jax.tree.map(
        lambda x: jax.ShapeDtypeStruct(tuple(x.shape), x.dtype, sharding=device), tree
    )


def _flat_names(tree: Any) -> list[str]:
    return ["/".join(_key_name(k) for k in path) for path, _ in _flatten(tree)]


def _check_names(where: Path, fmt: int, saved: list[str], wanted: list[str]) -> None:
    """Raise :class:`_Skip` saying how the step's arrays differ from the live state's."""
    if sorted(saved) == sorted(wanted):
        return
    if fmt == LEGACY:
        raise _Skip(
            f'{where}: written by an older vin_jax with positional keys ("00000", ...) and its '
            f"{len(saved)} arrays do not fit this state's {len(wanted)}; train the run again in a "
            f"new folder, or resume it with the vin_jax version that wrote it",
            damage=False,
        )
    missing, extra = sorted(set(wanted) - set(saved)), sorted(set(saved) - set(wanted))
    raise _Skip(
        f"{where}: holds other arrays than this state (missing {missing[:3]}, "
        f"unexpected {extra[:3]})",
        damage=False,
    )


def _first_line(e: Exception) -> str:
    first = str(e).strip().splitlines()[0][:200] if str(e).strip() else ""
    return f"{type(e).__name__}: {first}"


def _flatten(tree: Any) -> list:
    return jax.tree_util.tree_flatten_with_path(tree)[0]


def _key_name(key: Any) -> str:
    """One step of a pytree path as a name: a dict key, an attribute or a sequence index."""
    if isinstance(key, jax.tree_util.DictKey):
        return str(key.key)
    if isinstance(key, jax.tree_util.GetAttrKey):
        return key.name
    if isinstance(key, jax.tree_util.SequenceKey):
        return str(key.idx)
    if isinstance(key, jax.tree_util.FlattenedIndexKey):
        return str(key.key)
    return str(key)


def named_tree(state: Any) -> dict:
    """``state`` as a nested dict whose keys are its pytree path names.

    Path names are dict keys, NamedTuple and dataclass fields, and sequence indices as strings;
    subtrees without leaves are left out.

    Args:
      state: any pytree (a ``TrainState``).

    Returns:
      A nested dict of str keys with ``state``'s leaves.

    Raises:
      ValueError: a leaf at the root, an empty, ``.`` or ``/`` name, or two paths with the same
        names.
    """
    out: dict = {}
    for path, leaf in _flatten(state):
        names = [_key_name(k) for k in path]
        if not names or any(not n or "." in n or "/" in n for n in names):
            raise ValueError(f"checkpoint: cannot name the state's leaf at {names or 'the root'}")
        node = out
        for n in names[:-1]:
            node = node.setdefault(n, {})
            if not isinstance(node, dict):
                raise ValueError(f"checkpoint: two leaves of the state are named {names}")
        if names[-1] in node:
            raise ValueError(f"checkpoint: two leaves of the state are named {names}")
        node[names[-1]] = leaf
    return out


def from_named_tree(template: Any, tree: dict) -> Any:
    """The leaves of a :func:`named_tree` put back into the structure of ``template``.

    Args:
      template: a pytree of the wanted structure (its leaves are not read).
      tree: a nested dict from :func:`named_tree` (e.g. a restored step).

    Returns:
      ``template``'s structure with ``tree``'s leaves.

    Raises:
      CheckpointError: ``tree`` lacks an array of ``template`` or holds one that ``template`` has
        not (naming the first few).
    """
    paths, treedef = jax.tree_util.tree_flatten_with_path(template)
    wanted = ["/".join(_key_name(k) for k in path) for path, _ in paths]
    saved = _flat_names(tree)
    missing, extra = sorted(set(wanted) - set(saved)), sorted(set(saved) - set(wanted))
    if missing or extra:
        raise CheckpointError(
            f"checkpoint: the saved arrays are not the state's (missing {missing[:3]}, "
            f"unexpected {extra[:3]})"
        )
    leaves = []
    for path, _ in paths:
        node: Any = tree
        for k in path:
            node = node[_key_name(k)]
        leaves.append(node)
    return jax.tree.unflatten(treedef, leaves)


def positional_tree(state: Any) -> dict:
    """Format 1: ``state``'s leaves under the keys ``"00000"``, ``"00001"``, ... in order.

    Args:
      state: any pytree.

    Returns:
      A flat dict of five-digit str keys, in leaf order.
    """
    return {f"{i:05d}": leaf for i, leaf in enumerate(jax.tree.leaves(state))}


def from_positional_tree(template: Any, tree: dict) -> Any:
    """A format-1 tree put back into the structure of ``template`` (its leaves in key order).

    Args:
      template: a pytree of the wanted structure (its leaves are not read).
      tree: a flat dict of positional keys (:func:`positional_tree`), as many as ``template``'s
        leaves.

    Returns:
      ``template``'s structure with ``tree``'s leaves.
    """
    treedef = jax.tree.structure(template)
    return jax.tree.unflatten(treedef, [tree[k] for k in sorted(tree)])


def config_difference(saved: dict, new: dict) -> str | None:
    """The first difference between a run's saved config and ``new``, or None.

    A key ``saved`` lacks whose new value is None (a field added later, at its "off" default) is
    not a difference.

    Args:
      saved: the config the run folder holds (JSON dicts).
      new: the config to compare (made JSON-able first).

    Returns:
      ``"key.sub: old != new"`` for the first differing key, or None if they agree.
    """
    new = _strip_new_nones(json.loads(json.dumps(new)), saved)
    return None if new == saved else _diff(saved, new)


def _learning_rate(config: dict) -> float | None:
    train = config.get("train")
    lr = train.get("learning_rate") if isinstance(train, dict) else None
    return float(lr) if isinstance(lr, int | float) and not isinstance(lr, bool) else None


def _with_learning_rate(config: dict, lr: float) -> dict:
    return {**config, "train": {**config["train"], "learning_rate": lr}}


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
