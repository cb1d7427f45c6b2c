"""Command-line flags from an experiment's frozen config dataclass (shared by the entry points).

Every field ``some_name`` becomes ``--some-name``; the type annotation picks the parser:
``int``/``float``/``str``, ``bool`` (``true``/``false``, ``1``/``0``, ``yes``/``no``), ``X | None``
(``none`` gives None), ``tuple[X, ...]`` (zero or more values; the config's own checks say where
an empty tuple is refused). A flag not given keeps the preset's value. Every entry point also gets ``--preset``,
``--out``, ``--resume`` and the multi-host flags of :mod:`vin_jax.training.distributed`, which are acted on
here (``jax.distributed.initialize`` before any training).
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from vin_jax.training import distributed

_SCALARS: dict[str, Callable[[str], Any]] = {"int": int, "float": float, "str": str}


def _bool(s: str) -> bool:
    low = s.lower()
    if low in ("1", "true", "yes"):
        return True
    if low in ("0", "false", "no"):
        return False
    raise argparse.ArgumentTypeError(f"expected true or false, got {s!r}")


def _scalar(type_str: str) -> Callable[[str], Any]:
    """The parser of one value of an annotation such as ``int``, ``float | None`` or ``bool``."""
    parts = [p.strip() for p in type_str.split("|")]
    optional = "None" in parts
    base = [p for p in parts if p != "None"]
    if len(base) != 1 or (base[0] not in _SCALARS and base[0] != "bool"):
        raise TypeError(f"no flag parser for the annotation {type_str!r}")
    conv = _bool if base[0] == "bool" else _SCALARS[base[0]]
    if not optional:
        return conv
    return lambda s: None if s.lower() == "none" else conv(s)


def add_config_flags(
    parser: argparse.ArgumentParser, cls: type, choices: Mapping[str, Sequence] | None = None
) -> None:
    """One flag per field of the dataclass ``cls``; ``choices`` restricts a field's values."""
    choices = choices or {}
    for f in dataclasses.fields(cls):
        flag = "--" + f.name.replace("_", "-")
        t = str(f.type)
        kw: dict[str, Any] = {"default": argparse.SUPPRESS, "dest": f.name}
        if f.name in choices:
            kw["choices"] = list(choices[f.name])
        if t.startswith("tuple["):
            item = t[len("tuple[") :].split(",")[0].strip()
            parser.add_argument(flag, nargs="*", type=_scalar(item), **kw)
        else:
            parser.add_argument(flag, type=_scalar(t), **kw)


def config_overrides(args: argparse.Namespace, cls: type) -> dict[str, Any]:
    """The fields whose flags were given (lists turned into tuples)."""
    out = {}
    for f in dataclasses.fields(cls):
        if hasattr(args, f.name):
            v = getattr(args, f.name)
            out[f.name] = tuple(v) if isinstance(v, list) else v
    return out


def parse_experiment(
    cls: type,
    presets: Mapping[str, Any],
    argv: Sequence[str] | None,
    *,
    name: str,
    description: str | None,
    choices: Mapping[str, Sequence] | None = None,
) -> tuple[Any, Path, bool]:
    """Parse an entry point's command line: ``(config, output folder, resume)``.

    The config is ``presets[--preset]`` with the given flags replacing its fields; a value the
    config's own checks refuse is reported as a usage error naming the flag. The output folder
    defaults to ``runs/<name>/<preset>``.
    """
    parser = argparse.ArgumentParser(
        description=description, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--preset", choices=sorted(presets), default="quick")
    parser.add_argument(
        "--out", type=Path, default=None, help=f"output folder (runs/{name}/<preset>)"
    )
    parser.add_argument(
        "--resume", action="store_true", help="continue killed runs from checkpoints"
    )
    add_config_flags(parser, cls, choices)
    distributed.add_flags(parser)
    args = parser.parse_args(argv)
    try:
        exp = dataclasses.replace(presets[args.preset], **config_overrides(args, cls))
    except ValueError as e:
        parser.error(str(e))
    try:
        distributed.initialize_from_args(args)
    except ValueError as e:
        parser.error(str(e))
    return exp, args.out or Path("runs") / name / args.preset, args.resume
