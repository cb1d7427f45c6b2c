"""Field checks for the pipelines' frozen config dataclasses.

Every check raises ValueError with a message that starts with the field's name (``"variants:
expected ..."``), which :func:`experiments.cli.parse_experiment` reports as a usage error naming
the flag, before any data is built.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Collection, Iterator, Mapping
from contextlib import contextmanager
from typing import Any

from vin_jax.core import checks


def config_of(value: Any, cls: type, name: str = "exp") -> None:
    """A pipeline's argument ``name`` is a ``cls`` (not another pipeline's config).

    Args:
      value: the argument to check.
      cls: the config class expected.
      name: the argument's name in the error message.
    """
    if not isinstance(value, cls):
        article = "an" if cls.__name__[0] in "AEIOU" else "a"
        raise ValueError(f"{name}: expected {article} {cls.__name__}, got {type(value).__name__}")


def integer(obj: Any, name: str, lo: int = 1, hi: int | None = None, none: str = "") -> None:
    """``obj.name`` is an int in ``[lo, hi]``.

    Args:
      obj: the config.
      name: the field.
      lo: the least value allowed.
      hi: the largest value allowed; None: no bound.
      none: if non-empty, None is allowed and means this (shown in the message).
    """
    checks.check_int(getattr(obj, name), name, lo, hi, none=none)


def number(obj: Any, name: str, lo: float = 0.0, strict: bool = True, none: str = "") -> None:
    """``obj.name`` is a finite number ``> lo`` (``>= lo`` unless ``strict``).

    Args:
      obj: the config.
      name: the field.
      lo: the bound.
      strict: the bound is excluded.
      none: if non-empty, None is allowed and means this (shown in the message).
    """
    checks.check_number(getattr(obj, name), name, lo, strict=strict, none=none)


def boolean(obj: Any, name: str) -> None:
    """``obj.name`` is a bool.

    Args:
      obj: the config.
      name: the field.
    """
    checks.check_bool(getattr(obj, name), name)


def folder(obj: Any, name: str, none: str = "") -> None:
    """``obj.name`` is a non-empty path string (a folder, not checked on disk).

    Args:
      obj: the config.
      name: the field.
      none: if non-empty, None is allowed and means this (shown in the message).
    """
    v = getattr(obj, name)
    if none and v is None:
        return
    if not isinstance(v, str) or not v.strip():
        want = "a folder path" + (f" or none ({none})" if none else "")
        raise ValueError(f"{name}: expected {want}, got {v!r}")


def one_of(obj: Any, name: str, allowed: Collection) -> None:
    """``obj.name`` is one of the strings ``allowed``.

    Args:
      obj: the config.
      name: the field.
      allowed: the strings allowed.
    """
    v = getattr(obj, name)
    if not isinstance(v, str):
        raise ValueError(f"{name}: expected one of {tuple(allowed)}, got {v!r}")
    checks.check_choice(v, name, allowed)


def as_tuple(obj: Any, name: str) -> tuple:
    """``obj.name`` as a tuple (a list given in code is stored as a tuple).

    Args:
      obj: the config (a frozen dataclass; the field is set in place).
      name: the field.

    Returns:
      The field's tuple; anything but a tuple or list is a ValueError.
    """
    v = getattr(obj, name)
    if isinstance(v, list):
        v = tuple(v)
        object.__setattr__(obj, name, v)
    if not isinstance(v, tuple):
        raise ValueError(f"{name}: expected a tuple of values, got {v!r}")
    return v


def subset(obj: Any, name: str, allowed: Collection, empty_ok: bool = False) -> None:
    """``obj.name`` is a tuple of distinct values of ``allowed`` (one or more unless ``empty_ok``).

    Args:
      obj: the config (a list is stored as a tuple).
      name: the field.
      allowed: the values allowed.
      empty_ok: allow an empty tuple.
    """
    v = as_tuple(obj, name)
    if (not v and not empty_ok) or any(x not in allowed for x in v):
        many = "zero or more" if empty_ok else "one or more"
        raise ValueError(f"{name}: expected {many} of {tuple(allowed)}, got {v!r}")
    if len(set(v)) != len(v):
        raise ValueError(f"{name}: expected distinct values, got {v!r}")


def integers(
    obj: Any,
    name: str,
    lo: int = 1,
    *,
    length: int | None = None,
    empty_ok: bool = False,
    distinct: bool = False,
    what: str = "",
) -> None:
    """``obj.name`` is a tuple of ints >= ``lo``.

    Args:
      obj: the config (a list is stored as a tuple).
      name: the field.
      lo: the least value allowed.
      length: the number of ints required; None: one or more (zero or more with ``empty_ok``).
      empty_ok: allow an empty tuple (when ``length`` is None).
      distinct: require distinct values.
      what: what each int is for (``length`` of them, one per ``what``), shown in the message.
    """
    v = as_tuple(obj, name)
    if length is not None:
        count = f"{length} ints >= {lo} (one per {what})" if what else f"{length} ints >= {lo}"
    else:
        count = f"{'zero' if empty_ok else 'one'} or more ints >= {lo}"
    bad_len = (length is not None and len(v) != length) or (not v and not empty_ok)
    if bad_len or any(not checks.is_int(x) or x < lo for x in v):
        raise ValueError(f"{name}: expected {count}, got {v!r}")
    if distinct and len(set(v)) != len(v):
        raise ValueError(f"{name}: expected distinct values, got {v!r}")


def zero_is_none(obj: Any, *names: str) -> None:
    """Store None for each of ``names`` that is 0 (for fields whose None means "all" or "off").

    Args:
      obj: the config (a frozen dataclass; the fields are set in place).
      *names: the fields.
    """
    for name in names:
        v = getattr(obj, name)
        if v == 0 and not isinstance(v, bool):
            object.__setattr__(obj, name, None)


@contextmanager
def renamed(fields: Mapping[str, str], default: str) -> Iterator[None]:
    """Re-raise a library config's ValueError under the experiment's field names.

    A message ``"x: ..."`` becomes ``"fields[x]: ..."``, any other ``"default: ..."``.

    Args:
      fields: library field name -> the experiment's field name.
      default: the field named for any other error.

    Yields:
      None; the ``with`` block runs in between.
    """
    try:
        yield
    except ValueError as e:
        msg = str(e)
        head, sep, rest = msg.partition(":")
        if sep and head in fields:
            raise ValueError(f"{fields[head]}:{rest}") from e
        raise ValueError(f"{default}: {msg}") from e


def checked(obj: Any, build: Callable[[], Any], fields: Mapping[str, str], default: str) -> Any:
    """``build()`` with its ValueError renamed (:func:`renamed`).

    A library field named as one of ``obj``'s fields keeps its name, ``fields`` renames others,
    anything else is ``default``'s.

    Args:
      obj: the experiment config (a dataclass).
      build: a function of no arguments that builds the library config.
      fields: library field name -> the experiment's field name, besides ``obj``'s own.
      default: the field named for any other error.

    Returns:
      What ``build()`` returns.
    """
    names = {f.name: f.name for f in dataclasses.fields(obj)}
    with renamed({**names, **fields}, default):
        return build()
