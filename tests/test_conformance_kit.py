"""The conformance kit over every generator, option set and executor of the library (issue 37,
item 6): one shared check each, as jumanji's and pgx's API tests run on every environment."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vin_jax import testing
from vin_jax.core import engine
from vin_jax.domains import block_maps, four_rooms, gridworld, rooms
from vin_jax.domains.families import mixture, pairs
from vin_jax.hierarchy import controllers, induced
from vin_jax.hierarchy import rooms_plan as rp
from vin_jax.options.grid_options import GRID_OPTIONS
from vin_jax.options.rollout import grid_executor

GENERATORS = {
    "gridworld": (gridworld.generate, gridworld.GridWorldConfig(height=8, width=8)),
    "four_rooms": (four_rooms.generate, four_rooms.FourRoomsConfig(size=9, max_gaps=3)),
    "rooms": (rooms.generate, rooms.RoomsConfig(rows=2, cols=2, room_size=3, max_doors=1)),
    "block_maps": (block_maps.generate_block_map, block_maps.BlockMapConfig()),
    **{f"family_{name}": (pairs.generate_map, cls()) for name, cls in mixture.FAMILIES.items()},
}


@pytest.mark.parametrize("name", sorted(GENERATORS))
def test_every_generator_conforms(name):
    generate, config = GENERATORS[name]
    testing.check_generator(generate, config)


def _four_rooms_case():
    fmap = four_rooms.generate(jax.random.key(3), four_rooms.FourRoomsConfig(size=9, max_gaps=3))
    plan = controllers.expert_plan(fmap)
    ex = controllers.four_rooms_executor(option_cap=16)
    return ex, plan, fmap.obstacles, fmap.start, fmap.goal


def _rooms_case():
    m = rooms.generate(jax.random.key(4), rooms.RoomsConfig(2, 2, 3, 1))
    spec = induced.OptionSpec(2, 2, 3, "door", 2)
    win = induced.room_windows(m.obstacles, m.goal, spec)
    plan = rp.smdp_plan(induced.expert_actions(win), win, m.goal, spec)
    ex = rp.rooms_executor("door", 2, 16)
    return ex, rp.rollout_context(plan, spec), m.obstacles, m.start, m.goal


def _grid_case(executor):
    m = gridworld.generate(jax.random.key(5), gridworld.GridWorldConfig(height=8, width=8))
    return executor, None, m.obstacles, m.start, m.goal


EXECUTORS = {
    "moves": lambda: _grid_case(engine.MOVES_ONLY),
    "moves_no_corner_cutting": lambda: _grid_case(engine.Executor(corner_cutting=False)),
    "grid_options": lambda: _grid_case(grid_executor()),
    "four_rooms": _four_rooms_case,
    "rooms": _rooms_case,
}


@pytest.mark.parametrize("name", ["four_rooms", "grid_options", "rooms"])
def test_every_option_set_conforms(name):
    ex, ctx, obstacles, _, _ = EXECUTORS[name]()
    testing.check_option_set(ex.option_set, ctx, np.asarray(obstacles))


def test_the_option_set_cases_are_every_executor_with_options():
    with_options = {n for n, case in EXECUTORS.items() if case()[0].option_set is not None}
    assert with_options == {"four_rooms", "grid_options", "rooms"}


@pytest.mark.parametrize("name", sorted(EXECUTORS))
def test_every_executor_keeps_random_rollouts_legal(name):
    """A random policy over the executor's actions: every step a legal move into a free cell
    (a blocked move ends the rollout in place), frozen after its end, the outcome flags
    exclusive."""
    ex, ctx, obstacles, start, goal = EXECUTORS[name]()
    n, t = 16, 24
    keys = jax.random.split(jax.random.key(6), n)

    def run(key):
        table = jax.random.randint(key, (t,), 0, ex.num_actions)

        def policy(o, position, g):
            return table[(position[0] * 7 + position[1]) % t]

        return engine.rollout(policy, obstacles, start, goal, t, ex, ctx)

    tr = jax.device_get(jax.jit(jax.vmap(run))(keys))
    obs = np.asarray(obstacles)
    for i in range(n):
        p, steps = tr.positions[i], int(tr.steps[i])
        assert not obs[p[:, 0], p[:, 1]].any(), f"row {i} enters an obstacle"
        assert (np.abs(np.diff(p, axis=0)).max(-1) <= 1).all(), f"row {i} jumps"
        assert (p[steps:] == p[steps]).all(), f"row {i} moves after its end"
        ends = [bool(tr.reached[i]), bool(tr.hit[i]), bool(tr.strayed[i]), bool(tr.stuck[i])]
        assert sum(ends) <= 1, f"row {i}: outcomes {ends}"
        if tr.reached[i]:
            assert tuple(p[steps]) == tuple(np.asarray(goal)), f"row {i} reached elsewhere"


def test_the_option_set_check_catches_a_move_out_of_range():
    bad = GRID_OPTIONS.__class__(
        GRID_OPTIONS.num_options,
        GRID_OPTIONS.max_steps,
        GRID_OPTIONS.initiation,
        lambda ctx, o, pos, t: jnp.int32(9),
        GRID_OPTIONS.termination,
        GRID_OPTIONS.names,
    )
    with pytest.raises(AssertionError, match="outside"):
        testing.check_option_set(bad, None, np.zeros((6, 6), bool))
