"""What :func:`vin_jax.plan` accepts as a planner: a planner of the protocol, a
:class:`vin_jax.RestoredRun` (a flat or options training run), or a run folder (flat, options or a
four-rooms hierarchy)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from vin_jax.core.protocol import check_registered, is_planner
from vin_jax.planners.flat import Planner
from vin_jax.runs import RestoredRun


def as_planner(x: Any):
    """``x`` as a planner of the protocol (:mod:`vin_jax.core.protocol`).

    Args:
      x: one of
        - a planner: itself (checked to be registered);
        - a :class:`~vin_jax.runs.RestoredRun`: :meth:`Planner.from_run` (a metacontroller run
          plans with the grid options);
        - a ``str`` or ``Path`` run folder: a four-rooms hierarchy's (``sub/`` and ``meta/``) as
          :meth:`vin_jax.HierarchyPlanner.from_run`, else :meth:`Planner.from_run`.
        Anything else (or a rooms run without ``meta/``, or a folder without ``config.json``) is
        a ValueError.

    Returns:
      The planner: ``x`` itself, a :class:`Planner` or a :class:`vin_jax.HierarchyPlanner`.
    """
    if is_planner(x):
        check_registered(x)
        return x
    if isinstance(x, RestoredRun):
        return Planner.from_run(x)
    if isinstance(x, (str, Path)):
        path = Path(x)
        if (path / "sub" / "config.json").is_file() and (path / "meta" / "config.json").is_file():
            from vin_jax.planners.hierarchy import HierarchyPlanner  # imports the planners

            return HierarchyPlanner.from_run(path)
        if (path / "sub" / "config.json").is_file() and not (path / "config.json").is_file():
            raise ValueError(
                f"planner: {str(x)!r} is a rooms run (a sub-controller in sub/, no meta/): "
                "export it (python -m experiments.export_rooms --run RUN --name NAME) and plan "
                "with vin_jax.pretrained.load(NAME)"
            )
        if not (path / "config.json").is_file():
            raise ValueError(
                f"planner: {str(x)!r} is not a run folder (no config.json, nor sub/ and meta/ "
                "of a four-rooms run); for a shipped planner use vin_jax.pretrained.load(name)"
            )
        return Planner.from_run(path)
    raise ValueError(
        "planner: expected a planner (vin_jax.Planner, HierarchyPlanner, BFSPlanner, "
        "vin_jax.pretrained.load(...) or any object of the vin_jax.planners protocol), a "
        f"RestoredRun or a run folder, got {type(x).__name__}"
    )


__all__ = ["as_planner"]
