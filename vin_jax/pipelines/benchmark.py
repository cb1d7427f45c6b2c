"""The grid path-planning benchmark (Sturtevant 2012, the MovingAI maps) for any planner: every
``.map`` of a folder, its ``.scen`` problems (or queries sampled in its largest connected
component), planned by :func:`vin_jax.plan` under a (corner rule, move cost) pair, scored against
the exact expert (:mod:`vin_jax.domains.shortest_path`; or, with ``verify_optimal=False`` under
the benchmark's rule, the ``.scen``'s optimal lengths) in the rule's cost
(:func:`run_benchmark`; the command line is ``experiments.benchmark``).

Per map and per scenario bucket: the fraction of queries reached (the goal within
:func:`vin_jax.plan`'s default budget, twice the BFS number of moves, without touching an
obstacle), the suboptimality (path cost / optimal cost, in the rule's cost, over the reached
queries), the fraction reached at exactly the optimal cost, the time per query (the plan calls'
wall time over the queries, every call timed after its shapes are compiled) and the precompute
time (reading the map, the expert's optimal costs, and the plan calls that compiled: each such
call is run again and timed). A planner of the protocol plans once per (map, goal) inside
:func:`vin_jax.plan`, so the time per query includes that plan. A map's ``.scen`` is looked up as
``<scen folder>/<map file name>.scen`` (the benchmark's naming, ``arena.map.scen``); its rows
whose map name is not the map's file name are ignored. Sampled queries get the benchmark's
bucket, ``floor(optimal / 4)``.

Writes ``results.json`` (after every map: a killed run resumed with ``resume=True`` skips the
maps already in it) and ``summary.md``; logs a progress bar with an ETA over all queries.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
import time
import zlib
from pathlib import Path

import jax
import numpy as np
from scipy import ndimage

import vin_jax
from vin_jax import pretrained, progress
from vin_jax.data import movingai
from vin_jax.domains import bfs
from vin_jax.domains import shortest_path as sp
from vin_jax.evaluation import metrics
from vin_jax.pipelines.common import num, pct, run_metadata, write_json
from vin_jax.planners import rules
from vin_jax.planners.core import compiled_shapes

log = logging.getLogger(__name__)

EXPERT = "expert"  # the planner name of the exact expert (vin_jax.BFSPlanner)
BUCKET_WIDTH = 4  # the benchmark's bucket: floor(optimal / 4)


@dataclasses.dataclass(frozen=True)
class BenchmarkConfig:
    """One benchmark run (``experiments.benchmark`` makes every field a flag, ``--field-name``)."""

    maps: str = ""  # the folder of .map files (required)
    scen: str = ""  # the folder of .scen files ("": the maps' folder); a map without one: sampled
    planner: str = EXPERT  # a pretrained name (vin_jax.pretrained.names()) or 'expert'
    queries: int = 100  # queries sampled per map without a .scen
    scen_limit: int = 0  # at most this many .scen problems per map, the first ones (0: all)
    seed: int = 0  # the sampled queries' seed
    corner_cutting: bool = False  # the corner rule (the benchmark's: no corner cutting)
    move_cost: str = "octile"  # 'octile' (the benchmark's: a diagonal sqrt 2) or 'unit'
    chunk: int = 64  # queries planned per vin_jax.plan call
    # false: under the benchmark's rule, take a .scen's optimal lengths as given instead of
    # computing them with the exact expert (0.7 s a query on a 256x256 random map, 2-core CPU)
    verify_optimal: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.maps, str):
            raise ValueError(f"maps: expected a folder, got {self.maps!r}")
        if self.planner != EXPERT and self.planner not in pretrained.names():
            raise ValueError(
                f"planner: expected 'expert' or one of {pretrained.names()}, got {self.planner!r}"
            )
        for name in ("queries", "chunk"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name}: expected an int >= 1, got {v!r}")
        if isinstance(self.scen_limit, bool) or not isinstance(self.scen_limit, int):
            raise ValueError(f"scen_limit: expected an int >= 0, got {self.scen_limit!r}")
        if self.scen_limit < 0:
            raise ValueError(f"scen_limit: expected an int >= 0, got {self.scen_limit!r}")
        sp.check_corner_cutting(self.corner_cutting)
        sp.check_move_cost(self.move_cost)
        if not isinstance(self.verify_optimal, bool):
            raise ValueError(f"verify_optimal: expected True or False, got {self.verify_optimal!r}")


def load_planner(name: str):
    """The planner of a benchmark.

    Args:
      name: ``'expert'`` or a pretrained name (:func:`vin_jax.pretrained.names`).

    Returns:
      A :class:`vin_jax.BFSPlanner` for ``'expert'``, else the pretrained planner.
    """
    return vin_jax.BFSPlanner() if name == EXPERT else pretrained.load(name)


# --- queries -----------------------------------------------------------------------------------------


def largest_component(obstacles: np.ndarray, corner_cutting: bool) -> np.ndarray:
    """The largest set of free cells connected by legal moves.

    With corner cutting any two 8-neighbours are connected; without, 4-neighbours (a legal diagonal
    move has both orthogonal cells free, so it adds no connection).

    Args:
      obstacles: bool[H, W], True where a cell is blocked.
      corner_cutting: the moves' corner rule.

    Returns:
      bool[H, W], True on the component's cells (all False without a free cell).
    """
    structure = np.ones((3, 3), bool) if corner_cutting else ndimage.generate_binary_structure(2, 1)
    labels, n = ndimage.label(~obstacles, structure=structure)
    if n == 0:
        return np.zeros_like(obstacles)
    sizes = np.bincount(labels.ravel())[1:]
    return labels == (1 + int(np.argmax(sizes)))


def sample_queries(
    obstacles: np.ndarray, n: int, seed: int, name: str, corner_cutting: bool
) -> tuple[np.ndarray, np.ndarray]:
    """``n`` (start, goal) pairs, start != goal, uniform over the largest connected component.

    The same for the same (seed, map name) whatever else is run.

    Args:
      obstacles: bool[H, W], the map.
      n: int, the queries to draw.
      seed: int, the draw's seed (mixed with a hash of ``name``).
      name: the map's name (a component of the seed, and in the error message).
      corner_cutting: the moves' corner rule (see :func:`largest_component`).

    Returns:
      ``(start int32[n, 2], goal int32[n, 2])``, (row, col) cells.
    """
    cells = np.argwhere(largest_component(obstacles, corner_cutting)).astype(np.int32)
    if len(cells) < 2:
        raise ValueError(f"{name}: no two connected free cells to sample queries from")
    rng = np.random.default_rng([seed, zlib.crc32(name.encode())])
    i = rng.integers(0, len(cells), n)
    j = (i + rng.integers(1, len(cells), n)) % len(cells)  # never i
    return cells[i], cells[j]


def scen_queries(path: Path, obstacles: np.ndarray, map_name: str, limit: int):
    """The problems of the ``.scen`` ``path`` that are on ``map_name``.

    ValueError naming the file and row for a row whose map size differs or whose cell is blocked.

    Args:
      path: the ``.scen`` file.
      obstacles: bool[H, W], the map.
      map_name: the map's file name (a row's map name is matched by its last component).
      limit: at most this many rows, the first ones; 0: all.

    Returns:
      ``(start int32[N, 2], goal int32[N, 2], bucket int32[N], optimal float64[N])``.
    """
    s = movingai.read_scen(path)
    rows = [k for k in range(len(s)) if Path(s.map_name[k]).name == map_name]
    if not rows:
        raise ValueError(f"{path}: no row for the map {map_name!r}")
    if limit:
        rows = rows[:limit]
    rows = np.asarray(rows)
    h, w = obstacles.shape
    for k in rows:
        if tuple(s.map_shape[k]) != (h, w):
            raise ValueError(
                f"{path}: problem {k + 1}: map size {int(s.map_shape[k][1])}x"
                f"{int(s.map_shape[k][0])} (width x height), but {map_name} is {w}x{h}"
            )
        for what, cell in (("start", s.start[k]), ("goal", s.goal[k])):
            if obstacles[cell[0], cell[1]]:
                raise ValueError(
                    f"{path}: problem {k + 1}: {what} (x {cell[1]}, y {cell[0]}) is blocked"
                )
    return s.start[rows], s.goal[rows], s.bucket[rows], s.optimal[rows]


# --- the expert's optimal costs ---------------------------------------------------------------------


@functools.partial(jax.jit, static_argnames=("corner_cutting", "move_cost"))
def _costs_at(obstacles, goals, starts, corner_cutting: bool, move_cost: str):
    def one(g, s):
        c = sp.cost_map(obstacles, g, corner_cutting, move_cost)
        moves = bfs.distance_map(obstacles, g, corner_cutting)
        return c.ones[s[0], s[1]], c.roots[s[0], s[1]], moves[s[0], s[1]]

    return jax.vmap(one)(goals, starts)


def optimal_costs(
    obstacles: np.ndarray,
    start: np.ndarray,
    goal: np.ndarray,
    corner_cutting: bool,
    move_cost: str,
    chunk: int = 16,
) -> tuple[np.ndarray, np.ndarray]:
    """The exact optimal cost of each (start, goal) and its BFS number of moves.

    In chunks of ``chunk`` goals (the last one padded).

    Args:
      obstacles: bool[H, W], the map.
      start: int32[N, 2], (row, col) of each start.
      goal: int32[N, 2], (row, col) of each goal.
      corner_cutting: the moves' corner rule.
      move_cost: ``"unit"`` or ``"octile"``.
      chunk: int, the goals per jitted call.

    Returns:
      ``(cost float64[N], moves int32[N])``: the cost (inf where unreachable) and the BFS moves
      (``bfs.UNREACHABLE`` there).
    """
    n = len(start)
    cost, moves = np.empty(n), np.empty(n, np.int32)
    o = np.asarray(obstacles)
    for i in range(0, n, chunk):
        g, s = goal[i : i + chunk], start[i : i + chunk]
        m = len(g)
        g, s = (np.concatenate([x, np.repeat(x[:1], chunk - m, 0)]) for x in (g, s))
        ones, roots, d = jax.device_get(_costs_at(o, g, s, corner_cutting, move_cost))
        cost[i : i + m] = sp.cost_value(ones[:m], roots[:m])
        moves[i : i + m] = d[:m]
    return cost, moves


@functools.partial(jax.jit, static_argnames=("corner_cutting",))
def _moves_at(obstacles, goals, starts, corner_cutting: bool):
    return jax.vmap(lambda g, s: bfs.distance_map(obstacles, g, corner_cutting)[s[0], s[1]])(
        goals, starts
    )


def bfs_moves(
    obstacles: np.ndarray, start: np.ndarray, goal: np.ndarray, corner_cutting: bool, chunk=64
) -> np.ndarray:
    """The BFS number of moves of each (start, goal), in chunks of ``chunk`` goals.

    Args:
      obstacles: bool[H, W], the map.
      start: int32[N, 2], (row, col) of each start.
      goal: int32[N, 2], (row, col) of each goal.
      corner_cutting: the moves' corner rule.
      chunk: int, the goals per jitted call.

    Returns:
      int32[N], the moves (``bfs.UNREACHABLE`` where unreachable).
    """
    n = len(start)
    out = np.empty(n, np.int32)
    for i in range(0, n, chunk):
        g, s = goal[i : i + chunk], start[i : i + chunk]
        m = len(g)
        g, s = (np.concatenate([x, np.repeat(x[:1], chunk - m, 0)]) for x in (g, s))
        out[i : i + m] = np.asarray(_moves_at(np.asarray(obstacles), g, s, corner_cutting))[:m]
    return out


# --- one map -------------------------------------------------------------------------------------------


def _mean(x) -> float:
    x = np.asarray(x)
    return float(x.mean()) if x.size else math.nan


def _bar(done: int, total: int, elapsed: float, width: int = 24) -> str:
    filled = int(width * done / total) if total else width
    return (
        "["
        + "#" * filled
        + "." * (width - filled)
        + "] "
        + progress.status(done, total, elapsed, "queries")
    )


def _bucket_rows(bucket, reached, sub, optimal_hit) -> dict[str, dict]:
    out = {}
    for b in sorted(set(bucket.tolist())):
        sel = bucket == b
        out[str(b)] = {
            "pairs": int(sel.sum()),
            "reached": int(reached[sel].sum()),
            "optimal": int(optimal_hit[sel].sum()),
            "suboptimality_sum": float(sub[sel & reached].sum()),
        }
    return out


def run_map(cfg: BenchmarkConfig, planner, map_path: Path, scen_dir: Path, on_chunk=None) -> dict:
    """Benchmark one map (see the module docstring).

    Args:
      cfg: the :class:`BenchmarkConfig`.
      planner: the planner (:func:`load_planner`), checked for the rule.
      map_path: the ``.map`` file.
      scen_dir: the folder of its ``.scen`` (``<map file name>.scen``; absent: sampled queries).
      on_chunk: ``on_chunk(n)``, called after each plan call with the queries it planned; None: not
        called.

    Returns:
      dict, the map's record for ``results.json``: ``map``, ``shape``, ``queries``, ``skipped``,
      ``reached``, ``suboptimality``, ``optimal_rate``, ``hit_rate``, ``time_per_query_s``,
      ``precompute_s`` and the other timings, ``by_bucket`` (sums per bucket).
    """
    t0 = time.perf_counter()
    obstacles = movingai.read_map(map_path)
    scen_path = scen_dir / f"{map_path.name}.scen"
    scen_optimal = None
    if scen_path.is_file():
        start, goal, bucket, scen_optimal = scen_queries(
            scen_path, obstacles, map_path.name, cfg.scen_limit
        )
        source = str(scen_path)
    else:
        start, goal = sample_queries(
            obstacles, cfg.queries, cfg.seed, map_path.name, cfg.corner_cutting
        )
        bucket = None
        source = "sampled"
    t_read = time.perf_counter()
    field_rule = (cfg.corner_cutting, cfg.move_cost) == (False, "octile")
    given = scen_optimal is not None and field_rule and not cfg.verify_optimal
    if given:
        moves = bfs_moves(obstacles, start, goal, cfg.corner_cutting)
        optimal = np.where(moves < bfs.UNREACHABLE, scen_optimal, np.inf)
    else:
        optimal, moves = optimal_costs(obstacles, start, goal, cfg.corner_cutting, cfg.move_cost)
    t_ref = time.perf_counter()
    ok = np.isfinite(optimal) & np.any(start != goal, axis=1)
    skipped = int((~ok).sum())
    scen_error = None
    if scen_optimal is not None and field_rule and not given:
        scen_error = float(np.max(np.abs(optimal[ok] - scen_optimal[ok]), initial=0.0))
    start, goal, optimal, moves = start[ok], goal[ok], optimal[ok], moves[ok]
    if bucket is None:
        bucket = np.floor(optimal / BUCKET_WIDTH + 1e-9).astype(np.int32)
    else:
        bucket = bucket[ok]
    n = len(start)
    if n == 0:
        raise ValueError(f"{map_path}: no query whose start reaches its goal")
    # One budget for the whole map (one compiled rollout length); a query counts as reached
    # within twice its own BFS number of moves, vin_jax.plan's default budget.
    kw = {"corner_cutting": cfg.corner_cutting, "move_cost": cfg.move_cost,
          "budget": 2 * int(moves.max())}  # fmt: skip
    c = min(cfg.chunk, n)
    pad = lambda x, i: np.concatenate([x[i : i + c], np.repeat(x[i : i + 1], c, 0)])[:c]  # noqa: E731
    reached, hit, steps, cost = (np.zeros(n, bool), np.zeros(n, bool),
                                 np.zeros(n, np.int32), np.zeros(n))  # fmt: skip
    t_plan = t_compile = 0.0
    for i in range(0, n, c):
        m = min(c, n - i)
        before = compiled_shapes()
        t = time.perf_counter()
        r = vin_jax.plan(planner, obstacles, start=pad(start, i), goal=pad(goal, i), **kw)
        dt = time.perf_counter() - t
        if compiled_shapes() != before:  # a call that compiled: precompute; timed again
            t_compile += dt
            t = time.perf_counter()
            r = vin_jax.plan(planner, obstacles, start=pad(start, i), goal=pad(goal, i), **kw)
            dt = time.perf_counter() - t
        t_plan += dt
        own = r.steps[:m] <= 2 * moves[i : i + m]
        reached[i : i + m], hit[i : i + m] = r.reached[:m] & own, r.hit[:m]
        steps[i : i + m] = r.steps[:m]
        cost[i : i + m] = metrics.path_cost(r.path[:m], r.steps[:m], cfg.move_cost)
        if on_chunk is not None:
            on_chunk(m)
    sub = np.where(reached, cost / np.maximum(optimal, 1e-300), np.nan)
    optimal_hit = reached & (np.abs(cost - optimal) <= 1e-9 * np.maximum(optimal, 1.0))
    return {
        "map": map_path.name,
        "shape": list(obstacles.shape),
        "queries_from": source,
        "optimal_from": "scen" if given else "expert",
        "queries": n,
        "skipped": skipped,  # unreachable under the rule, or start == goal
        "reached": _mean(reached),
        "suboptimality": metrics.suboptimality(reached, cost, optimal),
        "optimal_rate": _mean(optimal_hit),
        "hit_rate": _mean(hit),
        "mean_optimal_cost": float(optimal.mean()),
        "time_per_query_s": t_plan / n,
        "plan_s": t_plan,
        "precompute_s": t_ref - t0 + t_compile,
        "read_s": t_read - t0,
        "reference_s": t_ref - t_read,
        "compile_s": t_compile,
        "scen_optimal_max_error": scen_error,
        "by_bucket": _bucket_rows(bucket, reached, np.nan_to_num(sub), optimal_hit),
    }


# --- the run ---------------------------------------------------------------------------------------------


def _count_queries(cfg: BenchmarkConfig, map_path: Path, scen_dir: Path) -> int:
    scen_path = scen_dir / f"{map_path.name}.scen"
    if not scen_path.is_file():
        return cfg.queries
    s = movingai.read_scen(scen_path)
    k = sum(Path(name).name == map_path.name for name in s.map_name)
    return min(k, cfg.scen_limit) if cfg.scen_limit else k


def aggregate(maps: dict[str, dict]) -> dict:
    """Overall and per-bucket figures over the maps' records.

    Args:
      maps: map name -> :func:`run_map`'s record.

    Returns:
      ``{"overall": ..., "buckets": {bucket: ...}}``, each with ``pairs``, ``reached``,
      ``optimal_rate``, ``suboptimality`` (NaN over none); ``overall`` also ``time_per_query_s``
      and ``precompute_s``.
    """
    total: dict[str, dict] = {}
    for rec in maps.values():
        for b, row in rec["by_bucket"].items():
            t = total.setdefault(b, dict.fromkeys(row, 0))
            for k, v in row.items():
                t[k] += v

    def figures(row):
        p, r = row["pairs"], row["reached"]
        return {
            "pairs": p,
            "reached": r / p if p else math.nan,
            "optimal_rate": row["optimal"] / p if p else math.nan,
            "suboptimality": row["suboptimality_sum"] / r if r else math.nan,
        }

    overall = {k: sum(t[k] for t in total.values()) for k in ("pairs", "reached", "optimal")}
    overall["suboptimality_sum"] = sum(t["suboptimality_sum"] for t in total.values())
    out = figures(overall)
    n = sum(rec["queries"] for rec in maps.values())
    out["time_per_query_s"] = sum(r["plan_s"] for r in maps.values()) / n if n else math.nan
    out["precompute_s"] = sum(r["precompute_s"] for r in maps.values())
    return {
        "overall": out,
        "buckets": {b: figures(total[b]) for b in sorted(total, key=int)},
    }


def summary_markdown(results: dict) -> str:
    """``summary.md``: the rule, then the per-map and per-bucket tables.

    Args:
      results: :func:`run_benchmark`'s results (``config``, ``meta``, ``maps``, ``aggregate``).

    Returns:
      str, the Markdown.
    """
    cfg, agg = results["config"], results["aggregate"]
    o = agg["overall"]
    lines = [
        f"# Grid benchmark: {cfg['planner']} on {cfg['maps']}",
        "",
        f"Rule: corner_cutting={cfg['corner_cutting']}, move_cost={cfg['move_cost']!r}. "
        f"Machine: {results['meta']['machine']}; {results['meta']['date']} UTC.",
        "",
        f"Overall: {o['pairs']} queries, reached {pct(o['reached'])}, optimal "
        f"{pct(o['optimal_rate'])}, suboptimality {num(o['suboptimality'])}, "
        f"{num(1e3 * o['time_per_query_s'], '.3f')} ms/query, precompute "
        f"{num(o['precompute_s'], '.1f')} s.",
        "",
        "| map | size | queries | reached | optimal | suboptimality | ms/query | precompute s |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, r in results["maps"].items():
        lines.append(
            f"| {name} | {r['shape'][0]}x{r['shape'][1]} | {r['queries']} | {pct(r['reached'])} | "
            f"{pct(r['optimal_rate'])} | {num(r['suboptimality'])} | "
            f"{num(1e3 * r['time_per_query_s'], '.3f')} | {num(r['precompute_s'], '.2f')} |"
        )
    lines += [
        "",
        "| bucket | queries | reached | optimal | suboptimality |",
        "|---|---|---|---|---|",
    ]
    for b, r in agg["buckets"].items():
        lines.append(
            f"| {b} | {r['pairs']} | {pct(r['reached'])} | {pct(r['optimal_rate'])} | "
            f"{num(r['suboptimality'])} |"
        )
    return "\n".join(lines) + "\n"


def run_benchmark(
    cfg: BenchmarkConfig, out_dir: str | Path, resume: bool = False, command: str = ""
) -> dict:
    """Benchmark ``cfg.planner`` on every map of ``cfg.maps``.

    Writes ``results.json`` (after each map) and ``summary.md`` under ``out_dir``.

    Args:
      cfg: the :class:`BenchmarkConfig`.
      out_dir: the output folder (made if absent).
      resume: skip the maps already in ``out_dir/results.json`` (written by the same config).
      command: the command line, stored in the results' metadata.

    Returns:
      The results dict: ``config``, ``meta`` (:func:`~vin_jax.pipelines.common.run_metadata`),
      ``maps`` (map name -> :func:`run_map`'s record) and ``aggregate`` (:func:`aggregate`).

    Raises:
      ValueError: no ``maps`` folder or no ``.map`` in it, a rule the planner was not trained for
        (before any map is read), a malformed file (named), or, with ``resume``, a
        ``results.json`` of another config.
    """
    maps_dir = Path(cfg.maps)
    if not cfg.maps or not maps_dir.is_dir():
        raise ValueError(f"maps: expected a folder of .map files, got {cfg.maps!r}")
    map_paths = sorted(maps_dir.glob("*.map"))
    if not map_paths:
        raise ValueError(f"maps: no .map file in {maps_dir}")
    scen_dir = Path(cfg.scen) if cfg.scen else maps_dir
    if cfg.scen and not scen_dir.is_dir():
        raise ValueError(f"scen: expected a folder of .scen files, got {cfg.scen!r}")
    planner = rules.check_rules(load_planner(cfg.planner), cfg.corner_cutting, cfg.move_cost)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "results.json"
    config = dataclasses.asdict(cfg)
    done: dict[str, dict] = {}
    if resume and path.is_file():
        import json

        old = json.loads(path.read_text())
        if old.get("config") != config:
            raise ValueError(
                f"{path}: written by another config ({old.get('config')}); resume with the same "
                "flags, or choose another --out"
            )
        done = old.get("maps", {})
    todo = [p for p in map_paths if p.name not in done]
    if done:
        log.info("resuming: %d of %d maps already in %s", len(done), len(map_paths), path)
    total = sum(_count_queries(cfg, p, scen_dir) for p in todo)
    state = {"done": 0, "t0": time.perf_counter(), "last": 0.0}

    def on_chunk(m: int) -> None:
        state["done"] += m
        now = time.perf_counter()
        if now - state["last"] >= 2.0 or state["done"] >= total:
            state["last"] = now
            log.info("benchmark %s", _bar(state["done"], total, now - state["t0"]))

    results = {"config": config, "meta": run_metadata(command), "maps": dict(done)}
    for p in todo:
        log.info("map %s", p.name)
        results["maps"][p.name] = run_map(cfg, planner, p, scen_dir, on_chunk)
        results["aggregate"] = aggregate(results["maps"])
        write_json(path, results)
    results["maps"] = {p.name: results["maps"][p.name] for p in map_paths}
    results["aggregate"] = aggregate(results["maps"])
    write_json(path, results)
    (out_dir / "summary.md").write_text(summary_markdown(results))
    return results


__all__ = [
    "EXPERT",
    "BenchmarkConfig",
    "aggregate",
    "bfs_moves",
    "largest_component",
    "load_planner",
    "optimal_costs",
    "run_benchmark",
    "run_map",
    "sample_queries",
    "scen_queries",
    "summary_markdown",
]
