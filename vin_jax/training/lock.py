"""One writer per run folder: an OS file lock held while a run trains, resumes or is exported.

:func:`hold` takes an exclusive ``fcntl.flock`` on ``LOCK_FILE`` inside the run folder and writes
the holder's process id, host and purpose into it. The kernel releases the lock when the holder
closes it or dies (``kill -9`` included), so a lock file left by a dead process is free: no stale
lock needs deleting by hand (a holder that exits normally removes the file). A second writer is
refused at once with :class:`RunLocked`, naming the holder's process id. An export holds the lock
as a reader (``reader=True``): it keeps training out while it reads, and reads a folder it cannot
write to without one.

In a multi-process JAX job every process locks its own file (``LOCK_FILE`` for process 0,
``LOCK_FILE.<index>`` for the others): the processes of one job do not refuse each other, while a
second job on the same folder is refused in each of its processes.

:func:`clean_stale_tmp` removes the temporary folders an interrupted orbax save leaves under
``checkpoints/`` (``*.orbax-checkpoint-tmp*``); training calls it once the lock is held, when no
other writer can be saving.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import logging
import os
import shutil
import socket
import time
from collections.abc import Iterator
from pathlib import Path

log = logging.getLogger(__name__)

LOCK_FILE = ".vin_jax.lock"
TMP_GLOB = "*.orbax-checkpoint-tmp*"


class RunLocked(RuntimeError):
    """Another live process holds the run folder's lock."""


def lock_path(run_dir: str | Path, process_index: int = 0) -> Path:
    """The lock file of process ``process_index`` of a job writing ``run_dir``.

    Args:
      run_dir: the run folder.
      process_index: the process's index in its JAX job (``jax.process_index()``).

    Returns:
      Path, ``run_dir / LOCK_FILE`` for process 0, ``run_dir / f"{LOCK_FILE}.{i}"`` for process i.
    """
    name = LOCK_FILE if process_index == 0 else f"{LOCK_FILE}.{process_index}"
    return Path(run_dir) / name


def holder(path: str | Path) -> dict:
    """What the lock file ``path`` says about its holder.

    Args:
      path: the lock file (:func:`lock_path`).

    Returns:
      dict with ``pid``, ``host``, ``what`` and ``since``; empty when the file says nothing
      readable (or is missing).
    """
    try:
        info = json.loads(Path(path).read_text() or "{}")
    except (OSError, ValueError):
        return {}
    return info if isinstance(info, dict) else {}


@contextlib.contextmanager
def hold(
    run_dir: str | Path, what: str = "training", process_index: int = 0, *, reader: bool = False
) -> Iterator[Path | None]:
    """Hold the lock of ``run_dir`` (created if missing) for the ``with`` block.

    Args:
      run_dir: the run folder.
      what: the holder's purpose, written into the lock file (e.g. ``"training"``, ``"export"``).
      process_index: this process's index in its JAX job (``jax.process_index()``).
      reader: the holder only reads the run (an export): a folder this process cannot write to
        (read-only, so no one trains there through it) is read without a lock (yields None).

    Yields:
      The lock file's Path, or None for a reader of a read-only folder.

    Raises:
      RunLocked: a live process holds the lock (this one included, through another ``hold``),
        naming the holder's process id.
    """
    run_dir = Path(run_dir)
    if reader and run_dir.is_dir() and not os.access(run_dir, os.W_OK):
        log.debug("%s: not writable; read without a lock", run_dir)
        yield None
        return
    run_dir.mkdir(parents=True, exist_ok=True)
    path = lock_path(run_dir, process_index)
    fd = _acquire(path, run_dir)
    try:
        info = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "what": what,
            "since": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        }
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(info).encode(), 0)
        yield path
    finally:
        # Unlinked while still locked, then closed (which releases the lock): a process that
        # opened the old file meanwhile sees it is gone once it gets the lock, and tries again.
        with contextlib.suppress(OSError):
            path.unlink()
        os.close(fd)


def _acquire(path: Path, run_dir: Path) -> int:
    """An open descriptor of ``path`` holding its exclusive flock; raises :class:`RunLocked`."""
    for _ in range(100):
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise RunLocked(_refusal(path, run_dir)) from None
        except BaseException:
            os.close(fd)
            raise
        try:
            same = os.path.samestat(os.fstat(fd), os.stat(path))
        except FileNotFoundError:
            same = False
        if same:
            return fd
        os.close(fd)  # the holder removed this file as it released it: lock the new one
    raise RunLocked(f"run_dir: could not lock {path} (it keeps being replaced)")


def _refusal(path: Path, run_dir: Path) -> str:
    info = holder(path)
    who = f"process {info['pid']}" if "pid" in info else "another process"
    if info.get("host"):
        who += f" on {info['host']}"
    doing = f" ({info['what']} since {info.get('since', '?')})" if "what" in info else ""
    return (
        f"run_dir: {run_dir} is in use by {who}{doing}; one writer per run folder: wait for it "
        f"to finish or stop it, or use another run folder (--out). The lock ({path}) is "
        f"released when its holder exits"
    )


def clean_stale_tmp(checkpoint_dir: str | Path) -> list[Path]:
    """Remove the temporary folders (and files) an interrupted orbax save left, logging each.

    Call it only while holding the run's lock (no save can be under way).

    Args:
      checkpoint_dir: the checkpoints folder; ``*.orbax-checkpoint-tmp*`` entries in it or one
        level below it are removed.

    Returns:
      list of the Paths removed (empty if ``checkpoint_dir`` is not a folder).
    """
    checkpoint_dir = Path(checkpoint_dir)
    if not checkpoint_dir.is_dir():
        return []
    stale = sorted({*checkpoint_dir.glob(TMP_GLOB), *checkpoint_dir.glob(f"*/{TMP_GLOB}")})
    for p in stale:
        log.warning("checkpoint: removing %s, left by an interrupted save", p)
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p, ignore_errors=True)
        else:
            with contextlib.suppress(OSError):
                p.unlink()
    return stale


__all__ = ["LOCK_FILE", "RunLocked", "clean_stale_tmp", "hold", "holder", "lock_path"]
