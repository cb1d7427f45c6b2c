"""Command-line flags from an experiment's frozen config dataclass (shared by the entry points).

Every field ``some_name`` becomes ``--some-name``; the type annotation picks the parser:
``int``/``float``/``str``, ``bool`` (``true``/``false``, ``1``/``0``, ``yes``/``no``), ``X | None``
(``none`` gives None), ``tuple[X, ...]`` (zero or more values; the config's own checks say where
an empty tuple is refused). A flag not given keeps the preset's value. Every entry point also gets ``--preset``,
``--out``, ``--resume`` and the multi-host flags (:func:`add_distributed_flags`), which are acted on here
(``jax.distributed.initialize`` before any training). :func:`setup_logging` sends the library's
``logging`` records (level INFO) to stderr. Flags are never abbreviated; a value the config
refuses is a usage error (exit 2) naming the flag, before any work; ``--debug`` shows the
traceback of a runtime failure, which :func:`entry_point` otherwise prints as one line.
"""

from __future__ import annotations

import argparse
import ast
import contextvars
import dataclasses
import errno
import functools
import inspect
import io
import json
import logging
import os
import re
import shlex
import sys
import textwrap
import tokenize
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import jax

from vin_jax.pipelines import common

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


def field_help(cls: type) -> dict[str, str]:
    """Each field's help: the comment on the field's own lines in ``cls``'s source (``name: type
    = x  # help``, also inside a default that spans lines), then the comment-only lines right
    above the field (comments apply to the code that follows), else its entry in an
    ``Attributes:`` docstring section. The source is read with Python's own parser and tokenizer
    (``ast``, ``tokenize``), not patterns."""
    names = {f.name for f in dataclasses.fields(cls)}
    out: dict[str, str] = {}
    try:
        source = textwrap.dedent(inspect.getsource(cls))
    except (OSError, TypeError):
        source = ""
    if source:
        comments = {
            tok.start[0]: tok.string.lstrip("#").strip()
            for tok in tokenize.generate_tokens(io.StringIO(source).readline)
            if tok.type == tokenize.COMMENT
        }
        lines = source.splitlines()
        (node,) = ast.parse(source).body
        for field in node.body:
            if not (isinstance(field, ast.AnnAssign) and isinstance(field.target, ast.Name)):
                continue
            if field.target.id not in names:
                continue
            own = [comments[i] for i in range(field.lineno, field.end_lineno + 1) if i in comments]
            above, line = [], field.lineno - 1
            while line in comments and lines[line - 1].lstrip().startswith("#"):
                above.insert(0, comments[line])
                line -= 1
            if own or above:
                out[field.target.id] = " ".join(own + above)
    doc = inspect.getdoc(cls) or ""
    if "Attributes:" in doc:
        for m in re.finditer(
            r"^\s*(\w+):\s*(.+(?:\n\s{4,}.+)*)", doc.split("Attributes:", 1)[1], re.M
        ):
            if m.group(1) in names and m.group(1) not in out:
                out[m.group(1)] = " ".join(m.group(2).split())
    return out


def _group_name(field: str, prefixes: Sequence[str]) -> str | None:
    for p in prefixes:
        if field.startswith(p + "_"):
            return p
    return None


def add_config_flags(
    parser: argparse.ArgumentParser,
    cls: type,
    choices: Mapping[str, Sequence] | None = None,
    presets: Mapping[str, Any] | None = None,
) -> None:
    """One flag per field of the dataclass ``cls``, with its help (:func:`field_help`) and each
    preset's value; ``choices`` restricts a field's values. Fields that share a prefix (``cnn_``,
    ``meta_``, ...) are grouped."""
    choices = choices or {}
    helps = field_help(cls)
    fields = dataclasses.fields(cls)
    counts: dict[str, int] = {}
    for f in fields:
        if "_" in f.name:
            counts[f.name.split("_")[0]] = counts.get(f.name.split("_")[0], 0) + 1
    prefixes = [p for p, n in counts.items() if n >= 3]
    groups: dict[str, Any] = {}
    for f in fields:
        g = _group_name(f.name, prefixes)
        target = parser
        if g is not None:
            if g not in groups:
                groups[g] = parser.add_argument_group(f"{g} options")
            target = groups[g]
        flag = _flag(f.name)
        t = str(f.type)
        text = helps.get(f.name, "")
        if presets:
            values = ", ".join(f"{k}: {_show(getattr(v, f.name))}" for k, v in presets.items())
            text = f"{text} [{values}]" if text else f"[{values}]"
        text = text.replace("%", "%%")  # argparse formats help strings with %
        kw: dict[str, Any] = {"default": argparse.SUPPRESS, "dest": f.name, "help": text}
        if f.name in choices:
            kw["choices"] = list(choices[f.name])
        if t.startswith("tuple["):
            item = t[len("tuple[") :].split(",")[0].strip()
            target.add_argument(flag, nargs="*", type=_scalar(item), **kw)
        else:
            target.add_argument(flag, type=_scalar(t), **kw)


def _flag(field: str) -> str:
    return "--" + field.replace("_", "-")


def apply_overrides(parser: argparse.ArgumentParser, preset: Any, overrides: dict[str, Any]):
    """``preset`` with ``overrides`` applied; a value its checks refuse is a usage error (exit 2)
    that names the flag that caused it (found by applying the given flags one at a time)."""
    try:
        return dataclasses.replace(preset, **overrides)
    except (ValueError, TypeError) as e:
        culprit = None
        for name, value in overrides.items():
            try:
                dataclasses.replace(preset, **{name: value})
            except (ValueError, TypeError):
                culprit = name
                break
        message = str(e)
        if culprit is not None:
            head = message.split(":", 1)[0].strip()
            if head == culprit:
                message = message.split(":", 1)[1].strip()
            elif head.isidentifier():  # an inner config's field: say which flag set it
                message = f"{message} (from {_flag(culprit)} {_show(overrides[culprit])})"
            parser.error(f"{_flag(culprit)}: {message}")
        parser.error(message)


def _show(value: Any) -> str:
    if isinstance(value, tuple):
        return " ".join(str(v) for v in value)
    return str(value)


def config_overrides(args: argparse.Namespace, cls: type) -> dict[str, Any]:
    """The fields whose flags were given (lists turned into tuples)."""
    out = {}
    for f in dataclasses.fields(cls):
        if hasattr(args, f.name):
            v = getattr(args, f.name)
            out[f.name] = tuple(v) if isinstance(v, list) else v
    return out


# ---------------------------------------------------------------------------------------------
# Multi-host start-up: JAX's own distributed runtime. On one host nothing is needed: training
# shards each batch over all local devices. On a cluster, start the same command on every host
# with --coordinator-address HOST:PORT --num-processes N --process-id I.


def add_distributed_flags(parser: argparse.ArgumentParser) -> None:
    """Add --coordinator-address, --num-processes and --process-id to ``parser``."""
    g = parser.add_argument_group("multi-host (jax.distributed)")
    g.add_argument("--coordinator-address", default=None, help="HOST:PORT of process 0")
    g.add_argument("--num-processes", type=int, default=None, help="number of processes (hosts)")
    g.add_argument("--process-id", type=int, default=None, help="this process's index")


def check_host_port(addr: str) -> None:
    """ValueError naming ``--coordinator-address`` unless ``addr`` is ``HOST:PORT`` (a host name
    or address, ``[IPv6]`` in brackets, and a port in 1..65535)."""
    host, sep, port = str(addr).rpartition(":")
    ok = bool(sep and host and port.isdigit() and 0 < int(port) < 65536)
    if ok and ":" in host:  # IPv6: in brackets, as in [::1]:1234
        ok = host.startswith("[") and host.endswith("]")
    if not ok:
        raise ValueError(
            f"--coordinator-address: expected HOST:PORT (e.g. localhost:1234 or 10.0.0.1:1234, "
            f"the port in 1..65535), got {addr!r}"
        )


def initialize_distributed(args: argparse.Namespace) -> bool:
    """Call ``jax.distributed.initialize`` when a coordinator is given; True if it was called.

    Raises ValueError (naming the flag) for an incomplete or inconsistent set of flags."""
    addr = getattr(args, "coordinator_address", None)
    if addr is None:
        if getattr(args, "num_processes", None) or getattr(args, "process_id", None) is not None:
            raise ValueError("--num-processes/--process-id: need --coordinator-address as well")
        return False
    check_host_port(addr)
    if args.num_processes is None or args.process_id is None:
        raise ValueError("--coordinator-address: needs --num-processes and --process-id")
    if not 0 <= args.process_id < args.num_processes:
        raise ValueError(
            f"--process-id: expected 0 <= id < {args.num_processes}, got {args.process_id}"
        )
    jax.distributed.initialize(addr, args.num_processes, args.process_id)
    return True


# ---------------------------------------------------------------------------------------------
# Failures: a usage error before any work, one line for a runtime failure.


def add_debug_flag(parser: argparse.ArgumentParser) -> None:
    """``--debug`` (a failure's traceback) and ``--quiet`` (no progress lines)."""
    parser.add_argument(
        "--debug", action="store_true", help="on a failure, show the Python traceback"
    )
    parser.add_argument(
        "--quiet", action="store_true", help="no progress lines (warnings and errors only)"
    )


def apply_quiet(args: argparse.Namespace) -> None:
    if getattr(args, "quiet", False):
        for name in LOGGERS:
            logging.getLogger(name).setLevel(logging.WARNING)


def folder_problem(path: str | os.PathLike) -> str | None:
    """Why ``path`` cannot be used as an output folder (None: it can): it exists and is not a
    folder or not writable, or the missing folders on the way to it cannot be created. Checked by
    creating those folders and removing them again, so the answer is the file system's own."""
    p = Path(path).absolute()
    if p.exists():
        if not p.is_dir():
            return f"{path} exists and is not a folder"
        if not os.access(p, os.W_OK | os.X_OK):
            return f"{path} is not writable"
        return None
    top = p
    while not top.parent.exists() and top.parent != top:
        top = top.parent
    parent = top.parent
    if not parent.is_dir():
        return f"{path} cannot be created: {parent} is not a folder"
    try:
        p.mkdir(parents=True)
    except OSError as e:
        return f"{path} cannot be created ({e.strerror or e})"
    finally:  # leave nothing behind: remove what was created, deepest first
        q = p
        while q != parent and q.is_dir():
            try:
                q.rmdir()
            except OSError:
                break
            q = q.parent
    return None


def check_folder_flag(parser: argparse.ArgumentParser, flag: str, path) -> None:
    """A usage error naming ``flag`` unless ``path`` can be used as an output folder (see
    :func:`folder_problem`); nothing is left on disk."""
    problem = folder_problem(path)
    if problem is not None:
        parser.error(f"{flag}: {problem}")


def check_out_folder(parser: argparse.ArgumentParser, out: Path) -> None:
    """A usage error unless ``out`` is a folder that exists or can be created (nothing is left
    on disk)."""
    check_folder_flag(parser, "--out", out)


def check_cache_folder(parser: argparse.ArgumentParser, cache_dir: str | None) -> None:
    """A usage error unless the dataset cache's folder (``--cache-dir``, else
    ``$VIN_JAX_CACHE_DIR``) can be used, before any data is built."""
    from vin_jax.data import io as data_io

    if cache_dir is not None:
        check_folder_flag(parser, "--cache-dir", cache_dir)
    elif os.environ.get(data_io.CACHE_ENV):
        check_folder_flag(parser, f"${data_io.CACHE_ENV}", data_io.default_cache_dir())


def check_resume_seed(parser: argparse.ArgumentParser, out: Path, seed: int) -> None:
    """With --resume, a usage error (before any data is built) when a run folder under ``out``
    was trained with another seed."""
    for cfg in sorted(Path(out).glob("*/config.json")):
        try:
            saved = json.loads(cfg.read_text()).get("train", {}).get("seed")
        except (OSError, ValueError, AttributeError):
            continue  # a damaged file is reported where the run reads it
        if saved is not None and saved != seed:
            parser.error(
                f"--seed: {seed}, but {cfg.parent} was trained with seed {saved}; resume with "
                f"--seed {saved}, or choose another --out"
            )


def entry_point(main: Callable[[Sequence[str] | None], Any], resumable: bool = True) -> Callable:
    """Wrap an experiment's ``main(argv)``: a runtime failure prints one line (what failed, and
    what to do) and exits 1; ``--debug`` shows the traceback instead; Ctrl-C exits 130. A full
    disk (``OSError`` ENOSPC or EDQUOT, also as the cause of another error) is one line naming
    the file and saying to free space and rerun (with ``--resume`` when ``resumable``). Usage
    errors (argparse, exit 2) pass through. The output folders the failed run created (``--out``,
    or the default one :func:`parse_experiment` chose, and the missing folders above it) are
    removed if they are still empty; anything written stays, and so does every folder that
    existed before."""

    @functools.wraps(main)
    def wrapped(argv: Sequence[str] | None = None):
        args = sys.argv[1:] if argv is None else list(argv)
        debug = "--debug" in args
        tracker = OutputTracker()
        token = _CURRENT_TRACKER.set(tracker)
        out = _out_arg(args)
        if out is not None:
            tracker.track(out)
        try:
            return main(argv)
        except KeyboardInterrupt:
            tracker.remove_new_empty_folders()
            print("interrupted; --resume continues from the last checkpoint", file=sys.stderr)
            return 130
        except Exception as e:
            tracker.remove_new_empty_folders()
            if debug:
                raise
            full = disk_full(e)
            if full is not None:
                print(disk_full_message(full, resumable), file=sys.stderr)
                return 1
            text = " ".join(str(e).split()) or type(e).__name__
            print(f"error: {text}", file=sys.stderr)
            print("(run again with --debug to see the traceback)", file=sys.stderr)
            return 1
        finally:
            _CURRENT_TRACKER.reset(token)

    return wrapped


_DISK_FULL = {errno.ENOSPC, getattr(errno, "EDQUOT", errno.ENOSPC)}


def disk_full(e: BaseException) -> OSError | None:
    """The ``OSError`` ENOSPC / EDQUOT (device full, quota exceeded) that ``e`` is or was raised
    from (its ``__cause__`` / ``__context__`` chain), preferring one that names its file; None
    if there is none."""
    found, seen = [], set()
    while e is not None and id(e) not in seen:
        seen.add(id(e))
        if isinstance(e, OSError) and e.errno in _DISK_FULL:
            found.append(e)
        e = e.__cause__ or e.__context__
    named = [x for x in found if x.filename]
    return (named or found or [None])[0]


def disk_full_message(e: OSError, resumable: bool = True) -> str:
    """One line: which write failed for lack of space, and what to do."""
    what = "disk quota exceeded" if e.errno != errno.ENOSPC else "no space left on the device"
    where = f" writing {e.filename}" if e.filename else ""
    again = "rerun the same command with --resume" if resumable else "run the same command again"
    return (
        f"error: {what}{where}: free some space there (or choose another --out or --cache-dir), "
        f"then {again}"
    )


class OutputTracker:
    """The output folders of one run: for each tracked folder, the topmost folder of its path
    that did not exist when it was tracked and the folders that existed below that one then, so
    that :meth:`remove_new_empty_folders` removes only the ones the run creates."""

    def __init__(self) -> None:
        self._tracked: list[tuple[Path, Path, frozenset[Path]]] = []

    def track(self, out: Path) -> None:
        """Remember, before anything is written, which folders on the way to ``out`` and below
        it exist now."""
        p = Path(out).absolute()
        if any(t[0] == p for t in self._tracked):
            return
        top = p
        while not top.parent.exists() and top.parent != top:
            top = top.parent
        if top.exists() and not top.is_dir():
            return
        existing = frozenset(_folders(top)) if top.exists() else frozenset()
        self._tracked.append((p, top, existing))

    def remove_new_empty_folders(self) -> list[Path]:
        """Remove (deepest first) every tracked folder that this run created and left empty;
        returns them. A folder that existed before, or holds a file, stays."""
        removed = []
        for _, top, existing in self._tracked:
            if not top.is_dir():
                continue
            for folder in sorted(_folders(top), key=lambda f: len(f.parts), reverse=True):
                if folder in existing:
                    continue
                try:
                    folder.rmdir()  # only an empty folder
                    removed.append(folder)
                except OSError:
                    pass
        return removed


# The tracker of the :func:`entry_point` call in progress (None outside one): the entry point
# creates it, :func:`parse_experiment` adds the output folder it chose, deep inside ``main``.
_CURRENT_TRACKER: contextvars.ContextVar[OutputTracker | None] = contextvars.ContextVar(
    "vin_jax_output_tracker", default=None
)


def track_new_folders(out: Path) -> None:
    """Track ``out`` (see :class:`OutputTracker`) for the :func:`entry_point` call in progress,
    which removes the folders its run created if it fails and leaves them empty; nothing
    outside one."""
    tracker = _CURRENT_TRACKER.get()
    if tracker is not None:
        tracker.track(out)


def _folders(root: Path) -> list[Path]:
    out = [root]
    for dirpath, dirnames, _ in os.walk(root):
        out += [Path(dirpath) / d for d in dirnames]
    return out


def _out_arg(args: list[str]) -> Path | None:
    for i, a in enumerate(args):
        if a == "--out" and i + 1 < len(args):
            return Path(args[i + 1])
        if a.startswith("--out="):
            return Path(a.split("=", 1)[1])
    return None


# ---------------------------------------------------------------------------------------------
# Start-up and run metadata.


LOGGERS = ("vin_jax", "experiments", "__main__")


def experiment_main(
    module: str,
    parse_args: Callable[[Sequence[str] | None], tuple[Any, Path, bool]],
    run: Callable[..., Any],
) -> Callable[[Sequence[str] | None], int]:
    """The ``main(argv)`` of an experiment ``python -m module``: set up logging, parse the
    flags (``parse_args(argv) -> (config, out, resume)``), then ``run(config, out, resume,
    command)``, the command being the shell line that ran it (for its results files)."""

    def main(argv: Sequence[str] | None = None) -> int:
        setup_logging()
        exp, out, resume = parse_args(argv)
        run(exp, out, resume, command_line(module, argv))
        return 0

    main.__doc__ = f"The entry point of ``python -m {module}`` (argv: its flags)."
    return main


class _StderrHandler(logging.StreamHandler):
    """Writes to whatever ``sys.stderr`` is when a record is emitted, not the stream of the day it
    was made (a caller that swaps stderr, as pytest's capture does, then closes it)."""

    def __init__(self) -> None:
        super().__init__(sys.stderr)

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value) -> None:
        pass


def setup_logging(level: int = logging.INFO) -> None:
    """Log the library's and the experiments' records of ``level`` and above to stderr as plain
    ``message`` lines (the library reports progress through :mod:`logging`); other packages'
    (orbax, absl, jax) from WARNING up."""
    handler = _StderrHandler()
    handler.setFormatter(logging.Formatter("%(message)s"))
    logging.basicConfig(level=logging.WARNING, handlers=[handler], force=True)
    for name in LOGGERS:
        logging.getLogger(name).setLevel(level)


machine = common.machine
run_metadata = common.run_metadata


def command_line(module: str, argv: Sequence[str] | None) -> str:
    """The shell command that ran ``python -m module`` with ``argv`` (default: ``sys.argv[1:]``)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    return shlex.join(["python", "-m", module, *argv])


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
        description=description,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        allow_abbrev=False,
    )
    parser.add_argument(
        "--preset",
        choices=sorted(presets),
        default="quick",
        help="the settings the other flags start from (default: quick). tiny: a plumbing check "
        "the tests run (every step in seconds, on maps and data too small to learn from: its "
        "scores mean nothing); quick: the smallest run that learns (minutes on a CPU); paper: "
        "the report's scale",
    )
    parser.add_argument(
        "--out", type=Path, default=None, help=f"output folder (runs/{name}/<preset>)"
    )
    parser.add_argument(
        "--resume", action="store_true", help="continue killed runs from checkpoints"
    )
    add_debug_flag(parser)
    add_config_flags(parser, cls, choices, presets)
    add_distributed_flags(parser)
    args = parser.parse_args(argv)
    exp = apply_overrides(parser, presets[args.preset], config_overrides(args, cls))
    apply_quiet(args)
    if args.out is not None:
        check_out_folder(parser, args.out)
    if hasattr(exp, "cache_dir"):
        check_cache_folder(parser, exp.cache_dir)
    out = args.out or Path("runs") / name / args.preset
    track_new_folders(out)  # entry_point removes it on a failure if the run leaves it empty
    if args.resume and hasattr(exp, "seed"):
        check_resume_seed(parser, out, exp.seed)
    try:
        initialize_distributed(args)
    except ValueError as e:
        parser.error(str(e))
    return exp, out, args.resume
