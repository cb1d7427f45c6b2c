"""Dataset build time and jitted BFS against the plain-Python deque BFS.

    python -m benchmarks.dataset_speed                      # paper size: 5000 x 10, train + test
    python -m benchmarks.dataset_speed --num-maps 500 --bfs-maps 200 --repeats 3   # quick

Times (wall clock, ``block_until_ready`` / NumPy results):
  * build_cold: the first ``build_train_test`` in this process (includes compilation);
  * build_warm: later builds with other seeds (compiled), median/min/max over ``--build-repeats``;
  * bfs_jax: ``jit(vmap(distance_map))`` on ``--bfs-maps`` maps after a warm-up call, and
    bfs_numpy: ``numpy_bfs`` on the same maps, each median/min/max over ``--repeats``; the ratio
    is numpy median / jax median. The two are also checked equal.

Appends one JSON line per run to benchmarks/results/dataset_speed.jsonl and rewrites
benchmarks/results/dataset_speed.md (a table of every run). Timings on a shared machine are noisy:
the load average at the start is recorded with each run.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import statistics
import time

import jax
import numpy as np

from benchmarks.results_io import RESULTS, write_results
from vin_jax import DatasetConfig, GridWorldConfig
from vin_jax.data import building, views
from vin_jax.domains import bfs, gridworld


def _stats(times: list[float]) -> dict:
    return {
        "median_s": statistics.median(times),
        "min_s": min(times),
        "max_s": max(times),
        "n": len(times),
    }


def _timeit(fn, repeats: int) -> dict:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return _stats(times)


def bench_bfs(grid: GridWorldConfig, num_maps: int, repeats: int) -> dict:
    keys = jax.random.split(jax.random.key(123), num_maps)
    maps = jax.jit(jax.vmap(lambda k: gridworld.generate(k, grid)))(keys)
    obstacles, goals = maps.obstacles, maps.goal
    f = jax.jit(jax.vmap(lambda o, g: bfs.distance_map(o, g, grid.corner_cutting)))
    t = time.perf_counter()
    dist = jax.block_until_ready(f(obstacles, goals))  # warm-up (compiles)
    compile_s = time.perf_counter() - t
    jax_t = _timeit(lambda: jax.block_until_ready(f(obstacles, goals)), repeats)
    obs_np, goals_np = np.asarray(obstacles), np.asarray(goals)

    def run_numpy():
        return [
            bfs.numpy_bfs(o, g, grid.corner_cutting) for o, g in zip(obs_np, goals_np, strict=True)
        ]

    ref = np.stack(run_numpy())
    np_t = _timeit(run_numpy, max(1, min(repeats, 3)))
    return {
        "maps": num_maps,
        "jax_compile_s": compile_s,
        "jax": jax_t,
        "numpy": np_t,
        "ratio": np_t["median_s"] / jax_t["median_s"],
        "equal": bool(np.array_equal(np.asarray(dist), ref)),
    }


def bench_build(config: DatasetConfig, num_test_maps: int, repeats: int, chunk_maps: int) -> dict:
    t = time.perf_counter()
    s = building.build_train_test(config, num_test_maps, chunk_maps=chunk_maps)
    cold = time.perf_counter() - t
    warm = []
    for i in range(repeats):
        cfg = DatasetConfig(config.grid, config.num_maps, config.pairs_per_map, config.seed + 1 + i)
        t = time.perf_counter()
        building.build_train_test(cfg, num_test_maps, chunk_maps=chunk_maps)
        warm.append(time.perf_counter() - t)
    return {
        "cold_s": cold,
        "warm": _stats(warm) if warm else None,
        "train": views.summary(s.train) | {"dropped": s.dropped_train},
        "test": views.summary(s.test) | {"dropped": s.dropped_test},
    }


def machine() -> dict:
    try:
        load = os.getloadavg()
    except OSError:
        load = None
    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "loadavg_at_start": load,
        "python": platform.python_version(),
    }


def markdown(rows: list[dict]) -> str:
    """The table of every run's ``rows`` (``dataset_speed.jsonl``)."""
    out = [
        "# Dataset build and BFS speed",
        "",
        "Written by `python -m benchmarks.dataset_speed` (one row per run; raw data in",
        "`dataset_speed.jsonl`). Wall-clock seconds; warm = compiled, median [min, max]. The",
        "machine may be shared: see the load average (1 min) at the start of each run.",
        "",
        "| date (UTC) | device | cpus | load | grid | maps x pairs (train + test) | samples | "
        "build cold | build warm | BFS maps | jitted BFS | numpy BFS | ratio | equal |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        b, q, g = r["build"], r["bfs"], r["config"]["grid"]
        warm = b["warm"]
        warm_s = (
            "-"
            if not warm
            else f"{warm['median_s']:.2f} [{warm['min_s']:.2f}, {warm['max_s']:.2f}]"
        )
        load = r["machine"]["loadavg_at_start"]
        out.append(
            f"| {r['date'][:19]} | {r['device']} | {r['machine']['cpu_count']} | "
            f"{load[0]:.1f} | {g['height']}x{g['width']} <= {g['max_obstacles']} "
            f"{'cut' if g['corner_cutting'] else 'no-cut'} | "
            f"{r['config']['num_maps']}x{r['config']['pairs_per_map']} + "
            f"{r['num_test_maps']}x{r['config']['pairs_per_map']} | "
            f"{b['train']['samples'] + b['test']['samples']} | {b['cold_s']:.2f} | {warm_s} | "
            f"{q['maps']} | {q['jax']['median_s'] * 1e3:.2f} ms [{q['jax']['min_s'] * 1e3:.2f}, "
            f"{q['jax']['max_s'] * 1e3:.2f}] | {q['numpy']['median_s']:.2f} s | "
            f"{q['ratio']:.0f}x | {q['equal']} |"
        )
    return "\n".join(out) + "\n"


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--height", type=int, default=20)
    p.add_argument("--width", type=int, default=20)
    p.add_argument("--max-obstacles", type=int, default=50)
    p.add_argument("--no-corner-cutting", action="store_true")
    p.add_argument("--num-maps", type=int, default=5000, help="training maps (and test maps)")
    p.add_argument("--num-test-maps", type=int, default=None)
    p.add_argument("--pairs-per-map", type=int, default=10)
    p.add_argument("--chunk-maps", type=int, default=500)
    p.add_argument("--build-repeats", type=int, default=2, help="warm builds after the cold one")
    p.add_argument("--bfs-maps", type=int, default=1000)
    p.add_argument("--repeats", type=int, default=7, help="repeats of the BFS timings")
    p.add_argument("--results", default=RESULTS)
    args = p.parse_args(argv)

    grid = GridWorldConfig(args.height, args.width, args.max_obstacles, not args.no_corner_cutting)
    config = DatasetConfig(grid, args.num_maps, args.pairs_per_map, seed=0)
    num_test = args.num_test_maps or args.num_maps
    record = {
        "date": datetime.datetime.now(datetime.UTC).isoformat(),
        "jax": jax.__version__,
        "device": str(jax.devices()[0].device_kind),
        "machine": machine(),
        "config": config.to_dict(),
        "num_test_maps": num_test,
    }
    record["build"] = bench_build(config, num_test, args.build_repeats, args.chunk_maps)
    record["bfs"] = bench_bfs(grid, args.bfs_maps, args.repeats)
    write_results(args.results, "dataset_speed", [record], markdown, echo=False)  # every run
    b, q = record["build"], record["bfs"]
    warm = b["warm"]["median_s"] if b["warm"] else float("nan")
    print(
        f"build {args.num_maps}+{num_test} maps x {args.pairs_per_map}: cold {b['cold_s']:.2f} s, "
        f"warm {warm:.2f} s | BFS {q['maps']} maps: jax {q['jax']['median_s'] * 1e3:.2f} ms, "
        f"numpy {q['numpy']['median_s']:.2f} s, ratio {q['ratio']:.0f}x, equal {q['equal']} | "
        f"load {record['machine']['loadavg_at_start']}"
    )
    return record


if __name__ == "__main__":
    main()
