"""Matplotlib pictures of maps, learned reward and value images, plans, kernels and learning curves.

Every function draws on an ``ax`` (a new figure if None) and returns the figure; ``save`` writes PNG.
Images show real values with a colour bar (not only rescaled grey), obstacles hatched in black.
The backend is the user's choice (e.g. ``MPLBACKEND=Agg`` on a machine without a display); this
module does not set one.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from vin_jax.core.moves import MOVE_NAMES


def _ax(ax, size=(4.5, 4)):
    if ax is None:
        fig, ax = plt.subplots(figsize=size)
    return ax.figure, ax


def observation_rgb(obstacles, start, goal) -> np.ndarray:
    """The paper's colouring (Figure 3): agent red, goal blue, obstacles green, free cells white.

    Args:
      obstacles: bool[H, W] (or 0/1 numbers).
      start: int[2], (row, col) of the agent.
      goal: int[2], (row, col) of the goal.

    Returns:
      float64[H, W, 3], an RGB image in [0, 1].
    """
    obstacles = np.asarray(obstacles, bool)
    img = np.ones(obstacles.shape + (3,))
    img[obstacles] = (0.1, 0.6, 0.2)
    img[tuple(np.asarray(goal))] = (0.1, 0.2, 0.9)
    img[tuple(np.asarray(start))] = (0.9, 0.1, 0.1)
    return img


def plot_observation(obstacles, start, goal, ax=None, title: str = "observation"):
    """The state observation: agent (red), goal (blue), obstacles (green).

    Args:
      obstacles: bool[H, W].
      start: int[2], the agent's cell.
      goal: int[2], the goal's cell.
      ax: the matplotlib Axes to draw on; None: a new figure.
      title: the axes' title.

    Returns:
      The matplotlib Figure.
    """
    fig, ax = _ax(ax)
    ax.imshow(observation_rgb(obstacles, start, goal), interpolation="nearest")
    ax.set_title(title)
    ax.set_xticks([])
    ax.set_yticks([])
    return fig


def plot_image(image, obstacles=None, ax=None, title: str = "", cmap: str = "viridis", marks=None):
    """A real-valued image (reward, value) with a colour bar; obstacles drawn black on top.

    Args:
      image: float[H, W].
      obstacles: bool[H, W], drawn black over the image; None: none.
      ax: the matplotlib Axes to draw on; None: a new figure.
      title: the axes' title.
      cmap: a matplotlib colour map name.
      marks: {label: (row, col)} cells to mark (e.g. agent, goal; at most three colours); None:
        none.

    Returns:
      The matplotlib Figure.
    """
    fig, ax = _ax(ax)
    im = ax.imshow(np.asarray(image, float), cmap=cmap, interpolation="nearest")
    fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
    if obstacles is not None:
        over = np.zeros(np.asarray(obstacles).shape + (4,))
        over[np.asarray(obstacles, bool)] = (0, 0, 0, 1)
        ax.imshow(over, interpolation="nearest")
    for (label, cell), colour in zip(
        (marks or {}).items(), ("red", "blue", "orange"), strict=False
    ):
        ax.scatter([cell[1]], [cell[0]], c=colour, s=40, marker="o", label=label, edgecolors="w")
    if marks:
        ax.legend(loc="upper right", fontsize=7)
    ax.set_title(title)
    ax.set_xticks([])
    ax.set_yticks([])
    return fig


def plot_plan(obstacles, positions, start, goal, ax=None, title: str = "plan", boundaries=None):
    """A rolled-out plan over the map (Figure 8).

    Args:
      obstacles: bool[H, W].
      positions: int[T, 2], the path's cells in order.
      start: int[2], the agent's start cell.
      goal: int[2], the goal's cell.
      ax: the matplotlib Axes to draw on; None: a new figure.
      title: the axes' title.
      boundaries: int[K], indices into ``positions`` where a new option starts (Figure 1), marked
        with squares; None: none.

    Returns:
      The matplotlib Figure.
    """
    fig, ax = _ax(ax)
    ax.imshow(observation_rgb(obstacles, start, goal), interpolation="nearest")
    p = np.asarray(positions)
    ax.plot(p[:, 1], p[:, 0], "-o", color="orange", markersize=3, linewidth=1.5)
    if boundaries is not None:
        b = p[np.asarray(boundaries)]
        ax.scatter(b[:, 1], b[:, 0], marker="s", s=60, facecolors="none", edgecolors="purple")
    ax.set_title(title)
    ax.set_xticks([])
    ax.set_yticks([])
    return fig


def plot_clusters(obstacles, cluster_size: int, nodes, path, ax=None, title: str = "clusters"):
    """An HPA*-style decomposition over the map, with one rolled-out path.

    Args:
      obstacles: bool[H, W].
      cluster_size: int, the cluster grid's spacing in cells.
      nodes: int[M, 2], the entrance nodes (dots; cells off the map, e.g. padding, are left out).
      path: int[T, 2], one rolled-out path (its start and goal marked).
      ax: the matplotlib Axes to draw on; None: a new figure.
      title: the axes' title.

    Returns:
      The matplotlib Figure.
    """
    fig, ax = _ax(ax, size=(8, 8))
    obstacles = np.asarray(obstacles)
    h, w = obstacles.shape
    ax.imshow(np.where(obstacles, 0.15, 1.0), cmap="gray", vmin=0, vmax=1, interpolation="nearest")
    for k in range(cluster_size, max(h, w), cluster_size):
        if k < w:
            ax.axvline(k - 0.5, color="tab:blue", linewidth=0.6, alpha=0.7)
        if k < h:
            ax.axhline(k - 0.5, color="tab:blue", linewidth=0.6, alpha=0.7)
    n = np.asarray(nodes).reshape(-1, 2)
    n = n[(n[:, 0] < h) & (n[:, 1] < w)]
    ax.scatter(n[:, 1], n[:, 0], s=4, color="tab:green", label=f"{len(n)} entrances")
    pth = np.asarray(path)
    ax.plot(pth[:, 1], pth[:, 0], "-", color="tab:red", linewidth=1.2, label="plan")
    ax.scatter([pth[0, 1], pth[-1, 1]], [pth[0, 0], pth[-1, 0]], s=40, color="tab:red",
               marker="o", zorder=3)  # fmt: skip
    ax.legend(loc="upper right", fontsize=7)
    ax.set_title(title)
    ax.set_xticks([])
    ax.set_yticks([])
    return fig


def plot_kernels(kernel_r, kernel_v, names: Sequence[str] | None = None):
    """The learned transition kernels: one column per Q channel, rows W_r (on R) and W_v (on V).

    The sign of W_r tells whether the planner uses the reward or its negative (paper, section 3).

    Args:
      kernel_r: float[kh, kw, 1, L], the kernel applied to the reward image.
      kernel_v: float[kh, kw, 1, L], the kernel applied to the value image.
      names: the columns' titles; None: the move names for L = 8, else ``q0``, ``q1``, ...

    Returns:
      The matplotlib Figure (a new one).
    """
    kr = np.asarray(kernel_r)[:, :, 0, :]
    kv = np.asarray(kernel_v)[:, :, 0, :]
    n = kr.shape[-1]
    names = list(names or (MOVE_NAMES if n == 8 else [f"q{i}" for i in range(n)]))
    fig, axes = plt.subplots(2, n, figsize=(1.3 * n + 1, 3), squeeze=False)
    lim = max(np.abs(kr).max(), np.abs(kv).max(), 1e-9)
    for i in range(n):
        for row, (k, lab) in enumerate(((kr, "W_r"), (kv, "W_v"))):
            ax = axes[row, i]
            im = ax.imshow(k[:, :, i], cmap="RdBu_r", vmin=-lim, vmax=lim, interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            if row == 0:
                ax.set_title(names[i] if i < len(names) else f"q{i}", fontsize=8)
            if i == 0:
                ax.set_ylabel(lab)
    fig.colorbar(im, ax=axes, fraction=0.02)
    return fig


def plot_curves(
    curves: Mapping[str, Sequence[float]],
    ylabel: str,
    title: str = "",
    xlabel: str = "epoch",
    ax=None,
    expanding_mean: bool = True,
    x: Mapping[str, Sequence[float]] | None = None,
):
    """One line per run (e.g. test success per epoch), as the paper's expanding mean by default.

    Args:
      curves: {run name: values per epoch}.
      ylabel: the y axis' label (prefixed "expanding mean " with ``expanding_mean``).
      title: the axes' title.
      xlabel: the x axis' label.
      ax: the matplotlib Axes to draw on; None: a new figure.
      expanding_mean: plot the running mean of each run's values instead of the values.
      x: {run name: x values} (e.g. training passes when runs' epochs differ in size), one per
        value; None (default): 1, 2, ... (epochs).

    Returns:
      The matplotlib Figure.
    """
    fig, ax = _ax(ax, size=(6, 4))
    for name, values in curves.items():
        v = np.asarray(values, float)
        if expanding_mean and len(v):
            v = np.cumsum(v) / np.arange(1, len(v) + 1)
        xs = np.arange(1, len(v) + 1) if x is None else np.asarray(x[name], float)
        if xs.shape != v.shape:
            raise ValueError(f"x[{name!r}]: expected {v.shape[0]} values, got {xs.shape}")
        ax.plot(xs, v, marker=".", label=name)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(("expanding mean " if expanding_mean else "") + ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def save(fig, path: str | Path) -> Path:
    """Write ``fig`` as PNG (creating folders) and close it.

    Args:
      fig: a matplotlib Figure.
      path: the PNG's path.

    Returns:
      ``path`` as a :class:`~pathlib.Path`.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")  # long titles stay inside the PNG
    plt.close(fig)
    return path
