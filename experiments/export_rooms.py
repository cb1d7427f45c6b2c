"""Ship the sub-controller of a finished ``experiments.rooms`` run as a pretrained rooms planner.

    python -m experiments.export_rooms --run runs/rooms/quick --name rooms_any

Reads ``RUN/sub`` (its config and latest verified checkpoint) and ``RUN/results.json`` (the
held-out figures measured by the run, copied into the planner's metadata with the run's command,
machine and date) and writes ``vin_jax/pretrained/NAME.{npz,json}``
(:func:`vin_jax.pretrained.save`); :func:`vin_jax.pretrained.load` then returns a
:class:`~vin_jax.HierarchyPlanner` (:class:`~vin_jax.planners.RoomOptions`) that plans rooms worlds
of any size.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import vin_jax
from vin_jax import restore_run
from vin_jax.training import lock as run_lock


def check_rooms_run(run: Path) -> dict:
    """The ``results.json`` of the ``experiments.rooms`` run folder ``run``; a ValueError naming
    ``run`` says what else it is (a four-rooms hierarchy, an unfinished run, not a run)."""
    run = Path(run)
    if (run / "meta" / "config.json").is_file():
        raise ValueError(
            f"run: {run} is a four-rooms hierarchy run (sub/ and meta/), not an experiments.rooms "
            f"run; export it with python -m experiments.export_hierarchy {run} --name NAME "
            f"--trained-by COMMAND"
        )
    if not (run / "sub" / "config.json").is_file():
        raise ValueError(f"run: {run} has no sub/config.json; expected an experiments.rooms run")
    if not (run / "results.json").is_file():
        raise ValueError(
            f"run: {run} has no results.json; finish the run first (python -m experiments.rooms "
            f"--out {run} --resume)"
        )
    results = json.loads((run / "results.json").read_text())
    exp = results.get("experiment") if isinstance(results, dict) else None
    need = ("room_size", "door_slots", "option_cap", "seed", "train_rooms")
    missing = [k for k in need if not isinstance(exp, dict) or k not in exp]
    if missing:
        raise ValueError(
            f"run: {run / 'results.json'} is not an experiments.rooms run's (its experiment "
            f"lacks {missing})"
        )
    return results


def export(run: Path, name: str, folder: Path = vin_jax.pretrained.FOLDER) -> Path:
    results = check_rooms_run(run)
    with run_lock.hold(run / "sub", "export", reader=True):  # no training writes the run meanwhile
        sub = restore_run(run / "sub")
    exp = results["experiment"]
    planner = vin_jax.HierarchyPlanner.rooms(
        sub.model_config, sub.params, room_size=exp["room_size"], mode="door",
        door_slots=exp["door_slots"], option_cap=exp["option_cap"],
    )  # fmt: skip
    heldout = {
        "four_rooms": results.get("four_rooms_test", {}).get("learned_door_options"),
        "rooms": {k: v["hierarchy"] for k, v in results.get("rooms_test", {}).items()},
        "seed": exp["seed"] + 2,  # the test pairs' seed (vin_jax.pipelines.rooms.rooms_pairs)
    }
    metadata = {
        "trained_by": results["command"],
        "train_data": sub.config.get("windows_config"),
        "command": results["command"],
        "date": results["date"],
        "machine": results["machine"],
        "epoch": sub.epoch,
        "trained_on": results["experiment"]["train_rooms"],
        "heldout": heldout,
    }
    return vin_jax.pretrained.save(planner, name, None, metadata, folder)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, allow_abbrev=False)
    parser.add_argument("--run", type=Path, required=True, help="a finished experiments.rooms run")
    parser.add_argument("--name", required=True, help="the pretrained name (contains 'rooms')")
    args = parser.parse_args(argv)
    if "rooms" not in args.name:
        parser.error(f"--name: expected a name containing 'rooms', got {args.name!r}")
    try:
        check_rooms_run(args.run)
    except ValueError as e:
        parser.error(str(e).replace("run: ", "--run: ", 1))
    print(export(args.run, args.name))
    return 0


if __name__ == "__main__":
    sys.exit(main())
