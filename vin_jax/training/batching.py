"""Host-side batching for training (NumPy): epochs, the stream of shuffled passes, the curriculum.

Deterministic in (seed, epoch, step): a resumed run draws the same batches as an uninterrupted one.
Curriculum (section 2.8): training starts on states at distance 1 from the goal; after each further
1/D of the training steps (D = the largest distance in the training set) the next distance is added.
"""

from __future__ import annotations

import numpy as np

from vin_jax.data.datasets import Dataset
from vin_jax.data.views import pair_paths
from vin_jax.training.config import TrainConfig


class IndexSampler:
    """The one sampler of every training: which of ``n`` rows each step reads.

    ``indices(epoch, i, step, total_steps) -> int[B]`` (B = ``config.batch_size``), by
    ``config``: shuffled passes over the rows, one an epoch (the default); a stream of shuffled
    passes cut into epochs of ``epoch_samples`` rows; or the curriculum (rows ordered by
    ``distance`` int[n], drawn among those within the stage's distance). Deterministic in
    (seed, ``stream``, epoch, step): a resumed run draws the same batches. ``stream``: a tuple of
    ints naming this sampler among several of one run (the nine sub-controllers' options).
    ``epoch_rows``: rows an epoch covers in the default mode (default ``n``; more wraps the pass).
    ``max_distance``: the curriculum's last stage (default the largest ``distance``).

    A setting it cannot honour is refused: ``curriculum`` without distances.
    """

    def __init__(
        self,
        n: int,
        config: TrainConfig,
        *,
        distance: np.ndarray | None = None,
        stream: tuple[int, ...] = (),
        epoch_rows: int | None = None,
        max_distance: int | None = None,
    ):
        if n < 1:
            raise ValueError(f"n: expected at least one training row, got {n}")
        if config.curriculum and distance is None:
            raise ValueError(
                "curriculum: this training has no distances to order its rows by; "
                "expected curriculum=False"
            )
        self.n, self.config, self.stream = n, config, tuple(stream)
        self.epoch_rows = n if epoch_rows is None else epoch_rows
        self._orders: dict[int, np.ndarray] = {}
        if distance is not None:
            distance = np.asarray(distance)
            self.max_distance = int(
                max(distance.max(), 1) if max_distance is None else max_distance
            )
            self.by_distance = np.argsort(distance, kind="stable")
            self.count_upto = np.searchsorted(
                distance[self.by_distance], np.arange(1, self.max_distance + 2), "right"
            )

    def steps_per_epoch(self) -> int:
        """The steps of one epoch: its rows (``epoch_samples``, else ``epoch_rows``) per batch.

        Returns:
          int >= 1.
        """
        per_epoch = self.config.epoch_samples or self.epoch_rows
        return max(per_epoch // self.config.batch_size, 1)

    def _pass_order(self, p: int) -> np.ndarray:
        """The shuffled order of pass ``p`` over the rows (cached: one per pass)."""
        if p not in self._orders:
            if len(self._orders) >= 2:
                self._orders.pop(min(self._orders))
            rng = np.random.default_rng([self.config.seed, *self.stream, 0, p])
            self._orders[p] = rng.permutation(self.n)
        return self._orders[p]

    def stage(self, step: int, total_steps: int) -> int:
        """The curriculum's largest allowed distance at ``step`` (without it: the largest).

        Args:
          step: the global step (0-based).
          total_steps: the run's number of steps; the curriculum adds a distance every
            ``total_steps / max_distance`` steps.

        Returns:
          int in [1, max_distance] under the curriculum; else ``max_distance`` (0 without
          distances).
        """
        if not self.config.curriculum:
            return getattr(self, "max_distance", 0)
        per_stage = total_steps / self.max_distance
        return min(self.max_distance, 1 + int(step // per_stage))

    def indices(self, epoch: int, i: int, step: int = 0, total_steps: int = 1) -> np.ndarray:
        """Which rows step ``i`` of ``epoch`` reads.

        Args:
          epoch: the epoch (0-based).
          i: the step within the epoch (0-based, < :meth:`steps_per_epoch`).
          step: the global step (the curriculum's only input, with ``total_steps``).
          total_steps: the run's number of steps (for the curriculum's stage).

        Returns:
          int64[B] (NumPy), B = ``config.batch_size``, indices into the ``n`` rows.
        """
        bs = self.config.batch_size
        if self.config.curriculum:
            rng = np.random.default_rng([self.config.seed, *self.stream, 1, step])
            allowed = max(int(self.count_upto[self.stage(step, total_steps) - 1]), 1)
            return self.by_distance[rng.integers(0, allowed, bs)]
        if self.config.epoch_samples is None:
            perm = self._pass_order(epoch)
            perm = np.resize(perm, max(self.n, self.steps_per_epoch() * bs))
            return perm[i * bs : (i + 1) * bs]
        # Position in the stream of passes: pass g // n, entry g % n of its order.
        g = epoch * self.steps_per_epoch() * bs + i * bs + np.arange(bs)
        idx = np.empty(bs, np.int64)
        for p in np.unique(g // self.n):
            sel = g // self.n == p
            idx[sel] = self._pass_order(int(p))[g[sel] % self.n]
        return idx


class Batcher:
    """The batches of a flat planner's run for sample or path mode, drawn by an
    :class:`IndexSampler` (with the curriculum's max distance).

    ``batch(epoch, i, step, total_steps) -> (batch, max_distance)``: ``batch`` is a dict of NumPy
    arrays for B = ``config.batch_size`` rows. Sample mode: ``map`` int[B] (index into the
    dataset's obstacle maps), ``goal``, ``position`` int[B, 2], ``label`` int[B], ``optimal``
    bool[B, A], ``distance`` int[B]. Path mode (one row a pair, L its longest path): ``map`` int[B],
    ``goal`` int[B, 2], ``position`` int[B, L, 2], ``label`` int[B, L], ``optimal`` bool[B, L, A],
    ``mask`` bool[B, L] (the real states), ``distance`` int[B, L].
    """

    def __init__(self, ds: Dataset, path_mode: bool, config: TrainConfig):
        self.path_mode = path_mode
        self.config = config
        if path_mode:
            # A pair's sample count, not its length: option data has one sample per decision.
            counts = np.bincount(np.asarray(ds.sample_pair), minlength=ds.num_pairs)
            pos, lab, opt, mask = pair_paths(ds.replace(length=counts.astype(np.int32)))
            dist = np.where(mask, path_distances(ds, mask.shape[1]), np.iinfo(np.int32).max)
            self.arrays = {
                "map": np.asarray(ds.pair_map),
                "goal": np.asarray(ds.goal),
                "position": pos,
                "label": lab,
                "optimal": opt,
                "mask": mask,
                "distance": dist.astype(np.int32),
            }
        else:
            pair = np.asarray(ds.sample_pair)
            self.arrays = {
                "map": np.asarray(ds.pair_map)[pair],
                "goal": np.asarray(ds.goal)[pair],
                "position": np.asarray(ds.position),
                "label": np.asarray(ds.label),
                "optimal": np.asarray(ds.optimal),
                "distance": np.asarray(ds.distance),
            }
        self.n = len(self.arrays["map"])
        self.max_distance = int(np.asarray(ds.distance).max())
        min_dist = self.arrays["distance"]
        if path_mode:
            min_dist = np.where(self.arrays["mask"], min_dist, np.iinfo(np.int32).max).min(1)
        # The curriculum's stages: one per distance of the dataset.
        self.sampler = IndexSampler(
            self.n, config, distance=min_dist, max_distance=self.max_distance
        )

    def steps_per_epoch(self) -> int:
        """The steps of one epoch (:meth:`IndexSampler.steps_per_epoch`).

        Returns:
          int >= 1.
        """
        return self.sampler.steps_per_epoch()

    def stage(self, step: int, total_steps: int) -> int:
        """The curriculum's largest allowed distance at ``step``.

        Args:
          step: the global step (0-based).
          total_steps: the run's number of steps.

        Returns:
          int, as :meth:`IndexSampler.stage`.
        """
        return self.sampler.stage(step, total_steps)

    def batch(self, epoch: int, i: int, step: int, total_steps: int) -> tuple[dict, int]:
        """The batch of step ``i`` of ``epoch``.

        Args:
          epoch: the epoch (0-based).
          i: the step within the epoch (0-based).
          step: the global step (for the curriculum).
          total_steps: the run's number of steps (for the curriculum).

        Returns:
          ``(batch, max_distance)``: ``batch`` a dict of NumPy arrays of B rows (see the class
          docstring for its keys and shapes) and ``max_distance`` the curriculum's stage (an int).
        """
        idx = self.sampler.indices(epoch, i, step, total_steps)
        return {k: v[idx] for k, v in self.arrays.items()}, self.stage(step, total_steps)


def path_distances(ds: Dataset, max_len: int) -> np.ndarray:
    """The BFS distance of each state on each pair's path (padded with 0).

    Args:
      ds: the :class:`vin_jax.data.datasets.Dataset`, its samples grouped by pair in path order.
      max_len: L, the padded path length (at least the most samples of any pair).

    Returns:
      int32[P, L] (NumPy), P = ``ds.num_pairs``.
    """
    pair = np.asarray(ds.sample_pair)
    first = np.searchsorted(pair, np.arange(ds.num_pairs))
    offset = np.arange(len(pair)) - first[pair]
    out = np.zeros((ds.num_pairs, max_len), np.int32)
    out[pair, offset] = np.asarray(ds.distance)
    return out


__all__ = ["Batcher", "IndexSampler", "path_distances"]
