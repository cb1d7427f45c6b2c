"""Train-step speed of the recurrent CNN (vin_jax.models.cnn), reference against fast, against matmul.

    python -m benchmarks.cnn_speed                # 20x20, batch 128, K = 30 and K = 10
    python -m benchmarks.cnn_speed --quick        # about a minute: batch 32, K = 10, fewer repeats
    python -m benchmarks.cnn_speed --impls fast --chunks 1,2,4,8   # sweep the fast path's chunk

What is timed (wall clock, ``block_until_ready``, after one warm-up call; median, min and max over
``--repeats``; compilation timed apart with ``jit(step).lower(...).compile()``):
  * matmul: ``jnp.dot`` of two float32 [n, n] matrices (2 n^3 FLOPs), measured right before and
    right after each CNN measurement; the CNN's fraction is taken against their mean, so both
    come from the same minutes of this shared machine.
  * step: one training step on random observations: forward, cross-entropy, backward and an
    optax Adam update, jitted, parameters and optimiser state donated.
  The CPU time of this process (all threads) is recorded too: "cpu" fractions compare FLOPs per
  CPU-second with the matmul's, which holds up when other processes take turns on the cores
  (wall-clock rates then fall, the matmul's most, as its threads wait for each other).

FLOPs are counted analytically (multiply-add = 2), per state (one map) and step:
  * model: the recurrence as written, ``conv3x3([obs, s])`` with C + 1 input channels, then the
    L -> 1 conv: forward ``H W K (2 * 9 (C + 1) L + 2 * 9 L)``; training 3 times the forward
    (forward, and backward for activations and weights), plus the MLP head likewise. 20x20,
    K = 30, L = 250, C = 3: 0.81 GFLOP. This is the count of the reference (lax.conv) path and
    the one both impls' "GFLOP/s" use, so the column compares like with like.
  * executed (fast path only): what ``vin_jax.models.cnn_fast`` computes, which skips the obs part of
    the first conv at every step: ``H W K * 31500 + H W * 4 * 2 * 9 C L`` (+ head), 0.38 GFLOP.
    Its GFLOP/s is the honest hardware-utilisation figure.

Appends one JSON line per measurement to benchmarks/results/cnn_speed.jsonl and rewrites
benchmarks/results/cnn_speed.md (a table of every run). The machine is shared: the load average
is recorded at the start and end of each run, and the ratios (fast / reference, fraction of the
matmul rate) are the numbers to compare, not the absolute rates.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import os
import platform
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax

from benchmarks.results_io import RESULTS, write_results
from vin_jax import training
from vin_jax.models import cnn


def model_flops(h: int, w: int, c: int, k: int, cfg: cnn.CNNConfig) -> float:
    """Training FLOPs per state of the literal formulation (see the module docstring)."""
    l = cfg.channels
    conv = h * w * k * (2 * 9 * (c + 1) * l + 2 * 9 * l)
    head = 2 * (h * w * cfg.mlp_hidden + cfg.mlp_hidden * cfg.num_actions)
    return 3.0 * (conv + head)


def executed_flops(h: int, w: int, c: int, k: int, cfg: cnn.CNNConfig) -> float:
    """Training FLOPs per state that the fast path executes."""
    l = cfg.channels
    per_step = 2 * 9 * l * 2 + 5 * 2 * 9 * l  # forward (2 products); backward (recompute + 4)
    obs_term = 4 * 2 * 9 * c * l  # A forward, A again in the backward, dW_obs, d obs
    head = 2 * (h * w * cfg.mlp_hidden + cfg.mlp_hidden * cfg.num_actions)
    return h * w * (k * per_step + obs_term) + 3.0 * head


def _timeit(fn, repeats: int) -> dict:
    """Wall-clock median/min/max of ``fn()`` after a warm-up call, and the median CPU time."""
    fn()
    times, cpu = [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        fn()
        times.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return {
        "median_s": statistics.median(times),
        "min_s": min(times),
        "max_s": max(times),
        "cpu_s": statistics.median(cpu),
        "n": len(times),
    }


def bench_matmul(n: int, repeats: int) -> dict:
    a = jnp.asarray(np.random.default_rng(0).standard_normal((n, n)), jnp.float32)
    f = jax.jit(jnp.dot)
    st = _timeit(lambda: f(a, a).block_until_ready(), repeats)
    st["gflops"] = 2.0 * n**3 / st["median_s"] / 1e9
    st["cpu_gflops"] = 2.0 * n**3 / st["cpu_s"] / 1e9
    return st


def _observations(b: int, h: int, w: int) -> np.ndarray:
    """Random grid-world-like observations: one agent cell, one goal cell, ~12% obstacles."""
    rng = np.random.default_rng(1)
    obs = np.zeros((b, h, w, 3), np.float32)
    cells = rng.permuted(np.tile(np.arange(h * w), (b, 1)), axis=1)
    obs[np.arange(b), cells[:, 0] // w, cells[:, 0] % w, 0] = 1
    obs[np.arange(b), cells[:, 1] // w, cells[:, 1] % w, 1] = 1
    obs[..., 2] = (rng.random((b, h, w)) < 0.12) & (obs[..., :2].sum(-1) == 0)
    return obs


def bench_step(cfg: cnn.CNNConfig, b: int, h: int, w: int, repeats: int) -> dict:
    obs = jnp.asarray(_observations(b, h, w))
    pos = jnp.zeros((b, 2), jnp.int32)
    labels = jnp.asarray(np.random.default_rng(2).integers(0, cfg.num_actions, b))
    opt = optax.adam(1e-3)
    params = cnn.init(jax.random.key(0), cfg, (h, w, 3))
    state = opt.init(params)

    def loss(p):
        logits = cnn.apply(p, obs, pos, cfg).logits
        return optax.softmax_cross_entropy_with_integer_labels(logits, labels).mean(), 0.0

    update = training.make_update(loss, opt)  # the library's optimiser step

    def step(p, s):
        new, value, _ = update(training.TrainState(p, s, 0))
        return new.params, new.opt_state, value

    t = time.perf_counter()
    compiled = jax.jit(step, donate_argnums=(0, 1)).lower(params, state).compile()
    compile_s = time.perf_counter() - t
    carry = [params, state]

    def run():
        carry[0], carry[1], value = compiled(carry[0], carry[1])
        value.block_until_ready()

    st = _timeit(run, repeats)
    st["compile_s"] = compile_s
    st["states_per_s"] = b / st["median_s"]
    return st


def _row_md(r: dict) -> str:
    def opt(key, fmt):
        return format(r[key], fmt) if key in r else ""

    return (
        f"| {r['date'][:16]} | {r['impl']} | {r.get('chunk', '')} | {r['batch']} | {r['k']} | "
        f"{r['median_s']:.3f} ({r['min_s']:.3f}-{r['max_s']:.3f}) | {r['states_per_s']:.1f} | "
        f"{r['model_gflops']:.1f} | {r['model_fraction']:.2f} | {opt('executed_gflops', '.1f')} | "
        f"{opt('executed_fraction', '.2f')} | {opt('model_cpu_fraction', '.2f')} | "
        f"{opt('executed_cpu_fraction', '.2f')} | {r['matmul_gflops']:.0f} | "
        f"{r['compile_s']:.1f} | {r.get('speedup', '')} | "
        f"{r['load_start']:.1f}/{r['load_end']:.1f} |"
    )


def markdown(rows: list[dict]) -> str:
    """The table of every run's ``rows`` (``cnn_speed.jsonl``)."""
    head = (
        "# CNN train-step speed (python -m benchmarks.cnn_speed)\n\n"
        "One training step (forward, backward, Adam) of the 250-channel recurrent CNN on 20x20 "
        "maps. Step time in seconds: median (min-max). GFLOP/s and fraction use the model FLOP "
        "count (the literal formulation, 0.81 GFLOP per state at K = 30) for both impls; "
        "'exec' uses the FLOPs the fast path actually executes (0.38 GFLOP per state at K = 30). "
        "Fractions are of the float32 matmul rate measured around each row in the same run; "
        "the 'cpu' fractions compare FLOPs per CPU-second of this process instead (robust to "
        "other processes taking turns on the cores, not to their use of the caches). "
        "Speedup: fast states/s over reference states/s in the same run and K. Load: the "
        "1-minute load average at the start and end of the run (2 cores; above 2 means other "
        "processes shared them, so absolute numbers are noisy, ratios less so).\n\n"
        "| date | impl | chunk | batch | K | step s | states/s | GFLOP/s | frac | exec GFLOP/s | "
        "exec frac | cpu frac | exec cpu frac | matmul GFLOP/s | compile s | speedup | load |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    return head + "\n".join(_row_md(r) for r in rows) + "\n"


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="batch 32, K = 10, few repeats")
    ap.add_argument("--batch", type=int, default=128)
    ap.add_argument("--ks", default="30,10", help="comma-separated recurrence lengths")
    ap.add_argument("--size", type=int, default=20, help="grid height = width")
    ap.add_argument("--impls", default="reference,fast")
    ap.add_argument("--chunks", default=str(cnn.CNNConfig.chunk), help="fast path chunk sizes")
    ap.add_argument("--repeats", type=int, default=5, help="timed steps (fast path)")
    ap.add_argument("--ref-repeats", type=int, default=3, help="timed steps (reference)")
    ap.add_argument("--matmul-n", type=int, default=4096)
    ap.add_argument("--out", default=RESULTS)
    args = ap.parse_args(argv)
    if args.quick:
        args.batch, args.ks, args.repeats, args.ref_repeats, args.matmul_n = 32, "10", 3, 2, 2048

    load_start = os.getloadavg()[0]
    base = {
        "date": datetime.datetime.now().isoformat(timespec="seconds"),
        "jax": jax.__version__,
        "device": str(jax.devices()[0].device_kind),
        "backend": jax.default_backend(),
        "cpus": os.cpu_count(),
        "machine": platform.processor() or platform.machine(),
        "quick": args.quick,
        "batch": args.batch,
        "size": args.size,
    }
    h = w = args.size
    rows = []
    for k in [int(x) for x in args.ks.split(",")]:
        ref_rate = None
        for impl in args.impls.split(","):
            chunks = [int(x) for x in args.chunks.split(",")] if impl == "fast" else [None]
            for chunk in chunks:
                cfg = cnn.CNNConfig(k=k, impl=impl)
                if chunk is not None:
                    cfg = dataclasses.replace(cfg, chunk=chunk)
                reps = args.repeats if impl == "fast" else args.ref_repeats
                mm0 = bench_matmul(args.matmul_n, 3)
                st = bench_step(cfg, args.batch, h, w, reps)
                mm1 = bench_matmul(args.matmul_n, 3)
                mm = (mm0["gflops"] + mm1["gflops"]) / 2
                mm_cpu = (mm0["cpu_gflops"] + mm1["cpu_gflops"]) / 2
                row = dict(base, impl=impl, k=k, **st, matmul_gflops=mm, matmul_cpu_gflops=mm_cpu)
                row.update(matmul_before=mm0["gflops"], matmul_after=mm1["gflops"])
                flops = {"model": model_flops(h, w, 3, k, cfg) * args.batch}
                if impl == "fast":
                    row["chunk"] = chunk
                    flops["executed"] = executed_flops(h, w, 3, k, cfg) * args.batch
                for name, f in flops.items():
                    row[f"{name}_gflops"] = f / st["median_s"] / 1e9
                    row[f"{name}_fraction"] = row[f"{name}_gflops"] / mm
                    # Per CPU-second of this process against the matmul's: robust to other
                    # processes taking turns on the cores (not to their use of the caches).
                    row[f"{name}_cpu_fraction"] = f / st["cpu_s"] / 1e9 / mm_cpu
                if impl == "fast":
                    if ref_rate:
                        row["speedup"] = round(st["states_per_s"] / ref_rate, 1)
                else:
                    ref_rate = st["states_per_s"]
                rows.append(row)
                print(_row_md(dict(row, load_start=load_start, load_end=os.getloadavg()[0])))
    load_end = os.getloadavg()[0]
    loads = [dict(r, load_start=load_start, load_end=load_end) for r in rows]
    write_results(args.out, "cnn_speed", loads, markdown, echo=False)  # a table of every run
    return rows


if __name__ == "__main__":
    main()
