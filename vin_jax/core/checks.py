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
    """An integer (Python or NumPy) that is not a bool."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def check_int(value: Any, name: str, lo: int | None = 1, hi: int | None = None, *,
              none: str = "") -> Any:  # fmt: skip
    """``value`` as an int in ``[lo, hi]`` (either bound None: open); ``none``: None is allowed
    and means this (the message says so)."""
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
    """``value`` as a finite float ``> lo`` (``>= lo`` unless ``strict``) and ``<= hi``."""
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
    """``value`` is a bool (not 0/1, not ``"no"``, not None)."""
    if not isinstance(value, bool | np.bool_):
        raise ValueError(f"{name}: expected True or False, got {value!r}")
    return bool(value)


def check_choice(value: Any, name: str, allowed: Collection) -> Any:
    """``value`` is one of ``allowed``."""
    try:
        ok = value in allowed
    except TypeError:  # an unhashable value
        ok = False
    if not ok:
        raise ValueError(f"{name}: expected one of {tuple(allowed)}, got {value!r}")
    return value


__all__ = ["check_bool", "check_choice", "check_int", "check_number", "is_int"]
