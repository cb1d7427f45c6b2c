"""Bad input at the functional API's boundary is a clear error naming the argument, or (under
jit, where values are traced) the documented behaviour; never another cell's answer silently."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vin_jax.domains import bfs, gridworld
from vin_jax.models import vin

CFG = vin.VINConfig(k=3, l_h=4, l_q=8)


@pytest.fixture(scope="module")
def params():
    return vin.init(jax.random.key(0), CFG, (6, 6, CFG.in_channels))


@pytest.mark.parametrize("cell", [(6, 0), (0, -1), (-1, 3), (2, 6)])
def test_vin_apply_refuses_an_off_grid_position_naming_the_row(params, cell):
    obs = jnp.zeros((2, 6, 6, CFG.in_channels))
    pos = jnp.asarray([(1, 1), cell], jnp.int32)
    with pytest.raises(
        ValueError, match=rf"position: row 1 is \({cell[0]}, {cell[1]}\), off the 6x6"
    ):
        vin.apply(params, obs, pos, CFG)


def test_vin_apply_under_jit_clamps_a_traced_position_as_documented(params):
    obs = jax.random.normal(jax.random.key(1), (1, 6, 6, CFG.in_channels))
    f = jax.jit(lambda p, o, s: vin.apply(p, o, s, CFG).logits)
    edge = f(params, obs, jnp.asarray([[5, 2]], jnp.int32))
    off = f(params, obs, jnp.asarray([[9, 2]], jnp.int32))
    np.testing.assert_array_equal(np.asarray(edge), np.asarray(off))


def test_distance_map_checks_batched_concrete_goals():
    obstacles = np.zeros((3, 5, 5), bool)
    obstacles[2, 4, 4] = True
    goals = np.asarray([[0, 0], [1, 1], [4, 4]], np.int32)
    with pytest.raises(ValueError, match=r"goal: \(4, 4\) \(row 2\) is on an obstacle"):
        bfs.check_cell(obstacles, goals, "goal")
    with pytest.raises(ValueError, match=r"goal: \(0, 5\) is off the 5x5 grid"):
        bfs.distance_map(obstacles[0], jnp.asarray([0, 5], jnp.int32))
    with pytest.raises(ValueError, match=r"goal: \(4, 4\) is on an obstacle"):
        bfs.distance_map(obstacles[2], jnp.asarray([4, 4], jnp.int32))


def test_distance_map_under_vmap_gives_unreachable_everywhere_for_a_bad_goal_as_documented():
    obstacles = np.zeros((2, 5, 5), bool)
    obstacles[1, 2, 2] = True
    goals = jnp.asarray([[2, 2], [2, 2]], jnp.int32)
    dist = np.asarray(jax.vmap(bfs.distance_map)(jnp.asarray(obstacles), goals))
    assert dist[0, 2, 2] == 0 and (dist[0] < bfs.UNREACHABLE).all()
    assert (dist[1] == bfs.UNREACHABLE).all()


def test_generate_refuses_a_config_of_the_wrong_type():
    with pytest.raises(TypeError, match=r"config: expected a GridWorldConfig, got dict"):
        gridworld.generate(jax.random.key(0), config={"height": 8})


# --- the battery's bad API inputs, one row each: (id, a call, the argument the error names) ----
# A new public function's bad input joins this table: the test checks a ValueError whose message
# starts with the argument's name.


def _other_lh_params():
    return vin.init(jax.random.key(0), vin.VINConfig(k=3, l_h=7, l_q=8), (6, 6, 3))


def _apply_other_lh():
    obs, pos = jnp.zeros((1, 6, 6, CFG.in_channels)), jnp.zeros((1, 2), jnp.int32)
    vin.apply(_other_lh_params(), obs, pos, CFG)


def _registry_apply_other_lh_under_jit():
    from vin_jax import models

    obs, pos = jnp.zeros((1, 6, 6, CFG.in_channels)), jnp.zeros((1, 2), jnp.int32)
    jax.jit(models.make(CFG).apply)(_other_lh_params(), obs, pos)


def _apply_foreign_tree():
    obs, pos = jnp.zeros((1, 6, 6, CFG.in_channels)), jnp.zeros((1, 2), jnp.int32)
    vin.apply({"w": jnp.zeros(3)}, obs, pos, CFG)


def _goal_maps(goal, obstacle=None):
    obstacles = np.zeros((2, 5, 5), bool)
    if obstacle is not None:
        obstacles[(1, *obstacle)] = True
    bfs.goal_maps(obstacles, np.asarray([[0, 0], goal], np.int32))


def _pretrained_path():
    from vin_jax import pretrained

    pretrained.load("../pretrained/vin20_2ch")


def _original_folder(tmp_path):
    from vin_jax.data import original

    original.load_train(tmp_path)


BAD_API = [
    ("vin.apply, params of another l_h", _apply_other_lh, r"params: \['h'\]\['bias'\] has shape"),
    ("registry apply under jit", _registry_apply_other_lh_under_jit, r"params: \['h'\]"),
    ("vin.apply, a foreign tree", _apply_foreign_tree, r"params: not the parameters of"),
    (
        "goal_maps, goal off the grid",
        lambda: _goal_maps([5, 0]),
        r"goal: \(5, 0\) \(row 1\) is off",
    ),
    (
        "goal_maps, goal on an obstacle",
        lambda: _goal_maps([2, 3], (2, 3)),
        r"goal: \(2, 3\) \(row 1\) is on an obstacle",
    ),
    ("pretrained.load of a path", _pretrained_path, r"name: expected a planner's name"),
    ("model.init, a 0x0 grid", lambda: _init(jax.random.key(0), (0, 0)), r"grid_shape: expected"),
    ("model.init, a float size", lambda: _init(jax.random.key(0), (8, 8.5)), r"grid_shape: .*8\.5"),
    ("model.init, one size", lambda: _init(jax.random.key(0), (8,)), r"grid_shape: expected \(H"),
    ("model.init, an int key", lambda: _init(0, (8, 8)), r"key: expected a JAX PRNG key.*int 0"),
    ("model.init, a float key", lambda: _init(jnp.zeros(2), (8, 8)), r"key: expected a JAX PRNG"),
]


def _init(key, grid_shape):
    from vin_jax import models

    models.make(CFG).init(key, grid_shape)


@pytest.mark.parametrize(("call", "message"), [b[1:] for b in BAD_API], ids=[b[0] for b in BAD_API])
def test_a_bad_api_input_is_a_value_error_naming_the_argument(call, message):
    with pytest.raises(ValueError, match=f"^{message}"):
        call()


def test_load_train_of_a_folder_says_it_is_a_folder(tmp_path):
    with pytest.raises(ValueError, match=r"^path_or_size: .* is a folder, not a \.mat file"):
        _original_folder(tmp_path)


def test_is_free_cell_is_the_jittable_form_of_check_cell():
    obstacles = np.zeros((5, 5), bool)
    obstacles[2, 3] = True
    cells = jnp.asarray([[0, 0], [2, 3], [5, 0], [0, -1], [4, 4]], jnp.int32)
    got = jax.jit(jax.vmap(bfs.is_free_cell, in_axes=(None, 0)))(jnp.asarray(obstacles), cells)
    assert np.asarray(got).tolist() == [True, False, False, False, True]
    for cell, ok in zip(np.asarray(cells), np.asarray(got), strict=True):
        try:
            bfs.check_cell(obstacles, cell)
            assert ok
        except ValueError:
            assert not ok
    # The sentinel the jitted BFS gives for such a goal, which is_free_cell predicts.
    dist = jax.jit(bfs.distance_map)(jnp.asarray(obstacles), jnp.asarray([2, 3], jnp.int32))
    assert (np.asarray(dist) == bfs.UNREACHABLE).all()


# --- planning's inputs (issue 40): plan_fn checks dtypes at trace time, values where concrete ---

PCFG = vin.VINConfig(k=3, l_h=4, l_q=8, include_agent=False)


@pytest.fixture(scope="module")
def planner():
    import vin_jax

    return vin_jax.Planner(PCFG, vin_jax.models.make(PCFG).init(jax.random.key(0), (6, 6)))


def _rows(b=2):
    return np.zeros((b, 6, 6), bool), np.full((b, 2), 5, np.int32), np.zeros((b, 2), np.int32)


def _jit_plan(planner, obstacles, goal, start):
    import vin_jax

    return jax.jit(vin_jax.plan_fn(planner, max_steps=8))(obstacles, start=start, goal=goal)


def _eager_plan(planner, obstacles, goal, start):
    import vin_jax

    return vin_jax.plan_fn(planner, max_steps=8)(obstacles, start=start, goal=goal)


def _nan_map():
    o = np.zeros((2, 6, 6), np.float32)
    o[1, 2, 3] = np.nan
    return o


def _twos_map():
    o = np.zeros((2, 6, 6), np.float32)
    o[0, 1, 1] = 2.0
    return o


def _plan(planner, obstacles, goal, start):
    import vin_jax

    return vin_jax.plan(planner, obstacles, start=start, goal=goal)


o, g, s = _rows()
BAD_PLAN = [
    (
        "plan_fn jit, float goal",
        _jit_plan,
        (o, g.astype(np.float32), s),
        r"goal: expected an integer",
    ),
    ("plan_fn jit, float start", _jit_plan, (o, g, s + 0.5), r"start: expected an integer dtype"),
    ("plan_fn jit, bool start", _jit_plan, (o, g, s.astype(bool)), r"start: expected an integer"),
    ("plan_fn jit, complex map", _jit_plan, (o.astype(np.complex64), g, s), r"obstacles: expected"),
    ("plan_fn, NaN map cell", _eager_plan, (_nan_map(), g, s), r"obstacles: .* NaN at \(1, 2, 3\)"),
    ("plan_fn, a 2 in the map", _eager_plan, (_twos_map(), g, s), r"obstacles: .* 2\.0 at \(0, 1"),
    ("plan, NaN map cell", _plan, (_nan_map(), g, s), r"obstacles: .* NaN at \(1, 2, 3\)"),
    ("plan, a 2 in the map", _plan, (_twos_map(), g, s), r"obstacles: .* 2\.0 at \(0, 1, 1\)"),
    ("plan, float goal", _plan, (o, g.astype(float), s), r"goal: expected int\[2, 2\]"),
]
del o, g, s


@pytest.mark.parametrize(
    ("call", "args", "message"), [b[1:] for b in BAD_PLAN], ids=[b[0] for b in BAD_PLAN]
)
def test_a_bad_planning_input_is_a_value_error_naming_the_argument(planner, call, args, message):
    with pytest.raises(ValueError, match=f"^{message}"):
        call(planner, *args)


@pytest.mark.filterwarnings("ignore::vin_jax.planners.HorizonWarning")
def test_maps_of_0_1_numbers_plan_as_bool_maps(planner):
    import vin_jax

    o, g, s = _rows()
    o[:, 2, 1:5] = True
    want = vin_jax.plan(planner, o, start=s, goal=g)
    for dtype in (np.float32, np.int32, np.uint8):
        got = vin_jax.plan(planner, o.astype(dtype), start=s, goal=g)
        np.testing.assert_array_equal(got.path, want.path)
        jitted = _jit_plan(planner, jnp.asarray(o, dtype), g, s)
        np.testing.assert_array_equal(np.asarray(jitted.steps), want.steps)
    goal = jnp.asarray([5, 5], jnp.int32)
    for dtype in (np.int32, np.float32):
        np.testing.assert_array_equal(
            np.asarray(bfs.distance_map(o[0].astype(dtype), goal)),
            np.asarray(bfs.distance_map(o[0], goal)),
        )
    with pytest.raises(ValueError, match=r"^obstacles: .* 3 at \(0, 0\)"):
        bfs.distance_map(np.full((4, 4), 3, np.int32), goal)


def test_a_hand_built_planner_warns_past_its_configs_horizon(planner):
    import warnings

    import vin_jax

    assert planner.metadata == {} and planner.horizon() == PCFG.k
    with pytest.warns(vin_jax.planners.HorizonWarning, match=r"k=3 iterations.*about 3 moves"):
        vin_jax.plan(planner, np.zeros((12, 12), bool), start=[0, 0], goal=[11, 11])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        vin_jax.plan(
            planner, np.zeros((12, 12), bool), start=[0, 0], goal=[5, 5]
        )  # 5 moves: no warning
    free = vin_jax.Planner(
        vin.VINConfig(l_h=4, l_q=8, include_agent=False), planner.params
    )  # k None: the K rule of the planned maps
    assert free.horizon() is None and free.horizon((12, 12)) == 17


def _level_folder(tmp_path, key):
    run = tmp_path / key
    run.mkdir()
    (run / "config.json").write_text(json.dumps({"model": {}, "train": {}, key: 1}))
    return run


LEVELS = [
    ("windows", r"a rooms sub-controller \(a room-window policy over 8 moves \+ STOP\)"),
    ("supervision", r"the sub-controller of a four-rooms hierarchy"),
    ("mask_unavailable", r"the metacontroller of a four-rooms hierarchy"),
]


@pytest.mark.parametrize(("key", "what"), LEVELS, ids=[k for k, _ in LEVELS])
def test_a_hierarchy_level_folder_is_refused_as_a_planner_saying_what_it_is(tmp_path, key, what):
    import vin_jax

    run = _level_folder(tmp_path, key)
    with pytest.raises(ValueError, match=f"^planner: {run} is {what}.*, not a planner; "):
        vin_jax.plan(str(run), np.zeros((6, 6), bool), start=[0, 0], goal=[5, 5])
    with pytest.raises(ValueError, match=f"^planner: {run} is {what}"):
        vin_jax.Planner.from_run(run)


def test_a_rooms_run_folder_says_to_export_it(tmp_path):
    import vin_jax

    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "config.json").write_text("{}")
    with pytest.raises(ValueError, match=r"^planner: .* is a rooms run .*export_rooms"):
        vin_jax.plan(tmp_path, np.zeros((6, 6), bool), start=[0, 0], goal=[5, 5])


def test_model_init_takes_both_kinds_of_jax_keys():
    from vin_jax import models

    a = models.make(CFG).init(jax.random.key(0), (6, 6))
    b = models.make(CFG).init(jax.random.PRNGKey(0), np.array([6, 6]))
    assert jax.tree.structure(a) == jax.tree.structure(b)


def _four_rooms_run(tmp_path):
    for level in ("sub", "meta"):
        (tmp_path / level).mkdir()
        (tmp_path / level / "config.json").write_text("{}")
    (tmp_path / "results.json").write_text('{"experiment": {"size": 9}}')
    return tmp_path


def test_export_rooms_of_a_four_rooms_run_says_what_it_is(tmp_path, capsys):
    from experiments import export_rooms

    run = _four_rooms_run(tmp_path)
    with pytest.raises(ValueError, match=r"^run: .* is a four-rooms hierarchy run .*export_hier"):
        export_rooms.export(run, "x_rooms")
    with pytest.raises(SystemExit):
        export_rooms.main(["--run", str(run), "--name", "x_rooms"])
    assert "--run: " in capsys.readouterr().err
    (run / "meta" / "config.json").unlink()
    with pytest.raises(ValueError, match=r"^run: .*results\.json is not an experiments\.rooms"):
        export_rooms.export(run, "x_rooms")
