"""Bad input at the functional API's boundary is a clear error naming the argument, or (under
jit, where values are traced) the documented behaviour; never another cell's answer silently."""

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
]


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
