"""The gated propagation under the grid benchmarks' rules (octile costs, no corner cutting), the
data relabelled under a rule, fine-tuning from given parameters, and the field_rules experiment
(issue 39, item 3)."""

import dataclasses
import itertools
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import vin_jax
from experiments import field_rules
from vin_jax.core.moves import MOVES, legal_moves
from vin_jax.data import families as family_data
from vin_jax.domains import shortest_path as sp
from vin_jax.evaluation import metrics
from vin_jax.models import gate_certificate
from vin_jax.models import gated_prop as gp
from vin_jax.training import TrainConfig

RULES = list(itertools.product((True, False), sp.MOVE_COSTS))


def _map(seed: int = 0, side: int = 12, density: float = 0.25) -> np.ndarray:
    return np.random.default_rng(seed).random((side, side)) < density


def _obs(obstacles: np.ndarray, goal) -> jax.Array:
    g = np.zeros(obstacles.shape, np.float32)
    g[tuple(goal)] = 1.0
    return jnp.asarray(np.stack([g, obstacles.astype(np.float32)], -1)[None])


@pytest.mark.parametrize("corner_cutting, move_cost", RULES)
def test_mask_gate_and_constant_costs_give_the_exact_expert_under_every_rule(
    corner_cutting, move_cost
):
    # With the gate copied from the map and every open cell costing 1, the fixed point is minus
    # the exact shortest-path cost of the rule, and the greedy plan is a shortest path.
    obstacles = _map(3)
    free = np.argwhere(~obstacles)
    goal, start = free[0], free[-1]
    cfg = gp.GatedPropConfig(
        l_h=4, gate="mask", costs="constant", corner_cutting=corner_cutting, move_cost=move_cost
    )
    params = gp.init(jax.random.key(0), cfg, (*obstacles.shape, 2))
    out = gp.apply(params, _obs(obstacles, goal), jnp.asarray([start]), cfg)
    exact = sp.cost_map(obstacles, goal, corner_cutting, move_cost)
    want = sp.cost_value(exact.ones, exact.roots)
    value = -np.asarray(out.value[0], np.float64)
    reach = np.isfinite(want)
    np.testing.assert_allclose(value[reach], want[reach], rtol=1e-5, atol=1e-4)
    assert np.all(value[~reach & ~obstacles] >= gp.BIG / 2)
    planner = vin_jax.Planner(cfg, params)
    if not np.isfinite(want[tuple(start)]):
        return
    r = vin_jax.plan(
        planner, obstacles, start=start, goal=goal, corner_cutting=corner_cutting,
        move_cost=move_cost,
    )  # fmt: skip
    assert r.reached[0] and not r.hit[0]
    cost = metrics.path_cost(r.path, r.steps, move_cost)[0]
    assert cost == pytest.approx(want[tuple(start)], rel=1e-9)


def test_a_rule_the_model_was_not_built_for_is_refused_at_plan_time():
    cfg = gp.GatedPropConfig(l_h=4, corner_cutting=False, move_cost="octile")
    planner = vin_jax.Planner(cfg, gp.init(jax.random.key(0), cfg, (8, 8, 2)))
    obstacles = np.zeros((8, 8), bool)
    with pytest.raises(ValueError, match=r"corner_cutting=False, move_cost='octile'"):
        vin_jax.plan(planner, obstacles, start=[0, 0], goal=[7, 7])  # the default rule
    r = vin_jax.plan(
        planner, obstacles, start=[0, 0], goal=[7, 7], corner_cutting=False, move_cost="octile"
    )
    assert r.path.shape[-1] == 2


@pytest.mark.parametrize(
    "field, value", [("corner_cutting", "no"), ("corner_cutting", 0), ("move_cost", "euclid")]
)
def test_a_bad_rule_in_the_config_names_the_field(field, value):
    with pytest.raises(ValueError, match=f"^{field}: expected"):
        gp.GatedPropConfig(**{field: value})


def test_a_closed_or_expensive_corner_closes_or_charges_the_diagonal_move():
    cost = jnp.ones((1, 3, 3)).at[0, 0, 1].set(gp.BIG).at[0, 1, 0].set(5.0)
    for cc, mc in RULES:
        paid = np.asarray(gp.move_cost_image(cost, cc, mc))[0, 1, 1]
        w = np.sqrt(2) if mc == "octile" else 1.0
        ne, sw = 4, 7  # MOVES order: N, S, E, W, NE, NW, SE, SW
        assert tuple(MOVES[ne]) == (-1, 1) and tuple(MOVES[sw]) == (1, -1)
        nw = 5
        if cc:  # a diagonal pays its length times the cell's own cost, whatever its corners
            np.testing.assert_allclose(paid[[ne, nw, sw]], w, rtol=1e-6)
        else:  # NE and NW pass the closed north cell; SW passes the west cell, which costs 5
            assert paid[ne] >= gp.BIG and paid[nw] >= gp.BIG
            assert paid[sw] == pytest.approx(5.0 * w, rel=1e-6)
        np.testing.assert_allclose(paid[:4], 1.0)  # cardinal moves pay the cell's cost


@pytest.mark.parametrize("corner_cutting, move_cost", RULES)
def test_the_gradient_through_the_fixed_point_is_exact_under_every_rule(corner_cutting, move_cost):
    rng = np.random.default_rng(1)
    cost = jnp.asarray(rng.uniform(0.5, 1.5, (1, 6, 6)), jnp.float32).at[0, 2, 1:4].set(gp.BIG)
    u0 = jnp.full((1, 6, 6), -gp.BIG).at[0, 0, 0].set(0.0)

    def f(c):
        return gp.propagate(u0, c, 36, 4, "jacobi", corner_cutting, move_cost)[0, 5, 5]

    grad = np.asarray(jax.grad(f)(cost))[0]
    eps = 1e-3
    for i, j in np.argwhere(np.asarray(cost[0]) < gp.BIG):
        num = (f(cost.at[0, i, j].add(eps)) - f(cost.at[0, i, j].add(-eps))) / (2 * eps)
        assert grad[i, j] == pytest.approx(float(num), abs=2e-2), (i, j)
    assert np.abs(grad).sum() > 1  # the path's cells get a gradient


@pytest.mark.parametrize("corner_cutting, move_cost", RULES)
def test_the_two_schedules_reach_the_same_fixed_point_under_every_rule(corner_cutting, move_cost):
    rng = np.random.default_rng(2)
    cost = jnp.asarray(rng.uniform(0.5, 1.5, (2, 9, 9)), jnp.float32)
    cost = jnp.where(jnp.asarray(rng.random((2, 9, 9)) < 0.2), gp.BIG, cost)
    u0 = jnp.full((2, 9, 9), -gp.BIG).at[:, 4, 4].set(0.0)
    a = gp.fixed_point(u0, cost, 81, 4, "jacobi", corner_cutting, move_cost)[0]
    b = gp.fixed_point(u0, cost, 81, 4, "sweep", corner_cutting, move_cost)[0]
    np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-6)


def test_the_ring_detour_follows_the_corner_rule():
    lone = np.zeros((3, 3), np.float32)
    lone[1, 1] = 1
    assert (
        gate_certificate._ring_detour(lone, True) == 3
        and gate_certificate._ring_detour(lone, False) == 4
    )
    split = lone.copy()
    split[0, 1] = split[2, 0] = 1  # north and south-west walls
    # With corner cutting the west cell reaches the south cell diagonally; without, the only
    # way between the ring's two halves is through the centre.
    assert gate_certificate._ring_detour(split, True) is not None
    assert gate_certificate._ring_detour(split, False) is None


def test_relabelled_pairs_follow_the_rules_optimal_paths():
    obstacles = np.stack([_map(s, 14, 0.3) for s in range(3)])
    ds = family_data.dataset_from_obstacles(jax.random.key(0), obstacles, 6)
    octile = family_data.with_rule(ds, False, "octile")
    assert 0 < octile.num_pairs <= ds.num_pairs
    w = np.where(np.abs(MOVES).sum(-1) == 2, np.sqrt(2), 1.0)
    for p in range(octile.num_pairs):
        rows = np.flatnonzero(octile.sample_pair == p)
        pos, lab = octile.position[rows], octile.label[rows]
        assert (pos[-1] + MOVES[lab[-1]] == octile.goal[p]).all()
        assert octile.optimal[rows, lab].all()
        o = obstacles[octile.pair_map[p]]
        exact = sp.cost_map(o, octile.goal[p], False, "octile")
        s = tuple(octile.start[p])
        assert w[lab].sum() == pytest.approx(sp.cost_value(exact.ones[s], exact.roots[s]))
        legal = np.asarray(legal_moves(jnp.asarray(o), False))
        assert legal[pos[:, 0], pos[:, 1], lab].all()  # no corner cut


def test_a_pair_joined_only_through_a_cut_corner_is_dropped():
    o = np.ones((4, 4), bool)
    o[0, 0] = o[1, 1] = o[2, 2] = o[1, 2] = False  # (0,0)-(1,1) only diagonally, both corners walls
    ds = family_data.dataset_from_pairs(
        o[None], np.array([0, 0]), np.array([[0, 0], [1, 1]]), np.array([[2, 2], [2, 2]])
    )
    kept = family_data.with_rule(ds, False, "unit")
    assert kept.num_pairs == 1 and tuple(kept.start[0]) == (1, 1)


def test_training_refuses_init_params_of_another_model():
    from vin_jax import training

    cfg = gp.GatedPropConfig(l_h=4)
    ds = family_data.dataset_from_obstacles(jax.random.key(0), _map(0, 8, 0.1)[None], 2)
    with pytest.raises(ValueError, match="^init_params: expected the parameters of GatedProp"):
        training.train(cfg, TrainConfig(epochs=1, batch_size=2), ds, init_params={"w": 1.0})


def test_field_rules_fine_tunes_chooses_on_validation_and_ships(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    ship = tmp_path / "shipped"
    ship.mkdir()
    argv = ["--preset", "tiny", "--out", "out", "--ship", "tiny_octile", "--ship-folder", str(ship)]
    assert field_rules.main(argv) == 0
    exp = field_rules.PRESETS["tiny"]
    results = json.loads((tmp_path / "out" / "results.json").read_text())
    assert results["command"].startswith("python -m experiments.field_rules --preset tiny")
    assert set(results["validation"]) == {"init", "fine_tuned"} and results["kept"] in (
        "init", "fine_tuned"
    )  # fmt: skip
    names = {f"random_{s}" for s in exp.test_sizes}
    names |= {f"{f}_{exp.family_test_size}" for f in exp.test_families}
    assert set(results["tests"]) == names
    for t in results["tests"].values():
        assert 0 < t["pairs"] <= exp.test_maps and 0 <= t["reached"] <= 1
        assert t["suboptimality"] is None or t["suboptimality"] >= 1 - 1e-9
    assert len(results["curves"]["loss"]) == exp.epochs
    planner = vin_jax.pretrained.load("tiny_octile", folder=ship)
    assert planner.model_config.rule == (False, "octile")
    assert planner.metadata["rules"] == [[False, "octile"]]
    assert planner.metadata["heldout"]["tests"] == results["tests"]
    o = np.zeros((10, 10), bool)
    o[3:7, 5] = True
    r = vin_jax.plan(
        planner, o, start=[5, 2], goal=[5, 8], corner_cutting=False, move_cost="octile"
    )
    assert r.path.shape[-1] == 2
    assert "| validation | fine_tuned |" in (tmp_path / "out" / "summary.md").read_text()


def test_the_kits_hard_rows_follow_the_corner_rule():
    from vin_jax import testing
    from vin_jax.domains import bfs

    o, s, g = testing.hard_rows(jax.random.key(3), (10, 10), n=8, corner_cutting=False)
    d = jax.vmap(lambda o, g: bfs.distance_map(o, g, False))(jnp.asarray(o), jnp.asarray(g))
    length = np.asarray(d)[np.arange(8), s[:, 0], s[:, 1]]
    assert len(o) == 8 and np.all((length >= 1) & (length < bfs.UNREACHABLE))


def test_the_any_map_hierarchy_refuses_a_sub_controller_of_another_rule():
    octile = vin_jax.pretrained.load("gated32_octile")
    with pytest.raises(ValueError, match=r"^planner: its gated propagation plans under"):
        vin_jax.HierarchyPlanner.any_map(octile)


@pytest.mark.parametrize("corner_cutting", [True, False])
def test_an_octile_dataset_config_builds_the_relabelled_data_and_round_trips(
    corner_cutting, tmp_path
):
    from vin_jax.data import building, datasets, io
    from vin_jax.domains.gridworld import GridWorldConfig

    grid = GridWorldConfig(10, 10, 25, corner_cutting=corner_cutting)
    unit = datasets.DatasetConfig(grid, 6, 3, seed=4)
    octile = dataclasses.replace(unit, move_cost="octile")
    key = jax.random.key(4)
    built = building.build_dataset(key, octile)
    relabelled = family_data.with_rule(building.build_dataset(key, unit), corner_cutting, "octile")
    for f in datasets.FIELDS:
        np.testing.assert_array_equal(getattr(built, f), getattr(relabelled, f), err_msg=f)
    assert unit.to_dict() == {k: v for k, v in octile.to_dict().items() if k != "move_cost"}
    assert datasets.DatasetConfig.from_dict(octile.to_dict()) == octile
    path = tmp_path / "octile.npz"
    io.save_dataset(path, built, octile)
    back = io.load_dataset(path, octile)
    np.testing.assert_array_equal(back.optimal, built.optimal)
    with pytest.raises(ValueError, match=r"^move_cost: 'unit', but config.move_cost is 'octile'"):
        io.save_dataset(tmp_path / "x.npz", built, octile, move_cost="unit")
    if not np.array_equal(built.distance, building.build_dataset(key, unit).distance):
        with pytest.raises(ValueError, match="distance"):  # checked against the unit expert
            io.save_dataset(tmp_path / "y.npz", built, move_cost="unit")
