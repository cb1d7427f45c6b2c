"""Planning and training throughput of the VIN, reference formulation against the fast one.

    python -m benchmarks.vi_speed              # the full sweep (tens of minutes on 2 shared cores)
    python -m benchmarks.vi_speed --quick      # 1-2 minutes: 8x8 and 20x20, 3x3 kernels, K <= 30
    python -m benchmarks.vi_speed --targets    # 1-2 minutes: the target cases against the targets
    python -m benchmarks.vi_speed --sizes 20 --ks 10,30,60 --batches 128 --kernels 3

The model is the paper's VIN (l_h = 150, l_q = 10, 2 input channels: goal and obstacles, a linear
head, attention at the agent's cell) on random maps, for each case (grid size S, iterations K,
batch B, transition kernel k x k) and each impl ("reference": lax.conv and autodiff; "fast":
vin_jax.models.fast_vi):
  * plan: ``argmax(vin.apply(...).logits)``, jitted.
  * train: forward, cross-entropy, backward and an optax Adam update, jitted.
  * train_paths (``--paths``): the library's own training step in path mode
    (``vin_jax.training.make_train_step``, the step paper-size VIN runs take): B (start, goal)
    pairs of generated S x S maps (at most S * S / 8 obstacles), one forward pass per pair scoring
    every state of its BFS path. Samples/s there counts the states scored (~ B x the mean path
    length), the unit the other train rows use; pairs/s is recorded beside it.
  * numpy: K steps of a vectorised NumPy value iteration (shifted multiply-adds over the whole
    batch, float32) on the same reward images: the VI module alone, a floor to compare against.
Timing: ``jit(f).lower(...)`` and ``.compile()`` timed apart; one warm-up call; then repeats of
``f(...)`` with ``block_until_ready`` until ``--min-time`` seconds and ``--repeats`` calls have
passed (at most ``--max-repeats``): median, min and max seconds per call; samples/s = B / median.
Memory: the compiled executable's ``memory_analysis()`` (temporaries, arguments, outputs) and the
process's peak RSS (``resource.getrusage``) after each case.

Writes one JSON line per measurement (with jax/flax versions, device, date, load average) to
benchmarks/results/vi_speed.jsonl, a table of this run to benchmarks/results/vi_speed.md and a
plot of cost against grid size and K to benchmarks/results/vi_speed.png. The machine is shared:
the fast/reference ratios, measured minutes apart in the same run, are the numbers to compare.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import os
import platform
import resource
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax

from benchmarks.results_io import RESULTS, write_results
from benchmarks.vi_speed_report import line, plot, table, target_table
from vin_jax import DatasetConfig, GridWorldConfig, training
from vin_jax.data import building
from vin_jax.models import plan_jit, vin
from vin_jax.training import TrainConfig, TrainState, batching, make_optimizer, make_train_step

IMPLS = ("reference", "fast")


@dataclasses.dataclass(frozen=True)
class Case:
    """One benchmark point. ``k=None``: the paper's rule, ``vin.default_k(size, size)``."""

    size: int
    k: int | None
    batch: int
    kernel: int = 3
    remat: bool = False

    @property
    def resolved_k(self) -> int:
        return self.k if self.k is not None else vin.default_k(self.size, self.size)

    def config(self, impl: str) -> vin.VINConfig:
        return vin.VINConfig(
            k=self.resolved_k, l_h=150, l_q=10, num_actions=8, kernel_size=self.kernel,
            include_agent=False, impl=impl, remat=self.remat,
        )  # fmt: skip


# The speed issue's targets (samples/s of the fast path, batch 128): (train, plan) per case.
TARGETS = {Case(20, 30, 128): (3000, 25000), Case(28, 36, 128): (1200, 13000)}


def random_batch(case: Case, seed: int = 0):
    """Observations float32[B, S, S, 2] (goal, obstacles), agent cells, expert-like labels."""
    rng = np.random.default_rng(seed)
    b, s = case.batch, case.size
    obstacles = rng.random((b, s, s)) < 0.15
    goal = np.zeros((b, s, s), np.float32)
    goal[np.arange(b), rng.integers(0, s, b), rng.integers(0, s, b)] = 1.0
    obs = np.stack([goal, obstacles.astype(np.float32)], axis=-1)
    pos = rng.integers(0, s, (b, 2)).astype(np.int32)
    labels = rng.integers(0, 8, b).astype(np.int32)
    return jnp.asarray(obs), jnp.asarray(pos), jnp.asarray(labels)


def make_fns(cfg: vin.VINConfig):
    opt = optax.adam(1e-3)

    def plan(params, obs, pos):
        return jnp.argmax(vin.apply(params, obs, pos, cfg).logits, axis=-1)

    def loss(p, obs, pos, labels):
        logits = vin.apply(p, obs, pos, cfg).logits
        return optax.softmax_cross_entropy_with_integer_labels(logits, labels).mean(), 0.0

    train = training.make_update(loss, opt)  # the library's optimiser step

    return opt, plan, train


def time_calls(fn, args, min_time: float, repeats: int, max_repeats: int) -> list[float]:
    jax.block_until_ready(fn(*args))  # warm-up
    times, start = [], time.perf_counter()
    while len(times) < max_repeats and (
        len(times) < repeats or time.perf_counter() - start < min_time
    ):
        t = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t)
    return times


def memory(compiled) -> dict:
    try:
        m = compiled.memory_analysis()
    except Exception:  # not every backend reports it
        return {}
    fields = ("temp_size_in_bytes", "argument_size_in_bytes", "output_size_in_bytes")
    return {f.replace("_size_in_bytes", "_bytes"): int(getattr(m, f, 0) or 0) for f in fields}


def measure_jax(case: Case, impl: str, mode: str, opts) -> dict:
    cfg = case.config(impl)
    obs, pos, labels = random_batch(case)
    params = vin.init(jax.random.key(0), cfg, obs.shape[1:])
    opt, plan, train = make_fns(cfg)
    if mode == "plan":
        fn, args = plan, (params, obs, pos)
    else:
        fn, args = train, (training.TrainState(params, opt.init(params), 0), obs, pos, labels)
    # Planning is jitted as the library's own planning code is (vin_jax.models.plan_jit), for
    # both impls; training steps with plain jax.jit, as vin_jax.training does.
    jit = plan_jit if mode == "plan" else jax.jit
    return compile_and_time(jit(fn), args, opts)


def compile_and_time(jitted, args, opts) -> dict:
    """Lower and compile ``jitted`` for ``args`` (each timed), then time calls of the executable."""
    t0 = time.perf_counter()
    lowered = jitted.lower(*args)
    t1 = time.perf_counter()
    compiled = lowered.compile()
    t2 = time.perf_counter()
    times = time_calls(compiled, args, opts.min_time, opts.repeats, opts.max_repeats)
    return {
        "lower_s": t1 - t0, "compile_s": t2 - t1, "times_s": times, **memory(compiled),
    }  # fmt: skip


def numpy_value_iteration(reward: np.ndarray, kernel_r, kernel_v, k: int) -> np.ndarray:
    """V_K of the VI module in vectorised NumPy (float32): reward [B, H, W] -> [B, H, W]."""
    kh, kw, _, num_q = kernel_v.shape
    ph, pw = (kh - 1) // 2, (kw - 1) // 2
    b, h, w = reward.shape

    def taps(x):
        xp = np.zeros((b, h + kh - 1, w + kw - 1), np.float32)
        xp[:, ph : ph + h, pw : pw + w] = x
        return [xp[:, u : u + h, v : v + w] for u in range(kh) for v in range(kw)]

    def stencil(x, kernel, base):
        q = base.copy()
        for t, plane in enumerate(taps(x)):
            q += kernel.reshape(kh * kw, num_q)[t][:, None, None, None] * plane[None]
        return q

    q_r = stencil(reward, kernel_r, np.zeros((num_q, b, h, w), np.float32))
    v = np.zeros_like(reward)
    for _ in range(k):
        v = stencil(v, kernel_v, q_r).max(axis=0)
    return v


def path_batch(case: Case, seed: int = 0):
    """(obstacles bool[M, S, S], a path-mode batch of ``case.batch`` pairs, states in it)."""
    grid = GridWorldConfig(case.size, case.size, max_obstacles=case.size * case.size // 8)
    maps = max(1, case.batch // 4)
    ds = building.build_dataset(
        jax.random.key(seed), DatasetConfig(grid, num_maps=maps, pairs_per_map=4)
    )
    batcher = batching.Batcher(ds, True, TrainConfig(batch_size=case.batch, seed=seed))
    batch, max_distance = batcher.batch(0, 0, 0, 1)
    return jnp.asarray(ds.obstacles), batch, max_distance, int(batch["mask"].sum())


def measure_paths(case: Case, impl: str, opts) -> dict:
    """The library's path-mode train step (forward, backward, Adam) on one batch of pairs."""
    cfg = case.config(impl)
    obstacles, batch, max_distance, states = path_batch(case)
    train_cfg = TrainConfig(batch_size=case.batch)
    optimizer = make_optimizer(train_cfg, 1000)
    step = make_train_step(cfg, train_cfg, optimizer)
    params = vin.init(jax.random.key(0), cfg, (case.size, case.size, 2))
    state = TrainState(params, optimizer.init(params), jnp.int32(0))
    args = (state, obstacles, {k: jnp.asarray(v) for k, v in batch.items()}, max_distance)
    res = compile_and_time(step, args, opts)
    return {**res, "samples": states, "pairs_per_s": case.batch / statistics.median(res["times_s"])}


def measure_numpy(case: Case, opts) -> dict:
    rng = np.random.default_rng(0)
    reward = rng.standard_normal((case.batch, case.size, case.size)).astype(np.float32)
    shape = (case.kernel, case.kernel, 1, 10)
    kr, kv = (0.1 * rng.standard_normal(shape)).astype(np.float32), None
    kv = (0.1 * rng.standard_normal(shape)).astype(np.float32)
    k = case.resolved_k
    times, start = [], time.perf_counter()
    while len(times) < opts.max_repeats and (
        len(times) < max(1, opts.repeats // 2) or time.perf_counter() - start < opts.min_time / 2
    ):
        t = time.perf_counter()
        numpy_value_iteration(reward, kr, kv, k)
        times.append(time.perf_counter() - t)
    return {"times_s": times}


def machine() -> dict:
    import flax

    return {
        "jax": jax.__version__, "flax": flax.__version__, "device": str(jax.devices()[0]),
        "device_kind": jax.devices()[0].device_kind, "platform": platform.platform(),
        "cpu_count": os.cpu_count(), "python": platform.python_version(),
    }  # fmt: skip


def record(case: Case, impl: str, mode: str, result: dict, run_id: str, meta: dict) -> dict:
    times = result.pop("times_s")
    median = statistics.median(times)
    samples = result.pop("samples", case.batch)
    return {
        "run": run_id, "date": datetime.datetime.now(datetime.UTC).isoformat(), **meta,
        "loadavg": list(os.getloadavg()), "case": dataclasses.asdict(case),
        "k": case.resolved_k, "impl": impl, "mode": mode, "n": len(times),
        "median_s": median, "min_s": min(times), "max_s": max(times),
        "samples": samples, "samples_per_s": samples / median, "maxrss_mb": peak_rss_mb(), **result,
    }  # fmt: skip


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def cases(opts) -> list[Case]:
    """The sweep: sizes at the default K; K and batch sweeps at 20x20; kernels; remat at 64x64."""
    if opts.quick:
        return [Case(8, None, 32), Case(20, 30, 128), Case(20, 10, 32)]
    if opts.targets:
        return list(TARGETS)
    out = [Case(s, None, b) for s in opts.sizes for b in opts.batches]
    out += [Case(20, k, 128) for k in opts.ks] + [Case(28, 36, 128)]
    for kernel in opts.kernels:
        if kernel != 3:
            out += [Case(s, None, 32, kernel) for s in ((20, 28) if kernel < 20 else (28,))]
    out += [Case(64, 100, 64, 3, remat=True)]
    seen, unique = set(), []
    for c in out:
        if c not in seen and c.kernel <= c.size:
            seen.add(c)
            unique.append(c)
    return unique


def run(opts) -> list[dict]:
    meta, run_id = machine(), datetime.datetime.now(datetime.UTC).strftime("%Y%m%dT%H%M%S")
    rows = []
    for case in cases(opts):
        modes = ["plan", "train"] if case.size < 64 or case.remat else ["plan"]
        for mode in modes:
            for impl in opts.impls:
                if case.remat and impl == "reference" and mode == "train" and opts.skip_slow:
                    continue
                res = measure_jax(case, impl, mode, opts)
                rows.append(record(case, impl, mode, res, run_id, meta))
                print(line(rows[-1]), flush=True)
        if opts.paths and not case.remat:
            for impl in opts.impls:
                res = measure_paths(case, impl, opts)
                rows.append(record(case, impl, "train_paths", res, run_id, meta))
                print(line(rows[-1]), flush=True)
        if not case.remat:
            rows.append(record(case, "numpy", "plan", measure_numpy(case, opts), run_id, meta))
            print(line(rows[-1]), flush=True)
    return rows


def parse(argv=None):
    def ints(s):
        return [int(x) for x in s.split(",") if x]

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="a 1-2 minute run")
    p.add_argument(
        "--targets", action="store_true",
        help="only the target cases (20x20 K=30 and 28x28 K=36, batch 128), against the targets",
    )  # fmt: skip
    p.add_argument(
        "--paths", action="store_true",
        help="also the library's path-mode train step (B pairs, every state of each path scored)",
    )  # fmt: skip
    p.add_argument("--sizes", type=ints, default=[8, 16, 20, 28, 64])
    p.add_argument("--ks", type=ints, default=[10, 20, 30, 40, 60], help="K sweep at 20x20")
    p.add_argument("--batches", type=ints, default=[32, 128])
    p.add_argument("--kernels", type=ints, default=[3, 5, 20])
    p.add_argument("--impls", type=lambda s: s.split(","), default=list(IMPLS))
    p.add_argument("--repeats", type=int, default=5, help="at least this many timed calls")
    p.add_argument("--max-repeats", type=int, default=30)
    p.add_argument("--min-time", type=float, default=1.0, help="keep timing for this long (s)")
    p.add_argument("--skip-slow", action="store_true", help="no reference train with remat")
    p.add_argument("--out", default=RESULTS)
    p.add_argument("--no-plot", action="store_true")
    opts = p.parse_args(argv)
    if opts.quick:
        opts.repeats, opts.max_repeats, opts.min_time = 3, 10, 0.3
    return opts


def main(argv=None) -> None:
    opts = parse(argv)
    os.makedirs(opts.out, exist_ok=True)
    load = os.getloadavg()
    rows = run(opts)
    m = rows[0]
    kind = "quick" if opts.quick else "targets" if opts.targets else "full"
    flag = {"quick": " --quick", "targets": " --targets", "full": ""}[kind]
    flag += " --paths" if opts.paths else ""
    header = (
        f"# VI speed ({kind} run {m['run']})\n\n"
        f"jax {m['jax']}, flax {m['flax']}, {m['device_kind']} ({m['cpu_count']} cores), "
        f"{m['date'][:19]} UTC. Load average at start {load[0]:.1f}, at end "
        f"{os.getloadavg()[0]:.1f} (a shared machine: compare ratios). Samples/s = B / median "
        "time per call; plan = forward + argmax; train = forward, backward, Adam; numpy VI = the "
        "value iteration alone in vectorised NumPy; train_paths = the library's path-mode train "
        "step, B pairs a batch, samples/s = states scored / median time. Peak RSS "
        f"{peak_rss_mb():.0f} MiB. Command: `python -m benchmarks.vi_speed{flag}`.\n\n"
    )
    body = table(rows) + (("\n" + target_table(rows, TARGETS)) if opts.targets else "")
    md_name = "vi_speed_targets" if opts.targets else "vi_speed"
    write_results(opts.out, "vi_speed", rows, header + body, md_name=md_name, echo=False)
    if not opts.no_plot and not opts.targets:
        plot(rows, os.path.join(opts.out, "vi_speed.png"))
    print(body)


if __name__ == "__main__":
    main()
