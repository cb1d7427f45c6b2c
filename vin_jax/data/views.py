"""Views of a :class:`~vin_jax.data.datasets.Dataset`: per-pair padded paths, pair subsets,
concatenation, device arrays and a summary."""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.data.datasets import Dataset

# ---------------------------------------------------------------------------------------------
# Views.


def pair_paths(ds: Dataset) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per-pair padded paths, to score a whole path in one forward pass.

    Args:
      ds: the :class:`~vin_jax.data.datasets.Dataset` (P pairs).

    Returns:
      ``(positions int32[P, L, 2], labels int32[P, L], optimal bool[P, L, 8], mask bool[P, L])``
      with ``L`` the longest path; padding repeats the pair's goal, with label -1, no optimal move
      and mask False.
    """
    length = np.asarray(ds.length)
    p = len(length)
    max_len = int(length.max()) if p else 0
    offsets = np.concatenate([[0], np.cumsum(length)[:-1]]).astype(np.int64)
    mask = np.arange(max_len)[None, :] < length[:, None]
    idx = np.where(mask, offsets[:, None] + np.arange(max_len)[None, :], 0)
    positions = np.where(
        mask[..., None], np.asarray(ds.position)[idx], np.asarray(ds.goal)[:, None]
    )
    labels = np.where(mask, np.asarray(ds.label)[idx], -1)
    optimal = np.asarray(ds.optimal)[idx] & mask[..., None]
    return positions.astype(np.int32), labels.astype(np.int32), optimal, mask


def select_pairs(ds: Dataset, pairs: np.ndarray) -> Dataset:
    """The sub-dataset of the given pair indices (sorted), with all their samples.

    The maps are kept (``pair_map`` still indexes ``obstacles``).

    Args:
      ds: the :class:`~vin_jax.data.datasets.Dataset`.
      pairs: int[K], distinct pair indices (in any order; they are sorted).

    Returns:
      A :class:`~vin_jax.data.datasets.Dataset` of NumPy arrays with the K pairs.
    """
    pairs = np.sort(np.asarray(pairs))
    sel = np.flatnonzero(np.isin(np.asarray(ds.sample_pair), pairs))
    remap = np.full(ds.num_pairs, -1, np.int32)
    remap[pairs] = np.arange(len(pairs), dtype=np.int32)
    take = lambda x, i: np.asarray(x)[i]  # noqa: E731
    return Dataset(
        obstacles=np.asarray(ds.obstacles),
        pair_map=take(ds.pair_map, pairs),
        start=take(ds.start, pairs),
        goal=take(ds.goal, pairs),
        length=take(ds.length, pairs),
        sample_pair=remap[take(ds.sample_pair, sel)],
        position=take(ds.position, sel),
        label=take(ds.label, sel),
        optimal=take(ds.optimal, sel),
        distance=take(ds.distance, sel),
    )


def subsample_pairs(ds: Dataset, n: int | None, seed: int) -> Dataset:
    """Whole pairs drawn at random (fixed by ``seed``) up to at most ``n`` samples, for the CNN.

    Args:
      ds: the :class:`~vin_jax.data.datasets.Dataset`.
      n: int, the most samples to keep (at least one pair is kept); None: all.
      seed: int, the draw's seed.

    Returns:
      A :class:`~vin_jax.data.datasets.Dataset` of the drawn pairs in index order (``ds`` itself
      when it has at most ``n`` samples).
    """
    if n is None or ds.num_samples <= n:
        return ds
    rng = np.random.default_rng([seed, 3])
    order = rng.permutation(ds.num_pairs)
    lengths = np.bincount(np.asarray(ds.sample_pair), minlength=ds.num_pairs)[order]
    keep = np.sort(order[: max(int(np.searchsorted(np.cumsum(lengths), n)), 1)])
    return select_pairs(ds, keep)


def concatenate(parts: Sequence[Dataset]) -> Dataset:
    """One dataset of the maps and pairs of ``parts`` in order (same grid size; NumPy arrays).

    Args:
      parts: one or more :class:`~vin_jax.data.datasets.Dataset` s with maps of one [H, W].

    Returns:
      A :class:`~vin_jax.data.datasets.Dataset` of NumPy arrays, its ``pair_map`` and
      ``sample_pair`` offset to the joined maps and pairs.
    """
    parts = list(parts)
    if not parts or not all(isinstance(p, Dataset) for p in parts):
        raise ValueError("parts: expected one or more vin_jax.data.datasets.Dataset")
    shapes = {tuple(np.asarray(p.obstacles).shape[1:]) for p in parts}
    if len(shapes) != 1:
        raise ValueError(f"parts: expected maps of one size, got {sorted(shapes)}")
    map_offset = np.cumsum([0] + [p.num_maps for p in parts[:-1]])
    pair_offset = np.cumsum([0] + [p.num_pairs for p in parts[:-1]])
    cat = lambda name: np.concatenate([np.asarray(getattr(p, name)) for p in parts])  # noqa: E731
    return Dataset(
        obstacles=cat("obstacles"),
        pair_map=np.concatenate(
            [np.asarray(p.pair_map) + o for p, o in zip(parts, map_offset, strict=True)]
        ).astype(np.int32),
        start=cat("start"),
        goal=cat("goal"),
        length=cat("length"),
        sample_pair=np.concatenate(
            [np.asarray(p.sample_pair) + o for p, o in zip(parts, pair_offset, strict=True)]
        ).astype(np.int32),
        position=cat("position"),
        label=cat("label"),
        optimal=cat("optimal"),
        distance=cat("distance"),
    )


def to_jax(ds: Dataset) -> Dataset:
    """The same dataset with every field a jax.Array (on the default device).

    Args:
      ds: the :class:`~vin_jax.data.datasets.Dataset`.

    Returns:
      A :class:`~vin_jax.data.datasets.Dataset` of JAX arrays.
    """
    return jax.tree.map(jnp.asarray, ds)


def summary(ds: Dataset) -> dict:
    """Plain-Python statistics (JSON-serialisable).

    Args:
      ds: the :class:`~vin_jax.data.datasets.Dataset`.

    Returns:
      dict with keys maps, pairs, samples, height, width, mean_length, max_length, obstacles
      (min, mean, max count per map), length_histogram (list: number of pairs whose shortest path
      has each length).
    """
    length = np.asarray(ds.length)
    counts = np.asarray(ds.obstacles).reshape(ds.num_maps, -1).sum(-1)
    return {
        "maps": ds.num_maps,
        "pairs": ds.num_pairs,
        "samples": ds.num_samples,
        "height": int(ds.obstacles.shape[1]),
        "width": int(ds.obstacles.shape[2]),
        "mean_length": float(length.mean()) if len(length) else 0.0,
        "max_length": int(length.max()) if len(length) else 0,
        "obstacles": {
            "min": int(counts.min()) if len(counts) else 0,
            "mean": float(counts.mean()) if len(counts) else 0.0,
            "max": int(counts.max()) if len(counts) else 0,
        },
        "length_histogram": np.bincount(length).tolist(),
    }


__all__ = [
    "concatenate",
    "pair_paths",
    "select_pairs",
    "subsample_pairs",
    "summary",
    "to_jax",
]
