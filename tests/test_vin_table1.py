"""Tests of the Table 1 experiment: its metrics with a perfect policy on the original test files,
the 28x28 generator (wall ring, obstacle count), the data transforms and the presets."""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from experiments import vin_table1 as t1
from vin_jax import evaluation
from vin_jax.core import engine
from vin_jax.core.moves import MOVES
from vin_jax.data import building
from vin_jax.data import original as od
from vin_jax.data import original_files as of
from vin_jax.data import table1 as lib
from vin_jax.domains import bfs, gridworld
from vin_jax.domains.gridworld import GridWorldConfig
from vin_jax.evaluation import table1 as lib_eval
from vin_jax.pipelines import table1


@functools.cache
def _test(n: int) -> od.TestSet:
    return od.load_test(n)  # the copies shipped with the package


class _Out:
    def __init__(self, logits, policy_logits):
        self.logits, self.policy_logits = logits, policy_logits


def _bfs_action_map(obstacles, goal_mask):
    dist = bfs.multi_source_distance(obstacles, goal_mask, corner_cutting=True)
    labels = bfs.expert_labels(bfs.optimal_actions(obstacles, dist, corner_cutting=True))
    return jnp.maximum(labels, 0)


def _perturbed(labels):
    """A deterministic imperfect policy: the BFS move, turned at one cell in five."""
    h, w = labels.shape[-2:]
    r, c = jnp.arange(h)[:, None], jnp.arange(w)[None, :]
    return jnp.where((r * 7 + c * 3) % 5 == 0, (labels + 3) % 8, labels)


def _oracle(with_agent: bool, perturb: bool = False):
    """A 'model' that plans with our BFS expert from the observation's goal and obstacle
    channels: the perfect policy (include_agent False: read through evaluation.map_policy)."""

    def apply(params, obs, position):
        goal, obstacles = obs[..., -2] > 0.5, obs[..., -1] > 0.5
        labels = jax.vmap(_bfs_action_map)(obstacles, goal)
        maps = jax.nn.one_hot(_perturbed(labels) if perturb else labels, 8)
        b = jnp.arange(obs.shape[0])
        return _Out(maps[b, position[:, 0], position[:, 1]], maps)

    return apply


@pytest.mark.parametrize("n, with_agent", [(8, True), (28, False)])
def test_perfect_policy_scores_full_success(n, with_agent):
    test = _test(n)
    out = lib_eval.evaluate_test(_oracle(with_agent), {}, with_agent, test)
    demo, short = np.asarray(test.demo_length), np.asarray(test.bfs_length)
    assert out["instances"] == 1000
    assert out["success"] == 1.0 and out["strict_success"] == 1.0 and out["hit_rate"] == 0.0
    assert out["traj_diff_bfs"] == 0.0
    # The demonstrations (Dijkstra, diagonals cost sqrt 2) are never shorter than BFS, sometimes longer.
    assert out["traj_diff"] == pytest.approx((short - demo).mean())
    assert out["traj_diff"] <= 0 and (n < 28 or out["traj_diff"] < 0)


def test_map_policy_rollouts_reach_goal_in_bfs_steps():
    test = _test(8)
    dist, opt = bfs.goal_maps(np.asarray(test.obstacles), np.asarray(test.goal))
    np.testing.assert_array_equal(
        dist[np.arange(1000), test.start[:, 0], test.start[:, 1]], test.bfs_length
    )
    labels = jnp.asarray(np.where(opt.any(-1), opt.argmax(-1), 0), jnp.int32)
    run = jax.vmap(lambda m, o, s, g: engine.rollout(evaluation.map_policy(m), o, s, g, 32))
    ro = run(labels, test.obstacles, test.start, test.goal)
    np.testing.assert_array_equal(ro.steps, test.bfs_length)
    scored = lib_eval.score(ro.steps, ro.reached, test.demo_length, test.bfs_length)
    assert scored["success"] == 1.0 and scored["traj_diff_bfs"] == 0.0


def test_early_exit_rollouts_match_full_budget_rollouts():
    """An imperfect policy (hits, cycles, detours): early exit changes no outcome."""
    test = _test(16)
    idx = np.arange(0, 1000, 4)
    got = lib_eval.evaluate_test(_oracle(True, perturb=True), {}, True, test, idx)
    o, s, g = (np.asarray(x)[idx] for x in (test.obstacles, test.start, test.goal))
    goal_mask = jax.vmap(lambda g: gridworld.one_hot_cell(g, 16, 16))(jnp.asarray(g))
    maps = _perturbed(jax.vmap(_bfs_action_map)(jnp.asarray(o), goal_mask))
    run = jax.vmap(lambda m, o, s, g: engine.rollout(evaluation.map_policy(m), o, s, g, 128))
    ro = run(maps, o, s, g)
    want = lib_eval.score(
        ro.steps, ro.reached, np.asarray(test.demo_length)[idx], np.asarray(test.bfs_length)[idx]
    )
    assert 0.2 < want["success"] < 0.9  # a policy that fails often, in several ways
    for key in ("success", "traj_diff", "traj_diff_bfs", "strict_success"):
        assert got[key] == pytest.approx(want[key]), key
    assert got["hit_rate"] <= float(np.mean(ro.hit))  # a cycle may end a rollout before its hit


def test_score_budget_and_differences():
    # demo 3 -> budget 2 * (3 + 1) - 1 = 7 moves (the original loop's length).
    steps = np.array([3, 7, 8, 2, 5])
    reached = np.array([True, True, True, False, True])
    demo = np.array([3, 3, 3, 3, 4])
    short = np.array([3, 3, 3, 3, 3])
    out = lib_eval.score(steps, reached, demo, short)
    assert out["success"] == pytest.approx(3 / 5)  # 8 > 7 and the unreached fail
    assert out["traj_diff"] == pytest.approx((0 + 4 + 1) / 3)
    assert out["traj_diff_bfs"] == pytest.approx((0 + 4 + 2) / 3)
    assert out["strict_success"] == pytest.approx(1 / 5)


def test_failing_policy_fails():
    test = _test(8)

    def north(params, obs, position):  # into the wall ring sooner or later
        maps = jnp.zeros(obs.shape[:3] + (8,)).at[..., 0].set(1.0)
        return _Out(maps[jnp.arange(obs.shape[0]), position[:, 0], position[:, 1]], maps)

    out = lib_eval.evaluate_test(north, {}, True, test)
    # Exactly the instances whose goal is straight north up a free column succeed.
    o, st, g = (np.asarray(x) for x in (test.obstacles, test.start, test.goal))
    ok = [
        g[i, 1] == st[i, 1] and g[i, 0] < st[i, 0] and not o[i, g[i, 0] : st[i, 0], st[i, 1]].any()
        for i in range(1000)
    ]
    assert out["success"] == pytest.approx(np.mean(ok)) and 0 < out["success"] < 0.2
    assert out["hit_rate"] > 0.8


def test_test_dataset_labels_follow_the_demonstration():
    test = _test(16)
    ds = lib.test_dataset(test)
    assert ds.num_samples == int(test.demo_length.sum())
    nxt = ds.position + MOVES[ds.label]
    path = np.asarray(test.demo_path)
    first = np.searchsorted(ds.sample_pair, np.arange(ds.num_pairs))
    t = np.arange(ds.num_samples) - first[ds.sample_pair]
    np.testing.assert_array_equal(nxt, path[ds.sample_pair, t + 1])
    assert (ds.distance >= 1).all() and ds.optimal.any(-1).all()


def test_wall_ring_generator_honours_ring_and_count():
    cfg = GridWorldConfig(28, 28, 280, wall_ring=True)
    keys = jax.random.split(jax.random.key(0), 400)
    obs = np.asarray(jax.vmap(lambda k: gridworld.generate_obstacles(k, cfg))(keys))
    ring = np.ones((28, 28), bool)
    ring[1:-1, 1:-1] = False
    assert obs[:, ring].all()
    inner = obs[:, 1:-1, 1:-1].reshape(400, -1).sum(1)
    assert inner.min() >= 0 and inner.max() <= 280 and len(np.unique(inner)) > 100
    assert abs(inner.mean() - 140) < 15  # uniform on [0, 280]
    # The matched density: within 2 points of the 28x28 test maps' inner density.
    test = _test(28)
    density = np.asarray(test.obstacles)[:, 1:-1, 1:-1].mean()
    assert abs(inner.mean() / 676 - density) < 0.02
    # Without the ring nothing changes: no forced border.
    plain = jax.vmap(lambda k: gridworld.generate_obstacles(k, GridWorldConfig(28, 28, 0)))(keys)
    assert not np.asarray(plain).any()


def test_wall_ring_validation():
    GridWorldConfig(6, 6, 14, wall_ring=True)  # 16 inner cells, 2 kept free
    with pytest.raises(ValueError, match="max_obstacles"):
        GridWorldConfig(6, 6, 15, wall_ring=True)
    with pytest.raises(ValueError, match="wall_ring"):
        GridWorldConfig(6, 6, 3, wall_ring=1)
    with pytest.raises(ValueError, match="wall_ring"):
        GridWorldConfig(3, 3, 0, wall_ring=True)


def test_generated_dataset_has_ring_and_dense_labels():
    exp = dataclasses.replace(t1.PRESETS["quick"], gen_maps=12, gen_max_obstacles=200)
    cfg = dataclasses.replace(
        table1.generated_config(exp), grid=GridWorldConfig(10, 10, 40, wall_ring=True)
    )
    ds = building.build_dataset(jax.random.key(1), cfg)
    assert (
        np.asarray(ds.obstacles)[:, [0, -1]].all() and np.asarray(ds.obstacles)[:, :, [0, -1]].all()
    )
    dense = lib.densify(ds)
    assert dense.num_pairs == 12
    for p in range(dense.num_pairs):
        o, g = np.asarray(ds.obstacles)[dense.pair_map[p]], np.asarray(dense.goal[p])
        ref = bfs.numpy_bfs(o, tuple(g), corner_cutting=True)
        sel = np.asarray(dense.sample_pair) == p
        cells = np.asarray(dense.position)[sel]
        want = np.argwhere((ref > 0) & (ref < bfs.UNREACHABLE))
        np.testing.assert_array_equal(cells, want)
        np.testing.assert_array_equal(np.asarray(dense.distance)[sel], ref[want[:, 0], want[:, 1]])
        nxt = cells + MOVES[np.asarray(dense.label)[sel]]
        np.testing.assert_array_equal(ref[nxt[:, 0], nxt[:, 1]], ref[want[:, 0], want[:, 1]] - 1)


def test_goal_paths_follow_the_expert_to_the_goal():
    cfg = dataclasses.replace(
        table1.generated_config(t1.PRESETS["quick"]),
        grid=GridWorldConfig(10, 10, 40, wall_ring=True),
        num_maps=12,
    )
    ds = building.build_dataset(jax.random.key(2), cfg)
    gp = lib.goal_paths(ds, starts=3, seed=0)
    assert gp.num_pairs == 12 and (np.bincount(gp.sample_pair) == gp.length).all()
    pos, sp = np.asarray(gp.position), np.asarray(gp.sample_pair)
    goal = np.asarray(gp.goal)[sp]
    nxt = pos + MOVES[np.asarray(gp.label)]
    ends = (nxt == goal).all(1)
    for i in np.flatnonzero(~ends):  # a path goes on with its next state
        assert sp[i + 1] == sp[i] and (nxt[i] == pos[i + 1]).all()
    np.testing.assert_array_equal(ends, np.asarray(gp.distance) == 1)
    assert ends.sum() == 12 * 3  # three paths to each goal
    for i in range(len(pos)):
        o = np.asarray(ds.obstacles)[gp.pair_map[sp[i]]]
        ref = bfs.numpy_bfs(o, tuple(goal[i]), corner_cutting=True)
        assert ref[tuple(pos[i])] == gp.distance[i] and gp.optimal[i, gp.label[i]]


def _symmetries(x):
    for k in range(4):
        r = np.rot90(x, k)
        yield r
        yield r[:, ::-1]


def test_tiled_maps_are_crops_of_the_sources():
    rng = np.random.default_rng(0)
    sources = rng.random((3, 16, 16)) < 0.3
    sources[:, [0, -1]] = sources[:, :, [0, -1]] = True
    tiled = lib.tiled_maps(sources, 6, 28, seed=1)
    o = np.asarray(tiled.obstacles)
    assert o.shape == (6, 28, 28) and o[:, [0, -1]].all() and o[:, :, [0, -1]].all()
    crops = [
        sym
        for src in sources
        for r0 in range(2)
        for c0 in range(2)
        for sym in _symmetries(src[1 + r0 : 14 + r0, 1 + c0 : 14 + c0])
    ]
    for m in o:
        for r, c in ((1, 1), (1, 14), (14, 1), (14, 14)):
            assert any((m[r : r + 13, c : c + 13] == x).all() for x in crops)
    g = np.asarray(tiled.goal)
    assert not o[np.arange(6), g[:, 0], g[:, 1]].any()  # goals are free
    with pytest.raises(ValueError, match="size"):
        lib.tiled_maps(sources, 2, 40, seed=0)


def test_group_by_goal_keeps_the_samples(train8):
    ds = od.load_train(8)
    assert of.file_path(8) == train8
    g = lib.group_by_goal(ds)
    key = lambda d: np.sort(  # noqa: E731
        np.c_[
            np.asarray(d.pair_map)[d.sample_pair],
            np.asarray(d.goal)[d.sample_pair],
            d.position,
            d.label,
        ].view("i4,i4,i4,i4,i4,i4"),
        axis=0,
    )
    np.testing.assert_array_equal(key(ds), key(g))
    combos = np.unique(np.c_[ds.pair_map, ds.goal], axis=0)
    assert g.num_pairs == len(combos) < ds.num_pairs
    assert (np.diff(g.sample_pair) >= 0).all() and (np.bincount(g.sample_pair) == g.length).all()


def test_presets_and_flags_parse():
    exp, out, resume = t1.parse_args(["--preset", "paper"])
    assert exp == t1.PRESETS["paper"] and str(out) == "runs/vin_table1/paper" and not resume
    assert exp.k == (10, 20, 36) and exp.sizes == (8, 16, 28)
    assert exp.models == ("vin", "cnn", "reactive_cnn")
    exp, _, resume = t1.parse_args(
        ["--sizes", "28", "--models", "vin", "--k", "10", "20", "40", "--supervision-28", "dense",
         "--learning-rate", "0.01", "--resume"]
    )  # fmt: skip
    assert exp.sizes == (28,) and exp.models == ("vin",) and exp.per_size("k", 28) == 40
    assert (
        exp.source_28 == "tiles"
        and exp.supervision_28 == "dense"
        and exp.learning_rate == 0.01
        and resume
    )
    vin_cfg, train_cfg = t1.model_configs(exp, "vin", 28)
    assert vin_cfg.k == 40 and not vin_cfg.include_agent and vin_cfg.r_kernel == 1
    assert train_cfg.learning_rate == 0.01


def test_bad_flags_are_usage_errors(capsys):
    for argv, message in (
        (["--k", "10", "20"], "--k: expected 3 ints >= 1 (one per size"),
        (["--sizes", "12"], "sizes"),
    ):
        with pytest.raises(SystemExit):
            t1.parse_args(argv)
        assert message in capsys.readouterr().err


def test_reactive_cnn_row_end_to_end(tmp_path, train8):
    """The VIN paper's CNN trains on an 8x8 training file and gets a row: its metrics are the
    rollouts' (a perfect score is impossible after 1 epoch of 400 states, a zero one unlikely),
    its summary line has no K and compares with the paper's CNN column."""
    exp = dataclasses.replace(
        t1.PRESETS["quick"], sizes=(8,), models=("reactive_cnn",), reactive_epochs=(1, 1, 1),
        reactive_max_samples=(400, 400, 400), eval_pairs=20,
    )  # fmt: skip
    cfg, train = t1.model_configs(exp, "reactive_cnn", 8)
    assert cfg.filters == (50, 50, 100, 100, 100) and cfg.pool_after == (0, 2)
    assert train.batch_size == exp.reactive_batch_size and train.epoch_samples is None
    results = t1.run(exp, tmp_path)
    row = results["runs"]["reactive_cnn8"]
    assert row["k"] is None and row["train_data"]["samples"] == 400
    assert row["paper_success"] == pytest.approx(0.979)
    f = row["final"]
    assert 0 < f["success"] < 1 and 0 <= f["strict_success"] <= f["success"]
    assert f["state_instances"] == 1000  # all test instances' states (cheap, unlike the tied CNN)
    assert len(row["curve"]) == 1 and row["curve"][0]["success"] is not None
    line = next(
        x for x in (tmp_path / "summary.md").read_text().splitlines() if "reactive_cnn8" in x
    )
    assert "| 8x8 | reactive CNN |" in line and "97.9%" in line
    assert (tmp_path / "reactive_cnn8" / "checkpoints").is_dir()
