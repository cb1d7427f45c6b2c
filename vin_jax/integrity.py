"""Content checksums of saved pytrees and atomic file writes, so that a corrupt checkpoint or a
half-written run file is detected (and skipped) instead of being trained on."""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import jax
import numpy as np


def tree_digest(tree: Any) -> str:
    """SHA-256 over every leaf of ``tree``: its path, dtype, shape and bytes (hex string).

    Two trees have the same digest exactly when they hold the same arrays under the same names;
    a changed byte, shape, dtype or key changes it.

    Args:
      tree: a pytree of arrays (JAX or NumPy; device arrays are fetched).

    Returns:
      str, the SHA-256 digest in hex (64 characters).
    """
    h = hashlib.sha256()
    for path, leaf in jax.tree_util.tree_flatten_with_path(tree)[0]:
        a = np.ascontiguousarray(np.asarray(jax.device_get(leaf)))
        h.update(jax.tree_util.keystr(path).encode())
        h.update(f"|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike, mode: str = "w") -> Iterator[IO]:
    """Open a temporary file beside ``path`` (``.NAME.*.tmp``) for writing, renamed onto it.

    On a clean exit it is flushed, synced and renamed onto ``path``, so a reader never sees half a
    file. An exception removes it; a killed process leaves it for
    :func:`remove_stale_temporaries`. The file gets the permissions of a plain ``open`` (0666 less
    the umask), not mkstemp's 0600.

    Args:
      path: the file to write (its folder must exist).
      mode: the ``open`` mode, ``"w"`` (text, default) or ``"wb"`` (bytes).

    Yields:
      The open temporary file object.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, mode) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def remove_stale_temporaries(path: str | os.PathLike, older_than: float = 600.0) -> None:
    """Delete the temporary files of :func:`atomic_open` for ``path`` left by a killed write.

    Args:
      path: the file whose temporaries (``.NAME.*.tmp`` beside it) are removed.
      older_than: float, seconds since a temporary's last change for it to count as stale.
    """
    path = Path(path).absolute()
    if not path.parent.is_dir():
        return
    now = time.time()
    for tmp in path.parent.glob(f".{path.name}.*.tmp"):
        try:
            if now - tmp.stat().st_mtime > older_than:
                tmp.unlink()
        except OSError:
            pass


def write_atomic(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` to ``path`` through :func:`atomic_open`.

    Args:
      path: the file to write.
      text: str, its whole content.
    """
    with atomic_open(path) as f:
        f.write(text)


def strict_json(obj: Any) -> Any:
    """``obj`` as strict-JSON-ready Python values: what :func:`dumps` writes.

    Every NaN or infinite float (Python or NumPy) is replaced by None and NumPy scalars and arrays
    are made Python values (tuples become lists).

    Args:
      obj: a JSON-like value: dicts, lists, tuples, numbers, strings, NumPy or JAX arrays.

    Returns:
      The converted value.
    """
    if isinstance(obj, dict):
        return {k: strict_json(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [strict_json(v) for v in obj]
    if isinstance(obj, np.ndarray | jax.Array):
        return strict_json(np.asarray(obj).tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


def dumps(obj: Any, **kwargs: Any) -> str:
    """Standard JSON (``json.dumps`` with ``allow_nan=False``) of :func:`strict_json` of ``obj``.

    A NaN or infinite float is written as ``null``, so every JSON reader takes the file (Python's
    default writes ``NaN``).

    Args:
      obj: a JSON-like value (see :func:`strict_json`).
      **kwargs: passed to ``json.dumps`` (``indent``, ``sort_keys``, ...).

    Returns:
      str, the JSON text.
    """
    return json.dumps(strict_json(obj), allow_nan=False, **kwargs)


def write_json_atomic(path: str | os.PathLike, obj: Any) -> None:
    """Write ``obj`` as indented, key-sorted strict JSON (:func:`dumps`), atomically.

    Args:
      path: the file to write.
      obj: a JSON-like value (see :func:`strict_json`).
    """
    write_atomic(path, dumps(obj, indent=2, sort_keys=True) + "\n")


def read_json(path: str | os.PathLike, what: str) -> Any:
    """``json.load`` whose errors name the file, what it is, and what to do.

    Args:
      path: the JSON file to read.
      what: what the file is, the start of the error messages (e.g. ``"checkpoint"``).

    Returns:
      The parsed JSON value.
    """
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"{what}: {path} does not exist") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(
            f"{what}: {path} is not valid JSON ({e}); the file is damaged: restore it, or delete "
            f"the run folder and start the run again"
        ) from None
