"""Plan speed of the rooms hierarchy against flat planners on the same rooms worlds (issue 29):
pairs per second of ``vin_jax.plan`` (the whole batched, jitted plan and rollout), after a
warm-up call of the same shape, the median of ``--repeats`` calls.

    python -m benchmarks.rooms_speed                     # 2x2 (the report's 33x33) and 4x4 rooms
    python -m benchmarks.rooms_speed --rooms 2 --pairs 32 --repeats 1    # seconds
    python -m benchmarks.rooms_speed --rooms 8,16 --pairs 128 --queries-per-map 128 \
        --planners rooms_any,rooms_any/per_row,any_gated32,gated32,bfs   # many queries, one map

Every planner plans the same fresh pairs (:func:`vin_jax.pipelines.rooms.rooms_pairs` of the
quick preset's worlds: 0-3 doors per wall): one per map, or ``--queries-per-map`` Q distinct
(start, goal) room cells on each of ``pairs / Q`` maps. ``rooms_any`` goes through
``vin_jax.plan``, which computes its per-map cache (every doorway option) once per distinct map;
``rooms_any/per_row`` is the same planner through ``vin_jax.plan_fn`` (jitted), which plans
every row from scratch (the cache per (map, goal), as ``vin_jax.plan`` did before the cache);
``bfs`` is the jitted BFS expert. The machine is shared: compare planners
within one run. Writes a JSON line per (world, planner) to ``benchmarks/results/rooms_speed.jsonl``
and the run's table to ``benchmarks/results/rooms_speed.md`` (``rooms_speed_many.*`` with
``--queries-per-map`` > 1).
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import os
import statistics
import sys
import time

import jax
import numpy as np

import vin_jax
from benchmarks.results_io import RESULTS, write_results
from benchmarks.vi_speed import machine
from vin_jax.domains import rooms as rw
from vin_jax.pipelines import rooms

PLANNERS = ("rooms_any", "vin20_2ch", "mvprop32", "gated32")
PER_ROW = "/per_row"  # a planner name + this: through plan_fn (no per-map cache)


def load(name: str):
    """A shipped planner by name, or the BFS expert for ``"bfs"``."""
    if name == "bfs":
        return vin_jax.BFSPlanner()
    return vin_jax.pretrained.load(name.removesuffix(PER_ROW))


def _per_row_fn(planner, obstacles, start, goal):
    length = vin_jax.plan(vin_jax.BFSPlanner(), obstacles, start=start, goal=goal).length
    fn = jax.jit(vin_jax.plan_fn(planner, max_steps=vin_jax.planners.rows.budget_bucket(
        int(2 * length.max()))))  # fmt: skip

    def run():
        r = jax.device_get(fn(obstacles, start=start, goal=goal))
        return r._replace(reached=np.asarray(r.reached) & (np.asarray(r.steps) <= 2 * length))

    return run


def many_queries(exp, r: int, pairs: int, q: int, seed: int):
    """``pairs / q`` fresh ``r`` x ``r`` rooms worlds with ``q`` (start, goal) pairs of distinct
    room cells each (NumPy rows)."""
    obstacles, _, _ = rooms.rooms_pairs(exp, r, max(1, pairs // q), seed)
    room = rw.base_layout(r, r, exp.room_size)[1]
    cells = np.argwhere(room > 0)
    rng = np.random.default_rng(seed)
    idx = np.stack([rng.choice(len(cells), 2, replace=False) for _ in range(len(obstacles) * q)])
    return (
        np.repeat(obstacles, q, axis=0),
        cells[idx[:, 0]].astype(np.int32),
        cells[idx[:, 1]].astype(np.int32),
    )


def measure(
    planner, obstacles, *, start, goal, repeats: int, per_row: bool = False, cap: int = 16
) -> dict:
    """Seconds per call (median) and pairs per second of ``vin_jax.plan`` on these rows (with
    ``per_row``: of ``vin_jax.plan_fn``, jitted, on the first ``cap`` rows at once: it holds a
    cache per row)."""
    if per_row:
        obstacles, start, goal = obstacles[:cap], start[:cap], goal[:cap]
        run = _per_row_fn(planner, obstacles, start, goal)
    else:
        run = lambda: vin_jax.plan(planner, obstacles, start=start, goal=goal)  # noqa: E731
    t = time.perf_counter()
    r = run()  # compiles this shape
    first = time.perf_counter() - t
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        r = run()
        times.append(time.perf_counter() - t)
    median = statistics.median(times)
    return {
        "first_call_s": first,
        "median_s": median,
        "pairs_per_s": len(start) / median,
        "reached": float(np.mean(r.reached)),
        "length_ratio": float(
            np.sum(np.asarray(r.steps)[np.asarray(r.reached)])
            / max(1, np.sum(np.asarray(r.length)[np.asarray(r.reached)]))
        ),
        "decisions_per_pair": float(np.mean(r.decisions)),
    }


def table(rows: list[dict]) -> str:
    lines = [
        "| world | map | pairs | queries/map | planner | pairs/s | median s/call | first call s "
        "| reached | steps/BFS | decisions/pair | vs rooms_any |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    base = {r["world"]: r["pairs_per_s"] for r in rows if r["planner"] == "rooms_any"}
    for r in rows:
        ratio = r["pairs_per_s"] / base[r["world"]] if r["world"] in base else float("nan")
        lines.append(
            f"| {r['world']} | {r['size']}x{r['size']} | {r['pairs']} | "
            f"{r.get('queries_per_map', 1)} | {r['planner']} | "
            f"{r['pairs_per_s']:,.1f} | {r['median_s']:.3f} | {r['first_call_s']:.1f} | "
            f"{r['reached']:.1%} | {r.get('length_ratio', float('nan')):.4f} | "
            f"{r['decisions_per_pair']:.1f} | {ratio:.2f}x |"
        )
    return "\n".join(lines)


def parse(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rooms", type=lambda s: [int(x) for x in s.split(",")], default=[2, 4])
    p.add_argument("--pairs", type=int, default=256, help="pairs per world (one per map)")
    p.add_argument("--repeats", type=int, default=3, help="timed calls after the warm-up")
    p.add_argument(
        "--queries-per-map", type=int, default=1,
        help="Q: (start, goal) pairs per map (pairs / Q maps); 1: one pair per map",
    )  # fmt: skip
    p.add_argument(
        "--planners", type=lambda s: s.split(","), default=list(PLANNERS),
        help=f"shipped planners, 'bfs', or NAME{PER_ROW} (through plan_fn, no per-map cache)",
    )  # fmt: skip
    p.add_argument(
        "--per-row-cap", type=int, default=16,
        help=f"NAME{PER_ROW}: rows timed (its pairs/s from them; all rows at once in memory)",
    )  # fmt: skip
    p.add_argument("--seed", type=int, default=5)
    p.add_argument("--out", default=RESULTS)
    opts = p.parse_args(argv)
    for name in opts.planners:
        if name != "bfs" and name.removesuffix(PER_ROW) not in vin_jax.pretrained.names():
            p.error(f"--planners: {name!r} is not a shipped planner, 'bfs' or NAME{PER_ROW}")
    for r in opts.rooms:
        if r < 1:
            p.error(f"--rooms: expected R = C >= 1, got {r}")
    for name in ("pairs", "repeats", "queries_per_map", "per_row_cap"):
        if getattr(opts, name) < 1:
            p.error(f"--{name.replace('_', '-')}: expected >= 1, got {getattr(opts, name)}")
    return opts


def main(argv=None) -> list[dict]:
    opts = parse(argv)
    exp = rooms.RoomsHierarchyConfig()
    run_id = datetime.datetime.now(datetime.UTC).strftime("%Y%m%dT%H%M%S")
    meta = {"run": run_id, "date": datetime.datetime.now(datetime.UTC).isoformat(), **machine()}
    out = []
    for r in opts.rooms:
        q = opts.queries_per_map
        if q == 1:
            obstacles, start, goal = rooms.rooms_pairs(exp, r, opts.pairs, opts.seed)
        else:
            obstacles, start, goal = many_queries(exp, r, opts.pairs, q, opts.seed)
        for name in opts.planners:
            row = measure(
                load(name), obstacles, start=start, goal=goal, repeats=opts.repeats,
                per_row=name.endswith(PER_ROW), cap=opts.per_row_cap,
            )  # fmt: skip
            timed = min(len(start), opts.per_row_cap) if name.endswith(PER_ROW) else len(start)
            row = {**meta, "world": f"{r}x{r}", "size": obstacles.shape[-1],
                   "pairs": timed, "queries_per_map": q, "planner": name,
                   "loadavg": list(os.getloadavg()), **row}  # fmt: skip
            out.append(row)
            print(json.dumps({k: row[k] for k in ("world", "planner", "pairs_per_s", "reached")}))
    md = (
        f"# rooms hierarchy vs flat planners: plan speed\n\nRun {run_id}, {meta['device_kind']}, "
        f"`python -m benchmarks.rooms_speed {' '.join(argv or sys.argv[1:])}` "
        f"({dataclasses.asdict(exp)['eval_doors']} doors per wall at most)\n\n{table(out)}\n"
    )
    # One pair per map: rooms_speed.*; many queries per map: rooms_speed_many.* (RESULTS 7, 9).
    name = "rooms_speed" if opts.queries_per_map == 1 else "rooms_speed_many"
    write_results(opts.out, name, out, md)
    return out


if __name__ == "__main__":
    main()
