"""Progress text for long phases (dataset builds, epochs, evaluations): done/total, rate, ETA.

The library logs it through :mod:`logging` at INFO level; an application chooses where it goes
(the experiments print plain lines to stderr, ``--quiet`` silences them)."""

from __future__ import annotations


def duration(seconds: float) -> str:
    """A short duration text: ``"45s"``, ``"12m05s"``, ``"3h07m"``.

    Args:
      seconds: float, rounded to whole seconds (a negative value reads as 0).

    Returns:
      str.
    """
    s = int(round(max(seconds, 0.0)))
    if s < 60:
        return f"{s}s"
    if s < 3600:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s // 3600}h{(s % 3600) // 60:02d}m"


def status(done: int, total: int, elapsed: float, unit: str = "") -> str:
    """``"30/100 (30%), 12.5 maps/s, ETA 5s"`` after ``elapsed`` seconds for ``done`` of ``total``.

    Args:
      done: int, the items done.
      total: int, the items in all (0 reads as 100%).
      elapsed: float, seconds since the start (no rate and ETA while 0).
      unit: the items' name in the rate (e.g. ``"maps"``); "" (default): none.

    Returns:
      str.
    """
    unit = f" {unit}" if unit else ""
    pct = 100.0 * done / total if total else 100.0
    text = f"{done}/{total} ({pct:.0f}%)"
    if elapsed > 0 and done > 0:
        rate = done / elapsed
        text += f", {rate:.3g}{unit}/s"
        if done < total:
            text += f", ETA {duration((total - done) / rate)}"
    return text
