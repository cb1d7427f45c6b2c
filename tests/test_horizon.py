"""The planning-horizon diagnostic (vin_jax.evaluation.horizon): exact on the BFS expert, chance
on a random planner, ~1 at short distances for the shipped VIN, both model paths, tables, plots
and argument checks."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import vin_jax
from vin_jax import models
from vin_jax.domains import bfs, gridworld
from vin_jax.domains import families as F
from vin_jax.domains.gridworld import observation
from vin_jax.evaluation import horizon as H
from vin_jax.models.reactive_cnn import ReactiveCNNConfig
from vin_jax.models.vin import VINConfig


def _free_goals(obstacles: np.ndarray, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.array([np.argwhere(~o)[rng.integers((~o).sum())] for o in obstacles], np.int32)


@functools.cache
def random_maps(size: int = 32, n: int = 4, seed: int = 1) -> np.ndarray:
    """Grid-world maps of the shipped VIN's training density (up to 1 obstacle in 8 cells)."""
    cfg = gridworld.GridWorldConfig(height=size, width=size, max_obstacles=size * size // 8)
    keys = jax.random.split(jax.random.key(seed), n)
    return np.asarray(jax.jit(jax.vmap(lambda k: gridworld.generate_obstacles(k, cfg)))(keys))


@functools.cache
def maze_maps() -> np.ndarray:
    cfg = F.MazeConfig(height=16, width=16)
    keys = jax.random.split(jax.random.key(0), 4)
    return np.asarray(jax.jit(jax.vmap(lambda k: F.generate(k, cfg)))(keys))


@functools.cache
def shipped():
    return vin_jax.pretrained.load("vin20_2ch")


# ---------------------------------------------------------------------------------------------
# The shipped VIN.


@pytest.mark.parametrize("kind", ["empty", "random"])
def test_shipped_vin_is_exact_at_short_distances(kind):
    maps = np.zeros((4, 32, 32), bool) if kind == "empty" else random_maps()
    goal = _free_goals(maps, 2)
    r = H.diagnose_planner(shipped(), maps, goal, bins=[1, 6, 11, 16])
    near = r.distance <= 15
    pooled = r.accuracy[near] @ r.cells[near] / r.cells[near].sum()
    if kind == "empty":
        assert pooled >= 0.995 and r.accuracy[near].min() >= 0.99
        assert r.horizon >= 15
    else:  # a few errors beside obstacles (its held-out strict success: 99.45%)
        assert pooled >= 0.98
    np.testing.assert_allclose(
        r.bin_accuracy[:3] @ r.bin_cells[:3], r.accuracy[near] @ r.cells[near]
    )
    # The learned value falls with the distance to the goal near it.
    assert np.all(np.diff(r.value_mean[:15]) < 0)


# ---------------------------------------------------------------------------------------------
# The references.


def test_expert_policy_is_exact_everywhere():
    maps = np.concatenate([random_maps(16, 4), maze_maps()])
    goal = _free_goals(maps, 3)
    r = H.diagnose(H.expert_map_policy(), maps, goal, bins=4, chunk=3)  # a padded last chunk
    dist, _ = bfs.goal_maps(maps, goal)
    reach = (dist > 0) & (dist < bfs.UNREACHABLE)
    assert r.maps == 8 and len(r.distance) == dist[reach].max()
    np.testing.assert_array_equal(r.cells, np.bincount(dist[reach])[1:])
    seen = r.cells > 0
    np.testing.assert_array_equal(r.accuracy[seen], 1.0)
    assert np.isnan(r.accuracy[~seen]).all()
    np.testing.assert_allclose(r.value_mean[seen], -r.distance[seen])  # value = -distance
    np.testing.assert_allclose(r.value_std[seen], 0.0, atol=1e-9)
    assert r.horizon == len(r.distance)
    np.testing.assert_array_equal(r.bin_lo, np.arange(1, len(r.distance) + 1, 4))
    np.testing.assert_array_equal(r.bin_hi[-1], len(r.distance))
    assert r.bin_cells.sum() == reach.sum()
    np.testing.assert_array_equal(r.bin_accuracy, 1.0)


def test_random_policy_is_right_by_chance():
    maps = np.concatenate([random_maps(16, 4), maze_maps(), np.zeros((4, 16, 16), bool)])
    goal = _free_goals(maps, 4)
    r = H.diagnose(H.random_map_policy(jax.random.key(0)), maps, goal, bins=[1, 4, 8, 16])
    # A uniformly random move is optimal with probability |optimal set| / 8.
    dist, optimal = bfs.goal_maps(maps, goal)
    reach = (dist > 0) & (dist < bfs.UNREACHABLE)
    d, chance = dist[reach], optimal[reach].sum(-1) / 8
    for lo, hi, acc, n in zip(r.bin_lo, r.bin_hi, r.bin_accuracy, r.bin_cells, strict=True):
        sel = (d >= lo) & (d <= hi)
        assert n == sel.sum()
        expect = chance[sel].mean()
        assert abs(acc - expect) < 4 * np.sqrt(expect * (1 - expect) / n) + 0.01
    assert r.horizon == 0
    assert 0.4 < np.nanmean(r.value_mean) < 0.6  # uniform values
    # Pure: the same rows give the same result.
    again = H.diagnose(H.random_map_policy(jax.random.key(0)), maps, goal, bins=[1, 4, 8, 16])
    np.testing.assert_array_equal(again.accuracy, r.accuracy)


# ---------------------------------------------------------------------------------------------
# Models with the agent channel: one pass per cell.


def _random_array(x: jax.ShapeDtypeStruct) -> np.ndarray:
    return (0.3 * np.random.default_rng(x.size).normal(size=x.shape)).astype(x.dtype)


def test_agent_channel_models_run_one_pass_per_cell():
    maps = random_maps(8, 2, seed=3)
    goal = _free_goals(maps, 5)
    for config in (
        VINConfig(k=4, l_h=4, l_q=8, include_agent=True),
        ReactiveCNNConfig(filters=(4, 4), pool_after=(0,)),
    ):
        # Random parameters of the model's shapes (eval_shape: no compile of its init).
        shapes = jax.eval_shape(
            functools.partial(models.make(config).init, jax.random.key(0), (8, 8))
        )
        params = jax.tree.map(_random_array, shapes)
        policy = H.model_map_policy(config, params, cell_chunk=24)  # 64 cells: a padded chunk
        logits, value = policy(jnp.asarray(maps), jnp.asarray(goal))
        assert logits.shape == (2, 8, 8, 8) and value.shape == (2, 8, 8)
        # The model applied with the agent at a few cells, in one batch.
        m, r, c = np.array([0, 1, 1]), np.array([2, 7, 0]), np.array([5, 0, 7])
        pos = jnp.asarray(np.stack([r, c], 1), jnp.int32)
        obs = jax.vmap(lambda o, p, g: observation(o, p, g, True))(
            jnp.asarray(maps[m]), pos, jnp.asarray(goal[m])
        )
        out = models.make(config).apply(params, obs, pos)
        np.testing.assert_allclose(logits[m, r, c], out.logits, rtol=1e-4, atol=1e-5)
        if isinstance(config, VINConfig):
            want = out.value[np.arange(3), r, c]
            np.testing.assert_allclose(value[m, r, c], want, rtol=1e-4, atol=1e-5)
        else:
            assert np.isnan(value[m, r, c]).all()  # no value image
        res = H.diagnose(policy, maps, goal)
        assert res.cells.sum() > 0 and np.isfinite(res.bin_accuracy).all()


# ---------------------------------------------------------------------------------------------
# Table, plot, checks.


def test_table_and_plot(tmp_path):
    maps = maze_maps()
    r = H.diagnose(H.expert_map_policy(), maps, _free_goals(maps, 6), bins=[1, 2, 10])
    table = H.to_table(r)
    lines = table.splitlines()
    assert lines[0].startswith("| BFS distance |") and len(lines) == 2 + 3 + 2
    assert lines[2].startswith("| 1 | ") and "100.0%" in lines[2]
    assert lines[4].startswith(f"| 10-{len(r.distance)} |")
    assert f"up to {r.horizon}" in lines[-1]
    path = H.plot(r, tmp_path / "sub" / "horizon.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # No value image: the right panel says so.
    no_value = r._replace(
        value_mean=r.value_mean * np.nan, bin_value_mean=r.bin_value_mean * np.nan
    )
    assert H.to_table(no_value).splitlines()[2].endswith("| 100.0% | - |")
    H.plot(no_value, tmp_path / "nv.png")


def test_summary_lines_are_a_heading_and_the_table():
    maps = maze_maps()
    r = H.diagnose(H.expert_map_policy(), maps, _free_goals(maps, 6), bins=[1, 2, 10])
    summary = {"size": maps.shape[-1], **H.report(r)}
    n = maps.shape[-1]
    assert H.summary_lines("bfs", summary) == [
        "", f"Horizon diagnostic, bfs, {r.maps} random {n}x{n} maps:", "", H.to_table(r),
    ]  # fmt: skip
    lines = H.summary_lines("bfs", summary, maps="{size}x{size} mazes", caption="accuracy")
    assert lines[1] == f"Horizon diagnostic, bfs, {r.maps} {n}x{n} mazes: accuracy"


def test_bad_arguments_are_value_errors():
    expert = H.expert_map_policy()
    o = np.zeros((2, 8, 8), bool)
    o[:, 4, 4] = True
    g = np.array([[0, 0], [7, 7]], np.int32)
    with pytest.raises(ValueError, match="obstacles"):
        H.diagnose(expert, o.astype(int), g)
    with pytest.raises(ValueError, match="goal"):
        H.diagnose(expert, o, g[:1])
    with pytest.raises(ValueError, match="goal"):
        H.diagnose(expert, o, np.array([[4, 4], [0, 0]]))  # on an obstacle
    with pytest.raises(ValueError, match="bins"):
        H.diagnose(expert, o, g, bins=[2, 5])
    with pytest.raises(ValueError, match="bins"):
        H.diagnose(expert, o, g, bins=0)
    with pytest.raises(ValueError, match="threshold"):
        H.diagnose(expert, o, g, threshold=2)
    with pytest.raises(ValueError, match="chunk"):
        H.diagnose(expert, o, g, chunk=0)
    with pytest.raises(ValueError, match="policy"):
        H.diagnose(lambda obs, goal: (jnp.zeros((2, 8, 8, 3)), None), o, g)
    with pytest.raises(ValueError, match="policy"):
        H.diagnose("expert", o, g)
    with pytest.raises(ValueError, match="goal"):
        H.diagnose(expert, np.ones((1, 8, 8), bool), [0, 0])  # on an obstacle
    with pytest.raises(ValueError, match="config"):
        H.model_map_policy("vin", {})
    with pytest.raises(ValueError, match="planner"):
        H.planner_map_policy(object())
    with pytest.raises(ValueError, match="result"):
        H.to_table({})
    # A goal no cell reaches: nothing to score.
    walled = np.ones((1, 8, 8), bool)
    walled[0, 0, 0] = False
    with pytest.raises(ValueError, match="goal"):
        H.diagnose(expert, walled, [0, 0])
    # Goal given once for every map.
    r = H.diagnose(expert, o, np.array([0, 0]))
    assert r.maps == 2
