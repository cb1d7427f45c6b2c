"""Plan speed of the rooms hierarchy against flat planners on the same rooms worlds (issue 29):
pairs per second of ``vin_jax.plan`` (the whole batched, jitted plan and rollout), after a
warm-up call of the same shape, the median of ``--repeats`` calls.

    python -m benchmarks.rooms_speed                     # 2x2 (the report's 33x33) and 4x4 rooms
    python -m benchmarks.rooms_speed --rooms 2 --pairs 32 --repeats 1    # seconds

Every planner plans the same fresh pairs (one per map, :func:`vin_jax.pipelines.rooms.rooms_pairs`
of the quick preset's worlds: 0-3 doors per wall). The machine is shared: compare planners
within one run. Writes a JSON line per (world, planner) to ``benchmarks/results/rooms_speed.jsonl``
and the run's table to ``benchmarks/results/rooms_speed.md``.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import os
import statistics
import time

import numpy as np

import vin_jax
from benchmarks.results_io import RESULTS, write_results
from benchmarks.vi_speed import machine
from vin_jax.pipelines import rooms

PLANNERS = ("rooms_any", "vin20_2ch", "mvprop32", "gated32")


def measure(planner, obstacles, *, start, goal, repeats: int) -> dict:
    """Seconds per call (median) and pairs per second of ``vin_jax.plan`` on these rows."""
    t = time.perf_counter()
    r = vin_jax.plan(planner, obstacles, start=start, goal=goal)  # compiles this shape
    first = time.perf_counter() - t
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        r = vin_jax.plan(planner, obstacles, start=start, goal=goal)
        times.append(time.perf_counter() - t)
    median = statistics.median(times)
    return {
        "first_call_s": first,
        "median_s": median,
        "pairs_per_s": len(start) / median,
        "reached": float(r.reached.mean()),
        "decisions_per_pair": float(np.mean(r.decisions)),
    }


def table(rows: list[dict]) -> str:
    lines = [
        "| world | map | pairs | planner | pairs/s | median s/call | first call s | reached | "
        "decisions/pair | vs rooms_any |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    base = {r["world"]: r["pairs_per_s"] for r in rows if r["planner"] == "rooms_any"}
    for r in rows:
        ratio = r["pairs_per_s"] / base[r["world"]] if r["world"] in base else float("nan")
        lines.append(
            f"| {r['world']} | {r['size']}x{r['size']} | {r['pairs']} | {r['planner']} | "
            f"{r['pairs_per_s']:,.0f} | {r['median_s']:.3f} | {r['first_call_s']:.1f} | "
            f"{r['reached']:.1%} | {r['decisions_per_pair']:.1f} | {ratio:.2f}x |"
        )
    return "\n".join(lines)


def parse(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rooms", type=lambda s: [int(x) for x in s.split(",")], default=[2, 4])
    p.add_argument("--pairs", type=int, default=256, help="pairs per world (one per map)")
    p.add_argument("--repeats", type=int, default=3, help="timed calls after the warm-up")
    p.add_argument("--planners", type=lambda s: s.split(","), default=list(PLANNERS))
    p.add_argument("--seed", type=int, default=5)
    p.add_argument("--out", default=RESULTS)
    opts = p.parse_args(argv)
    for name in opts.planners:
        if name not in vin_jax.pretrained.names():
            p.error(f"--planners: {name!r} is not a shipped planner")
    for r in opts.rooms:
        if r < 1:
            p.error(f"--rooms: expected R = C >= 1, got {r}")
    for name in ("pairs", "repeats"):
        if getattr(opts, name) < 1:
            p.error(f"--{name}: expected >= 1, got {getattr(opts, name)}")
    return opts


def main(argv=None) -> list[dict]:
    opts = parse(argv)
    exp = rooms.RoomsHierarchyConfig()
    run_id = datetime.datetime.now(datetime.UTC).strftime("%Y%m%dT%H%M%S")
    meta = {"run": run_id, "date": datetime.datetime.now(datetime.UTC).isoformat(), **machine()}
    out = []
    for r in opts.rooms:
        obstacles, start, goal = rooms.rooms_pairs(exp, r, opts.pairs, opts.seed)
        for name in opts.planners:
            row = measure(
                vin_jax.pretrained.load(name),
                obstacles,
                start=start,
                goal=goal,
                repeats=opts.repeats,
            )
            row = {**meta, "world": f"{r}x{r}", "size": obstacles.shape[-1],
                   "pairs": opts.pairs, "planner": name, "loadavg": list(os.getloadavg()), **row}  # fmt: skip
            out.append(row)
            print(json.dumps({k: row[k] for k in ("world", "planner", "pairs_per_s", "reached")}))
    md = (
        f"# rooms hierarchy vs flat planners: plan speed\n\nRun {run_id}, {meta['device_kind']}, "
        f"`python -m benchmarks.rooms_speed` ({dataclasses.asdict(exp)['eval_doors']} doors per "
        f"wall at most)\n\n{table(out)}\n"
    )
    write_results(opts.out, "rooms_speed", out, md)
    return out


if __name__ == "__main__":
    main()
