"""vin_jax.plan's (corner rule, move cost) check (vin_jax.planners.rules): a learned planner
refuses a rule it was not trained for, naming the one it was; the expert plans under all four,
its octile paths as short as the heapq Dijkstra's; the path-cost and suboptimality metrics."""

import numpy as np
import pytest

import vin_jax
from vin_jax.domains import shortest_path as sp
from vin_jax.evaluation import metrics
from vin_jax.planners import rules


def _rows(seed=0, n=6, size=12):
    rng = np.random.default_rng(seed)
    obstacles, goal, start = [], [], []
    while len(obstacles) < n:
        o = rng.random((size, size)) < 0.25
        g, s = rng.integers(0, size, (2, 2))
        o[tuple(g)] = o[tuple(s)] = False
        if (g == s).all() or not np.isfinite(sp.numpy_dijkstra(o, g, False, "octile")[tuple(s)]):
            continue
        obstacles.append(o)
        goal.append(g)
        start.append(s)
    return np.stack(obstacles), np.stack(goal).astype(np.int32), np.stack(start).astype(np.int32)


@pytest.fixture(scope="module")
def gated32():
    return vin_jax.pretrained.load("gated32")


@pytest.mark.parametrize(
    "corner_cutting, move_cost", [(False, "unit"), (False, "octile"), (True, "octile")]
)
def test_gated32_refuses_a_rule_it_was_not_trained_for(gated32, corner_cutting, move_cost):
    o, g, s = _rows()
    with pytest.raises(ValueError) as e:
        vin_jax.plan(
            gated32, o, start=s, goal=g, corner_cutting=corner_cutting, move_cost=move_cost
        )
    msg = str(e.value)
    assert "'gated32' was trained for (corner_cutting=True, move_cost='unit')" in msg
    assert f"cannot plan under (corner_cutting={corner_cutting}, move_cost={move_cost!r})" in msg
    with pytest.raises(ValueError, match="was trained for"):
        vin_jax.plan_fn(gated32, max_steps=8, corner_cutting=corner_cutting, move_cost=move_cost)


def test_every_shipped_planner_states_its_rule():
    for name in vin_jax.pretrained.names():
        planner = vin_jax.pretrained.load(name)
        # gated32_octile (experiments.field_rules) was trained for the benchmarks' rule, the
        # rest with corner cutting and unit moves.
        want = (False, "octile") if name == "gated32_octile" else (True, "unit")
        assert rules.supported_rules(planner) == (want,), name
        if name == "gated32_octile":  # its metadata and its model say the same
            assert planner.model_config.rule == want
            assert planner.metadata["rules"] == [list(want)]


@pytest.mark.parametrize("bad", ["no", None, 0, 1])
def test_corner_cutting_must_be_a_bool(gated32, bad):
    o, g, s = _rows(n=2)
    with pytest.raises(ValueError, match="corner_cutting: expected True or False"):
        vin_jax.plan(gated32, o, start=s, goal=g, corner_cutting=bad)


def test_move_cost_checked(gated32):
    o, g, s = _rows(n=2)
    with pytest.raises(ValueError, match="move_cost: expected 'unit' or 'octile'"):
        vin_jax.plan(gated32, o, start=s, goal=g, move_cost="euclidean")


def test_trained_rule_read_from_metadata():
    p = vin_jax.pretrained.load("mvprop32")
    q = vin_jax.Planner(
        p.model_config, p.params, metadata={"train_data": {"grid": {"corner_cutting": False}}}
    )
    assert rules.supported_rules(q) == ((False, "unit"),)
    r = vin_jax.Planner(p.model_config, p.params, metadata={"rules": [[False, "octile"]]})
    assert rules.supported_rules(r) == ((False, "octile"),)
    o, g, s = _rows(n=2)
    with pytest.raises(ValueError, match=r"Planner was trained for \(corner_cutting=False"):
        vin_jax.plan(q, o, start=s, goal=g)  # the default rule: corner cutting


@pytest.mark.parametrize("corner_cutting", [True, False])
@pytest.mark.parametrize("move_cost", ["unit", "octile"])
def test_expert_plans_shortest_in_the_rules_cost(corner_cutting, move_cost):
    o, g, s = _rows(seed=1)
    r = vin_jax.plan(
        vin_jax.BFSPlanner(), o, start=s, goal=g, corner_cutting=corner_cutting, move_cost=move_cost
    )
    assert r.reached.all() and not r.hit.any()
    cost = metrics.path_cost(r.path, r.steps, move_cost)
    opt = np.array(
        [
            sp.numpy_dijkstra(a, b, corner_cutting, move_cost)[tuple(c)]
            for a, b, c in zip(o, g, s, strict=True)
        ]
    )
    np.testing.assert_allclose(cost, opt, atol=1e-9)
    assert metrics.suboptimality(r.reached, cost, opt) == pytest.approx(1.0)


def test_path_cost_and_suboptimality_metrics():
    path = np.array([[[0, 0], [1, 1], [1, 2], [1, 2]], [[0, 0], [0, 1], [0, 1], [0, 1]]])
    steps = np.array([2, 1])
    np.testing.assert_allclose(metrics.path_cost(path, steps, "octile"), [1 + np.sqrt(2), 1])
    np.testing.assert_allclose(metrics.path_cost(path, steps, "unit"), [2, 1])
    sub = metrics.suboptimality(np.array([True, False]), np.array([3.0, 9.0]), np.array([2.0, 1.0]))
    assert sub == 1.5


def test_plan_fn_of_the_octile_expert_equals_plan():
    import jax

    o, g, s = _rows(seed=4, n=4)
    host = vin_jax.plan(
        vin_jax.BFSPlanner(),
        o,
        start=s,
        goal=g,
        budget=32,
        corner_cutting=False,
        move_cost="octile",
    )
    f = jax.jit(vin_jax.plan_fn(vin_jax.BFSPlanner(), max_steps=32, corner_cutting=False,
                                move_cost="octile"))  # fmt: skip
    r = f(o, start=s, goal=g)
    for name in ("reached", "steps", "hit"):
        np.testing.assert_array_equal(np.asarray(getattr(r, name)), getattr(host, name))
    np.testing.assert_array_equal(np.asarray(r.path)[:, : host.path.shape[1]], host.path)
