"""The any-map hierarchy (issue 38): clusters and entrances, the per-map cache and its queries,
the planner through ``vin_jax.plan`` and the protocol. Small maps (32x32, 8x8 clusters)."""

from __future__ import annotations

import json

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import vin_jax
from vin_jax import testing
from vin_jax.domains import bfs
from vin_jax.hierarchy import abstract, clusters
from vin_jax.hierarchy.clusters import ClusterConfig
from vin_jax.planners import ClusterOptions, HierarchyPlanner, any_map, rules

SMALL = ClusterConfig(size=8, slots=4, piece=4, margin=4)


@pytest.fixture(scope="module")
def planner() -> HierarchyPlanner:
    return HierarchyPlanner.any_map(vin_jax.pretrained.load("gated32"), SMALL)


def _connected_rows(rng, obstacles: np.ndarray, n: int):
    """``n`` (start, goal) pairs of one 8-connected component of ``obstacles``."""
    free = np.argwhere(~obstacles)
    d = np.asarray(bfs.distance_map(jnp.asarray(obstacles), jnp.asarray(free[len(free) // 2])))
    cells = np.argwhere(d < bfs.UNREACHABLE)
    s = cells[rng.integers(len(cells), size=n)].astype(np.int32)
    g = cells[rng.integers(len(cells), size=n)].astype(np.int32)
    return s, g


def _random_map(seed: int, density: float = 0.15, side: int = 32) -> np.ndarray:
    return np.random.default_rng(seed).random((side, side)) < density


# --- clusters and entrances --------------------------------------------------------------------


def test_border_transitions_one_per_run_pair_and_piece():
    cfg = ClusterConfig(size=8, slots=3, piece=4)
    a = np.array([[1, 1, 1, 1, 1, 1, 1, 1], [1, 0, 1, 0, 1, 0, 1, 0]], bool)
    b = np.array([[1, 1, 1, 1, 1, 1, 1, 1], [0, 1, 0, 1, 0, 1, 0, 1]], bool)
    ac, bc, ok, dropped = (np.asarray(x) for x in clusters.border_transitions(a, b, cfg))
    # row 0: one run each side, two pieces of 4 columns -> 2 transitions, legal moves apart
    assert ok[0].tolist() == [True, True, False] and dropped[0] == 0
    assert (np.abs(ac[0, :2] - bc[0, :2]) <= 1).all()
    assert ac[0, 0] < 4 <= ac[0, 1]
    # row 1: a zigzag of single cells joined by diagonals only: 7 run pairs, 3 kept, 4 dropped
    assert ok[1].all() and dropped[1] == 4
    assert a[1][ac[1]].all() and b[1][bc[1]].all() and (np.abs(ac[1] - bc[1]) == 1).all()


def test_cluster_nodes_are_free_and_partners_one_move_apart():
    o = _random_map(0, 0.25)
    layout = clusters.Layout(32, 32, SMALL)
    free = ~clusters.pad_map(jnp.asarray(o), layout)
    nodes = jax.jit(clusters.cluster_nodes, static_argnums=1)(free, layout)
    cell, valid = np.asarray(nodes.cell), np.asarray(nodes.valid)
    partner = clusters.partner_index(layout)
    assert valid.sum() > 0
    flat_cell, flat_valid = cell.reshape(-1, 2), valid.reshape(-1)
    for k in np.flatnonzero(flat_valid):
        r, c = flat_cell[k]
        assert not o[r, c], "a node on an obstacle"
        assert k // SMALL.nodes == (r // 8) * 4 + c // 8, "a node outside its cluster"
        j = partner.reshape(-1)[k]
        assert j >= 0 and flat_valid[j], "a valid node without a valid partner"
        assert np.abs(flat_cell[j] - flat_cell[k]).max() == 1, "partner not one move away"
        assert partner.reshape(-1)[j] == k


# --- the cache and the queries -----------------------------------------------------------------


def test_cache_computed_once_and_reused_under_jit(planner):
    o = jnp.asarray(_random_map(1))
    cache = jax.jit(planner.prepare_map)(o)
    chex.clear_trace_counter()

    @jax.jit
    @chex.assert_max_traces(n=1)
    def solve(cache, s, g):
        return planner.solve(cache, s, g, jnp.full(s.shape[0], 64, jnp.int32), 64)

    rng = np.random.default_rng(0)
    for _ in range(3):  # other queries, the same cache: traced once, nothing recomputed
        s, g = _connected_rows(rng, np.asarray(o), 8)
        ro, q = solve(cache, jnp.asarray(s), jnp.asarray(g))
        assert np.asarray(ro.reached).all()
    # vin_jax.plan: one cache per distinct map, whatever the number of queries
    calls = []
    real = any_map._prepare_map_jit
    try:
        any_map._prepare_map_jit = lambda p, m: calls.append(1) or real(p, m)
        maps = np.stack([np.asarray(o)] * 8 + [_random_map(2)] * 8)
        s1, g1 = _connected_rows(rng, maps[0], 8)
        s2, g2 = _connected_rows(rng, maps[8], 8)
        r = vin_jax.plan(
            planner, maps, start=np.concatenate([s1, s2]), goal=np.concatenate([g1, g2]), budget=64
        )
    finally:
        any_map._prepare_map_jit = real
    assert len(calls) == 2
    assert r.reached.all()


@pytest.mark.parametrize("density", [0.0, 0.15, 0.3])
def test_paths_legal_reached_and_near_shortest(planner, density):
    rng = np.random.default_rng(int(density * 100))
    o = _random_map(3, density)
    s, g = _connected_rows(rng, o, 48)
    maps = np.broadcast_to(o, (48, 32, 32)).copy()
    r = vin_jax.plan(planner, maps, start=s, goal=g, budget=64)
    testing.check_paths(r, maps, start=s, goal=g)
    assert r.reached.all(), f"{(~r.reached).sum()} connected pairs not reached"
    assert not r.hit.any()
    ratio = r.steps.sum() / max(r.length.sum(), 1)
    assert ratio <= 1.05, f"steps / BFS = {ratio:.3f}"
    assert (r.steps <= np.maximum(1.5 * r.length, r.length + 2)).all()


def test_same_cluster_without_an_inside_path_goes_round(planner):
    o = np.zeros((32, 32), bool)
    o[0:8, 4] = True  # splits cluster (0, 0): the two sides meet only below it
    start, goal = np.array([[2, 2]], np.int32), np.array([[2, 6]], np.int32)
    r = vin_jax.plan(planner, o, start=start, goal=goal, budget=64)
    assert r.reached.all() and r.length[0] == 12
    assert r.steps[0] <= r.length[0] + 2, (r.steps, r.length)
    assert r.path[0, : r.steps[0] + 1, 0].max() >= 8  # it went through the cluster below


def test_same_cluster_leaves_the_cluster_when_shorter(planner):
    o = np.zeros((32, 32), bool)
    o[8:15, 12] = True  # a wall in cluster (1, 1), open at its bottom row only
    start, goal = np.array([[8, 11]], np.int32), np.array([[8, 13]], np.int32)
    r = vin_jax.plan(planner, o, start=start, goal=goal, budget=64)
    assert r.reached.all() and r.length[0] == 2  # over the wall's top, through cluster (0, 1)
    inside = 14  # the way round the wall's foot, inside the cluster
    assert r.steps[0] <= 5 < inside, (r.steps, r.path[0, : r.steps[0] + 1])
    assert r.path[0, : r.steps[0] + 1, 0].min() <= 7  # it left the cluster


def test_same_cluster_and_entrance_cells(planner):
    o = _random_map(4, 0.1)
    cache = jax.jit(planner.prepare_map)(jnp.asarray(o))
    cells = np.asarray(cache.node_cell)[np.asarray(cache.node_valid)]
    cells = cells[~o[cells[:, 0], cells[:, 1]]]
    rng = np.random.default_rng(1)
    pick = cells[rng.permutation(len(cells))[:16]].astype(np.int32)
    # entrance cell to entrance cell, entrance cell to a cell of its own cluster, and back
    own = np.array([[(r // 8) * 8 + 3, (c // 8) * 8 + 3] for r, c in pick], np.int32)
    ok = ~o[own[:, 0], own[:, 1]]
    start = np.concatenate([pick[:8], pick[ok], own[ok]])
    goal = np.concatenate([pick[8:16], own[ok], pick[ok]])
    d = np.stack([np.asarray(bfs.distance_map(jnp.asarray(o), jnp.asarray(gg)))[ss[0], ss[1]]
                  for ss, gg in zip(start, goal, strict=True)])  # fmt: skip
    keep = d < bfs.UNREACHABLE
    start, goal = start[keep], goal[keep]
    r = vin_jax.plan(planner, o, start=start, goal=goal, budget=64)
    testing.check_paths(r, np.broadcast_to(o, (len(start), 32, 32)), start=start, goal=goal)
    assert r.reached.all()
    assert (r.steps <= np.maximum(1.5 * r.length, r.length + 2)).all()


def test_unreachable_goal_gives_big_value_and_no_hit(planner):
    o = np.zeros((32, 32), bool)
    o[:, 15] = True  # two halves (a full wall)
    cache = jax.jit(planner.prepare_map)(jnp.asarray(o))
    ro, q = any_map._solve_jit(
        planner, cache, jnp.array([[3, 3]], jnp.int32), jnp.array([[3, 20]], jnp.int32),
        jnp.array([40], jnp.int32), 40,
    )  # fmt: skip
    assert not bool(ro.reached[0])
    w = jax.jit(abstract.value_at)(cache, jax.tree.map(lambda x: x[0], q), jnp.array([3, 3]))
    assert float(w) >= 1e8


# --- the planner: protocol and validation ------------------------------------------------------


def test_conformance(planner):
    o = _random_map(5, 0.15, side=16)
    rng = np.random.default_rng(2)
    s, g = _connected_rows(rng, o, 8)
    rows = (np.broadcast_to(o, (8, 16, 16)).copy(), s, g)
    r = testing.check_planner(planner, rows)
    assert r.reached.all()


def test_invalid_inputs_refused(planner):
    with pytest.raises(ValueError, match="size"):
        ClusterConfig(size=1)
    with pytest.raises(ValueError, match="slots"):
        ClusterConfig(slots=0)
    with pytest.raises(ValueError, match="planner"):
        HierarchyPlanner.any_map(vin_jax.BFSPlanner())
    with pytest.raises(ValueError, match="sub_config: the any-map hierarchy's sub-controller"):
        HierarchyPlanner(ClusterOptions(), sub_config="gated", sub_params={})
    with pytest.raises(ValueError, match="options: expected ClusterOptions"):
        HierarchyPlanner(SMALL, planner.sub_config, planner.sub_params)
    o = np.zeros((32, 32), bool)
    o[5, 5] = True
    with pytest.raises(ValueError, match="corner_cutting"):
        vin_jax.plan(planner, o, start=[20, 20], goal=[1, 1], corner_cutting=False)
    with pytest.raises(ValueError, match="start"):
        vin_jax.plan(planner, o, start=[5, 5], goal=[1, 1])
    with pytest.raises(ValueError, match="obstacles"):
        vin_jax.plan(planner, np.zeros((1, 1), bool), start=[0, 0], goal=[0, 0])
    wall = np.zeros((32, 32), bool)
    wall[:, 15] = True
    with pytest.raises(ValueError, match="start"):
        vin_jax.plan(planner, wall, start=[3, 3], goal=[3, 20])


def test_saved_and_loaded_back_as_a_pretrained_planner(planner, tmp_path):
    path = vin_jax.pretrained.save(planner, "anymap_tiny", (32, 32), {"date": "test"}, tmp_path)
    back = vin_jax.pretrained.load("anymap_tiny", tmp_path)
    assert isinstance(back.options, ClusterOptions) and path.exists()
    assert back.options == planner.options and back.sub_config == planner.sub_config
    for a, b in zip(jax.tree.leaves(back.sub_params), jax.tree.leaves(planner.sub_params),
                    strict=True):  # fmt: skip
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


# --- shipping: the quality run's figures in the pretrained planner's metadata ------------------


def test_the_quality_run_ships_a_pretrained_planner_with_its_figures(tmp_path):
    from benchmarks import many_queries

    argv = ["--quality", "--sides", "24", "--families", "random,family/bug_trap",
            "--quality-maps", "2", "--quality-queries", "8", "--quality-planners", "hierarchy",
            "--cluster", "8", "--slots", "4", "--piece", "4", "--margin", "4",
            "--out", str(tmp_path / "q"), "--ship", "tiny_any", "--ship-folder", str(tmp_path)]  # fmt: skip
    many_queries.main(argv)
    back = vin_jax.pretrained.load("tiny_any", tmp_path)
    assert isinstance(back.options, ClusterOptions) and back.options.clusters == SMALL
    assert rules.supported_rules(back) == ((True, "unit"),)
    held = back.metadata["heldout"]
    lines = (tmp_path / "q" / "many_queries_quality.jsonl").read_text().splitlines()
    rows = [json.loads(line) for line in lines]
    assert [r["family"] for r in rows] == ["random", "family/bug_trap"]
    assert held["pairs"] == sum(r["pairs"] for r in rows) > 0
    assert held["families"] == ["family/bug_trap", "random"] and held["sides"] == [24]
    assert held["commands"] == [" ".join(["python -m benchmarks.many_queries", *argv])]
    for mine, row in zip(held["rows"], rows, strict=True):
        for key in ("pairs", "reached", "length_ratio", "worst_ratio", "hits", "seed"):
            assert mine[key] == row[key], key
    assert held["hits"] == sum(r["hits"] for r in rows)
    assert held["length_ratio"] == sum(r["steps_sum"] for r in rows) / sum(
        r["bfs_sum"] for r in rows
    )
    # the loaded planner plans a fresh map through vin_jax.plan
    o = _random_map(9, 0.15)
    s, g = _connected_rows(np.random.default_rng(9), o, 16)
    r = vin_jax.plan(back, o, start=s, goal=g)
    testing.check_paths(r, np.broadcast_to(o, (16, 32, 32)), start=s, goal=g)
    assert r.reached.all() and not r.hit.any()
    # --ship-rows: an earlier run's rows are shipped too
    many_queries.main([*argv[:-4], "--ship", "twice", "--ship-folder", str(tmp_path),
                       "--ship-rows", str(tmp_path / "q" / "many_queries_quality.jsonl")])  # fmt: skip
    again = vin_jax.pretrained.load("twice", tmp_path).metadata["heldout"]
    # this run's rows (appended to the same file: counted once) and the first run's
    assert again["pairs"] == 2 * held["pairs"] and len(again["commands"]) == 2
    with pytest.raises(SystemExit):
        many_queries.main(["--ship", "x"])  # --ship without --quality
    with pytest.raises(ValueError, match="no hierarchy quality row"):
        many_queries.heldout_figures([{**rows[0], "planner": "gated32"}])


def test_the_repo_families_quality_rows_are_connected_distinct_pairs():
    from benchmarks import many_queries

    for fam in ("family/bug_trap", "family/mixture"):
        o, s, g = many_queries.family_rows(fam, 24, 2, 4, 3, 4)
        assert o.shape[1:] == (24, 24) and len(o) == len(s) == len(g) > 0
        assert np.any(s != g, -1).all()
        for i in range(len(o)):
            d = np.asarray(bfs.distance_map(jnp.asarray(o[i]), jnp.asarray(g[i])))
            assert d[s[i, 0], s[i, 1]] < bfs.UNREACHABLE
    with pytest.raises(ValueError, match="family"):
        many_queries.family_rows("family/nope", 24, 1, 4, 3, 4)


def test_the_speed_run_splits_the_abstract_part_for_the_hierarchy_alone(tmp_path):
    from benchmarks import many_queries

    many_queries.main(["--sides", "24", "--queries", "8", "--no-multi", "--hierarchy-only",
                       "--split", "--cluster", "8", "--slots", "4", "--piece", "4", "--margin",
                       "4", "--out", str(tmp_path)])  # fmt: skip
    lines = (tmp_path / "many_queries.jsonl").read_text().splitlines()
    (row,) = [json.loads(line) for line in lines]  # no flat planner timed
    assert row["planner"] == "hierarchy" and row["reached"] == 1.0 and row["hits"] == 0
    assert row["abstract_s"] > 0 and row["abstract_sweeps_mean"] >= 1 and row["nodes_last_map"] > 0
    assert "| 24 | 1 x 8 | hierarchy | 8 |" in (tmp_path / "many_queries.md").read_text()
