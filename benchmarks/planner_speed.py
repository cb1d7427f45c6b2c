"""Planning and training throughput of the planners beside each other: the report's VIN (fast
path, K by the paper's rule at each size) against the max-propagation planner
(:mod:`vin_jax.models.mvprop`, run to its fixed point), on the map sizes of the beyond-the-horizon
experiment.

    python -m benchmarks.planner_speed            # 20, 32, 64, 100 (a few minutes on 2 cores)
    python -m benchmarks.planner_speed --quick    # 20 and 32, B = 32 (about a minute)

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
import json
import os

import jax
import jax.numpy as jnp
import numpy as np
import optax

from benchmarks.vi_speed import compile_and_time, machine, peak_rss_mb
from vin_jax import models
from vin_jax.domains import bfs, gridworld
from vin_jax.models import mvprop, vin

RESULTS = os.path.join(os.path.dirname(__file__), "results")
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
    params = models.init(jax.random.key(0), cfg, obs.shape[1:3])
    apply = models.apply_fn(cfg)
    opt = optax.adam(1e-3)

    def plan(params, obs, pos):
        return jnp.argmax(apply(params, obs, pos).policy_logits[..., :8], axis=-1)

    def train(params, opt_state, obs, pos, label):
        def loss(p):
            logits = apply(p, obs, pos).logits
            return optax.softmax_cross_entropy_with_integer_labels(logits, label).mean()

        value, grads = jax.value_and_grad(loss)(params)
        updates, opt_state = opt.update(grads, opt_state, params)
        return optax.apply_updates(params, updates), opt_state, value

    args = (params, obs, pos) if mode == "plan" else (params, opt.init(params), obs, pos, label)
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
    opts = p.parse_args(argv)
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
    os.makedirs(opts.out, exist_ok=True)
    with open(os.path.join(opts.out, "planner_speed.jsonl"), "a") as f:
        for r in rows:
            f.write(json.dumps(r) + "\n")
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
    with open(os.path.join(opts.out, "planner_speed.md"), "w") as f:
        f.write(md)
    print(md)


if __name__ == "__main__":
    main()
