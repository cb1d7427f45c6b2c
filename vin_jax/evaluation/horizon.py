"""The planning-horizon diagnostic: how a planner's greedy move and value depend on the BFS
distance to the goal.

For every free cell that reaches the goal (BFS distance d >= 1) of every (map, goal) given, the
planner's greedy move (the argmax of its first 8 logits, the primitive moves) is scored against
the BFS expert's optimal set, and its value at the cell is read. The result, per distance and per
distance bin: the cell count, the optimal-move accuracy and the mean (and standard deviation) of
the value. A VIN's accuracy stays ~1 up to the distance its value iteration propagates reliably,
then drops: ``horizon`` is the largest d with accuracy >= ``threshold`` (default 95%) at every
distance 1..d.

    policy = horizon.model_map_policy(planner.model_config, planner.params)
    result = horizon.diagnose(policy, obstacles, goal)     # bool[M, H, W], int[M, 2]
    print(horizon.to_table(result)); horizon.plot(result, "/tmp/horizon.png")

A *map policy* is any function ``(obstacles bool[B, H, W], goal int32[B, 2]) -> (logits
float[B, H, W, A], value float[B, H, W] or None)`` (A >= 8): the planner's move scores at every
cell for that goal. :func:`model_map_policy` makes one from a model config and parameters (a VIN
without the agent channel: one forward pass per map; any other model: one pass per cell, the
agent there); :func:`expert_map_policy` and :func:`random_map_policy` are the two references.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple, TypeAlias

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax import models
from vin_jax.core import checks
from vin_jax.core.moves import NUM_MOVES
from vin_jax.domains import bfs
from vin_jax.domains.gridworld import observation
from vin_jax.domains.prng import check_key

MapPolicy: TypeAlias = Callable[[jax.Array, jax.Array], tuple[jax.Array, Any]]


class HorizonResult(NamedTuple):
    """Accuracy and value against BFS distance (NumPy arrays).

    Attributes:
      distance: int32[D], the distances 1..D (D: the largest seen).
      cells: int64[D], the cells at each distance (over every map).
      accuracy: float64[D], the fraction of them whose greedy move is optimal (nan: no cell).
      value_mean, value_std: float64[D], the planner's value there (nan: no cell or no value).
      bin_lo, bin_hi: int32[B], each distance bin's first and last distance (inclusive).
      bin_cells: int64[B]; bin_accuracy, bin_value_mean, bin_value_std: float64[B], the same
        over each bin's cells.
      horizon: int, the largest d such that accuracy >= ``threshold`` at every distance 1..d
        that has cells (0: already below at distance 1).
      threshold: float.
      maps: int, the (map, goal) rows scored.
    """

    distance: np.ndarray
    cells: np.ndarray
    accuracy: np.ndarray
    value_mean: np.ndarray
    value_std: np.ndarray
    bin_lo: np.ndarray
    bin_hi: np.ndarray
    bin_cells: np.ndarray
    bin_accuracy: np.ndarray
    bin_value_mean: np.ndarray
    bin_value_std: np.ndarray
    horizon: int
    threshold: float
    maps: int


# ---------------------------------------------------------------------------------------------
# Map policies.


@functools.partial(jax.jit, static_argnames=("apply_fn", "num_actions"))
def _vin_maps(params, obstacles, goal, *, apply_fn, num_actions: int):
    obs = jax.vmap(lambda o, g: observation(o, g, g, False))(obstacles, goal)
    out = apply_fn(params, obs, goal)
    return out.policy_logits[..., :num_actions], out.value


@functools.partial(jax.jit, static_argnames=("apply_fn", "num_actions", "cell_chunk"))
def _cell_maps(params, obstacles, goal, *, apply_fn, num_actions: int, cell_chunk: int):
    """One forward pass per cell, the agent there: logits [B, H, W, A], value at the agent's
    cell (NaN for models without a value image)."""
    b, h, w = obstacles.shape
    n = -(-h * w // cell_chunk) * cell_chunk
    flat = jnp.minimum(jnp.arange(n, dtype=jnp.int32), h * w - 1)
    cells = jnp.stack([flat // w, flat % w], -1).reshape(-1, cell_chunk, 2)

    def one_map(o, g):
        def chunk(pos):
            obs = jax.vmap(lambda p: observation(o, p, g, True))(pos)
            out = apply_fn(params, obs, pos)
            value = getattr(out, "value", None)
            v = (
                value[jnp.arange(len(pos)), pos[:, 0], pos[:, 1]]
                if value is not None
                else jnp.full(len(pos), jnp.nan)
            )
            return out.logits[:, :num_actions], v

        logits, value = jax.lax.map(chunk, cells)
        logits = logits.reshape(n, -1)[: h * w].reshape(h, w, -1)
        return logits, value.reshape(n)[: h * w].reshape(h, w)

    return jax.lax.map(lambda a: one_map(*a), (obstacles, goal))


def model_map_policy(
    config: models.ModelConfig, params, *, num_actions: int = NUM_MOVES, cell_chunk: int = 256
) -> MapPolicy:
    """The map policy of a model (a :data:`vin_jax.models.ModelConfig` and its parameters).

    A VIN without the agent channel runs one pass per map (its ``policy_logits`` and ``value``
    images); other models one pass per cell with the agent there (the value is the VIN's value at
    the agent's cell; NaN for the CNNs).

    Args:
      config: the model config; a VIN's K is its config's (``None``:
        :func:`vin_jax.models.common.default_k` of the map size).
      params: the model's parameters.
      num_actions: int, the logits read (at most ``config.num_actions``; default the 8 moves).
      cell_chunk: int >= 1, cells per forward pass for the per-cell models.

    Returns:
      A :data:`MapPolicy`: ``(obstacles bool[B, H, W], goal int32[B, 2]) -> (logits
      float32[B, H, W, num_actions], value float32[B, H, W])``, jitted.
    """
    if not isinstance(config, tuple(c for c, _ in models.MODELS.values())):
        raise ValueError(
            f"config: expected one of {sorted(models.MODELS)}, got {type(config).__name__}"
        )
    if config.num_actions < num_actions:
        raise ValueError(
            f"num_actions: {num_actions} moves read, but the model has {config.num_actions}"
        )
    checks.check_int(cell_chunk, "cell_chunk", 1)
    apply_fn = models.make(config).apply
    if models.is_vin(config) and not config.include_agent:
        return functools.partial(_vin_maps, params, apply_fn=apply_fn, num_actions=num_actions)
    return functools.partial(
        _cell_maps, params, apply_fn=apply_fn, num_actions=num_actions, cell_chunk=cell_chunk
    )


def planner_map_policy(planner, **kwargs) -> MapPolicy:
    """:func:`model_map_policy` of a :class:`vin_jax.Planner`.

    Args:
      planner: a :class:`vin_jax.Planner` (or anything with ``model_config`` and ``params``); an
        options metacontroller is refused (its greedy choice may be an option, not a move).
      **kwargs: ``num_actions``, ``cell_chunk`` of :func:`model_map_policy`.

    Returns:
      A :data:`MapPolicy`.
    """
    if not hasattr(planner, "model_config") or not hasattr(planner, "params"):
        raise ValueError(
            f"planner: expected a Planner (model_config and params), got {type(planner).__name__}"
        )
    if getattr(planner, "options", False):
        raise ValueError("planner: an options metacontroller; the diagnostic scores moves only")
    return model_map_policy(planner.model_config, planner.params, **kwargs)


def expert_map_policy(corner_cutting: bool = True) -> MapPolicy:
    """The BFS expert as a map policy.

    Logits 1 on optimal moves, 0 elsewhere (its greedy move is the lowest-index optimal one),
    value minus the BFS distance (-UNREACHABLE where none). On the host, from
    :func:`vin_jax.domains.bfs.goal_maps` (compiled once per grid size).

    Args:
      corner_cutting: bool, the moves' corner rule of the BFS.

    Returns:
      A :data:`MapPolicy` giving NumPy ``(float32[B, H, W, 8], float32[B, H, W])``.
    """

    def policy(obstacles, goal):
        dist, optimal = bfs.goal_maps(np.asarray(obstacles), np.asarray(goal), corner_cutting)
        return optimal.astype(np.float32), -dist.astype(np.float32)

    return policy


@functools.partial(jax.jit, static_argnames=("num_actions",))
def _random_maps(key, obstacles, goal, *, num_actions: int):
    def one(o, g):
        h, w = o.shape
        k = jax.random.fold_in(jax.random.fold_in(key, g[0] * w + g[1]), o.sum())
        k_logits, k_value = jax.random.split(k)
        logits = jax.random.normal(k_logits, (h, w, num_actions))
        return logits, jax.random.uniform(k_value, (h, w))

    return jax.vmap(one)(obstacles, goal)


def random_map_policy(key: jax.Array, num_actions: int = NUM_MOVES) -> MapPolicy:
    """A random planner, a pure function of ``key`` and each row's (map, goal).

    Standard-normal logits at every cell (greedy moves uniform over the moves) and a value
    uniform in [0, 1).

    Args:
      key: a JAX PRNG key.
      num_actions: int, the logits per cell (default the 8 moves).

    Returns:
      A :data:`MapPolicy`: ``(obstacles bool[B, H, W], goal int32[B, 2]) -> (logits
      float32[B, H, W, num_actions], value float32[B, H, W])``.
    """
    check_key(key)
    return functools.partial(_random_maps, key, num_actions=num_actions)


# ---------------------------------------------------------------------------------------------
# The diagnostic.


def _check_inputs(obstacles, goal) -> tuple[np.ndarray, np.ndarray]:
    obstacles = np.asarray(obstacles)
    if obstacles.ndim == 2:
        obstacles = obstacles[None]
    if obstacles.ndim != 3 or obstacles.dtype != np.bool_ or min(obstacles.shape) < 1:
        raise ValueError(
            f"obstacles: expected bool[M, H, W] (or [H, W]), got {obstacles.dtype}"
            f"{list(obstacles.shape)}"
        )
    goal = np.asarray(goal)
    if goal.ndim == 1:
        goal = np.broadcast_to(goal, (len(obstacles), *goal.shape))
    if goal.shape != (len(obstacles), 2) or not np.issubdtype(goal.dtype, np.integer):
        raise ValueError(
            f"goal: expected int[{len(obstacles)}, 2] (or [2]), got {goal.dtype}{list(goal.shape)}"
        )
    bfs.check_cell(obstacles, goal, "goal")
    return obstacles, goal.astype(np.int32)


def _bins(bins, max_distance: int) -> np.ndarray:
    """int64 lower edges (the last bin runs to ``max_distance``)."""
    if isinstance(bins, int) and not isinstance(bins, bool):
        if bins < 1:
            raise ValueError(f"bins: expected a bin width >= 1 or lower edges, got {bins!r}")
        return np.arange(1, max_distance + 1, bins)
    edges = np.asarray(bins)
    ok = edges.ndim == 1 and len(edges) >= 1 and np.issubdtype(edges.dtype, np.integer)
    if not ok or edges[0] != 1 or np.any(np.diff(edges) <= 0):
        raise ValueError(
            f"bins: expected a bin width or increasing int lower edges starting at 1, got {bins!r}"
        )
    return edges[edges <= max_distance].astype(np.int64)


def diagnose(
    policy: MapPolicy,
    obstacles,
    goal,
    *,
    bins: int | Sequence[int] = 8,
    corner_cutting: bool = True,
    chunk: int = 16,
    threshold: float = 0.95,
) -> HorizonResult:
    """Score ``policy`` on M (map, goal) rows against the BFS distance to the goal.

    Args:
      policy: a map policy (see the module docstring).
      obstacles: bool[M, H, W] (or [H, W]).
      goal: int[M, 2] (or [2], every map's), free cells.
      bins: a bin width (bins 1..w, w+1..2w, ...) or the bins' increasing lower edges (from 1;
        the last bin runs to the largest distance).
      corner_cutting: the moves' corner rule of the BFS expert.
      chunk: maps per policy call (the last call padded with copies of the first map).
      threshold: the accuracy the ``horizon`` distance must keep.

    Returns:
      A :class:`HorizonResult`.
    """
    obstacles, goal = _check_inputs(obstacles, goal)
    checks.check_int(chunk, "chunk", 1)
    if (
        isinstance(threshold, bool)
        or not isinstance(threshold, int | float)
        or not 0 <= threshold <= 1
    ):
        raise ValueError(f"threshold: expected a number in [0, 1], got {threshold!r}")
    if not callable(policy):
        raise ValueError(f"policy: expected a map policy function, got {type(policy).__name__}")
    m = len(obstacles)
    dist, optimal = bfs.goal_maps(obstacles, goal, corner_cutting)
    max_d = int(np.max(np.where(dist < bfs.UNREACHABLE, dist, 0)))
    if max_d < 1:
        raise ValueError("goal: no free cell reaches any goal (nothing to score)")
    size = max_d + 1
    cells = np.zeros(size, np.int64)
    correct = np.zeros(size, np.int64)
    v_sum, v_sq, v_n = np.zeros(size), np.zeros(size), np.zeros(size, np.int64)
    chunk = min(chunk, m)
    for i in range(0, m, chunk):
        n = min(chunk, m - i)
        idx = np.minimum(np.arange(i, i + chunk), m - 1)  # pad with copies of the last map
        logits, value = policy(jnp.asarray(obstacles[idx]), jnp.asarray(goal[idx]))
        logits = np.asarray(logits)[:n]
        if (
            logits.shape[:3] != obstacles[idx[:n]].shape
            or logits.ndim != 4
            or logits.shape[-1] < NUM_MOVES
        ):
            raise ValueError(
                f"policy: expected logits float[B, H, W, >= 8], got {list(logits.shape)}"
            )
        d, opt = dist[i : i + n], optimal[i : i + n]
        mask = (d > 0) & (d < bfs.UNREACHABLE)
        greedy = np.argmax(logits[..., :NUM_MOVES], axis=-1)
        hit = np.take_along_axis(opt, greedy[..., None], -1)[..., 0]
        dm = d[mask]
        cells += np.bincount(dm, minlength=size)
        correct += np.bincount(dm, weights=hit[mask], minlength=size).astype(np.int64)
        if value is not None:
            v = np.asarray(value, np.float64)[:n][mask]
            ok = np.isfinite(v)
            v_sum += np.bincount(dm[ok], weights=v[ok], minlength=size)
            v_sq += np.bincount(dm[ok], weights=v[ok] ** 2, minlength=size)
            v_n += np.bincount(dm[ok], minlength=size)

    def ratio(a, b):
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(b > 0, a / np.maximum(b, 1), np.nan)

    def stats(c, k, s, q, nv):
        mean = ratio(s, nv)
        std = np.sqrt(np.maximum(ratio(q, nv) - mean**2, 0.0))
        return ratio(k, c), mean, np.where(nv > 0, std, np.nan)

    acc, v_mean, v_std = stats(cells, correct, v_sum, v_sq, v_n)
    lo = _bins(bins, max_d)
    hi = np.append(lo[1:] - 1, max_d)
    sums = [np.add.reduceat(x[1:], lo - 1) for x in (cells, correct, v_sum, v_sq, v_n)]
    b_acc, b_mean, b_std = stats(*sums)
    below = np.flatnonzero((cells[1:] > 0) & (acc[1:] < threshold))
    reach = int(below[0]) if len(below) else max_d
    return HorizonResult(
        distance=np.arange(1, size, dtype=np.int32), cells=cells[1:], accuracy=acc[1:],
        value_mean=v_mean[1:], value_std=v_std[1:], bin_lo=lo.astype(np.int32),
        bin_hi=hi.astype(np.int32), bin_cells=sums[0], bin_accuracy=b_acc,
        bin_value_mean=b_mean, bin_value_std=b_std, horizon=reach, threshold=float(threshold),
        maps=m,
    )  # fmt: skip


def diagnose_planner(planner, obstacles, goal, **kwargs) -> HorizonResult:
    """:func:`diagnose` of a :class:`vin_jax.Planner` (:func:`planner_map_policy`).

    Args:
      planner: a :class:`vin_jax.Planner` (``model_config`` and ``params``).
      obstacles: bool[M, H, W] (or [H, W]).
      goal: int[M, 2] (or [2], every map's), free cells.
      **kwargs: ``bins``, ``corner_cutting``, ``chunk``, ``threshold`` of :func:`diagnose`.

    Returns:
      A :class:`HorizonResult`.
    """
    return diagnose(planner_map_policy(planner), obstacles, goal, **kwargs)


def to_table(result: HorizonResult) -> str:
    """A markdown table of the bins: distance range, cells, accuracy (%), mean value (+- sd).

    Args:
      result: a :class:`HorizonResult`.

    Returns:
      str, the table's lines, then a line with the horizon.
    """
    if not isinstance(result, HorizonResult):
        raise ValueError(f"result: expected a HorizonResult, got {type(result).__name__}")
    lines = [
        "| BFS distance | cells | optimal-move accuracy | mean value (sd) |",
        "|---|---:|---:|---:|",
    ]
    for lo, hi, n, acc, mean, sd in zip(
        result.bin_lo, result.bin_hi, result.bin_cells, result.bin_accuracy,
        result.bin_value_mean, result.bin_value_std, strict=True,
    ):  # fmt: skip
        span = f"{lo}" if lo == hi else f"{lo}-{hi}"
        a = "-" if np.isnan(acc) else f"{100 * acc:.1f}%"
        v = "-" if np.isnan(mean) else f"{mean:.3g} ({sd:.2g})"
        lines.append(f"| {span} | {n} | {a} | {v} |")
    lines.append("")
    lines.append(
        f"Horizon: accuracy >= {100 * result.threshold:g}% at every distance up to "
        f"{result.horizon} ({result.maps} maps)."
    )
    return "\n".join(lines)


def report(
    result: HorizonResult, png: str | Path | None = None, title: str = "planning horizon"
) -> dict:
    """A JSON-ready summary for an experiment's results.

    Args:
      result: a :class:`HorizonResult`.
      png: where to write the figure (:func:`plot`); None (default): no figure.
      title: the figure's title.

    Returns:
      dict: ``maps``, ``horizon`` (ints), ``threshold`` (float) and the markdown ``table``
      (:func:`to_table`).
    """
    if png is not None:
        plot(result, png, title)
    return {
        "maps": int(result.maps),
        "horizon": int(result.horizon),
        "threshold": float(result.threshold),
        "table": to_table(result),
    }


def summary_lines(
    name: str, summary: dict, maps: str = "random {size}x{size} maps", caption: str = ""
) -> list[str]:
    """The horizon block of an experiment's ``summary.md`` for planner ``name``.

    Args:
      name: the planner's name, in the heading.
      summary: a :func:`report` with the maps' ``size`` added.
      maps: the maps' description, ``{size}`` filled in from ``summary["size"]``.
      caption: text after the heading; "" (default): none.

    Returns:
      list[str]: a blank line, the heading ``Horizon diagnostic, NAME, COUNT MAPS:`` (then
      ``caption`` if any), a blank line and the table.
    """
    size = summary["size"]
    heading = f"Horizon diagnostic, {name}, {summary['maps']} {maps.format(size=size)}:"
    return ["", f"{heading} {caption}" if caption else heading, "", summary["table"]]


def plot(result: HorizonResult, path: str | Path, title: str = "planning horizon") -> Path:
    """Write a PNG: accuracy against BFS distance, and the mean value profile (+- sd).

    Accuracy per distance and per bin, the horizon marked. The backend is the caller's (e.g.
    ``MPLBACKEND=Agg``).

    Args:
      result: a :class:`HorizonResult`.
      path: the PNG's path (folders are created).
      title: the accuracy panel's title.

    Returns:
      The written file's :class:`~pathlib.Path`.
    """
    if not isinstance(result, HorizonResult):
        raise ValueError(f"result: expected a HorizonResult, got {type(result).__name__}")
    import matplotlib.pyplot as plt

    from vin_jax import plotting

    fig, (ax_a, ax_v) = plt.subplots(1, 2, figsize=(10, 3.8))
    d = result.distance
    ax_a.plot(d, result.accuracy, ".-", lw=1, ms=3, label="per distance")
    mid = (result.bin_lo + result.bin_hi) / 2
    ax_a.step(
        np.append(result.bin_lo - 0.5, result.bin_hi[-1] + 0.5),
        np.append(result.bin_accuracy, result.bin_accuracy[-1]),
        where="post", lw=2, alpha=0.7, label="per bin",
    )  # fmt: skip
    ax_a.axvline(result.horizon + 0.5, color="k", ls="--", lw=1, label=f"horizon {result.horizon}")
    ax_a.set(xlabel="BFS distance to the goal", ylabel="optimal-move accuracy", ylim=(-0.02, 1.02))
    ax_a.legend(fontsize=8)
    ax_a.set_title(title)
    if np.isfinite(result.value_mean).any():
        ax_v.plot(d, result.value_mean, ".-", lw=1, ms=3)
        ax_v.fill_between(
            d, result.value_mean - result.value_std, result.value_mean + result.value_std,
            alpha=0.25,
        )  # fmt: skip
        ax_v.plot(mid, result.bin_value_mean, "o", ms=4)
    else:
        ax_v.text(0.5, 0.5, "no value image", ha="center", va="center", transform=ax_v.transAxes)
    ax_v.set(xlabel="BFS distance to the goal", ylabel="mean value")
    ax_v.set_title("value profile")
    return plotting.save(fig, path)


__all__ = [
    "HorizonResult",
    "MapPolicy",
    "diagnose",
    "diagnose_planner",
    "expert_map_policy",
    "model_map_policy",
    "planner_map_policy",
    "plot",
    "random_map_policy",
    "to_table",
]
