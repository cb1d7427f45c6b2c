"""A run's ``metrics.jsonl``: one JSON line per finished epoch, written atomically, read back
with errors that name the damaged line."""

from __future__ import annotations

import json
from pathlib import Path

from vin_jax.integrity import dumps, write_atomic


def write_metrics(path: Path, metrics: list[dict]) -> None:
    """Write the metrics rows as JSON lines, atomically (a temporary file, then a rename)."""
    write_atomic(path, "".join(dumps(m) + "\n" for m in metrics))


def read_metrics(path: Path, upto_epoch: int) -> list[dict]:
    """The metrics rows of ``path`` up to epoch ``upto_epoch`` (none if the file is missing).

    A damaged file is a ValueError naming the file and the line."""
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
