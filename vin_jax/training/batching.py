"""Host-side batching for training (NumPy): epochs, the stream of shuffled passes, the curriculum.

Deterministic in (seed, epoch, step): a resumed run draws the same batches as an uninterrupted one.
Curriculum (section 2.8): training starts on states at distance 1 from the goal; after each further
1/D of the training steps (D = the largest distance in the training set) the next distance is added.
"""

from __future__ import annotations

import numpy as np

from vin_jax.data.datasets import Dataset, pair_paths
from vin_jax.training.config import TrainConfig


class Batcher:
    """The batches of a run for sample or path mode, with the curriculum's max distance.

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
        self._orders: dict[int, np.ndarray] = {}
        self.max_distance = int(np.asarray(ds.distance).max())
        min_dist = self.arrays["distance"]
        if path_mode:
            min_dist = np.where(self.arrays["mask"], min_dist, np.iinfo(np.int32).max).min(1)
        self.by_distance = np.argsort(min_dist, kind="stable")
        self.count_upto = np.searchsorted(
            min_dist[self.by_distance], np.arange(1, self.max_distance + 2), "right"
        )

    def steps_per_epoch(self) -> int:
        per_epoch = self.config.epoch_samples or self.n
        return max(per_epoch // self.config.batch_size, 1)

    def _pass_order(self, p: int) -> np.ndarray:
        """The shuffled order of pass ``p`` over the training set (cached: one per pass)."""
        if p not in self._orders:
            if len(self._orders) >= 2:
                self._orders.pop(min(self._orders))
            self._orders[p] = np.random.default_rng([self.config.seed, 0, p]).permutation(self.n)
        return self._orders[p]

    def stage(self, step: int, total_steps: int) -> int:
        """The curriculum's largest allowed distance at ``step``."""
        if not self.config.curriculum:
            return self.max_distance
        per_stage = total_steps / self.max_distance
        return min(self.max_distance, 1 + int(step // per_stage))

    def batch(self, epoch: int, i: int, step: int, total_steps: int) -> tuple[dict, int]:
        bs = self.config.batch_size
        stage = self.stage(step, total_steps)
        if self.config.curriculum:
            rng = np.random.default_rng([self.config.seed, 1, step])
            allowed = max(int(self.count_upto[stage - 1]), 1)
            idx = self.by_distance[rng.integers(0, allowed, bs)]
        elif self.config.epoch_samples is None:
            perm = self._pass_order(epoch)
            if self.n < bs:
                perm = np.resize(perm, bs)
            idx = perm[i * bs : (i + 1) * bs]
        else:
            # Position in the stream of passes: pass g // n, entry g % n of its order.
            g = epoch * self.steps_per_epoch() * bs + i * bs + np.arange(bs)
            idx = np.empty(bs, np.int64)
            for p in np.unique(g // self.n):
                sel = g // self.n == p
                idx[sel] = self._pass_order(int(p))[g[sel] % self.n]
        return {k: v[idx] for k, v in self.arrays.items()}, stage


def path_distances(ds: Dataset, max_len: int) -> np.ndarray:
    """int32[P, L]: the BFS distance of each state on each pair's path (padded with 0)."""
    pair = np.asarray(ds.sample_pair)
    first = np.searchsorted(pair, np.arange(ds.num_pairs))
    offset = np.arange(len(pair)) - first[pair]
    out = np.zeros((ds.num_pairs, max_len), np.int32)
    out[pair, offset] = np.asarray(ds.distance)
    return out


__all__ = ["Batcher", "path_distances"]
