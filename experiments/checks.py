"""Field checks for the experiments' config dataclasses (:mod:`vin_jax.pipelines.checks`, the
pipelines' own) and the command-line checks: a count flag and the run-folder arguments (a message
or None for ``parser.error``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from vin_jax.pipelines import checks as _fields


def __getattr__(name: str):
    """The field checks (``checks.integer``, ...) are :mod:`vin_jax.pipelines.checks`'s."""
    return getattr(_fields, name)


def count(text: str) -> int:
    """An argparse ``type``: an int >= 1 (the error names the flag)."""
    try:
        v = int(text)
    except ValueError:
        v = 0
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected an int >= 1, got {text!r}")
    return v


# ---------------------------------------------------------------------------------------------
# Run folders (experiments.evaluate_run, experiments.gridworld_figure5).


def variant_folders(root: Path) -> list[Path]:
    """The sub-folders of ``root`` that hold a ``config.json`` (an experiment's variants)."""
    if not root.is_dir():
        return []
    return sorted(p for p in root.iterdir() if (p / "config.json").is_file())


def run_folder_error(root: Path, needs: tuple[str, ...] = ("config.json",)) -> str | None:
    """Why ``root`` is not a variant run folder holding ``needs`` (None if it is one); for an
    experiment folder the message lists its variant folders to pass instead."""
    example = "a variant folder written by experiments.gridworld (e.g. runs/gridworld/quick/vin8)"
    if not root.exists():
        return f"run_dir: {root} does not exist; expected {example}"
    if not root.is_dir():
        return f"run_dir: {root} is not a folder; expected {example}"
    if not (root / "config.json").is_file():
        variants = variant_folders(root)
        if variants:
            listed = ", ".join(str(p) for p in variants)
            return (
                f"run_dir: {root} is an experiment folder, not a run: pass one of its variant "
                f"folders instead: {listed}"
            )
    for name in needs:
        if not (root / name).exists():
            return f"run_dir: {root} has no {name}; expected {example}"
    return None
