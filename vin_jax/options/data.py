"""Imitation data for the options metacontroller: the option-aware expert's decision states.

:func:`option_dataset` turns a flat dataset (:mod:`vin_jax.data.datasets`: maps and (start, goal)
pairs) into one with the same fields and meaning, except that the samples of each pair are the
decision states of the option-aware expert's trajectory (:mod:`vin_jax.options.grid_options`):

    position      int32[S, 2]       a decision state
    label         int32[S]          the expert's action in [0, 24) (options first, see options)
    optimal       bool[S, 24]       every optimal action there
    distance      int32[S]          its BFS distance to the goal (primitive steps)

``obstacles``, ``pair_map``, ``start``, ``goal`` and ``length`` (the BFS length, the rollout
budget) are the flat dataset's. A pair has as many samples as decisions (between length / 2 and
length), contiguous and in path order. With ``states="path"`` the samples are instead every state
of the flat dataset's shortest path (``length`` per pair, the flat positions and distances) with
the 24-action labels and optimal sets there: about twice the supervision, and the cells a planner
lands on when it takes another optimal option than the expert's are covered too. The BFS is recomputed per pair (jitted, vmapped, in
chunks), so ``vin_jax.training.train`` trains a 24-action VIN on it unchanged. Not for
:func:`vin_jax.data.io.save_dataset`, whose layout has 8 actions: rebuild it (seconds).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.data.datasets import Dataset
from vin_jax.data.views import pair_paths
from vin_jax.domains import bfs
from vin_jax.options import grid_options as options

STATES = ("decisions", "path")


@functools.partial(jax.jit, static_argnames=("max_decisions", "corner_cutting"))
def _decisions(obstacles, start, goal, max_decisions: int, corner_cutting: bool):
    """Per pair (arrays [C, ...]): decision states, labels, optimal sets, distances, counts."""

    def one(o, s, g):
        dist = bfs.distance_map(o, g, corner_cutting)
        optimal = options.optimal_actions(o, dist, corner_cutting)
        path = options.expert_path(options.expert_labels(optimal), s, max_decisions)
        pos = path.positions[:-1]
        return (
            pos,
            path.actions,
            optimal[pos[:, 0], pos[:, 1]],
            dist[pos[:, 0], pos[:, 1]],
            path.decisions,
            path.steps,
            dist[s[0], s[1]],
        )

    return jax.vmap(one)(obstacles, start, goal)


@functools.partial(jax.jit, static_argnames=("corner_cutting",))
def _path_labels(obstacles, goal, position, corner_cutting: bool):
    """Per pair: the 24-action labels and optimal sets at padded path cells ([C, L, 2])."""

    def one(o, g, pos):
        dist = bfs.distance_map(o, g, corner_cutting)
        optimal = options.optimal_actions(o, dist, corner_cutting)
        opt = optimal[pos[:, 0], pos[:, 1]]
        return options.expert_labels(opt), opt

    return jax.vmap(one)(obstacles, goal, position)


def _path_option_dataset(ds: Dataset, corner_cutting: bool, chunk: int) -> Dataset:
    obstacles = np.asarray(ds.obstacles)
    pair_map, goal = np.asarray(ds.pair_map), np.asarray(ds.goal)
    position, _, _, mask = pair_paths(ds)
    p = len(pair_map)
    label = np.zeros(ds.num_samples, np.int32)
    optimal = np.zeros((ds.num_samples, options.NUM_ACTIONS), np.bool_)
    offset = 0
    for i in range(0, p, chunk):
        idx = np.minimum(np.arange(i, i + chunk), p - 1)  # pad the last chunk: one shape
        n = min(chunk, p - i)
        lab, opt = (
            np.asarray(x)[:n]
            for x in _path_labels(
                jnp.asarray(obstacles[pair_map[idx]]),
                jnp.asarray(goal[idx], jnp.int32),
                jnp.asarray(position[idx]),
                corner_cutting,
            )
        )
        m = mask[i : i + n]
        count = int(m.sum())
        label[offset : offset + count] = lab[m]
        optimal[offset : offset + count] = opt[m]
        offset += count
    if p and (label < 0).any():
        j = int(np.asarray(ds.sample_pair)[np.flatnonzero(label < 0)[0]])
        raise ValueError(
            f"ds: pair {j} has a path state with no optimal action under corner_cutting="
            f"{corner_cutting} (generated with another corner rule?)"
        )
    return ds.replace(label=label, optimal=optimal)


def option_dataset(
    ds: Dataset, corner_cutting: bool = True, chunk: int = 1024, states: str = "decisions"
) -> Dataset:
    """The option-aware expert's labels on the pairs of ``ds`` (NumPy arrays).

    Raises ValueError if a pair's BFS length differs from ``ds.length`` (e.g. another corner
    rule than the one ``ds`` was generated with).

    Args:
      ds: a flat :class:`vin_jax.data.datasets.Dataset` (maps and (start, goal) pairs).
      corner_cutting: the moves' corner rule ``ds`` was generated with.
      chunk: int >= 1, pairs per jitted BFS call.
      states: ``"decisions"`` (the expert's decision states) or ``"path"`` (every state of the
        flat dataset's shortest path).

    Returns:
      A :class:`vin_jax.data.datasets.Dataset` with ``ds``'s maps and pairs and the samples of
      the module docstring: ``position`` int32[S, 2], ``label`` int32[S] in [0, 24),
      ``optimal`` bool[S, 24], ``distance`` int32[S].
    """
    if not isinstance(ds, Dataset):
        raise ValueError(f"ds: expected a vin_jax.data.datasets.Dataset, got {type(ds).__name__}")
    if not isinstance(chunk, int) or chunk < 1:
        raise ValueError(f"chunk: expected an int >= 1, got {chunk!r}")
    if states not in STATES:
        raise ValueError(f"states: expected one of {STATES}, got {states!r}")
    if states == "path":
        return _path_option_dataset(ds, corner_cutting, min(chunk, max(ds.num_pairs, 1)))
    obstacles = np.asarray(ds.obstacles)
    pair_map, start, goal = (np.asarray(x) for x in (ds.pair_map, ds.start, ds.goal))
    length = np.asarray(ds.length)
    p = len(length)
    chunk = min(chunk, max(p, 1))
    parts = {k: [] for k in ("position", "label", "optimal", "distance")}
    decisions = np.zeros(p, np.int32)
    for i in range(0, p, chunk):
        idx = np.minimum(np.arange(i, i + chunk), p - 1)  # pad the last chunk: one shape
        n = min(chunk, p - i)
        # Decisions <= length; a bound that is a multiple of 16 keeps the compiled shapes few.
        bound = max(16, -(-int(length[idx].max()) // 16) * 16)
        out = _decisions(
            jnp.asarray(obstacles[pair_map[idx]]),
            jnp.asarray(start[idx], jnp.int32),
            jnp.asarray(goal[idx], jnp.int32),
            bound,
            corner_cutting,
        )
        pos, act, opt, dist, dec, steps, d0 = (np.asarray(x)[:n] for x in out)
        bad = np.flatnonzero((d0 != length[i : i + n]) | (steps != length[i : i + n]))
        if len(bad):
            j = i + int(bad[0])
            raise ValueError(
                f"ds: pair {j} has length {int(length[j])} but its BFS distance is "
                f"{int(d0[bad[0]])} with corner_cutting={corner_cutting} (generated with "
                "another corner rule?)"
            )
        mask = np.arange(bound)[None, :] < dec[:, None]
        for k, v in zip(parts, (pos, act, opt, dist), strict=True):
            parts[k].append(v[mask])
        decisions[i : i + n] = dec
    cat = {k: np.concatenate(v) for k, v in parts.items()}
    return Dataset(
        obstacles=obstacles,
        pair_map=pair_map.astype(np.int32),
        start=start.astype(np.int32),
        goal=goal.astype(np.int32),
        length=length.astype(np.int32),
        sample_pair=np.repeat(np.arange(p, dtype=np.int32), decisions),
        position=cat["position"].astype(np.int32),
        label=cat["label"].astype(np.int32),
        optimal=cat["optimal"].astype(np.bool_),
        distance=cat["distance"].astype(np.int32),
    )


def option_summary(ds: Dataset) -> dict:
    """Plain-Python statistics of an option dataset.

    Args:
      ds: a :class:`vin_jax.data.datasets.Dataset` of :func:`option_dataset`.

    Returns:
      dict: ``pairs``, ``samples``, ``decisions_per_pair`` and ``decisions_per_step`` (samples
      per pair and per primitive step, so for ``states="path"`` they count every path state),
      ``option_label_fraction`` and ``optimal_set_size`` (mean optimal actions per sample).
    """
    label = np.asarray(ds.label)
    counts = np.bincount(np.asarray(ds.sample_pair), minlength=ds.num_pairs)
    length = np.asarray(ds.length)
    return {
        "pairs": ds.num_pairs,
        "samples": ds.num_samples,
        "decisions_per_pair": float(counts.mean()) if len(counts) else 0.0,
        "decisions_per_step": float(counts.sum() / max(length.sum(), 1)),
        "option_label_fraction": float((label >= options.NUM_PRIMITIVES).mean())
        if len(label)
        else 0.0,
        "optimal_set_size": float(np.asarray(ds.optimal).sum(-1).mean()) if len(label) else 0.0,
    }


__all__ = ["STATES", "option_dataset", "option_summary"]
