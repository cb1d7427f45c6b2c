"""The conformance kit (:mod:`vin_jax.testing`) run on every registered model, the BFS expert,
every shipped planner, the generators and the option sets; and the kit itself catches breakage."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import vin_jax
from vin_jax import models, pretrained, testing
from vin_jax.core.moves import MOVES
from vin_jax.domains import bfs, four_rooms, gridworld
from vin_jax.models import cnn, gated_prop, mvprop, reactive_cnn, vin
from vin_jax.options.grid_options import GRID_OPTIONS
from vin_jax.planners import rules
from vin_jax.planners.any_map import ClusterOptions
from vin_jax.planners.rooms import FourRoomsOptions, RoomOptions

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
@pytest.mark.filterwarnings("ignore::vin_jax.planners.HorizonWarning")  # untrained: short k
def test_every_registered_model_is_a_conformant_planner(name):
    cfg = CONFIGS[name]
    params = models.make(cfg).init(jax.random.key(0), (8, 8))
    testing.check_planner(vin_jax.Planner(cfg, params), grid_shape=(8, 8), max_hits=1.0)


def test_an_options_metacontroller_and_the_bfs_expert_conform():
    cfg = vin.VINConfig(k=6, l_h=4, l_q=24, num_actions=24, include_agent=False)
    params = models.make(cfg).init(jax.random.key(0), (8, 8))
    planner = vin_jax.Planner(cfg, params, options=True)
    r = testing.check_planner(planner, grid_shape=(8, 8), max_hits=1.0)  # untrained
    assert (r.option_choices <= r.decisions).all()
    testing.check_planner(vin_jax.BFSPlanner(), min_success=1.0)


def _four_rooms_rows(size, n=8):
    cfg = four_rooms.FourRoomsConfig(size=size)
    m = jax.vmap(lambda k: four_rooms.generate(k, cfg))(jax.random.split(jax.random.key(5), n))
    return np.asarray(m.obstacles), np.asarray(m.start), np.asarray(m.goal)


@pytest.mark.parametrize("name", pretrained.names())
def test_every_shipped_planner_conforms_and_plans_optimally(name):
    planner = pretrained.load(name)
    options = getattr(planner, "options", None)
    if isinstance(options, RoomOptions):  # rooms worlds: the report's four rooms are 2x2
        rows = _four_rooms_rows(2 * options.room_size + 3)
        r = testing.check_planner(planner, rows)
        assert r.reached.mean() >= 0.75
    elif isinstance(options, FourRoomsOptions):
        rows = _four_rooms_rows(options.size)
        r = testing.check_planner(planner, rows)
        assert r.reached.mean() >= 0.75
    elif isinstance(options, ClusterOptions):  # any map: 16 fresh rows of 2x2 clusters
        side = 3 * options.clusters.size // 2  # padded to 2x2 clusters: borders crossed
        rows = testing.random_rows(jax.random.key(11), (side, side))
        r = testing.check_planner(planner, rows, min_success=0.75)
        assert r.reached.all() and not r.hit.any()
    elif rules.supported_rules(planner) != (rules.DEFAULT_RULE,):  # under its own rule
        ((corner_cutting, move_cost),) = rules.supported_rules(planner)
        o, s, g = testing.random_rows(jax.random.key(11), planner.metadata["grid_shape"], n=24)
        d = jax.vmap(lambda o, g, s: bfs.distance_map(o, g, corner_cutting)[s[0], s[1]])(o, g, s)
        keep = np.flatnonzero(np.asarray(d) < bfs.UNREACHABLE)[:16]  # joined under the rule
        testing.check_planner(
            planner, (o[keep], s[keep], g[keep]), min_success=0.75,
            corner_cutting=corner_cutting, move_cost=move_cost,
        )  # fmt: skip
    else:  # 16 fresh rows (not the kit's harder default rows: the longest of 64), no wall hit
        rows = testing.random_rows(jax.random.key(11), planner.metadata["grid_shape"])
        testing.check_planner(planner, rows, min_success=0.75)


def test_the_generators_and_option_sets_conform():
    testing.check_generator(gridworld.generate, gridworld.GridWorldConfig(height=8, width=8))
    testing.check_generator(four_rooms.generate, four_rooms.FourRoomsConfig(size=9, max_gaps=3))
    testing.check_option_set(GRID_OPTIONS, None, np.zeros((6, 6), bool))


@dataclasses.dataclass(frozen=True)
class North(vin_jax.BFSPlanner):
    """Always moves north."""

    def decide(self, maps, obstacles, positions, goals):
        return jnp.zeros(positions.shape[0], jnp.int32)


@dataclasses.dataclass(frozen=True)
class IntoWalls(vin_jax.BFSPlanner):
    """The BFS move, except next to a wall (or the grid's edge): a move into it."""

    def decide(self, maps, obstacles, positions, goals):
        b, (h, w) = positions.shape[0], obstacles.shape[-2:]
        nxt = positions[:, None, :] + jnp.asarray(MOVES)[None]
        off = (nxt < 0).any(-1) | (nxt[..., 0] >= h) | (nxt[..., 1] >= w)
        r, c = jnp.clip(nxt[..., 0], 0, h - 1), jnp.clip(nxt[..., 1], 0, w - 1)
        blocked = off | obstacles[jnp.arange(b)[:, None], r, c]
        best = super().decide(maps, obstacles, positions, goals)
        return jnp.where(blocked.any(-1), jnp.argmax(blocked, -1), best).astype(jnp.int32)


@dataclasses.dataclass(frozen=True)
class Nine(vin_jax.BFSPlanner):
    """Emits action 9 (the executor runs 0..7)."""

    def decide(self, maps, obstacles, positions, goals):
        return jnp.full(positions.shape[0], 9, jnp.int32)


@dataclasses.dataclass(frozen=True)
class Unregistered(vin_jax.BFSPlanner):
    """A planner of the protocol never registered as a pytree."""


for _cls in (North, IntoWalls, Nine):
    vin_jax.planners.register_planner(_cls, ())

BROKEN = [
    (North, r"^hit: \d+ of 16 rollouts end on a blocked move"),
    (IntoWalls, r"^hit: \d+ of 16 rollouts end on a blocked move"),
    (Nine, r"^actions: the planner emits action 9 at .* executor runs actions 0\.\.7"),
]


@pytest.mark.parametrize(("cls", "message"), BROKEN, ids=[c.__name__ for c, _ in BROKEN])
def test_the_kit_fails_a_broken_planner_whatever_min_success(cls, message):
    rows = testing.hard_rows(jax.random.key(2), (16, 16))
    o, s, g = rows
    r = vin_jax.plan(cls(), o, start=s, goal=g)
    testing.check_paths(r, o, start=s, goal=g)  # its paths stop before blocked moves: still legal
    for min_success in (None, 0.0):
        with pytest.raises(AssertionError, match=message):
            testing.check_planner(cls(), rows, min_success=min_success)
    with pytest.raises(AssertionError, match=message):
        testing.check_planner(cls())  # the default (harder) rows


def test_the_kits_default_rows_are_long_paths_on_larger_maps():
    rows = testing.hard_rows(jax.random.key(0), testing.DEFAULT_GRID)
    assert rows[0].shape == (16, 16, 16)
    o, s, g = rows
    longest = vin_jax.plan(vin_jax.BFSPlanner(), o, start=s, goal=g).length
    o, s, g = testing.random_rows(jax.random.key(0), (16, 16), 64)
    every = vin_jax.plan(vin_jax.BFSPlanner(), o, start=s, goal=g).length
    assert longest.min() >= np.median(every)


def test_an_unregistered_planner_dataclass_is_told_to_register():
    rows = testing.random_rows(jax.random.key(2), (8, 8), 2)
    with pytest.raises(AssertionError, match=r"^planner: Unregistered .*register_planner"):
        testing.check_planner(Unregistered(), rows)
    with pytest.raises(ValueError, match=r"^planner: Unregistered .*not a registered pytree"):
        vin_jax.plan(Unregistered(), rows[0], start=rows[1], goal=rows[2])


def test_the_kit_catches_a_retracing_plan_fn():
    planner = vin_jax.BFSPlanner()
    rows = testing.random_rows(jax.random.key(2), (8, 8))
    f = testing.plan_fn_traced_once(planner, 16)
    f(rows[0], start=rows[1], goal=rows[2])
    with pytest.raises(AssertionError, match="traced"):
        f(*(x[:4] for x in rows))  # another shape: a second trace
