"""The conformance kit (:mod:`vin_jax.testing`) run on every registered model, the BFS expert,
every shipped planner, the generators and the option sets; and the kit itself catches breakage."""

import dataclasses

import jax
import numpy as np
import pytest

import vin_jax
from vin_jax import models, pretrained, testing
from vin_jax.domains import four_rooms, gridworld
from vin_jax.models import cnn, gated_prop, mvprop, reactive_cnn, vin
from vin_jax.options.grid_options import GRID_OPTIONS
from vin_jax.planners.rooms import RoomsPlanner

# Compile-bound (small maps, many programs): 197 s optimised, 160 s without most optimisations.
pytestmark = pytest.mark.usefixtures("fast_compiles")

# One small config of every registered model (and the options metacontroller).
CONFIGS = {
    "VINConfig": vin.VINConfig(k=6, l_h=4, include_agent=False),
    "VINConfig-agent": vin.VINConfig(k=6, l_h=4, include_agent=True),
    "CNNConfig": cnn.CNNConfig(k=3, channels=4),
    "ReactiveCNNConfig": reactive_cnn.ReactiveCNNConfig(filters=(4, 4), pool_after=(0,)),
    "MVPropConfig": mvprop.MVPropConfig(l_h=4),
    "GatedPropConfig": gated_prop.GatedPropConfig(l_h=4),
}


def test_every_registered_model_has_a_config_here():
    assert {name.split("-")[0] for name in CONFIGS} == set(models.MODELS)


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_every_registered_model_is_a_conformant_planner(name):
    cfg = CONFIGS[name]
    params = models.make(cfg).init(jax.random.key(0), (8, 8))
    testing.check_planner(vin_jax.Planner(cfg, params))


def test_an_options_metacontroller_and_the_bfs_expert_conform():
    cfg = vin.VINConfig(k=6, l_h=4, l_q=24, num_actions=24, include_agent=False)
    params = models.make(cfg).init(jax.random.key(0), (8, 8))
    r = testing.check_planner(vin_jax.Planner(cfg, params, options=True))
    assert (r.option_choices <= r.decisions).all()
    testing.check_planner(vin_jax.BFSPlanner(), min_success=1.0)


def _four_rooms_rows(size, n=8):
    cfg = four_rooms.FourRoomsConfig(size=size)
    m = jax.vmap(lambda k: four_rooms.generate(k, cfg))(jax.random.split(jax.random.key(5), n))
    return np.asarray(m.obstacles), np.asarray(m.goal), np.asarray(m.start)


@pytest.mark.parametrize("name", pretrained.names())
def test_every_shipped_planner_conforms_and_plans_optimally(name):
    planner = pretrained.load(name)
    if isinstance(planner, RoomsPlanner):  # rooms worlds: the report's four rooms are 2x2
        rows = _four_rooms_rows(2 * planner.room_size + 3)
        r = testing.check_planner(planner, rows)
        assert r.reached.mean() >= 0.75
    elif isinstance(planner, vin_jax.HierarchyPlanner):
        rows = _four_rooms_rows(planner.size)
        r = testing.check_planner(planner, rows)
        assert r.reached.mean() >= 0.75
    else:
        testing.check_planner(planner, key=jax.random.key(11), min_success=0.75)


def test_the_generators_and_option_sets_conform():
    testing.check_generator(gridworld.generate, gridworld.GridWorldConfig(height=8, width=8))
    testing.check_generator(four_rooms.generate, four_rooms.FourRoomsConfig(size=9, max_gaps=3))
    testing.check_option_set(GRID_OPTIONS, None, np.zeros((6, 6), bool))


def test_the_kit_catches_a_planner_that_walks_into_walls():
    @dataclasses.dataclass(frozen=True)
    class Reckless(vin_jax.BFSPlanner):
        def decide(self, maps, obstacles, positions, goals):  # always east
            return 0 * positions[:, 0] + 2

    vin_jax.planners.register_planner(Reckless, ())
    rows = testing.random_rows(jax.random.key(2), (8, 8))
    obstacles, start, goal = rows
    r = vin_jax.plan(Reckless(), obstacles, start=start, goal=goal)
    testing.check_paths(
        r, obstacles, start=start, goal=goal
    )  # its paths stop before blocked moves: still legal
    with pytest.raises(AssertionError, match="strict success"):
        testing.check_planner(Reckless(), rows, min_success=0.9)


def test_the_kit_catches_a_retracing_plan_fn():
    planner = vin_jax.BFSPlanner()
    rows = testing.random_rows(jax.random.key(2), (8, 8))
    f = testing.plan_fn_traced_once(planner, 16)
    f(rows[0], start=rows[1], goal=rows[2])
    with pytest.raises(AssertionError, match="traced"):
        f(*(x[:4] for x in rows))  # another shape: a second trace
