"""Planning and training throughput of the planners beside each other: the report's VIN (fast
path, K by the paper's rule at each size) against the max-propagation planner
(:mod:`vin_jax.models.mvprop`, run to its fixed point), on the map sizes of the beyond-the-horizon
experiment.

    python -m benchmarks.planner_speed            # 20, 32, 64, 100 (a few minutes on 2 cores)
    python -m benchmarks.planner_speed --quick    # 20 and 32, B = 32 (about a minute)
    python -m benchmarks.planner_speed --scaling --gated gated32   # 64-256 mazes, random maps

``--scaling`` (issue 28) times one plan of the trained max-propagation planners (``mvprop32``,
the gated planner with its two schedules) beside the jitted BFS expert on perfect mazes and
random maps of 64, 128 and 256 cells a side, with the propagation's iterations; it writes
``planner_scaling.jsonl`` and ``planner_scaling.md``.

Each case (map size S, batch B) times, for each planner, on the same B random-obstacle maps
(at most S * S / 8 obstacles, a goal each; ``vin_jax.domains.gridworld``):
  * plan: one forward pass per (map, goal) and the argmax move at every cell (what
    ``vin_jax.plan`` runs for these planners), jitted; samples/s = maps/s.
  * train: forward, the cross-entropy of the logits at one cell per map to the BFS label there,
    backward, an optax Adam update, jitted.
MVProp's work depends on the map (its ``while_loop`` stops at the fixed point): its iterations
on the batch are recorded beside the VIN's K. Timing as ``benchmarks.vi_speed`` (compile timed
apart, one warm-up, median of the calls). The machine is shared: compare the ratio mvprop / VIN,
measured minutes apart in the same run.

Writes a JSON line per measurement to ``benchmarks/results/planner_speed.jsonl`` and this run's
table to ``benchmarks/results/planner_speed.md``.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import os

import jax
import jax.numpy as jnp
import numpy as np
import optax

from benchmarks.results_io import RESULTS, write_results
from benchmarks.vi_speed import compile_and_time, machine, peak_rss_mb
from vin_jax import models, training
from vin_jax.domains import bfs, families, gridworld
from vin_jax.models import mvprop, vin

PLANNERS = ("vin", "mvprop")


@dataclasses.dataclass(frozen=True)
class Case:
    size: int
    batch: int


def planner_config(name: str, size: int):
    """The shipped planners' shapes: the 20x20 VIN (l_h = 150, 8 Q channels, K by the paper's
    rule at ``size``) and the max-propagation planner (l_h = 16)."""
    if name == "vin":
        return vin.VINConfig(k=vin.default_k(size, size), l_h=150, l_q=8, include_agent=False)
    return mvprop.MVPropConfig(l_h=16)


def batch(case: Case, seed: int = 0):
    """Observations float32[B, S, S, 2] (goal, obstacles), a free non-goal cell per map and the
    BFS expert's move there (the lowest-index optimal move)."""
    grid = gridworld.GridWorldConfig(case.size, case.size, case.size * case.size // 8)
    maps = [gridworld.generate(k, grid) for k in jax.random.split(jax.random.key(seed), case.batch)]
    obstacles = np.stack([np.asarray(m.obstacles) for m in maps])
    goal = np.stack([np.asarray(m.goal) for m in maps]).astype(np.int32)
    start = np.stack([np.asarray(m.start) for m in maps]).astype(np.int32)
    _, optimal = bfs.goal_maps(obstacles, goal)
    label = optimal[np.arange(case.batch), start[:, 0], start[:, 1]].argmax(-1).astype(np.int32)
    obs = jax.vmap(lambda o, g: gridworld.observation(o, g, g, False))(
        jnp.asarray(obstacles), jnp.asarray(goal)
    )
    return obs, jnp.asarray(start), jnp.asarray(label)


def measure(case: Case, name: str, mode: str, opts) -> dict:
    cfg = planner_config(name, case.size)
    obs, pos, label = batch(case)
    params = models.make(cfg).init(jax.random.key(0), obs.shape[1:3])
    apply = models.make(cfg).apply
    opt = optax.adam(1e-3)

    def plan(params, obs, pos):
        return jnp.argmax(apply(params, obs, pos).policy_logits[..., :8], axis=-1)

    def loss(p, obs, pos, label):
        logits = apply(p, obs, pos).logits
        return optax.softmax_cross_entropy_with_integer_labels(logits, label).mean(), 0.0

    train = training.make_update(loss, opt)  # the library's optimiser step
    state = training.TrainState(params, opt.init(params), 0)
    args = (params, obs, pos) if mode == "plan" else (state, obs, pos, label)
    out = compile_and_time(jax.jit(plan if mode == "plan" else train), args, opts)
    if name == "mvprop":
        out["iterations"] = int(mvprop.iterations(params, obs, cfg))
    else:
        out["iterations"] = cfg.k
    return out


def record(case: Case, name: str, mode: str, result: dict, run_id: str, meta: dict) -> dict:
    times = result.pop("times_s")
    median = float(np.median(times))
    return {
        "run": run_id, "date": datetime.datetime.now(datetime.UTC).isoformat(), **meta,
        "loadavg": list(os.getloadavg()), "case": dataclasses.asdict(case), "planner": name,
        "mode": mode, "n": len(times), "median_s": median, "min_s": min(times),
        "max_s": max(times), "samples_per_s": case.batch / median, "maxrss_mb": peak_rss_mb(),
        **result,
    }  # fmt: skip


def table(rows: list[dict]) -> str:
    """Markdown: one line per (size, batch, mode), the VIN and MVProp side by side, the ratio."""
    by_key: dict = {}
    for r in rows:
        key = (r["case"]["size"], r["case"]["batch"], r["mode"])
        by_key.setdefault(key, {})[r["planner"]] = r
    lines = [
        "| map | B | mode | VIN K | VIN maps/s | MVProp iterations | MVProp maps/s | "
        "MVProp / VIN | median ms VIN / MVProp | compile s VIN / MVProp |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for (size, b, mode), pair in sorted(by_key.items()):
        v, m = pair.get("vin"), pair.get("mvprop")
        rate = lambda r: f"{r['samples_per_s']:,.0f}" if r else "-"  # noqa: E731
        ratio = f"{m['samples_per_s'] / v['samples_per_s']:.2f}x" if v and m else "-"
        ms = " / ".join(f"{r['median_s'] * 1e3:.1f}" if r else "-" for r in (v, m))
        comp = " / ".join(f"{r['compile_s']:.2f}" if r else "-" for r in (v, m))
        lines.append(
            f"| {size}x{size} | {b} | {mode} | {v['iterations'] if v else '-'} | {rate(v)} | "
            f"{m['iterations'] if m else '-'} | {rate(m)} | {ratio} | {ms} | {comp} |"
        )
    return "\n".join(lines)


def cases(opts) -> list[Case]:
    return [Case(s, opts.batch) for s in opts.sizes]


def parse(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="20 and 32, B = 32")
    p.add_argument(
        "--sizes", type=lambda s: [int(x) for x in s.split(",")], default=[20, 32, 64, 100]
    )
    p.add_argument("--batch", type=int, default=32, help="maps per call")
    p.add_argument("--modes", type=lambda s: s.split(","), default=["plan", "train"])
    p.add_argument("--repeats", type=int, default=5, help="at least this many timed calls")
    p.add_argument("--max-repeats", type=int, default=20)
    p.add_argument("--min-time", type=float, default=1.0, help="keep timing for this long (s)")
    p.add_argument("--out", default=RESULTS)
    p.add_argument("--scaling", action="store_true", help="long paths: 64-256 mazes, BFS beside")
    p.add_argument("--gated", default="gated32", help="--scaling: a pretrained name or run folder")
    p.add_argument(
        "--planners", type=lambda s: s.split(","), default=list(SCALING_PLANNERS),
        help="--scaling: of " + ",".join(SCALING_PLANNERS),
    )  # fmt: skip
    opts = p.parse_args(argv)
    if opts.scaling:
        if "--sizes" not in (argv or []):
            opts.sizes = list(SCALING_SIZES)
        if "--batch" not in (argv or []):
            opts.batch = 4
        for n in opts.planners:
            if n not in SCALING_PLANNERS:
                p.error(f"--planners: expected some of {','.join(SCALING_PLANNERS)}, got {n!r}")
    if opts.quick:
        opts.sizes, opts.batch = [20, 32], 32
    for s in opts.sizes:
        if s < 4:
            p.error(f"--sizes: expected sizes >= 4, got {s}")
    if opts.batch < 1:
        p.error(f"--batch: expected >= 1, got {opts.batch}")
    for m in opts.modes:
        if m not in ("plan", "train"):
            p.error(f"--modes: expected plan and/or train, got {m!r}")
    return opts


def main(argv=None) -> None:
    import shlex
    import sys

    args = sys.argv[1:] if argv is None else list(argv)
    opts = parse(args)
    if opts.scaling:
        return scaling_main(opts, args)
    meta, run_id = machine(), datetime.datetime.now(datetime.UTC).strftime("%Y%m%dT%H%M%S")
    rows = []
    for case in cases(opts):
        for mode in opts.modes:
            for name in PLANNERS:
                rows.append(record(case, name, mode, measure(case, name, mode, opts), run_id, meta))
                r = rows[-1]
                print(
                    f"{case.size:3d}x{case.size:<3d} B={case.batch} {mode:5s} {name:6s} "
                    f"{r['samples_per_s']:9.1f} maps/s  median {r['median_s'] * 1e3:.1f} ms  "
                    f"iterations {r['iterations']}",
                    flush=True,
                )
    load = rows[0]["loadavg"][0], rows[-1]["loadavg"][0]
    md = (
        f"# Planner speed (run {run_id})\n\n"
        f"jax {meta['jax']}, {meta['device']} ({meta['cpu_count']} cores), "
        f"{rows[0]['date'][:16]} UTC. Load average at start {load[0]:.1f}, at end {load[1]:.1f} "
        "(a shared machine: compare the ratios). Command: `python -m benchmarks.planner_speed"
        f"{' ' + shlex.join(args) if args else ''}`. Maps/s = B / median seconds per call; plan = one "
        "forward pass per (map, goal) + the argmax at every cell; train = forward, backward, "
        "Adam. MVProp iterations: to its fixed point on this batch.\n\n" + table(rows) + "\n"
    )
    write_results(opts.out, "planner_speed", rows, md)


# ---------------------------------------------------------------------------------------------
# Scaling to long paths (issue 28): `python -m benchmarks.planner_speed --scaling`.

SCALING_SIZES = (64, 128, 256)
SCALING_PLANNERS = ("bfs", "mvprop", "gated", "gated_sweep")


def scaling_maps(kind: str, size: int, batch: int, seed: int = 0):
    """obstacles bool[B, S, S] (perfect mazes or random obstacles, at most S * S / 8) and a goal
    per map (a free cell drawn from ``seed``)."""
    keys = jax.random.split(jax.random.key(seed), batch)
    if kind == "maze":
        obstacles = np.stack(
            [np.asarray(families.generate_maze(k, families.MazeConfig(size, size))) for k in keys]
        )
    else:
        grid = gridworld.GridWorldConfig(size, size, size * size // 8)
        obstacles = np.stack([np.asarray(gridworld.generate(k, grid).obstacles) for k in keys])
    rng = np.random.default_rng(seed)
    goal = np.stack([(f := np.argwhere(~o))[rng.integers(len(f))] for o in obstacles])
    return obstacles, goal.astype(np.int32)


def scaling_planner(name: str, gated_source: str | None):
    """(config, params) of a trained planner: the shipped ``mvprop32``; the gated planner (a
    pretrained name or a run folder), with the Jacobi or the sweep schedule. Trained ones: an
    untrained planner's walls are cheap, so its propagation takes the straight-line distance."""
    import vin_jax

    if name == "mvprop":
        p = vin_jax.pretrained.load("mvprop32")
        return p.model_config, p.params
    if gated_source in vin_jax.pretrained.names():
        p = vin_jax.pretrained.load(gated_source)
        cfg, params = p.model_config, p.params
    else:
        run = vin_jax.restore_run(gated_source)
        cfg, params = run.model_config, run.params
    schedule = "sweep" if name == "gated_sweep" else "jacobi"
    return dataclasses.replace(cfg, schedule=schedule), params


def measure_scaling(kind: str, size: int, name: str, opts) -> dict:
    """Time one plan (the value image and the argmax move of every cell, B maps per call) and
    count the propagation's iterations (the BFS: its levels, the largest distance + 1)."""
    obstacles, goal = scaling_maps(kind, size, opts.batch)
    if name == "bfs":
        fn = jax.jit(lambda o, g: bfs._goal_maps_chunk(o, g, True))
        args = (jnp.asarray(obstacles), jnp.asarray(goal))
        out = compile_and_time(fn, args, opts)
        dist = np.asarray(fn(*args)[0])
        out["iterations"] = int(dist[dist < bfs.UNREACHABLE].max()) + 1
        return out
    from vin_jax.models import gated_prop

    cfg, params = scaling_planner(name, opts.gated)
    obs = jax.vmap(lambda o, g: gridworld.observation(o, g, g, False))(
        jnp.asarray(obstacles), jnp.asarray(goal)
    )
    apply = models.make(cfg).apply

    def plan(params, obs, goal):
        out = apply(params, obs, goal)
        return jnp.argmax(out.policy_logits[..., :8], axis=-1), out.value

    out = compile_and_time(jax.jit(plan), (params, obs, jnp.asarray(goal)), opts)
    module = mvprop if name == "mvprop" else gated_prop
    out["iterations"] = int(module.iterations(params, obs, cfg))
    return out


def scaling_table(rows: list[dict]) -> str:
    """Markdown: one line per (maps, size), each planner's iterations and ms per map, and each
    one's time over the BFS expert's (measured in the same run)."""
    by_key: dict = {}
    for r in rows:
        by_key.setdefault((r["kind"], r["case"]["size"]), {})[r["planner"]] = r
    names = [n for n in SCALING_PLANNERS if any(n in v for v in by_key.values())]
    head = " | ".join(f"{n} iterations | {n} ms/map" for n in names)
    lines = [
        f"| maps | size | B | {head} | " + " | ".join(f"{n} / bfs" for n in names[1:]) + " |",
        "|---|---|---|" + "---|---|" * len(names) + "---|" * len(names[1:]),
    ]
    for (kind, size), got in sorted(by_key.items()):
        cells, b = [], None
        for n in names:
            r = got.get(n)
            b = b or (r and r["case"]["batch"])
            cells.append(f"{r['iterations']} | {r['ms_per_map']:.1f}" if r else "- | -")
        base = got.get("bfs")
        ratios = [
            f"{got[n]['ms_per_map'] / base['ms_per_map']:.1f}x" if base and n in got else "-"
            for n in names[1:]
        ]
        lines.append(f"| {kind} | {size}x{size} | {b} | " + " | ".join(cells + ratios) + " |")
    return "\n".join(lines)


def scaling_main(opts, args) -> None:
    import shlex

    meta, run_id = machine(), datetime.datetime.now(datetime.UTC).strftime("%Y%m%dT%H%M%S")
    rows = []
    for kind in ("maze", "random"):
        for size in opts.sizes:
            for name in opts.planners:
                case = Case(size, opts.batch)
                r = record(
                    case, name, "plan", measure_scaling(kind, size, name, opts), run_id, meta
                )
                r["kind"], r["ms_per_map"] = kind, r["median_s"] * 1e3 / opts.batch
                rows.append(r)
                print(
                    f"{kind:6s} {size:3d}x{size:<3d} {name:11s} {r['iterations']:6d} iterations "
                    f"{r['ms_per_map']:9.1f} ms/map",
                    flush=True,
                )
    load = rows[0]["loadavg"][0], rows[-1]["loadavg"][0]
    md = (
        f"# Planner scaling to long paths (run {run_id})\n\n"
        f"jax {meta['jax']}, {meta['device']} ({meta['cpu_count']} cores, shared with other "
        f"jobs; niced), {rows[0]['date'][:16]} UTC. Load average at start {load[0]:.1f}, at end "
        f"{load[1]:.1f}: compare the ratios, measured in the same run. Command: "
        f"`python -m benchmarks.planner_speed {shlex.join(args)}`. One plan = the value image "
        "and the argmax move at every cell for one (map, goal), B maps per jitted call; "
        "iterations: the propagation's to its fixed point on the batch (the BFS: its levels). "
        "mvprop: the shipped `mvprop32` (8-way stacked step, tested every iteration); gated: "
        "the gated planner (3x3 max-filter step, tested every 8); gated_sweep: the same with "
        "row and column max-plus scans each iteration (lax.associative_scan).\n\n"
        + scaling_table(rows)
        + "\n"
    )
    write_results(opts.out, "planner_scaling", rows, md)


if __name__ == "__main__":
    main()
