"""Tests of vin_jax.domains.block_maps (rectangle and disc obstacles in a wall ring) and of the
``--source-28 blocks`` training data of experiments.vin_table1."""

from __future__ import annotations

import dataclasses
import functools

import chex
import jax
import numpy as np
import pytest
import scipy.ndimage

from experiments import vin_table1 as t1
from vin_jax.core.moves import MOVES
from vin_jax.data import original as od
from vin_jax.data import table1 as lib
from vin_jax.domains import bfs
from vin_jax.domains import block_maps as bm
from vin_jax.pipelines import table1

CFG = bm.BlockMapConfig()
PLUS = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], bool)
DISC2 = np.ones((5, 5), bool)
DISC2[[0, 0, -1, -1], [0, -1, 0, -1]] = False


@functools.partial(jax.jit, static_argnames="config")
def _batch_jit(keys, config):
    blocks = jax.vmap(lambda k: bm.sample_blocks(k, config))(keys)
    return blocks, jax.vmap(lambda k: bm.generate_block_obstacles(k, config))(keys)


def _batch(keys, config):
    """The drawn blocks and the maps of ``keys``, as NumPy."""
    return jax.device_get(_batch_jit(keys, config))


def _keys(n: int, seed: int = 0):
    return jax.random.split(jax.random.key(seed), n)


def _numpy_render(blocks, i: int, height: int, width: int, active=None) -> np.ndarray:
    """Reference: the ring and the active blocks of map ``i``, cell by cell."""
    out = np.zeros((height, width), bool)
    out[[0, -1]] = out[:, [0, -1]] = True
    active = blocks.active[i] if active is None else active
    for j in np.flatnonzero(active):
        r, c = int(blocks.row[i, j]), int(blocks.col[i, j])
        if blocks.disc[i, j]:
            rad = int(blocks.radius[i, j])
            for y in range(height):
                for x in range(width):
                    out[y, x] |= (y - r) ** 2 + (x - c) ** 2 < rad * (rad + 1)
        else:
            out[r : r + blocks.height[i, j], c : c + blocks.width[i, j]] = True
    return out


def test_maps_are_the_ring_and_the_drawn_blocks():
    cfg = bm.BlockMapConfig(14, 12, min_blocks=3, max_blocks=9, rect_max_size=3)
    blocks, maps = _batch(_keys(48), cfg)
    assert maps.shape == (48, 14, 12) and maps.dtype == bool
    assert maps[:, [0, -1]].all() and maps[:, :, [0, -1]].all()
    count = blocks.active.sum(1)
    assert count.min() >= 3 and count.max() <= 9 and len(set(count)) > 3
    np.testing.assert_array_equal(blocks.active, np.arange(9)[None] < count[:, None])  # a prefix
    d, rect = blocks.disc, ~blocks.disc
    assert (blocks.row >= 0).all() and (blocks.row < 14).all() and (blocks.col < 12).all()
    assert set(blocks.height[rect]) == set(blocks.width[rect]) == {1, 2, 3}
    assert set(blocks.radius[d]) == {1, 2} and (blocks.radius[rect] == 0).all()
    assert 0.4 < d.mean() < 0.6  # disc_fraction 1/2 over 432 slots
    for i in range(len(maps)):
        np.testing.assert_array_equal(maps[i], _numpy_render(blocks, i, 14, 12))


def test_rectangles_are_axis_aligned_and_clipped_inside():
    cfg = bm.BlockMapConfig(12, 12, min_blocks=1, max_blocks=1, disc_fraction=0.0, rect_max_size=4)
    blocks, maps = _batch(_keys(200, 1), cfg)
    whole = 0
    for i, m in enumerate(maps):
        labels, n = scipy.ndimage.label(m[1:-1, 1:-1])
        assert n <= 1
        r, c = int(blocks.row[i, 0]), int(blocks.col[i, 0])
        h, w = int(blocks.height[i, 0]), int(blocks.width[i, 0])
        inner = np.zeros((12, 12), bool)  # the rectangle clipped to the inner cells
        inner[max(r, 1) : min(r + h, 11), max(c, 1) : min(c + w, 11)] = True
        np.testing.assert_array_equal(m[1:-1, 1:-1], inner[1:-1, 1:-1])
        if n:
            (sl,) = scipy.ndimage.find_objects(labels)
            assert labels[sl].all()  # fills its bounding box: an axis-aligned rectangle
        if r >= 1 and c >= 1 and r + h <= 11 and c + w <= 11:
            whole += 1
            assert m[1:-1, 1:-1].sum() == h * w
    assert whole > 50


def test_discs_are_plus_and_rounded_squares():
    cfg = bm.BlockMapConfig(16, 16, min_blocks=1, max_blocks=1, disc_fraction=1.0)
    blocks, maps = _batch(_keys(200, 2), cfg)
    seen = set()
    for i, m in enumerate(maps):
        r, c, rad = (int(blocks.row[i, 0]), int(blocks.col[i, 0]), int(blocks.radius[i, 0]))
        if not (1 + rad <= r <= 14 - rad and 1 + rad <= c <= 14 - rad):
            continue
        shape = PLUS if rad == 1 else DISC2
        want = np.zeros((16, 16), bool)
        want[r - rad : r + rad + 1, c - rad : c + rad + 1] = shape
        np.testing.assert_array_equal(m[1:-1, 1:-1], want[1:-1, 1:-1])
        seen.add(rad)
    assert seen == {1, 2}


def test_max_density_stops_adding_blocks():
    cfg = bm.BlockMapConfig(20, 20, min_blocks=40, max_blocks=40, max_density=0.2)
    blocks, maps = _batch(_keys(32, 3), cfg)
    density = maps[:, 1:-1, 1:-1].mean((1, 2))
    assert density.max() <= 0.2 and density.min() > 0.1
    for i in range(len(maps)):
        k = int(blocks.active[i].sum())
        assert k < 40  # 40 blocks of ~7.6 cells always exceed 65 of 324 cells
        np.testing.assert_array_equal(blocks.active[i], np.arange(40) < k)
        more = _numpy_render(blocks, i, 20, 20, np.arange(40) <= k)
        assert more[1:-1, 1:-1].sum() > cfg.max_inner_obstacles  # the next one would exceed
    free = dataclasses.replace(cfg, max_density=1.0)
    blocks, _ = _batch(_keys(4, 3), free)
    assert blocks.active.all()  # no cap: all 40


def test_jit_vmap_deterministic_and_compiles_once():
    cfg = bm.BlockMapConfig(10, 10, max_blocks=12)

    @jax.jit
    @chex.assert_max_traces(n=1)
    def many(keys):
        return jax.vmap(lambda k: bm.generate_block_map(k, cfg))(keys)

    a, b = many(_keys(16)), many(_keys(16, 1))
    again = many(_keys(16))
    np.testing.assert_array_equal(a.obstacles, again.obstacles)
    np.testing.assert_array_equal(a.goal, again.goal)
    assert (np.asarray(a.obstacles) != np.asarray(b.obstacles)).any()
    k_obs, _ = jax.random.split(_keys(16)[5])  # as generate_block_map splits its key
    one = bm.generate_block_obstacles(k_obs, cfg)  # eager, unbatched: the same layout
    np.testing.assert_array_equal(one, a.obstacles[5])


def test_pairs_are_free_distinct_and_reachable():
    maps = bm.generate_block_maps(jax.random.key(4), CFG, 24, chunk=10)
    chunked = bm.generate_block_maps(jax.random.key(4), CFG, 24, chunk=7)
    np.testing.assert_array_equal(maps.obstacles, chunked.obstacles)
    np.testing.assert_array_equal(maps.start, chunked.start)
    assert maps.obstacles.shape == (24, 28, 28) and maps.start.dtype == np.int32
    for o, s, g in zip(maps.obstacles, maps.start, maps.goal, strict=True):
        assert not o[tuple(s)] and not o[tuple(g)] and (s != g).any()
        dist = bfs.numpy_bfs(o, tuple(g), corner_cutting=True)
        assert 0 < dist[tuple(s)] < bfs.UNREACHABLE


@pytest.mark.parametrize(
    "field, value",
    [
        ("height", 2),
        ("width", 2.0),
        ("height", True),
        ("min_blocks", -1),
        ("max_blocks", 0),  # < min_blocks = 1
        ("disc_fraction", 1.5),
        ("disc_fraction", True),
        ("rect_min_size", 0),
        ("rect_max_size", 0),  # < rect_min_size
        ("disc_min_radius", 0),
        ("disc_max_radius", 0),
        ("max_density", 0.0),
        ("max_density", 1.1),
        ("corner_cutting", 1),
    ],
)
def test_bad_config_names_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        bm.BlockMapConfig(**{field: value})


def test_bad_arguments():
    assert bm.BlockMapConfig(3, 4).inner_cells == 2  # the smallest: two inner cells
    with pytest.raises(ValueError, match="height"):
        bm.BlockMapConfig(3, 3)
    with pytest.raises(ValueError, match="key"):
        bm.generate_block_obstacles(np.zeros(2, np.int32), CFG)
    with pytest.raises(ValueError, match="num_maps"):
        bm.generate_block_maps(jax.random.key(0), CFG, 0)
    with pytest.raises(ValueError, match="config"):
        bm.generate_block_obstacles(jax.random.key(0), {"height": 28})


def test_statistics_of_a_known_map():
    m = np.ones((1, 7, 7), bool)
    m[0, 1:-1, 1:-1] = False
    m[0, 1, 1] = True  # a 1x1
    m[0, 3:5, 2:4] = True  # a 2x2 ...
    m[0, 5, 2] = True  # ... with a cell below: 5 cells, not a rectangle
    m[0, 2, 4] = True  # diagonal to the 2x2: a component of its own under 4-connectivity
    s = bm.obstacle_statistics(m)
    assert s["ring_blocked"] and s["density_mean"] == pytest.approx(7 / 25)
    assert s["components_per_map"] == 3 and s["component_size_mean"] == pytest.approx(7 / 3)
    assert s["size_fractions"]["1"] == pytest.approx(2 / 3)
    assert s["size_fractions"]["5"] == pytest.approx(1 / 3)
    assert s["rectangle_fraction"] == pytest.approx(2 / 3) and s["rectangle_shapes"] == {"1x1": 1.0}
    m[0, 0, 3] = False
    assert not bm.obstacle_statistics(m)["ring_blocked"]


def test_defaults_match_the_original_28x28_test_maps():
    ref = bm.obstacle_statistics(np.asarray(od.load_test(28).obstacles))
    gen = bm.obstacle_statistics(bm.generate_block_maps(jax.random.key(5), CFG, 500).obstacles)
    assert ref["ring_blocked"] and gen["ring_blocked"]
    # The mean's standard error over 500 maps is ~0.005; the fit's bias ~0.003.
    assert abs(gen["density_mean"] - ref["density_mean"]) < 0.02
    assert abs(gen["density_sd"] - ref["density_sd"]) < 0.02
    assert abs(gen["components_per_map"] / ref["components_per_map"] - 1) < 0.1
    assert abs(gen["component_size_mean"] / ref["component_size_mean"] - 1) < 0.15
    for k in ("1", "2", "4", "5", ">8"):  # single cells, 1x2, 2x2, plus discs, big unions
        assert abs(gen["size_fractions"][k] - ref["size_fractions"][k]) < 0.03, k
    assert abs(gen["rectangle_fraction"] - ref["rectangle_fraction"]) < 0.05


def test_blocks_source_builds_paths_to_each_goal():
    exp = dataclasses.replace(t1.PRESETS["quick"], source_28="blocks", gen_maps=6, gen_starts=3)
    ds, info = t1.training_data(exp, "vin", 28)
    assert info["source"] == "blocks" and info["maps"] == 6 and info["samples"] == ds.num_samples
    assert info["config"] == table1.blocks_config(28).to_dict()
    assert 0 < info["inner_density"] < 0.6
    obstacles = np.asarray(ds.obstacles)
    assert obstacles.shape == (6, 28, 28) and obstacles[:, [0, -1]].all()
    assert ds.num_pairs == 6 and (np.bincount(ds.sample_pair) == ds.length).all()
    pos, sp = np.asarray(ds.position), np.asarray(ds.sample_pair)
    goal = np.asarray(ds.goal)[sp]
    assert ((pos + MOVES[np.asarray(ds.label)]) == goal).all(1).sum() == 6 * 3  # 3 paths a goal
    for i in range(0, len(pos), 7):
        ref = bfs.numpy_bfs(obstacles[ds.pair_map[sp[i]]], tuple(goal[i]), corner_cutting=True)
        assert ref[tuple(pos[i])] == ds.distance[i] and ds.optimal[i, ds.label[i]]
    dense, _ = t1.training_data(dataclasses.replace(exp, supervision_28="dense"), "vin", 28)
    for p in range(dense.num_pairs):
        ref = bfs.numpy_bfs(obstacles[dense.pair_map[p]], tuple(dense.goal[p]), True)
        assert (np.asarray(dense.sample_pair) == p).sum() == (
            (ref > 0) & (ref < bfs.UNREACHABLE)
        ).sum()
    same = lib.block_map_set(table1.blocks_config(28), 6, exp.seed)
    np.testing.assert_array_equal(same.obstacles, obstacles)  # deterministic for the seed


def test_source_flag():
    exp, _, _ = t1.parse_args(["--sizes", "28", "--source-28", "blocks"])
    assert exp.source_28 == "blocks" and t1.PRESETS["paper"].source_28 == "tiles"
    with pytest.raises(SystemExit):
        t1.parse_args(["--source-28", "cells"])
    with pytest.raises(ValueError, match="source_28"):
        dataclasses.replace(t1.PRESETS["quick"], source_28="cells")
