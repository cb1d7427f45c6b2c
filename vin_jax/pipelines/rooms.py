"""Temporally extended actions at scale, end to end: the induced rooms hierarchy on rooms worlds
of any size (:func:`train_and_evaluate`; the command line is ``experiments.rooms``).

Trains ONE sub-controller VIN (:mod:`vin_jax.hierarchy.rooms_controller`: 8 moves + a learned
STOP) on the room windows of rooms worlds of at most 3 x 3 rooms and of the report's four rooms,
then evaluates the hierarchy that plans over the options induced from each map
(:mod:`vin_jax.hierarchy.induced`: one option per doorway, value iteration over the learned
options' models) once on held-out pairs:

- the report's four rooms (0-5 gaps per wall), against the report's own options ("segment":
  nearest doorway of a wall) with the same sub-controller, and the exact (BFS) window policies;
- rooms worlds of 2 x 2, 4 x 4 and 8 x 8 rooms (0-3 doors per wall), beside the shipped flat
  planners (``--flat``) on the same pairs, with the plan's cost: sub-controller windows,
  value-iteration sweeps and wall time per pair.

Writes into ``workdir``: ``sub/`` (the training run: config, metrics, checkpoints),
``results.json``, ``summary.md`` and ``plan_RxR.png`` (a hierarchical plan with its option
boundaries and early terminations on the largest map).
"""

from __future__ import annotations

import dataclasses
import logging
import time
from pathlib import Path

import jax
import numpy as np

import vin_jax
from vin_jax.domains import four_rooms as fr
from vin_jax.domains import generate_many
from vin_jax.domains import rooms as rw
from vin_jax.hierarchy import induced as ind
from vin_jax.hierarchy import rooms_controller as rc
from vin_jax.hierarchy import rooms_eval as re_
from vin_jax.hierarchy import rooms_plan as rp
from vin_jax.keys import ROOMS_FOUR_ROOMS_TEST, ROOMS_WORLDS_TEST
from vin_jax.pipelines import checks
from vin_jax.pipelines.common import num, pct, run_metadata, write_results
from vin_jax.training import TrainConfig

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class RoomsHierarchyConfig:
    """One run (``experiments.rooms`` makes every field a flag, ``--field-name``)."""

    room_size: int = 15  # cells per room side (the report: 15)
    train_rooms: tuple[int, ...] = (3, 2)  # R = C of the training worlds (each at most 3)
    train_doors: int = 3  # doors per wall in the training worlds: 0..train_doors
    train_maps: int = 60  # maps per training world
    four_rooms_maps: int = 60  # report four-rooms maps added to the training windows
    goals_per_map: int = 4  # goal-option windows per map
    door_slots: int = 5  # doorways per wall with their own option (the report's maps: up to 5)
    sub_k: int | None = None  # sub-controller VI iterations (None: room side + 5)
    sub_l_h: int = 32  # sub-controller hidden channels
    sub_epochs: int = 6  # epochs over the training windows
    sub_batch_size: int = 32  # windows per step
    sub_lr: float = 3e-3  # learning rate
    option_cap: int = 64  # moves before a running option is stopped
    four_rooms_pairs: int = 1000  # held-out four-rooms test pairs (one per map)
    val_pairs: int = 200  # validation four-rooms pairs (settings are chosen on these)
    eval_rooms: tuple[int, ...] = (2, 4, 8)  # R = C of the evaluation worlds
    eval_doors: int = 3  # doors per wall in the evaluation worlds
    eval_pairs: int = 200  # test pairs per evaluation world (one per map)
    flat: tuple[str, ...] = ("vin20_2ch", "mvprop32")  # shipped flat planners compared
    seed: int = 0  # training maps and init; validation seed + 1, test seed + 2
    pictures: bool = True  # draw the plan on the largest evaluation world

    def __post_init__(self) -> None:
        checks.integer(self, "room_size", lo=2)
        for name in ("train_doors", "train_maps", "goals_per_map", "door_slots", "sub_l_h"):
            checks.integer(self, name)
        for name in ("sub_epochs", "sub_batch_size", "option_cap", "eval_doors", "eval_pairs"):
            checks.integer(self, name)
        for name in ("four_rooms_maps", "four_rooms_pairs", "val_pairs"):
            checks.integer(self, name, lo=0)
        checks.integer(self, "sub_k", none="room side + 5")
        checks.integer(self, "seed", lo=0)
        checks.number(self, "sub_lr")
        checks.boolean(self, "pictures")
        if not self.train_rooms or any(not 1 <= r <= 3 for r in self.train_rooms):
            raise ValueError(
                f"train_rooms: expected one or more R = C in [1, 3] (trained on at most 3 x 3 "
                f"rooms), got {self.train_rooms!r}"
            )
        if not self.eval_rooms or any(r < 1 for r in self.eval_rooms):
            raise ValueError(f"eval_rooms: expected R = C >= 1, got {self.eval_rooms!r}")
        for name in ("train_doors", "eval_doors", "door_slots"):
            if getattr(self, name) > self.room_size:
                raise ValueError(f"{name}: expected at most room_size = {self.room_size}")
        if self.eval_doors > self.door_slots:
            raise ValueError(f"eval_doors: expected at most door_slots = {self.door_slots}")
        for name in self.flat:
            if name not in vin_jax.pretrained.names():
                raise ValueError(f"flat: {name!r} is not a shipped planner")

    @property
    def four_rooms(self) -> fr.FourRoomsConfig:
        """The report's four rooms at this room size (0-5 gaps per wall)."""
        return fr.FourRoomsConfig(size=2 * self.room_size + 3, max_gaps=min(5, self.room_size))


def window_config(exp: RoomsHierarchyConfig) -> rc.WindowDataConfig:
    """The training windows' config: the ``train_rooms`` worlds and, at room size 15, four rooms.

    Args:
      exp: the :class:`RoomsHierarchyConfig`.

    Returns:
      A :class:`vin_jax.hierarchy.rooms_controller.WindowDataConfig`.
    """
    worlds = tuple((r, r, exp.train_doors) for r in exp.train_rooms)
    four = exp.four_rooms_maps if exp.room_size == 15 else 0
    return rc.WindowDataConfig(
        worlds, four, exp.train_maps, exp.goals_per_map, exp.room_size, exp.door_slots, True,
        exp.seed,
    )  # fmt: skip


def four_rooms_rows(exp: RoomsHierarchyConfig, n: int, seed: int):
    """``n`` fresh maps of the report's four rooms (one pair each) from ``seed``.

    Args:
      exp: the :class:`RoomsHierarchyConfig` (its ``four_rooms``).
      n: int, the maps (= pairs).
      seed: int, the maps' seed.

    Returns:
      ``(obstacles bool[n, S, S], start int32[n, 2], goal int32[n, 2])``, NumPy arrays, with
      ``S = 2 * room_size + 3``.
    """
    key = jax.random.fold_in(jax.random.key(seed), ROOMS_FOUR_ROOMS_TEST)
    maps = generate_many(fr.generate, key, exp.four_rooms, n)
    return jax.tree.map(np.asarray, (maps.obstacles, maps.start, maps.goal))


def rooms_pairs(exp: RoomsHierarchyConfig, r: int, n: int, seed: int):
    """``n`` fresh ``r`` x ``r`` rooms worlds (one pair each) from ``seed``.

    Args:
      exp: the :class:`RoomsHierarchyConfig` (``room_size``, ``eval_doors``).
      r: int, the rooms per side.
      n: int, the maps (= pairs).
      seed: int, the maps' seed.

    Returns:
      ``(obstacles bool[n, H, W], start int32[n, 2], goal int32[n, 2])``, NumPy arrays.
    """
    cfg = rw.RoomsConfig(r, r, exp.room_size, min(exp.eval_doors, exp.room_size))
    key = jax.random.fold_in(jax.random.key(seed), ROOMS_WORLDS_TEST + r)
    maps = generate_many(rw.generate, key, cfg, n)
    return jax.tree.map(np.asarray, (maps.obstacles, maps.start, maps.goal))


def _flat_row(name: str, obstacles, start, goal) -> dict:
    planner = vin_jax.pretrained.load(name)
    vin_jax.plan(planner, obstacles[:1], start=start[:1], goal=goal[:1])  # warm-up compile
    t0 = time.perf_counter()
    res = vin_jax.plan(planner, obstacles, start=start, goal=goal)
    seconds = time.perf_counter() - t0
    reached = res.reached & (res.steps <= 2 * res.length)
    ratio = res.steps[reached] / np.maximum(res.length[reached], 1)
    h, w = obstacles.shape[-2:]
    cfg = planner.model_config
    sweeps = cfg.resolved_k(h, w) if hasattr(cfg, "resolved_k") else vin_jax.models.default_k(h, w)
    return {
        "planner": name,
        "pairs": len(start),
        "reached": float(reached.mean()),
        "length_ratio": float(ratio.mean()) if len(ratio) else float("nan"),
        "shortest": float((ratio == 1).mean()) if len(ratio) else float("nan"),
        "sweeps_per_plan": int(sweeps),
        "seconds_per_pair": seconds / len(start),
    }


def _picture(params, cfg, exp: RoomsHierarchyConfig, obstacles, start, goal, path: Path) -> None:
    import matplotlib.pyplot as plt

    spec = ind.OptionSpec.for_shape(obstacles.shape, exp.room_size, door_slots=exp.eval_doors)
    plans = re_.hierarchy_plans(params, obstacles[None], goal[None], config=cfg, spec=spec)
    executor = rp.rooms_executor("door", exp.eval_doors, exp.option_cap)
    length = int(vin_jax.plan(vin_jax.BFSPlanner(), obstacles, start=start, goal=goal).length[0])
    budget = 2 * length
    tr = re_.hierarchy_rollouts(
        plans, obstacles[None], start[None], goal[None], np.array([budget], np.int32), spec=spec,
        executor=executor, max_steps=vin_jax.core.engine.bucket_budget(budget),
    )  # fmt: skip
    tr = jax.device_get(tr)
    pos, choices = np.asarray(tr.positions[0]), np.asarray(tr.choices[0])
    steps = int(tr.steps[0])
    room = np.asarray(ind.geometry(spec)[2])
    fig, ax = plt.subplots(figsize=(8, 8))
    ax.imshow(obstacles, cmap="Greys", interpolation="nearest")
    cuts = [t for t in range(steps + 1) if t < len(choices) and choices[t] >= 0] + [steps]
    colors = plt.cm.tab10(np.arange(len(cuts)) % 10)
    for j in range(len(cuts) - 1):
        seg = pos[cuts[j] : cuts[j + 1] + 1]
        ax.plot(seg[:, 1], seg[:, 0], "-", color=colors[j], lw=2)
    dec = pos[cuts[:-1]]
    ax.plot(dec[:, 1], dec[:, 0], "o", ms=5, mfc="white", mec="k", label="option boundary")
    early = [c for c in cuts[1:-1] if room[pos[c][0], pos[c][1]] > 0]
    if early:
        e = pos[early]
        ax.plot(e[:, 1], e[:, 0], "x", color="red", ms=9, mew=2, label="early termination")
    ax.plot(start[1], start[0], "s", color="tab:blue", ms=8, label="start")
    ax.plot(goal[1], goal[0], "*", color="gold", mec="k", ms=14, label="goal")
    r = rw.rooms_shape(obstacles.shape, exp.room_size)
    ax.set_title(
        f"{r[0]}x{r[1]} rooms: {steps} moves (shortest {length}), "
        f"{int(tr.decisions[0])} options, {len(early)} early terminations"
    )
    ax.legend(loc="upper right", fontsize=8)
    ax.set_xticks([])
    ax.set_yticks([])
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def train_and_evaluate(
    exp: RoomsHierarchyConfig, workdir: str | Path, resume: bool = False, command: str = ""
) -> dict:
    """Build the windows, train the sub-controller, evaluate, write results and the picture.

    Args:
      exp: the :class:`RoomsHierarchyConfig`.
      workdir: the output folder; the training run is ``workdir/sub``.
      resume: continue a killed training from its checkpoints.
      command: the command line, recorded in the results.

    Returns:
      The results dict (as ``results.json``): run metadata, ``experiment``, ``windows``,
      ``train_seconds``, ``final_train_accuracy``, ``four_rooms_validation`` and
      ``four_rooms_test`` (when asked for) and ``rooms_test`` (``"RxR"`` -> ``hierarchy`` and
      ``flat`` rows).
    """
    checks.config_of(exp, RoomsHierarchyConfig)
    out_dir = Path(workdir)
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    windows = rc.build_windows(window_config(exp))
    data_s = time.perf_counter() - t0
    log.info("windows: %d (%.0fs)", len(windows["label"]), data_s)
    cfg = rc.sub_config(exp.room_size, exp.sub_k, exp.sub_l_h)
    tc = TrainConfig(
        learning_rate=exp.sub_lr, batch_size=exp.sub_batch_size, epochs=exp.sub_epochs,
        eval_pairs=0, seed=exp.seed,
    )  # fmt: skip
    res = rc.train_subcontroller(
        cfg, tc, windows, exp.room_size, run_dir=out_dir / "sub", resume=resume,
        extra_config={"windows_config": dataclasses.asdict(window_config(exp))},
    )  # fmt: skip
    params = res.params
    results: dict = {
        **run_metadata(command),
        "experiment": dataclasses.asdict(exp),
        "windows": len(windows["label"]),
        "train_seconds": res.seconds,
        "final_train_accuracy": res.metrics[-1]["train_accuracy"] if res.metrics else None,
    }
    fr_spec = ind.OptionSpec(2, 2, exp.room_size, "door", exp.door_slots)
    seg_spec = ind.OptionSpec(2, 2, exp.room_size, "segment", exp.door_slots)
    kw = {"option_cap": exp.option_cap}
    if exp.val_pairs:
        ob, st, go = four_rooms_rows(exp, exp.val_pairs, exp.seed + 1)
        results["four_rooms_validation"] = re_.summarize(
            re_.evaluate(params, cfg, ob, st, go, fr_spec, **kw)
        )
        log.info("four rooms, validation: %s", results["four_rooms_validation"])
    if exp.four_rooms_pairs:
        ob, st, go = four_rooms_rows(exp, exp.four_rooms_pairs, exp.seed + 2)
        results["four_rooms_test"] = {
            "learned_door_options": re_.summarize(
                re_.evaluate(params, cfg, ob, st, go, fr_spec, **kw)
            ),
            "learned_segment_options": re_.summarize(
                re_.evaluate(params, cfg, ob, st, go, seg_spec, **kw)
            ),
            "expert_door_options": re_.summarize(
                re_.evaluate(None, None, ob, st, go, fr_spec, **kw)
            ),
            "expert_segment_options": re_.summarize(
                re_.evaluate(None, None, ob, st, go, seg_spec, **kw)
            ),
        }
        log.info("four rooms, test: %s", results["four_rooms_test"])
    results["rooms_test"] = {}
    largest = None
    for r in exp.eval_rooms:
        ob, st, go = rooms_pairs(exp, r, exp.eval_pairs, exp.seed + 2)
        # One option per doorway of the layouts here (at most eval_doors per wall).
        spec = ind.OptionSpec(r, r, exp.room_size, "door", exp.eval_doors)
        row = {"hierarchy": re_.summarize(re_.evaluate(params, cfg, ob, st, go, spec, **kw))}
        row["hierarchy"]["windows_per_plan"] = spec.num_rooms * spec.num_slots
        row["hierarchy"]["sub_k"] = cfg.k
        row["flat"] = [_flat_row(name, ob, st, go) for name in exp.flat]
        results["rooms_test"][f"{r}x{r}"] = row
        log.info("%dx%d rooms: %s", r, r, row)
        far = int(np.argmax(np.abs(st - go).max(-1)))  # the pair farthest apart (Chebyshev)
        largest = (ob[far], st[far], go[far])
    if exp.pictures and largest is not None:
        _picture(
            params,
            cfg,
            exp,
            *largest,
            out_dir / f"plan_{exp.eval_rooms[-1]}x{exp.eval_rooms[-1]}.png",
        )
    write_results(out_dir, results)
    (out_dir / "summary.md").write_text(summary_markdown(results))
    return results


def summary_markdown(r: dict) -> str:
    """The results as Markdown: the sub-controller, then the four-rooms and rooms-worlds tables.

    Args:
      r: :func:`train_and_evaluate`'s results dict.

    Returns:
      str, the Markdown of ``summary.md``.
    """
    lines = [f"# rooms hierarchy ({r['date']}, {r['machine']})", "", f"`{r['command']}`", ""]
    lines.append(
        f"Sub-controller: {r['windows']} training windows, {r['train_seconds'] / 60:.1f} min, "
        f"final train accuracy {r['final_train_accuracy']}"
    )
    head = "| | pairs | reached | length ratio | shortest | decisions/pair | early/pair | s/pair |"
    sep = "|---|---|---|---|---|---|---|---|"

    def row(name, s):
        return (
            f"| {name} | {s['pairs']} | {pct(s['reached'])} | {num(s['length_ratio'])} | "
            f"{pct(s['shortest'])} | {s['decisions_per_pair']:.2f} | {s['early_per_pair']:.3f} | "
            f"{s['seconds_per_pair'] * 1e3:.1f} ms |"
        )

    if "four_rooms_test" in r:
        lines += ["", "## Four rooms, held-out test pairs", "", head, sep]
        lines += [row(k, v) for k, v in r["four_rooms_test"].items()]
    lines += ["", "## Rooms worlds, held-out test pairs", ""]
    lines += ["| world | planner | reached | length ratio | shortest | sweeps | s/pair |"]
    lines += ["|---|---|---|---|---|---|---|"]
    for world, v in r["rooms_test"].items():
        h = v["hierarchy"]
        lines.append(
            f"| {world} | hierarchy ({h['windows_per_plan']} windows x {h['sub_k']} sweeps + "
            f"{h['sweeps_per_plan']:.1f} SMDP sweeps) | {pct(h['reached'])} | "
            f"{num(h['length_ratio'])} | {pct(h['shortest'])} | {h['sub_k']} + "
            f"{h['sweeps_per_plan']:.1f} | {h['seconds_per_pair'] * 1e3:.1f} ms |"
        )
        for f in v["flat"]:
            lines.append(
                f"| {world} | {f['planner']} | {pct(f['reached'])} | {num(f['length_ratio'])} | "
                f"{pct(f['shortest'])} | {f['sweeps_per_plan']} | "
                f"{f['seconds_per_pair'] * 1e3:.1f} ms |"
            )
    return "\n".join(lines) + "\n"
