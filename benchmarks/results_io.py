"""Where every benchmark writes its results: one JSON line per measurement appended to
``NAME.jsonl`` (every run's, never rewritten) and a readable markdown table in ``NAME.md``, both
in the benchmark's ``--out`` folder (default ``benchmarks/results/``)."""

from __future__ import annotations

import json
import os
from collections.abc import Callable

from vin_jax.pipelines import common

RESULTS = os.path.join(os.path.dirname(__file__), "results")


def read_rows(out: str, name: str) -> list[dict]:
    """Every row of ``out/name.jsonl`` (none when there is no such file)."""
    path = os.path.join(out, f"{name}.jsonl")
    if not os.path.exists(path):
        return []
    with open(path) as f:
        return [json.loads(line) for line in f if line.strip()]


def write_results(
    out: str,
    name: str,
    rows: list[dict],
    markdown: str | Callable[[list[dict]], str],
    *,
    md_name: str | None = None,
    echo: bool = True,
) -> None:
    """Append ``rows`` to ``out/name.jsonl``, write ``markdown`` to ``out/name.md`` (or
    ``out/md_name.md``) and, with ``echo``, print it.

    ``markdown``: this run's text, or a function of every row of the jsonl once ``rows`` are
    appended (a table of every run)."""
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, f"{name}.jsonl"), "a") as f:
        for row in rows:
            f.write(common.dumps(row) + "\n")
    text = markdown(read_rows(out, name)) if callable(markdown) else markdown
    with open(os.path.join(out, f"{md_name or name}.md"), "w") as f:
        f.write(text)
    if echo:
        print(text)
