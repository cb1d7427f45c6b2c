"""A run's ``metrics.jsonl``: one JSON line per finished epoch, written atomically, read back
with errors that name the damaged line."""

from __future__ import annotations

import json
from pathlib import Path

from vin_jax.integrity import dumps, write_atomic


def write_metrics(path: Path, metrics: list[dict]) -> None:
    """Write the metrics rows as JSON lines, atomically (a temporary file, then a rename).

    Args:
      path: the file to write (a run's ``metrics.jsonl``).
      metrics: one dict per finished epoch, JSON-serialisable.
    """
    write_atomic(path, "".join(dumps(m) + "\n" for m in metrics))


def read_metrics(path: Path, upto_epoch: int) -> list[dict]:
    """The metrics rows of ``path`` up to epoch ``upto_epoch`` (none if the file is missing).

    Args:
      path: the file to read (a run's ``metrics.jsonl``).
      upto_epoch: the last epoch kept (rows with ``epoch <= upto_epoch``).

    Returns:
      list of dicts, one a line, in file order.

    Raises:
      ValueError: a damaged line (not JSON, or no int ``epoch``), naming the file and the line.
    """
    if not path.exists():
        return []
    rows = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
            int(row["epoch"])
        except (json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
            raise ValueError(
                f"metrics: {path} line {n} is damaged ({e}); delete the damaged lines (the "
                f"checkpoints are intact) or start the run again in a new folder"
            ) from None
        rows.append(row)
    return [r for r in rows if r["epoch"] <= upto_epoch]


__all__ = ["read_metrics", "write_metrics"]
