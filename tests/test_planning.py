"""One call to plan: ``vin_jax.plan`` (with a learned planner or the BFS expert) on maps of one's own."""

import dataclasses
import warnings

import jax
import numpy as np
import pytest

import vin_jax
from vin_jax.core import moves
from vin_jax.domains import gridworld
from vin_jax.models import vin

GRID = gridworld.GridWorldConfig(height=8, width=8, max_obstacles=10)


@pytest.fixture(scope="module")
def maps():
    m = jax.vmap(lambda k: gridworld.generate(k, GRID))(jax.random.split(jax.random.key(3), 24))
    return np.asarray(m.obstacles), np.asarray(m.goal), np.asarray(m.start)


def _planner(include_agent=False, options=False):
    a = 24 if options else 8
    cfg = vin.VINConfig(k=12, l_h=8, l_q=a, num_actions=a, include_agent=include_agent)
    params = vin.init(jax.random.key(1), cfg, (8, 8, cfg.in_channels))
    return vin_jax.Planner(cfg, params, options)


def _legal_path(path, steps, obstacles):
    for t in range(int(steps)):
        d = tuple((path[t + 1] - path[t]).tolist())
        assert d in {tuple(m) for m in moves.MOVES.tolist()}
        assert not obstacles[tuple(path[t + 1])]
    assert (path[int(steps) :] == path[int(steps)]).all()  # frozen after the end


def test_expert_plan_takes_shortest_legal_paths(maps):
    obstacles, goal, start = maps
    r = vin_jax.plan(vin_jax.BFSPlanner(), obstacles, start=start, goal=goal)
    assert r.reached.all() and (r.steps == r.length).all() and (r.decisions == r.steps).all()
    for i in range(len(start)):
        _legal_path(r.path[i], r.steps[i], obstacles[i])
        assert tuple(r.path[i, r.steps[i]]) == tuple(goal[i])
        assert tuple(r.path[i, 0]) == tuple(start[i])
    assert (r.value[np.arange(len(goal)), goal[:, 0], goal[:, 1]] == 0).all()


@pytest.mark.parametrize("include_agent", [False, True])
def test_plan_of_a_batch_equals_planning_each_row_alone(maps, include_agent):
    obstacles, goal, start = maps
    planner = _planner(include_agent)
    r = vin_jax.plan(planner, obstacles, start=start, goal=goal)
    assert r.reached.dtype == bool and r.steps.dtype == np.int32 and r.path.shape[:2][0] == 24
    assert (r.decisions == r.steps).all()  # a flat planner decides every move
    assert r.value.shape == obstacles.shape and np.isfinite(r.value).all()
    for i in (0, 5, 17):
        one = vin_jax.plan(
            planner, obstacles[i], start=start[i], goal=goal[i]
        )  # its own default budget
        assert one.steps[0] == r.steps[i] and one.reached[0] == r.reached[i]
        np.testing.assert_array_equal(one.path[0, : r.steps[i] + 1], r.path[i, : r.steps[i] + 1])
    for i in range(len(start)):
        if not r.hit[i]:
            _legal_path(r.path[i], r.steps[i], obstacles[i])


def test_many_starts_share_one_plan_per_map_and_goal(maps):
    obstacles, goal, start = maps
    planner = _planner()
    starts = np.asarray([s for s in zip(*np.nonzero(~obstacles[0]), strict=True)], np.int32)
    r = vin_jax.plan(planner, obstacles[0], start=starts, goal=goal[0])
    assert len(r.steps) == len(starts)
    assert (r.value == r.value[0]).all()  # one value image: one (map, goal)
    at_goal = (starts == goal[0]).all(1)
    assert r.reached[at_goal].all() and (r.steps[at_goal] == 0).all()


def test_an_options_planner_counts_decisions_and_primitive_steps(maps):
    obstacles, goal, start = maps
    r = vin_jax.plan(_planner(options=True), obstacles, start=start, goal=goal)
    assert (r.decisions <= r.steps).all() and (r.decisions < r.steps).any()


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            lambda o, g, s: (o, g, _set(s, 3, (8, 0))),
            r"start: \(8, 0\) \(row 3\) is off the 8x8 grid",
        ),
        (lambda o, g, s: (o, _set(g, 2, (0, -1)), s), r"goal: \(0, -1\) \(row 2\) is off"),
        (lambda o, g, s: (o.astype(np.float32) / 2, g, s), r"obstacles: .*numbers\).* 0\.5 at"),
        (lambda o, g, s: (o.astype(np.complex64), g, s), r"obstacles: expected bool\[B, H, W\]"),
        (lambda o, g, s: (2 * o.astype(np.int32), g, s), r"0/1 numbers\), got int32.* 2 at"),
        (lambda o, g, s: (o[..., None], g, s), r"obstacles: .*a trailing channel axis of 1\?"),
        (lambda o, g, s: (o, g[:5], s), r"goal: a batch of 5 rows, expected 1 or 24"),
        (lambda o, g, s: (o, g.astype(np.float32), s), r"goal: expected int\[24, 2\]"),
    ],
)
def test_bad_inputs_are_clear_errors(maps, change, message):
    with pytest.raises(ValueError, match=message):
        o, g, s = change(*maps)
        vin_jax.plan(_planner(), o, start=s, goal=g)


def test_int_maps_plan_as_bool_maps(maps):
    obstacles, goal, start = maps
    a = vin_jax.plan(_planner(), obstacles, start=start, goal=goal)
    b = vin_jax.plan(_planner(), obstacles.astype(np.int8), start=start, goal=goal)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)


def _set(a, i, v):
    a = a.copy()
    a[i] = v
    return a


def test_a_start_on_an_obstacle_or_cut_off_is_refused():
    obstacles = np.zeros((1, 6, 6), bool)
    obstacles[0, :, 3] = True  # a wall cuts the map in two
    with pytest.raises(ValueError, match=r"start: \(0, 3\) \(row 0\) is on an obstacle"):
        vin_jax.plan(vin_jax.BFSPlanner(), obstacles, start=[[0, 3]], goal=[[0, 0]])
    with pytest.raises(ValueError, match=r"start: row 0 \(0, 5\) cannot reach its goal"):
        vin_jax.plan(_planner(), obstacles, start=[[0, 5]], goal=[[0, 0]])
    with pytest.raises(ValueError, match="planner: 'vin' is not a run folder"):
        vin_jax.plan("vin", obstacles, start=[[1, 0]], goal=[[0, 0]])
    with pytest.raises(ValueError, match="planner: expected a planner .* got int"):
        vin_jax.plan(3, obstacles, start=[[1, 0]], goal=[[0, 0]])


def test_plan_takes_a_restored_run_and_a_run_folder(maps, tmp_path):
    from vin_jax.data import building, datasets

    cfg = datasets.DatasetConfig(gridworld.GridWorldConfig(8, 8, 6), num_maps=4, pairs_per_map=2)
    ds = building.build_dataset(jax.random.key(0), cfg)
    model = vin.VINConfig(k=6, l_h=4, include_agent=False)
    train = vin_jax.TrainConfig(batch_size=4, epochs=1, eval_pairs=0)
    vin_jax.train_and_evaluate(
        model, train, ds, ds, run_dir=tmp_path / "r", extra_config={"data": cfg.to_dict()},
        progress=False,
    )  # fmt: skip
    obstacles, goal, start = maps
    run = vin_jax.restore_run(tmp_path / "r")
    planner = vin_jax.Planner.from_run(tmp_path / "r")
    assert planner.metadata["grid_shape"] == (8, 8) and not planner.options
    want = vin_jax.plan(planner, obstacles, start=start, goal=goal)
    for p in (run, tmp_path / "r", str(tmp_path / "r")):
        got = vin_jax.plan(p, obstacles, start=start, goal=goal)
        np.testing.assert_array_equal(got.steps, want.steps)
        np.testing.assert_array_equal(got.value, want.value)
    # A metacontroller run (its config says "actions": "options") plans with the grid options.
    meta = vin.VINConfig(k=6, l_h=4, l_q=24, num_actions=24, include_agent=False)
    params = vin_jax.models.make(meta).init(jax.random.key(0), (8, 8))
    options_run = dataclasses.replace(run, params=params, model_config=meta,
                                      config={**run.config, "actions": "options"})  # fmt: skip
    assert vin_jax.planners.as_planner(options_run).options


def test_plan_warns_when_the_paths_are_far_past_the_trained_horizon():
    planner = dataclasses.replace(_planner(), metadata={"grid_shape": (4, 4)})  # K rule: 6 moves
    obstacles = np.zeros((32, 32), bool)
    with pytest.warns(vin_jax.planners.HorizonWarning, match="paths of up to 31 moves"):
        vin_jax.plan(planner, obstacles, start=[[0, 0], [31, 0]], goal=[31, 31])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        vin_jax.plan(planner, obstacles, start=[[0, 0], [1, 0]], goal=[5, 5])  # 5 moves: no warning


def test_a_planners_horizon_is_its_metadatas_integer():
    planner = dataclasses.replace(_planner(), metadata={"grid_shape": (4, 4), "horizon": 40})
    assert planner.horizon() == 40  # the stated horizon, not the K rule's 6
    summary = {"size": 201, "maps": 4, "horizon": 40}  # a diagnostic's summary: its own key
    for bad in (summary, "40", 40.0, True, None):
        odd = dataclasses.replace(planner, metadata={"grid_shape": (4, 4), "horizon": bad})
        with pytest.raises(ValueError, match=r"metadata\['horizon'\].*horizon_diagnostic"):
            odd.horizon()


def test_plan_compiles_a_handful_of_shapes_for_batches_of_many_sizes(maps):
    from vin_jax.planners import core

    obstacles, goal, start = maps
    planner = _planner()
    vin_jax.plan(planner, obstacles, start=start, goal=goal, budget=16)
    before = core.compiled_shapes()
    for n in (9, 11, 13, 15, 16):  # 9-16 rows, 9-16 (map, goal) groups: one bucket of 16
        vin_jax.plan(planner, obstacles[:n], start=start[:n], goal=goal[:n], budget=16)
    assert core.compiled_shapes() <= before + 2


def test_the_rollout_length_is_bucketed_in_powers_of_two():
    from vin_jax.planners import rows

    ns = (0, 1, 8, 9, 16, 17, 33, 64, 65, 100, 1000)
    assert [rows.budget_bucket(n) for n in ns] == [8, 8, 8, 16, 16, 32, 64, 64, 128, 128, 1024]


def test_the_default_budget_compiles_one_rollout_per_octave_of_path_lengths():
    from vin_jax.planners import core

    planner = _planner()
    obstacles = np.zeros((16, 16), bool)
    r = vin_jax.plan(planner, obstacles, start=[0, 0], goal=[0, 9])  # 9 moves: budget 18, T = 32
    assert r.path.shape == (1, 33, 2)
    before = core.compiled_shapes()
    for d in range(10, 16):  # budgets 20-30: a new longest path each call, the same T
        r = vin_jax.plan(planner, obstacles, start=[0, 0], goal=[0, d])
        assert r.path.shape == (1, 33, 2) and r.length[0] == d
    assert core.compiled_shapes() == before
