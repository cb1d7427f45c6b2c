"""Fixed-size block clusters and their entrances on any grid map (HPA*, Botea et al. 2004).

A map bool[H, W] is padded with obstacles to a multiple of the cluster size ``C`` and cut into
``R x K`` blocks of ``C x C`` cells. Two clusters that share a border are joined by *transitions*:
a pair of free cells ``(a, b)``, ``a`` on one side of the border, ``b`` on the other, one legal move
apart (8 moves, corner cutting allowed: any two free cells one king move apart). On each border
segment the free cells of the two border rows form runs (maximal stretches of consecutive free
cells, each connected inside its cluster); every pair of an ``a``-run and a ``b``-run joined by some
move gets one transition per ``piece`` columns (HPA*'s "one entrance per run", split on long runs so
crossings stay close to a shortest path's), up to ``slots`` per border (the rest are counted as
``dropped``). Four diagonal transitions per cluster corner join diagonally adjacent clusters
(corner cutting: a diagonal move between two blocked cardinal cells).

Each cluster has ``P = 4 * slots + 4`` node slots (N, S, W, E borders, then the NW, NE, SW, SE
corners); node ``p`` of cluster ``c`` is paired with one node of a neighbouring cluster
(:func:`partner_index`, static).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

SIDES = ("N", "S", "W", "E")
CORNERS = ("NW", "NE", "SW", "SE")


@dataclasses.dataclass(frozen=True)
class ClusterConfig:
    """Static configuration of the decomposition.

    Attributes:
      size: the cluster side C (cells).
      slots: the most transitions a border segment keeps (node slots per cluster side).
      piece: one transition per this many columns of a pair of runs (<= size).
      margin: the goal's window is its cluster grown by this many cells on every side (a
        query's own sub-controller run; 0: the cluster itself).
    """

    size: int = 32
    slots: int = 16
    piece: int = 16
    margin: int = 16

    def __post_init__(self):
        for name in ("size", "slots", "piece"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name}: expected an int >= 1, got {v!r}")
        if isinstance(self.margin, bool) or not isinstance(self.margin, int) or self.margin < 0:
            raise ValueError(f"margin: expected an int >= 0, got {self.margin!r}")
        if self.size < 2:
            raise ValueError(f"size: expected an int >= 2, got {self.size}")

    @property
    def nodes(self) -> int:
        """P: node slots per cluster."""
        return 4 * self.slots + 4


@dataclasses.dataclass(frozen=True)
class Layout:
    """The static geometry of one map shape: ``rows x cols`` clusters on the padded map."""

    height: int
    width: int
    config: ClusterConfig

    @property
    def rows(self) -> int:
        return -(-self.height // self.config.size)

    @property
    def cols(self) -> int:
        return -(-self.width // self.config.size)

    @property
    def clusters(self) -> int:
        return self.rows * self.cols

    @property
    def padded(self) -> tuple[int, int]:
        c = self.config.size
        return self.rows * c, self.cols * c


def pad_map(obstacles: jax.Array, layout: Layout) -> jax.Array:
    """``obstacles`` padded with obstacles to whole clusters (at the bottom and the right).

    Args:
      obstacles: bool[H, W], the map (H, W those of ``layout``).
      layout: the :class:`Layout` of the map's shape.

    Returns:
      bool[Hp, Wp], ``layout.padded``.
    """
    hp, wp = layout.padded
    return jnp.pad(
        obstacles, ((0, hp - layout.height), (0, wp - layout.width)), constant_values=True
    )


def windows(image: jax.Array, layout: Layout) -> jax.Array:
    """The cluster windows of a padded image (row-major clusters).

    Args:
      image: [Hp, Wp], any dtype, on the padded map (``layout.padded``).
      layout: the :class:`Layout` of the map's shape.

    Returns:
      [R * K, C, C] of ``image``'s dtype: cluster ``i * K + j`` is block (i, j).
    """
    c = layout.config.size
    x = image.reshape(layout.rows, c, layout.cols, c).transpose(0, 2, 1, 3)
    return x.reshape(layout.clusters, c, c)


def _runs(free: jax.Array) -> jax.Array:
    """int32[..., C]: the run index (1-based) of each free cell of a row, 0 on blocked ones."""
    prev = jnp.pad(free[..., :-1], [(0, 0)] * (free.ndim - 1) + [(1, 0)])
    starts = free & ~prev
    return jnp.where(free, jnp.cumsum(starts, axis=-1), 0)


def border_transitions(
    a_free: jax.Array, b_free: jax.Array, config: ClusterConfig
) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """The transitions of border segments between two rows of C cells (``a`` above ``b``).

    Args:
      a_free: bool[N, C], the free cells of the last row of the upper (left) clusters.
      b_free: bool[N, C], the free cells of the first row of the lower (right) clusters.
      config: the decomposition.

    Returns:
      ``(a_col, b_col, valid, dropped)``: int32[N, S] columns of each transition's two cells,
      bool[N, S] which of the S = ``config.slots`` slots hold one, int32[N] groups beyond S.
    """
    n, c = a_free.shape
    assert b_free.shape == (n, c), (a_free.shape, b_free.shape)
    s = config.slots
    ra, rb = _runs(a_free), _runs(b_free)
    j = np.repeat(np.arange(c), 3)  # candidates ordered by (a column, offset -1, 0, +1)
    o = np.tile(np.array([-1, 0, 1]), c)
    jb = j + o
    inside = (jb >= 0) & (jb < c)  # crossings into a diagonal neighbour are corner transitions
    jb_c = np.clip(jb, 0, c - 1)
    valid = a_free[:, j] & b_free[:, jb_c] & inside
    key = ra[:, j] * (4 * c * c) + rb[:, jb_c] * (2 * c) + jnp.asarray(j // config.piece)
    k = 3 * c
    order = jnp.argsort(~valid, axis=-1, stable=True)  # valid candidates first, in order
    nvalid = valid.sum(-1)
    ckey = jnp.take_along_axis(key, order, axis=-1)
    pos = jnp.arange(k)
    live = pos[None] < nvalid[:, None]
    new = live & jnp.concatenate([jnp.ones((n, 1), bool), ckey[:, 1:] != ckey[:, :-1]], axis=-1)
    gid = jnp.cumsum(new, axis=-1) - 1  # group of each live compacted candidate
    ngroups = new.sum(-1)
    slot = jnp.arange(s)
    member = live[:, None, :] & (gid[:, None, :] == slot[None, :, None])  # [N, S, K]
    first = jnp.min(jnp.where(member, pos, k), axis=-1)
    last = jnp.max(jnp.where(member, pos, -1), axis=-1)
    ok = slot[None] < ngroups[:, None]
    mid = jnp.where(ok, (first + last) // 2, 0)
    cand = jnp.take_along_axis(order, mid, axis=-1)
    a_col = jnp.asarray(j, jnp.int32)[cand]
    b_col = jnp.asarray(jb_c, jnp.int32)[cand]
    dropped = jnp.maximum(ngroups - s, 0).astype(jnp.int32)
    return a_col, b_col, ok, dropped


class ClusterNodes(NamedTuple):
    """The entrance nodes of every cluster of one map (leading axes: clusters R * K, slots P).

    Attributes:
      cell: int32[R * K, P, 2], each node's (row, col) on the padded map.
      valid: bool[R * K, P], the slot holds a node.
      dropped: int32[], transitions dropped because a border had more groups than slots.
    """

    cell: jax.Array
    valid: jax.Array
    dropped: jax.Array


def partner_index(layout: Layout) -> np.ndarray:
    """The flat index (cluster * P + slot) of each node slot's partner across its border (static:
    depends on the shape only).

    Args:
      layout: the :class:`Layout` of the map's shape.

    Returns:
      int32[R * K, P] (NumPy), -1 where the slot has no neighbour cluster.
    """
    r, k, s = layout.rows, layout.cols, layout.config.slots
    p = layout.config.nodes
    out = -np.ones((r, k, p), np.int64)

    def flat(i, j, slot):
        return (i * k + j) * p + slot

    sl = np.arange(s)
    for i in range(r):
        for j in range(k):
            if i > 0:  # N side <-> the S side of the cluster above
                out[i, j, 0 * s + sl] = flat(i - 1, j, 1 * s + sl)
            if i < r - 1:
                out[i, j, 1 * s + sl] = flat(i + 1, j, 0 * s + sl)
            if j > 0:  # W side <-> the E side of the cluster to the left
                out[i, j, 2 * s + sl] = flat(i, j - 1, 3 * s + sl)
            if j < k - 1:
                out[i, j, 3 * s + sl] = flat(i, j + 1, 2 * s + sl)
            c0 = 4 * s
            if i > 0 and j > 0:  # NW <-> SE of the up-left cluster
                out[i, j, c0 + 0] = flat(i - 1, j - 1, c0 + 3)
            if i > 0 and j < k - 1:  # NE <-> SW of the up-right cluster
                out[i, j, c0 + 1] = flat(i - 1, j + 1, c0 + 2)
            if i < r - 1 and j > 0:  # SW <-> NE of the down-left cluster
                out[i, j, c0 + 2] = flat(i + 1, j - 1, c0 + 1)
            if i < r - 1 and j < k - 1:  # SE <-> NW of the down-right cluster
                out[i, j, c0 + 3] = flat(i + 1, j + 1, c0 + 0)
    return out.reshape(r * k, p).astype(np.int32)


def cluster_nodes(free: jax.Array, layout: Layout) -> ClusterNodes:
    """The entrance nodes of a padded map.

    Args:
      free: bool[Hp, Wp], the free cells of the padded map.
      layout: its static geometry.

    Returns:
      A :class:`ClusterNodes`; a node's partner (:func:`partner_index`) is valid exactly when the
      node is.
    """
    cfg = layout.config
    c, s, r, k = cfg.size, cfg.slots, layout.rows, layout.cols
    hp, wp = layout.padded
    assert free.shape == (hp, wp), (free.shape, layout.padded)
    base_r = (jnp.arange(r) * c)[:, None, None]
    base_c = (jnp.arange(k) * c)[None, :, None]
    rows = jnp.zeros((r, k, cfg.nodes), jnp.int32)
    cols = jnp.zeros((r, k, cfg.nodes), jnp.int32)
    valid = jnp.zeros((r, k, cfg.nodes), bool)
    dropped = jnp.int32(0)
    if r > 1:  # horizontal borders: below cluster row i (i < r - 1)
        a = free[c - 1 : hp - 1 : c][: r - 1].reshape(r - 1, k, c)
        b = free[c::c][: r - 1].reshape(r - 1, k, c)
        ac, bc, ok, dr = border_transitions(a.reshape(-1, c), b.reshape(-1, c), cfg)
        ac, bc, ok = (x.reshape(r - 1, k, s) for x in (ac, bc, ok))
        dropped = dropped + dr.sum()
        # S side of clusters 0..r-2, N side of clusters 1..r-1
        rows = rows.at[:-1, :, s : 2 * s].set(jnp.broadcast_to(base_r[1:] - 1, (r - 1, k, s)))
        cols = cols.at[:-1, :, s : 2 * s].set(base_c + ac)
        valid = valid.at[:-1, :, s : 2 * s].set(ok)
        rows = rows.at[1:, :, 0:s].set(jnp.broadcast_to(base_r[1:], (r - 1, k, s)))
        cols = cols.at[1:, :, 0:s].set(base_c + bc)
        valid = valid.at[1:, :, 0:s].set(ok)
    if k > 1:  # vertical borders: right of cluster column j (j < k - 1), on the transpose
        ft = free.T
        a = ft[c - 1 : wp - 1 : c][: k - 1].reshape(k - 1, r, c)
        b = ft[c::c][: k - 1].reshape(k - 1, r, c)
        ac, bc, ok, dr = border_transitions(a.reshape(-1, c), b.reshape(-1, c), cfg)
        ac, bc, ok = (x.reshape(k - 1, r, s).transpose(1, 0, 2) for x in (ac, bc, ok))
        dropped = dropped + dr.sum()
        brc = (jnp.arange(r) * c)[:, None, None]
        bcc = (jnp.arange(1, k) * c)[None, :, None]
        rows = rows.at[:, :-1, 3 * s : 4 * s].set(brc + ac)
        cols = cols.at[:, :-1, 3 * s : 4 * s].set(jnp.broadcast_to(bcc - 1, (r, k - 1, s)))
        valid = valid.at[:, :-1, 3 * s : 4 * s].set(ok)
        rows = rows.at[:, 1:, 2 * s : 3 * s].set(brc + bc)
        cols = cols.at[:, 1:, 2 * s : 3 * s].set(jnp.broadcast_to(bcc, (r, k - 1, s)))
        valid = valid.at[:, 1:, 2 * s : 3 * s].set(ok)
    if r > 1 and k > 1:  # corners: junction below-right of cluster (i, j)
        jr = (jnp.arange(1, r) * c)[:, None]  # first row of the lower clusters
        jc = (jnp.arange(1, k) * c)[None, :]
        c0 = 4 * s
        full = lambda x: jnp.broadcast_to(x, (r - 1, k - 1))  # noqa: E731
        # "\": (jr - 1, jc - 1) SE of (i, j) <-> (jr, jc) NW of (i + 1, j + 1)
        d1 = free[jr - 1, jc - 1] & free[jr, jc]
        # "/": (jr - 1, jc) SW of (i, j + 1) <-> (jr, jc - 1) NE of (i + 1, j)
        d2 = free[jr - 1, jc] & free[jr, jc - 1]
        rows = rows.at[:-1, :-1, c0 + 3].set(full(jr - 1)).at[1:, 1:, c0 + 0].set(full(jr))
        cols = cols.at[:-1, :-1, c0 + 3].set(full(jc - 1)).at[1:, 1:, c0 + 0].set(full(jc))
        valid = valid.at[:-1, :-1, c0 + 3].set(d1).at[1:, 1:, c0 + 0].set(d1)
        rows = rows.at[:-1, 1:, c0 + 2].set(full(jr - 1)).at[1:, :-1, c0 + 1].set(full(jr))
        cols = cols.at[:-1, 1:, c0 + 2].set(full(jc)).at[1:, :-1, c0 + 1].set(full(jc - 1))
        valid = valid.at[:-1, 1:, c0 + 2].set(d2).at[1:, :-1, c0 + 1].set(d2)
    n = layout.clusters
    cell = jnp.stack([rows, cols], -1).reshape(n, cfg.nodes, 2)
    return ClusterNodes(cell, valid.reshape(n, cfg.nodes), dropped)


__all__ = [
    "CORNERS",
    "SIDES",
    "ClusterConfig",
    "ClusterNodes",
    "Layout",
    "border_transitions",
    "cluster_nodes",
    "pad_map",
    "partner_index",
    "windows",
]
