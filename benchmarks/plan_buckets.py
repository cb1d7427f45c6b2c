"""Compilations and time per pair of ``vin_jax.plan`` over calls of random sizes, against repeated
calls of one size (issue: plan compiled again for every new batch size and number of (map, goal)
rows).

    python -m benchmarks.plan_buckets            # 20 calls of 64-512 rows, the 20x20 VIN
    python -m benchmarks.plan_buckets --quick    # 6 calls of 8-64 rows, 8x8, a small VIN

For each call of the random phase, a fresh batch of ``n`` rows (``n`` uniform in
[``min_rows``, ``max_rows``], about ``n / 4`` distinct maps, so the number of distinct (map, goal)
rows changes too) is planned; XLA compilations are counted by JAX's monitoring events
(every backend compile is counted, the BFS's and the rollout's included). Then the same
planner plans one size repeatedly. Steady-state time per pair: the median over the calls that
compiled nothing. The machine is shared: compare the two phases' ratio, measured in one run.

Before them, the issue-40 ladder: one call per batch size B = 3, 5, 7, 8, 9, 17 on fresh random
16x16 maps with the default budget (twice each row's optimum), then the same calls with
``budget=40``, each from cold caches: the shapes ``vin_jax.planners.compiled_shapes()`` adds
over the calls, the XLA compilations (plan's, the rows drawn beforehand), and each call's
rollout length (``PlanResult.path``'s axis 1, minus 1).

Writes a JSON line per phase to ``benchmarks/results/plan_buckets.jsonl`` and the run's tables to
``benchmarks/results/plan_buckets.md``.
"""

from __future__ import annotations

import argparse
import datetime
import statistics
import time

import jax
import numpy as np

import vin_jax
from benchmarks.results_io import RESULTS, write_results
from benchmarks.vi_speed import machine
from vin_jax import models, planners, testing
from vin_jax.domains import bfs
from vin_jax.models import vin

_COMPILES = [0]


def _count(event: str, *args, **kwargs) -> None:
    if event.endswith("backend_compile_duration"):  # one XLA compilation
        _COMPILES[0] += 1


jax.monitoring.register_event_duration_secs_listener(_count)


def rows(key, n: int, size: int):
    """``n`` rows on about ``n / 4`` distinct maps of ``size`` (4 starts and goals a map)."""
    obstacles, start, goal = testing.random_rows(key, (size, size), -(-n // 4))
    k = np.random.default_rng(int(jax.random.randint(key, (), 0, 2**31 - 1)))
    pick = np.repeat(np.arange(len(obstacles)), 4)[:n]
    o = obstacles[pick]
    cells = [np.argwhere(~m) for m in o]
    s = np.stack([c[k.integers(len(c))] for c in cells]).astype(np.int32)
    g = goal[pick]
    # a start cut off from its goal is replaced by the generator's (which always reaches it)
    d = np.asarray(jax.vmap(bfs.distance_map)(o, g))
    bad = d[np.arange(n), s[:, 0], s[:, 1]] >= bfs.UNREACHABLE
    s[bad] = start[pick][bad]
    return o, g, s


def timed(planner, o, g, s) -> tuple[float, int]:
    before = _COMPILES[0]
    t = time.perf_counter()
    vin_jax.plan(planner, o, start=s, goal=g)
    return time.perf_counter() - t, _COMPILES[0] - before


def run(calls: int, min_rows: int, max_rows: int, size: int, l_h: int, seed: int = 0) -> list:
    cfg = vin.VINConfig(k=vin.default_k(size, size), l_h=l_h, include_agent=False)
    planner = vin_jax.Planner(cfg, models.make(cfg).init(jax.random.key(seed), (size, size)))
    rng = np.random.default_rng(seed)
    keys = jax.random.split(jax.random.key(seed + 1), calls + 1)
    sizes = rng.integers(min_rows, max_rows + 1, calls)
    out = []
    for phase, ns in (("random sizes", sizes), ("one size", np.full(calls, max_rows))):
        times, comps, pairs = [], [], []
        for i, n in enumerate(ns):
            o, g, s = rows(keys[i if phase == "random sizes" else -1], int(n), size)
            dt, c = timed(planner, o, g, s)
            times.append(dt), comps.append(c), pairs.append(int(n))
        steady = [t / p for t, c, p in zip(times, comps, pairs, strict=True) if c == 0]
        out.append({
            "phase": phase, "calls": calls, "size": size, "l_h": l_h,
            "rows": [int(x) for x in ns], "compilations": int(sum(comps)),
            "calls_that_compiled": int(sum(c > 0 for c in comps)),
            "steady_ms_per_pair": 1e3 * statistics.median(steady) if steady else None,
            "first_call_s": times[0],
        })  # fmt: skip
    return out


LADDER = (3, 5, 7, 8, 9, 17)  # the batch sizes of the default-budget measurement


def ladder(batches: tuple[int, ...] = LADDER, size: int = 16, l_h: int = 8, seed: int = 0,
           budget: int | None = None) -> dict:  # fmt: skip
    """One call of ``vin_jax.plan`` per batch size in ``batches`` (fresh random maps of ``size``
    each, so each call's longest path differs), with the default budget (``budget`` None) or a
    fixed one: the shapes :func:`vin_jax.planners.compiled_shapes` adds over the calls, the
    XLA compilations, and the rollout length (``path``'s axis 1) of each call."""
    cfg = vin.VINConfig(k=vin.default_k(size, size), l_h=l_h, include_agent=False)
    planner = vin_jax.Planner(cfg, models.make(cfg).init(jax.random.key(seed), (size, size)))
    keys = jax.random.split(jax.random.key(seed + 7), len(batches))
    calls = [testing.random_rows(k, (size, size), b) for k, b in zip(keys, batches, strict=True)]
    planners.clear_compiled()  # from cold: every shape these calls need is counted
    shapes0, comps0, lengths = planners.compiled_shapes(), _COMPILES[0], []  # plan's, from here
    for obstacles, start, goal in calls:
        res = vin_jax.plan(planner, obstacles, start=start, goal=goal, budget=budget)
        lengths.append(int(res.path.shape[1]) - 1)
    return {
        "phase": f"B = {', '.join(map(str, batches))}, budget {budget or 'default'}",
        "calls": len(batches), "size": size, "l_h": l_h, "rows": list(batches),
        "budget": budget, "compiled_shapes": planners.compiled_shapes() - shapes0,
        "compilations": _COMPILES[0] - comps0, "path_steps": lengths,
    }  # fmt: skip


def ladder_table(records: list[dict]) -> str:
    lines = [
        "| calls (batch sizes, maps) | budget | plan's compiled shapes | XLA compilations | "
        "path steps (T) per call |",
        "|---|---|---|---|---|",
    ]
    for r in records:
        lines.append(
            f"| {', '.join(map(str, r['rows']))} ({r['size']}x{r['size']}) | "
            f"{r['budget'] or 'default'} | {r['compiled_shapes']} | {r['compilations']} | "
            f"{', '.join(map(str, r['path_steps']))} |"
        )
    return "\n".join(lines)


def table(records: list[dict]) -> str:
    lines = [
        "| phase | calls | rows per call | XLA compilations | calls that compiled | "
        "steady ms / pair |",
        "|---|---|---|---|---|---|",
    ]
    for r in records:
        ms = "-" if r["steady_ms_per_pair"] is None else f"{r['steady_ms_per_pair']:.3f}"
        span = f"{min(r['rows'])}-{max(r['rows'])}"
        lines.append(
            f"| {r['phase']} | {r['calls']} | {span} | {r['compilations']} | "
            f"{r['calls_that_compiled']} | {ms} |"
        )
    return "\n".join(lines)


def parse(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="6 calls of 8-64 rows on 8x8 maps")
    p.add_argument("--out", default=RESULTS, help="folder of plan_buckets.jsonl and .md")
    return p.parse_args(argv)


def main(argv=None) -> None:
    args = parse(argv)
    # The default-budget ladder, then the same calls with a fixed budget, each from cold caches.
    ladders = [ladder(), ladder(budget=40)]
    if args.quick:
        records = run(6, 8, 64, 8, 8)
    else:
        records = run(20, 64, 512, 20, 150)
    meta = {"date": datetime.datetime.now(datetime.UTC).isoformat(), "machine": machine(),
            "quick": args.quick}  # fmt: skip
    text = (
        f"# plan_buckets ({meta['date'][:16]} UTC, {meta['machine']['device_kind']}, "
        f"{meta['machine']['cpu_count']} cores; `python -m benchmarks.plan_buckets"
        f"{' --quick' if args.quick else ''}`)\n\n{table(records)}\n\n"
        f"The default budget over calls of several batch sizes (16x16 random maps, one call "
        f"each):\n\n{ladder_table(ladders)}\n"
    )
    rows = [{**meta, **r} for r in records + ladders]
    write_results(args.out, "plan_buckets", rows, text)


if __name__ == "__main__":
    main()
