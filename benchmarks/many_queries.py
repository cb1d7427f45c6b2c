"""Many queries on one map: the any-map hierarchy (:mod:`vin_jax.planners.any_map`, its per-map
cache computed once) against the flat learned planner ``gated32`` and the jitted BFS expert.

    python -m benchmarks.many_queries                        # sides 129, 257, 513
    python -m benchmarks.many_queries --sides 129 --queries 1,64 --no-multi   # a quick run
    python -m benchmarks.many_queries --quality --sides 129,257              # quality check
    python -m benchmarks.many_queries --quality --sides 128 --quality-planners hierarchy \
        --families family/maze,family/forest --ship any_gated32  # ship, its figures in its json

Speed (default): for each side S, random-obstacle maps (20% of the cells blocked, i.i.d.), Q
queries (start, goal drawn from the map's largest 8-connected component) on one map for each Q
of ``--queries``, and 16 maps x 64 queries (``--no-multi`` skips it). Each planner's own query
path is timed, jitted, after a warm-up call on the same shapes (compile excluded), once:

* ``hierarchy``: ``prepare_map`` once per map (the precompute: cluster entrances and the learned
  option fields of every entrance, the trained gated propagation on every cluster window), then
  every query vmapped on the cache (the goal's window, min-plus value iteration on the abstract
  graph, the rollout);
* ``gated32``: its ``prepare`` (a forward pass to the fixed point, on the whole map, per query)
  and the engine's rollout, i.e. ``plan_fn`` without its BFS lengths;
* ``bfs``: the BFS expert (``BFSPlanner``: a bit-packed BFS from each goal, then its moves), the
  same way.

A flat planner with more than ``--flat-cap`` queries per map is timed on the first ``flat-cap``
of them and its queries/s reported from that subset (the table says so; ``timed`` column).
Cell updates: sub-controller iterations x window cells (all windows), plus per query the goal
window's iterations x its (C + 2 margin)^2 cells and abstract sweeps x nodes; flat: iterations x map cells (BFS: its
sweeps, the goal's eccentricity + 1).

Quality (``--quality``): random maps of 0-25% obstacles, DFS perfect mazes and rooms worlds of
each side, and the repo's map families (``family/NAME``, NAME of
:data:`vin_jax.domains.families.FAMILIES`, their own pairs: a bug trap's goal inside its trap);
on the same connected queries, reached %, steps / BFS length (summed, per pair, worst) and
obstacle hits for the hierarchy and gated32 (through ``vin_jax.plan``, its default budget).

Ship (``--quality --ship NAME``): write the hierarchy as the pretrained planner ``NAME``
(:func:`vin_jax.pretrained.save`: gated32's parameters and the cluster config) with the
hierarchy's quality rows of this run, and of the earlier runs' ``--ship-rows`` jsonl files
(each row names its command), as its held-out figures in ``metadata["heldout"]``.

Writes ``many_queries.jsonl`` / ``many_queries.md`` (or ``many_queries_quality.*``) to ``--out``.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import os
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import vin_jax
from benchmarks import results_io
from benchmarks.results_io import RESULTS, write_results
from benchmarks.vi_speed import machine
from vin_jax import pretrained
from vin_jax.core import engine
from vin_jax.domains import bfs, families, rooms
from vin_jax.hierarchy import abstract
from vin_jax.models import gated_prop
from vin_jax.planners import ClusterConfig

DENSITY = 0.2


def _components(obstacles: np.ndarray) -> np.ndarray:
    """int32[H, W]: the 8-connected component of each free cell (-1 on obstacles)."""
    from scipy import ndimage

    lab, _ = ndimage.label(~obstacles, structure=np.ones((3, 3)))
    return lab - 1


def random_map(rng: np.random.Generator, side: int, density: float) -> np.ndarray:
    return rng.random((side, side)) < density


def queries(rng: np.random.Generator, obstacles: np.ndarray, q: int) -> tuple[np.ndarray, ...]:
    """``q`` (start, goal) pairs int32[q, 2] in the largest component of ``obstacles``."""
    lab = _components(obstacles)
    big = np.bincount(lab[lab >= 0]).argmax()
    cells = np.argwhere(lab == big)
    s = cells[rng.integers(len(cells), size=q)]
    g = cells[rng.integers(len(cells), size=q)]
    return s.astype(np.int32), g.astype(np.int32)


def _timed(f, *args):
    jax.block_until_ready(f(*args))  # warm-up (compile)
    t = time.perf_counter()
    out = jax.block_until_ready(f(*args))
    return time.perf_counter() - t, out


def _lengths(obstacles, start, goal) -> np.ndarray:
    f = jax.jit(jax.vmap(lambda g, s: bfs.distance_map(obstacles, g)[s[0], s[1]]))
    out = [np.asarray(f(jnp.asarray(goal[i : i + 64]), jnp.asarray(start[i : i + 64])))
           for i in range(0, len(goal), 64)]  # fmt: skip
    return np.concatenate(out)


def _flat_fn(planner, max_steps: int):
    """Jitted: a flat planner's own path (prepare, then the engine's rollout) on B queries of
    one map, as ``plan_fn`` follows a plan (its BFS lengths left out); returns (steps, reached,
    hit)."""

    def f(obstacles, start, goal):
        b = start.shape[0]
        obs = jnp.broadcast_to(obstacles, (b, *obstacles.shape))
        maps = planner.prepare(obs, goal, corner_cutting=True)
        budget = jnp.full(b, max_steps, jnp.int32)
        ex = dataclasses.replace(planner.executor(corner_cutting=True), early_exit=True)

        def policy(o, positions, goals):
            return planner.decide(maps, o, positions, goals)

        tr = engine.batched_rollout(policy, obs, start, goal, max_steps, ex, maps.ctx, budget)
        return tr.steps, tr.reached & (tr.steps <= budget), tr.hit

    return jax.jit(f)


def speed_case(opts, hier, gated, side: int, maps: int, q: int, seed: int) -> list[dict]:
    rng = np.random.default_rng(seed)
    obstacles = [random_map(rng, side, DENSITY) for _ in range(maps)]
    qs = [queries(rng, o, q) for o in obstacles]
    lengths = [_lengths(jnp.asarray(o), s, g) for o, (s, g) in zip(obstacles, qs, strict=True)]
    max_steps = -(-(2 * int(max(x.max() for x in lengths)) + 2) // 8) * 8
    rows = []
    cfg = hier.options.clusters
    # --- hierarchy -------------------------------------------------------------------------------
    prep = jax.jit(lambda p, o: p.prepare_map(o))
    solve = jax.jit(lambda p, c, s, g, b: p.solve(c, s, g, b, max_steps))
    pre_s = qry_s = 0.0
    steps = reached = hit = 0
    updates_pre = updates_q = 0.0
    ratio_num = ratio_den = 0
    abstract_s, sweeps = 0.0, []
    for o, (s, g), ln in zip(obstacles, qs, lengths, strict=True):
        o = jnp.asarray(o)
        t, cache = _timed(prep, hier, o)
        pre_s += t
        budget = jnp.full(q, max_steps, jnp.int32)
        t, (ro, qq) = _timed(solve, hier, cache, jnp.asarray(s), jnp.asarray(g), budget)
        qry_s += t
        n, p, c, _ = cache.field.shape
        updates_pre += float(cache.sweeps) * n * p * c * c
        updates_q += float(
            np.sum(
                np.asarray(qq.goal_sweeps) * qq.goal_field.shape[-1] ** 2
                + np.asarray(qq.sweeps) * n * p
            )
        )
        if opts.split:  # the goal windows + abstract value iteration alone (no rollout)
            t, (sw, _, _) = _timed(_abstract_part(hier), cache, jnp.asarray(g))
            abstract_s += t
            sweeps.append(np.asarray(sw))
        r = np.asarray(ro.reached)
        reached += int(r.sum())
        hit += int(np.asarray(ro.hit).sum())
        ratio_num += int(np.asarray(ro.steps)[r].sum())
        ratio_den += int(ln[r].sum())
        steps += 1
        dropped = int(cache.dropped)
        nodes = int(np.asarray(cache.node_valid).sum())
    total = maps * q
    base = {"side": side, "maps": maps, "queries_per_map": q, "density": DENSITY,
            "cluster": cfg.size, "slots": cfg.slots, "piece": cfg.piece,
            "margin": cfg.margin}  # fmt: skip
    rows.append({
        **base, "planner": "hierarchy", "timed_queries": total, "precompute_s": pre_s,
        "query_s": qry_s, "queries_per_s": total / (pre_s + qry_s),
        "query_only_per_s": total / qry_s, "cell_updates": updates_pre + updates_q,
        "cell_updates_precompute": updates_pre, "reached": reached / total, "hits": hit,
        "length_ratio": ratio_num / max(ratio_den, 1), "dropped_transitions_last_map": dropped,
        "nodes_last_map": nodes,
    })  # fmt: skip
    if opts.split:
        rows[-1]["abstract_s"] = abstract_s  # of query_s: the part a second level could cut
        rows[-1]["abstract_sweeps_mean"] = float(np.concatenate(sweeps).mean())
    if opts.hierarchy_only:
        print(rows[-1], flush=True)
        return rows
    # --- flat planners -------------------------------------------------------------------------
    for name, planner in (("gated32", gated), ("bfs", vin_jax.BFSPlanner())):
        cap = min(q, opts.flat_cap) if name == "gated32" else min(q, opts.bfs_cap)
        f = _flat_fn(planner, max_steps)
        secs, reached, hit, updates, num, den = 0.0, 0, 0, 0.0, 0, 0
        for o, (s, g), ln in zip(obstacles, qs, lengths, strict=True):
            t, (st, r, h) = _timed(f, jnp.asarray(o), jnp.asarray(s[:cap]), jnp.asarray(g[:cap]))
            secs += t
            r = np.asarray(r)
            reached += int(r.sum())
            hit += int(np.asarray(h).sum())
            num += int(np.asarray(st)[r].sum())
            den += int(ln[:cap][r].sum())
            sample = jnp.asarray(g[: min(cap, 8)])  # the work per query, from 8 of them
            if name == "gated32":
                it = np.asarray(_gated_iterations(planner, jnp.asarray(o), sample))
            else:
                it = np.asarray(_bfs_sweeps(jnp.asarray(o), sample))
            updates += float(it.mean()) * cap * side * side
        timed = maps * cap
        rows.append({
            **base, "planner": name, "timed_queries": timed, "precompute_s": 0.0,
            "query_s": secs, "queries_per_s": timed / secs, "query_only_per_s": timed / secs,
            "cell_updates": updates * total / timed, "cell_updates_precompute": 0.0,
            "reached": reached / timed, "hits": hit, "length_ratio": num / max(den, 1),
        })  # fmt: skip
    for r in rows:
        print({k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.items()}, flush=True)
    return rows


def _abstract_part(hier):
    """Jitted: :func:`abstract.query_batch` on B goals in ``solve``'s chunks (goal windows and
    the abstract value iteration, no rollout); returns (int32[B] each goal's abstract sweeps,
    and each goal's least node value and goal-window value, so that nothing is left out)."""

    def f(cache, goal):
        b = goal.shape[0]
        chunk = min(b, abstract.CHUNK)  # as solve: one chunk of b when b <= CHUNK
        k = -(-b // chunk)
        g = jnp.concatenate([goal, jnp.repeat(goal[-1:], k * chunk - b, axis=0)])

        def one(gg):
            q = abstract.query_batch(cache, gg, hier.sub_config, hier.options.clusters.margin)
            return q.sweeps, q.value.min(axis=(1, 2)), q.goal_field.min(axis=(1, 2))

        return jax.tree.map(lambda x: x.reshape(-1)[:b], jax.lax.map(one, g.reshape(k, chunk, 2)))

    return jax.jit(f)


@jax.jit
def _gated_iterations(planner, obstacles, goals):
    """int32[G]: the propagation's iterations to its fixed point for each goal."""

    def one(g):
        obs = _obs(obstacles, g)[None]
        cfg = planner.model_config
        cost = gated_prop.cost_image(planner.params, obs, cfg)
        u0 = jnp.where(obs[..., 0] > 0, 0.0, -gated_prop.BIG)
        k = cfg.resolved_k(*obstacles.shape)
        return gated_prop.fixed_point(u0, cost, k, cfg.check_every, cfg.schedule)[1]

    return jax.lax.map(one, goals)


@jax.jit
def _bfs_sweeps(obstacles, goals):
    """int32[G]: the BFS's sweeps from each goal (its eccentricity + 1)."""

    def one(g):
        d = bfs.distance_map(obstacles, g)
        return jnp.max(jnp.where(d < bfs.UNREACHABLE, d, 0)) + 1

    return jax.lax.map(one, goals)


def _obs(o, g):
    h, w = o.shape
    goal = (jnp.arange(h)[:, None] == g[0]) & (jnp.arange(w)[None] == g[1])
    return jnp.stack([goal, jnp.asarray(o)], -1).astype(jnp.float32)


def speed_table(rows: list[dict]) -> str:
    out = [
        "| side | maps x queries | planner | timed queries | precompute s | query s | "
        "queries/s (incl. precompute) | x gated32 | x bfs | cell updates | reached | "
        "steps/BFS |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    key = lambda r: (r["side"], r["maps"], r["queries_per_map"])  # noqa: E731
    by = {}
    for r in rows:
        by.setdefault(key(r), {})[r["planner"]] = r
    for k in sorted(by):
        g = by[k]
        for name in ("hierarchy", "gated32", "bfs"):
            if name not in g:
                continue
            r = g[name]
            xg = r["queries_per_s"] / g["gated32"]["queries_per_s"] if "gated32" in g else None
            xb = r["queries_per_s"] / g["bfs"]["queries_per_s"] if "bfs" in g else None
            total = r["maps"] * r["queries_per_map"]
            timed = f"{r['timed_queries']}" + ("" if r["timed_queries"] == total else
                                               f" of {total}")  # fmt: skip
            out.append(
                f"| {r['side']} | {r['maps']} x {r['queries_per_map']} | {name} | {timed} | "
                f"{r['precompute_s']:.2f} | {r['query_s']:.2f} | {r['queries_per_s']:.1f} | "
                f"{'' if xg is None else f'{xg:.1f}'} | {'' if xb is None else f'{xb:.2f}'} | "
                f"{r['cell_updates']:.3g} | {100 * r['reached']:.1f}% | "
                f"{r['length_ratio']:.4f} |"
            )
    return "\n".join(out) + "\n"


# --- quality ----------------------------------------------------------------------------------


FAMILY = "family/"  # a family name's prefix for the repo's map families


def family_rows(
    name: str, side: int, n: int, q: int, seed: int, query_seed: int
) -> tuple[np.ndarray, ...]:
    """``n`` maps of family ``name`` (from ``seed``) and ``q`` pairs on each (from
    ``query_seed``): (obstacles bool[M, S, S], start, goal int32[M, 2]), start != goal, M <= n q.

    ``random`` (densities 0-25%), ``maze`` (DFS), ``rooms`` (15x15 rooms) and ``family/NAME`` (the
    repo's family NAME with its own pair placement, :func:`families.generate_pairs`); the pairs
    of the first three drawn in each map's largest component."""
    if name.startswith(FAMILY):
        fam = name[len(FAMILY) :]
        if fam not in families.FAMILIES:
            raise ValueError(
                f"family: {name!r}, expected {FAMILY}NAME of {list(families.FAMILIES)}"
            )
        cls = families.FAMILIES[fam]
        cfg = cls.of_size(side, side) if fam == "mixture" else cls(height=side, width=side)
        gen = jax.jit(lambda k: families.generate_pairs(k, cfg, q))
        keys = jax.random.split(jax.random.fold_in(jax.random.key(seed), query_seed), n)
        obs, st, go = [], [], []
        for k in keys:
            p = gen(k)
            o = np.asarray(p.obstacles)
            obs.append(np.broadcast_to(o, (q, side, side)))
            st.append(np.asarray(p.start, np.int32))
            go.append(np.asarray(p.goal, np.int32))
    else:
        maps = family_maps(name, side, n, seed)
        rng = np.random.default_rng(query_seed)
        obs, st, go = [], [], []
        for o in maps:
            s, g = queries(rng, o, q)
            obs.append(np.broadcast_to(o, (len(s), side, side)))
            st.append(s)
            go.append(g)
    obs, st, go = np.concatenate(obs), np.concatenate(st), np.concatenate(go)
    keep = np.any(st != go, -1)
    return obs[keep], st[keep], go[keep]


def family_maps(name: str, side: int, n: int, seed: int) -> list[np.ndarray]:
    """``n`` maps bool[S, S] of ``random`` (0-25% obstacles), ``maze`` or ``rooms``."""
    rng = np.random.default_rng(seed)
    keys = jax.random.split(jax.random.key(seed), n)
    if name == "random":
        return [random_map(rng, side, d) for d in np.linspace(0.0, 0.25, n)]
    if name == "maze":
        cfg = families.MazeConfig(height=side, width=side, algorithm="dfs")
        return [np.asarray(families.generate_maze(k, cfg)) for k in keys]
    if name == "rooms":
        k = (side - 1) // 16
        cfg = rooms.RoomsConfig(rows=k, cols=k, room_size=15, max_doors=3)
        assert cfg.shape == (side, side), cfg.shape
        return [np.asarray(rooms.generate(kk, cfg).obstacles) for kk in keys]
    raise ValueError(f"family: {name!r}")


def quality(opts, hier, gated) -> list[dict]:
    rows = []
    for side in opts.sides:
        for fam in opts.families:
            seed = opts.seed + side
            obs, st, go = family_rows(
                fam, side, opts.quality_maps, opts.quality_queries, seed, opts.seed
            )
            for name, planner in (("hierarchy", hier), ("gated32", gated)):
                if name not in opts.quality_planners:
                    continue
                t = time.perf_counter()
                r = vin_jax.plan(planner, obs, start=st, goal=go)
                secs = time.perf_counter() - t
                ok = r.reached
                pair = r.steps[ok] / np.maximum(r.length[ok], 1)
                row = {
                    "side": side, "family": fam, "planner": name, "pairs": int(len(st)),
                    "maps": opts.quality_maps, "seed": seed, "query_seed": opts.seed,
                    "reached": float(ok.mean()),
                    "hits": int(r.hit.sum()),
                    "length_ratio": float(r.steps[ok].sum() / max(r.length[ok].sum(), 1)),
                    "mean_pair_ratio": float(pair.mean()) if len(pair) else float("nan"),
                    "worst_ratio": float(pair.max()) if len(pair) else float("nan"),
                    "steps_sum": int(r.steps[ok].sum()), "bfs_sum": int(r.length[ok].sum()),
                    "mean_bfs_length": float(r.length.mean()), "seconds": secs,
                }  # fmt: skip
                print(row, flush=True)
                rows.append(row)
    return rows


def quality_table(rows: list[dict]) -> str:
    out = [
        "| side | family | planner | pairs | reached | steps / BFS (sum) | steps / BFS (mean of "
        "pairs) | worst ratio | obstacle hits | mean BFS length |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        pair = r.get("mean_pair_ratio")
        out.append(
            f"| {r['side']} | {r['family']} | {r['planner']} | {r['pairs']} | "
            f"{100 * r['reached']:.2f}% | {r['length_ratio']:.4f} | "
            f"{'' if pair is None else f'{pair:.4f}'} | {r['worst_ratio']:.3f} | "
            f"{r['hits']} | {r['mean_bfs_length']:.1f} |"
        )
    return "\n".join(out) + "\n"


def heldout_figures(rows: list[dict]) -> dict:
    """The shipped metadata's ``heldout``: the hierarchy's quality ``rows`` (each with its
    command), their totals, and gated32's rows on the same queries where measured."""
    mine = [r for r in rows if r["planner"] == "hierarchy"]
    if not mine:
        raise ValueError("rows: no hierarchy quality row to ship (--quality-planners hierarchy)")
    pairs = sum(r["pairs"] for r in mine)
    keep = ("side", "family", "pairs", "maps", "seed", "reached", "hits", "length_ratio",
            "mean_pair_ratio", "worst_ratio", "steps_sum", "bfs_sum", "mean_bfs_length",
            "run", "command")  # fmt: skip
    row = lambda r: {k: r[k] for k in keep if k in r}  # noqa: E731
    return {
        "pairs": pairs,
        "reached": sum(r["reached"] * r["pairs"] for r in mine) / pairs,
        "length_ratio": sum(r["steps_sum"] for r in mine) / max(sum(r["bfs_sum"] for r in mine), 1),
        "mean_pair_ratio": sum(r["mean_pair_ratio"] * r["reached"] * r["pairs"] for r in mine)
        / max(sum(r["reached"] * r["pairs"] for r in mine), 1),
        "worst_ratio": max(r["worst_ratio"] for r in mine),
        "hits": sum(r["hits"] for r in mine),
        "sides": sorted({r["side"] for r in mine}),
        "families": sorted({r["family"] for r in mine}),
        "seeds": sorted({r["seed"] for r in mine}),
        "budget": "vin_jax.plan's default: twice the BFS length",
        "commands": sorted({r["command"] for r in mine}),
        "rows": [row(r) for r in mine],
        "gated32_rows": [row(r) for r in rows if r["planner"] == "gated32"],
    }


def ship(opts, hier, gated, rows: list[dict], command: str) -> Path:
    """Save ``hier`` as the pretrained ``opts.ship`` with ``rows`` (+ ``--ship-rows``) as its
    held-out figures; returns the json's path."""
    for path in opts.ship_rows:  # a .jsonl of rows, read as results_io reads its own
        if not (str(path).endswith(".jsonl") and os.path.isfile(path)):
            raise ValueError(f"--ship-rows: {path} is not a .jsonl file of quality rows")
        folder, name = os.path.split(os.path.splitext(path)[0])
        rows = rows + results_io.read_rows(folder or ".", name)
    key = lambda r: (r.get("run"), r.get("command"), r["side"], r["family"], r["planner"])  # noqa: E731
    rows = list({key(r): r for r in rows}.values())  # a row read back from this run's --out once
    meta = gated.metadata
    metadata = {
        "trained_by": "not trained itself: the sub-controller is gated32 with its parameters "
        f"unchanged (gated32: {meta['trained_by']})",
        "sub_controller": meta.get("pretrained", "gated32"),
        "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "exported_by": command,
        "machine": machine(),
        "train_data": meta["train_data"],
        "rules": [[True, "unit"]],
        "heldout": heldout_figures(rows),
    }
    out = pretrained.save(hier, opts.ship, meta["grid_shape"], metadata, opts.ship_folder)
    print(f"shipped {opts.ship}: {out}", flush=True)
    return out


def picture(opts, hier) -> None:
    """The clusters, entrance nodes and the longest of 64 plans on one fresh random map."""
    from vin_jax import plotting

    side = opts.sides[0]
    rng = np.random.default_rng(opts.seed)
    obstacles = random_map(rng, side, 0.2)
    start, goal = queries(rng, obstacles, 64)
    r = vin_jax.plan(hier, obstacles, start=start, goal=goal)
    i = int(np.argmax(np.where(r.reached, r.length, -1)))
    cache = jax.jit(hier.prepare_map)(jnp.asarray(obstacles))
    nodes = np.asarray(cache.node_cell)[np.asarray(cache.node_valid)]
    path = r.path[i, : int(r.steps[i]) + 1]
    title = (
        f"{side}x{side}: {opts.cluster}x{opts.cluster} clusters, one plan of {int(r.steps[i])} "
        f"moves (shortest {int(r.length[i])})"
    )
    fig = plotting.plot_clusters(obstacles, opts.cluster, nodes, path, title=title)
    print(plotting.save(fig, opts.picture))


def main(argv=None) -> None:
    ints = lambda s: [int(x) for x in s.split(",")]  # noqa: E731
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sides", type=ints, default=[129, 257, 513])
    p.add_argument("--queries", type=ints, default=[1, 64, 1024], help="queries on one map")
    p.add_argument("--no-multi", action="store_true", help="skip the 16 maps x 64 queries case")
    p.add_argument("--split", action="store_true",
                   help="also time the hierarchy's goal windows + abstract value iteration alone")  # fmt: skip
    p.add_argument("--hierarchy-only", action="store_true", help="time the hierarchy only")
    p.add_argument("--flat-cap", type=int, default=64, help="gated32: queries timed per map")
    p.add_argument("--bfs-cap", type=int, default=1024, help="bfs: queries timed per map")
    p.add_argument("--cluster", type=int, default=32)
    p.add_argument("--slots", type=int, default=16)
    p.add_argument("--piece", type=int, default=16)
    p.add_argument("--margin", type=int, default=16, help="goal window margin (cells)")
    p.add_argument("--quality", action="store_true")
    p.add_argument("--quality-maps", type=int, default=4)
    p.add_argument("--families", type=lambda s: s.split(","), default=["random", "maze", "rooms"])
    p.add_argument("--quality-queries", type=int, default=64)
    p.add_argument(
        "--quality-planners", type=lambda s: s.split(","), default=["hierarchy", "gated32"]
    )
    p.add_argument("--ship", default=None, metavar="NAME",
                   help="with --quality: save the hierarchy as pretrained NAME, its quality rows "
                   "as its held-out figures")  # fmt: skip
    p.add_argument("--ship-rows", type=lambda s: s.split(","), default=[], metavar="JSONL",
                   help="with --ship: earlier quality runs' rows (many_queries_quality.jsonl) "
                   "to ship too")  # fmt: skip
    p.add_argument("--ship-folder", default=str(pretrained.FOLDER))
    p.add_argument("--seed", type=int, default=38)
    p.add_argument("--out", default=RESULTS)
    p.add_argument("--picture", default=None, metavar="PNG",
                   help="instead: draw the clusters, entrances and one plan on a fresh map of the "
                   "first --sides side (20%% obstacles) to PNG")  # fmt: skip
    opts = p.parse_args(argv)
    argv = sys.argv[1:] if argv is None else list(argv)
    command = " ".join(["python -m benchmarks.many_queries", *argv])
    if opts.ship and not opts.quality:
        p.error("--ship: with --quality (the figures it ships)")
    gated = pretrained.load("gated32")
    hier = vin_jax.HierarchyPlanner.any_map(
        gated,
        ClusterConfig(size=opts.cluster, slots=opts.slots, piece=opts.piece, margin=opts.margin),
    )
    run_id = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    meta = {"run": run_id, "machine": machine(), "command": command}
    if opts.picture:
        picture(opts, hier)
        return
    if opts.quality:
        rows = [{**r, **meta} for r in quality(opts, hier, gated)]
        write_results(opts.out, "many_queries_quality", rows, quality_table(rows))
        if opts.ship:
            ship(opts, hier, gated, rows, command)
        return
    rows = []
    for side in opts.sides:
        for q in opts.queries:
            rows += speed_case(opts, hier, gated, side, 1, q, opts.seed + q)
        if not opts.no_multi:
            rows += speed_case(opts, hier, gated, side, 16, 64, opts.seed + 7)
    rows = [{**r, **meta} for r in rows]
    write_results(opts.out, "many_queries", rows, speed_table(rows))


if __name__ == "__main__":
    main()
