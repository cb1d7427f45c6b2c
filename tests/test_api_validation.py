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
