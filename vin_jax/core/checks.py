"""The one set of argument checks every config and public function uses.

Each check returns the value and raises ``ValueError`` with a message that starts with the
argument's (or field's, or flag's) name: ``"num_maps: expected an int >= 1, got 0"``. A bool is
never an int here (``True`` is refused where a count is expected).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Collection
from typing import Any

import numpy as np


def is_int(value: Any) -> bool:
    """An integer (Python or NumPy) that is not a bool.

    Args:
      value: anything.

    Returns:
      bool, True for a Python or NumPy integer that is not a bool.
    """
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def check_int(value: Any, name: str, lo: int | None = 1, hi: int | None = None, *,
              none: str = "") -> Any:  # fmt: skip
    """``value`` as an int in ``[lo, hi]``.

    Args:
      value: the value to check.
      name: the argument's (or field's, or flag's) name, the start of the error message.
      lo: the least value allowed; None: no lower bound.
      hi: the greatest value allowed; None: no upper bound.
      none: if non-empty, None is allowed and means this (the message says so); "" (default):
        None is refused.

    Returns:
      int, the value (or None where ``none`` allows it).

    Raises:
      ValueError: not an int (a bool is not one) or out of ``[lo, hi]``.
    """
    if none and value is None:
        return None
    if not is_int(value) or (lo is not None and value < lo) or (hi is not None and value > hi):
        if lo is None and hi is None:
            want = "an int"
        elif hi is None:
            want = f"an int >= {lo}"
        elif lo is None:
            want = f"an int <= {hi}"
        else:
            want = f"an int in [{lo}, {hi}]"
        if none:
            want += f" or none ({none})"
        raise ValueError(f"{name}: expected {want}, got {value!r}")
    return int(value)


def check_number(value: Any, name: str, lo: float = 0.0, hi: float | None = None, *,
                 strict: bool = True, none: str = "") -> Any:  # fmt: skip
    """``value`` as a finite float ``> lo`` (``>= lo`` unless ``strict``) and ``<= hi``.

    Args:
      value: the value to check.
      name: the argument's name, the start of the error message.
      lo: the lower bound.
      hi: the upper bound (inclusive); None: no upper bound.
      strict: True: ``value > lo``; False: ``value >= lo``.
      none: if non-empty, None is allowed and means this (the message says so).

    Returns:
      float, the value (or None where ``none`` allows it).
    """
    if none and value is None:
        return None
    ok = (
        isinstance(value, numbers.Real)
        and not isinstance(value, bool)
        and math.isfinite(value)
        and (value > lo if strict else value >= lo)
        and (hi is None or value <= hi)
    )
    if not ok:
        want = f"a finite number {'>' if strict else '>='} {lo:g}"
        if hi is not None:
            want += f" and <= {hi:g}"
        if none:
            want += f" or none ({none})"
        raise ValueError(f"{name}: expected {want}, got {value!r}")
    return float(value)


def check_bool(value: Any, name: str) -> bool:
    """``value`` is a bool (not 0/1, not ``"no"``, not None).

    Args:
      value: the value to check.
      name: the argument's name, the start of the error message.

    Returns:
      bool, the value.
    """
    if not isinstance(value, bool | np.bool_):
        raise ValueError(f"{name}: expected True or False, got {value!r}")
    return bool(value)


def check_choice(value: Any, name: str, allowed: Collection) -> Any:
    """``value`` is one of ``allowed``.

    Args:
      value: the value to check.
      name: the argument's name, the start of the error message.
      allowed: the values allowed (a collection; an unhashable value is refused).

    Returns:
      The value, unchanged.
    """
    try:
        ok = value in allowed
    except TypeError:  # an unhashable value
        ok = False
    if not ok:
        raise ValueError(f"{name}: expected one of {tuple(allowed)}, got {value!r}")
    return value


__all__ = ["check_bool", "check_choice", "check_int", "check_number", "is_int"]
