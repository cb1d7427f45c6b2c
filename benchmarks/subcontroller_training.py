"""The report's remark on parallel training, measured (issue 29): the four-rooms hierarchy's 9
sub-controllers trained as one vmapped model (one jitted optimiser step over the stacked
parameter sets, as :func:`vin_jax.hierarchy.train.train_subcontrollers` does) against the same
9 models stepped one after another (one jitted single-model step called 9 times).

    python -m benchmarks.subcontroller_training              # the paper preset's sub-controller, B = 16
    python -m benchmarks.subcontroller_training --quick      # seconds: l_h = 8, B = 8

Both arms run the library's optimiser step (:func:`vin_jax.training.make_update` on
:func:`vin_jax.hierarchy.train.sub_loss_fn`) on the same windows of freshly generated four-rooms
maps; each arm is compiled once (timed apart), then the median of ``--repeats`` rounds of all 9
updates is taken. Parameters after one round are compared (the two arms are the same
computation). Writes a JSON line to ``benchmarks/results/subcontroller_training.jsonl`` and the
run's table to ``benchmarks/results/subcontroller_training.md``.
"""

from __future__ import annotations

import argparse
import datetime
import os
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax

from benchmarks.results_io import RESULTS, write_results
from benchmarks.vi_speed import machine
from vin_jax import training
from vin_jax.domains import four_rooms as fr
from vin_jax.hierarchy import controllers as hier
from vin_jax.hierarchy import data as hd
from vin_jax.hierarchy import train as ht

NUM = 9  # the report's four-rooms options


def _timed(fn, repeats: int) -> tuple[float, list[float]]:
    t = time.perf_counter()
    jax.block_until_ready(fn())
    first = time.perf_counter() - t
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - t)
    return first, times


def measure(l_h: int, batch: int, maps: int, repeats: int, seed: int = 0) -> dict:
    """Seconds per round of 9 updates, vmapped and one after another, and their ratio."""
    rooms = fr.FourRoomsConfig()
    data = hd.build(hd.DataConfig(rooms, maps, 2, 2, 4, seed)).train.sub
    cfg = hier.sub_config(rooms.size, None, l_h, "auto")
    size = 2 * data.obstacles.shape[-1] - 5
    params = hier.init_subcontrollers(jax.random.key(seed), cfg, size, "moves")
    opt = optax.adam(1e-3)
    update = training.make_update(ht.sub_loss_fn(cfg, "label"), opt)
    state = training.TrainState(params, jax.vmap(opt.init)(params), jnp.zeros(NUM, jnp.int32))
    mask = ht.path_cells(data)
    cells = {"obstacles": data.obstacles, "targets": data.targets, "label": data.labels,
             "optimal": data.optimal, "mask": mask}  # fmt: skip
    cells = jax.tree.map(jnp.asarray, cells)
    rng = np.random.default_rng(seed)
    rows = jnp.asarray(rng.integers(0, data.obstacles.shape[1], (NUM, batch)), jnp.int32)

    vmapped = jax.jit(jax.vmap(update))
    one = jax.jit(update)
    take = lambda tree, o: jax.tree.map(lambda x: x[o], tree)  # noqa: E731
    singles = [(take(state, o), take(cells, o), rows[o]) for o in range(NUM)]

    def parallel():
        return vmapped(state, cells, rows)[0].params

    def sequential():
        return [one(*args)[0].params for args in singles]

    first_v, times_v = _timed(parallel, repeats)
    first_s, times_s = _timed(sequential, repeats)
    a = parallel()
    b = jax.tree.map(lambda *x: jnp.stack(x), *sequential())
    diff = max(float(jnp.max(jnp.abs(x - y))) for x, y in zip(jax.tree.leaves(a),
                                                             jax.tree.leaves(b), strict=True))  # fmt: skip
    v, s = statistics.median(times_v), statistics.median(times_s)
    return {
        "l_h": l_h, "batch": batch, "k": cfg.k, "window": int(data.obstacles.shape[-1]),
        "vmapped_s": v, "sequential_s": s, "speedup": s / v,
        "vmapped_first_call_s": first_v, "sequential_first_call_s": first_s,
        "max_param_difference": diff, "repeats": repeats,
    }  # fmt: skip


def parse(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="l_h = 8, B = 8, 2 repeats")
    p.add_argument("--l-h", type=int, default=150, help="hidden channels (the report's 150)")
    p.add_argument(
        "--batch", type=int, default=16, help="windows per option per step (the paper preset's)"
    )
    p.add_argument("--maps", type=int, default=16, help="four-rooms layouts the windows come from")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--out", default=RESULTS)
    opts = p.parse_args(argv)
    if opts.quick:
        opts.l_h, opts.batch, opts.repeats = 8, 8, 2
    for name in ("l_h", "batch", "maps", "repeats"):
        if getattr(opts, name) < 1:
            p.error(f"--{name.replace('_', '-')}: expected >= 1, got {getattr(opts, name)}")
    return opts


def table(rows: list[dict]) -> str:
    lines = [
        "| l_h | K | window | B per option | 9 updates, vmapped | 9 updates, one after another "
        "| vmapped speed-up | compile (vmapped / 9 singles) | max param diff |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['l_h']} | {r['k']} | {r['window']}x{r['window']} | {r['batch']} | "
            f"{r['vmapped_s'] * 1e3:.0f} ms | {r['sequential_s'] * 1e3:.0f} ms | "
            f"{r['speedup']:.2f}x | {r['vmapped_first_call_s']:.1f} / "
            f"{r['sequential_first_call_s']:.1f} s | {r['max_param_difference']:.1e} |"
        )
    return "\n".join(lines)


def main(argv=None) -> dict:
    opts = parse(argv)
    meta = {"date": datetime.datetime.now(datetime.UTC).isoformat(), **machine(),
            "loadavg": list(os.getloadavg())}  # fmt: skip
    row = {**meta, **measure(opts.l_h, opts.batch, opts.maps, opts.repeats)}
    md = (
        f"# 9 sub-controllers: one vmapped step vs 9 single steps\n\n{meta['date'][:16]} UTC, "
        f"{meta['device_kind']}, {meta['cpu_count']} cores, `python -m "
        f"benchmarks.subcontroller_training{' --quick' if opts.quick else ''}`\n\n{table([row])}\n"
    )
    write_results(opts.out, "subcontroller_training", [row], md)
    return row


if __name__ == "__main__":
    main()
