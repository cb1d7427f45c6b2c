"""The four-rooms hierarchy as a planner: ``vin_jax.plan`` on a HierarchyPlanner (exact and
learned levels), its grouping, its input checks, its save/load through ``vin_jax.pretrained`` and
``experiments.export_hierarchy`` on a small run folder (9x9 maps, random parameters written as a
training run writes them, so that nothing here trains). Every plan runs 8 rows and a budget of
32 moves where it can, and every planner has the option cap 6: few compiled shapes."""

import dataclasses
import json

import jax
import numpy as np
import pytest

import vin_jax
from experiments import export_hierarchy
from vin_jax import pretrained
from vin_jax.data.datasets import layout_key
from vin_jax.domains import four_rooms as fr
from vin_jax.hierarchy import controllers as hier
from vin_jax.hierarchy import data as hd
from vin_jax.models import vin
from vin_jax.planners import core
from vin_jax.training import TrainConfig, checkpoints
from vin_jax.training.loop import make_run_config

# Compile-bound (small maps, many programs): 37 s optimised, 24 s without most optimisations.
pytestmark = pytest.mark.usefixtures("fast_compiles")

SIZE = 9
ROOMS = fr.FourRoomsConfig(size=SIZE, max_gaps=2)
# One pair and one sub-controller start per layout, as export_hierarchy regenerates the training
# layouts: the run's data and the held-out data share one compiled generator.
DATA = hd.DataConfig(ROOMS, num_maps=6, test_maps=6, pairs_per_map=1, sub_starts=1, seed=0)
CAP = 6
BUDGET = 32


def _random_params(init):
    """Random parameters in the shapes of ``init()`` (traced, not run: no compile)."""
    rng = np.random.default_rng(0)
    shapes = jax.eval_shape(init)
    return jax.tree.map(lambda s: (0.3 * rng.standard_normal(s.shape)).astype(s.dtype), shapes)


def _walls(gaps) -> np.ndarray:
    """The 9x9 four-rooms obstacles with gaps bool[4, 3] open (NumPy, no compile)."""
    m = SIZE // 2
    obstacles = np.zeros((SIZE, SIZE), bool)
    obstacles[[0, -1], :] = obstacles[:, [0, -1]] = obstacles[m, :] = obstacles[:, m] = True
    cells = fr.segment_cells(SIZE)[np.asarray(gaps, bool)]
    obstacles[cells[:, 0], cells[:, 1]] = False
    return obstacles


EXPERT = vin_jax.HierarchyPlanner.expert(SIZE, CAP)


def _write_level(folder, model_config, params, epoch: int) -> None:
    """A level's run folder as the training loop writes it: config.json and a checkpoint."""
    run_config = make_run_config(model_config, TrainConfig(), {"data": dataclasses.asdict(DATA)})
    folder.mkdir(parents=True)
    (folder / "config.json").write_text(json.dumps(run_config, indent=2))
    manager = checkpoints.Manager(folder / "checkpoints", run_config)
    manager.save(epoch, {"params": params, "step": np.int32(0)})
    manager.close()


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A four_rooms run folder (sub/, meta/, results.json) with untrained parameters."""
    out = tmp_path_factory.mktemp("four_rooms_run")
    sub_cfg = hier.sub_config(SIZE, l_h=4, impl="reference")
    meta_cfg = hier.meta_config(kernel_size=5, k=3, l_h=4)
    sub = _random_params(lambda: hier.init_subcontrollers(jax.random.key(1), sub_cfg, SIZE))
    sub["q_v"] = np.broadcast_to(np.asarray(hier.move_kernels(sub_cfg)), sub["q_v"].shape)
    meta = _random_params(lambda: vin.init(jax.random.key(2), meta_cfg, (SIZE, SIZE, 2)))
    _write_level(out / "sub", sub_cfg, sub, 3)
    _write_level(out / "meta", meta_cfg, meta, 2)
    (out / "results.json").write_text(json.dumps({"option_cap": CAP, "experiment": {}}))
    return out


@pytest.fixture(scope="module")
def learned(run_dir):
    return vin_jax.HierarchyPlanner.from_run(run_dir)


@pytest.fixture(scope="module")
def rows():
    """8 pairs on 4 layouts (one with a sealed wall segment): (obstacles, goal, start)."""
    gaps = [
        [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0]],
        [[0, 0, 0], [1, 0, 1], [0, 1, 0], [0, 0, 1]],  # segment 1 sealed
        [[1, 1, 0], [0, 0, 1], [1, 0, 0], [0, 1, 0]],
        [[0, 1, 0], [0, 1, 0], [0, 1, 0], [0, 1, 0]],
    ]
    obstacles = np.stack([_walls(g) for g in gaps for _ in range(2)])
    goal = np.array([[1, 1], [7, 7], [1, 7], [3, 2], [6, 6], [2, 3], [5, 1], [1, 5]], np.int32)
    start = np.array([[7, 6], [1, 2], [7, 1], [6, 7], [1, 1], [7, 7], [1, 7], [7, 5]], np.int32)
    return obstacles, goal, start


def _check_paths(r, obstacles, goal, start):
    """Every path starts at its start, moves one king step at a time onto free cells, ends at
    the goal when reached, and ``steps`` counts its moves (a blocked move counts, in place)."""
    assert (r.decisions >= 1).all() and (r.decisions <= r.steps).all()
    assert (r.path[:, 0] == start).all()
    for i in range(len(start)):
        p = r.path[i, : r.steps[i] + 1]
        d = np.abs(np.diff(p, axis=0))
        moved = d.any(1)
        assert (d.max(1) <= 1).all()
        assert not obstacles[i][p[:, 0], p[:, 1]].any()
        assert moved.sum() == r.steps[i] - int(r.hit[i])
        assert (r.path[i, r.steps[i] :] == p[-1]).all()  # frozen after the end
        if r.reached[i]:
            assert tuple(p[-1]) == tuple(goal[i]) and not r.hit[i]


def test_exact_hierarchy_reaches_every_goal_in_legal_moves(rows):
    obstacles, goal, start = rows
    r = vin_jax.plan(EXPERT, obstacles, start=start, goal=goal, budget=BUDGET)
    assert r.reached.all(), r
    assert (r.steps >= r.length).all() and (r.steps <= 2 * r.length + 2 * SIZE).all()
    assert (r.decisions >= 2).any()  # some pairs cross a room
    _check_paths(r, obstacles, goal, start)
    assert r.value.shape == (len(goal), SIZE, SIZE)
    assert (r.value[np.arange(len(goal)), goal[:, 0], goal[:, 1]] == 0).all()  # minus the cost


def test_learned_hierarchy_from_a_run_folder(run_dir, learned, rows):
    assert learned.options.size == SIZE and learned.option_cap == CAP
    assert learned.metadata["sub_epoch"] == 3 and learned.metadata["meta_epoch"] == 2
    obstacles, goal, start = rows
    r = vin_jax.plan(learned, obstacles, start=start, goal=goal, budget=BUDGET)
    _check_paths(r, obstacles, goal, start)
    assert np.isfinite(r.value).all() and r.value.shape == (len(goal), SIZE, SIZE)
    # The exact sub-controllers under the learned metacontroller: their paths are legal too.
    mixed = dataclasses.replace(learned, sub_config=None, sub_params=None)
    _check_paths(
        vin_jax.plan(mixed, obstacles, start=start, goal=goal, budget=BUDGET),
        obstacles,
        goal,
        start,
    )


def test_one_plan_per_map_and_goal_and_the_same_result_as_one_at_a_time(learned, rows, monkeypatch):
    obstacles, goal, _ = rows
    starts = np.array([[7, 7], [1, 3], [6, 2], [2, 6], [7, 1]], np.int32)
    planned = []
    real = core._prepare_cached_jit  # the hierarchy plans by map: prepare_map, then its goals

    def counting(planner, cache, obstacles, goals, *args, **kwargs):
        planned.append(goals.shape[0])
        return real(planner, cache, obstacles, goals, *args, **kwargs)

    monkeypatch.setattr(core, "_prepare_cached_jit", counting)
    for planner in (learned, EXPERT):
        planned.clear()
        many = vin_jax.plan(planner, obstacles[0], start=starts, goal=goal[0], budget=BUDGET)
        assert planned == [1]  # one (map, goal): one plan for every start
        for j, s in enumerate(starts):
            one = vin_jax.plan(planner, obstacles[0], start=s, goal=goal[0], budget=BUDGET)
            for field in ("reached", "steps", "decisions", "path", "hit", "value", "length"):
                np.testing.assert_array_equal(getattr(many, field)[j], getattr(one, field)[0])


def test_save_and_load_round_trip(learned, rows, tmp_path):
    obstacles, goal, start = rows
    for planner, name in ((learned, "learned"), (EXPERT, "exact")):
        pretrained.save(planner, name, None, {"trained_by": "a test"}, tmp_path)
        back = pretrained.load(name, tmp_path)
        assert isinstance(back, vin_jax.HierarchyPlanner) and back == planner
        assert back.metadata["trained_by"] == "a test" and back.metadata["grid_shape"] == (9, 9)
        for level in ("sub_params", "meta_params"):
            a, b = getattr(planner, level), getattr(back, level)
            assert jax.tree.structure(a) == jax.tree.structure(b)
            for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
                np.testing.assert_array_equal(np.asarray(x), y)
        r1, r2 = (
            vin_jax.plan(p, obstacles, start=start, goal=goal, budget=BUDGET)
            for p in (planner, back)
        )
        for x, y in zip(r1, r2, strict=True):
            np.testing.assert_array_equal(x, y)
    with pytest.raises(ValueError, match="grid_shape"):
        pretrained.save(learned, "bad", (8, 8), {}, tmp_path)
    assert isinstance(pretrained.load("vin20_2ch"), vin_jax.Planner)  # shipped files: unchanged


def test_bad_inputs_name_the_argument(learned, rows):
    obstacles, goal, start = rows
    with pytest.raises(ValueError, match=r"obstacles: expected bool\[B, 9, 9\] four-rooms maps"):
        vin_jax.plan(learned, np.zeros((1, 20, 20), bool), start=[1, 1], goal=[5, 5])
    with pytest.raises(ValueError, match=r"obstacles: expected bool .* 0\.5 at"):
        vin_jax.plan(
            learned, obstacles.astype(np.float32) / 2, start=start, goal=goal
        )  # 0/1 maps plan
    with pytest.raises(ValueError, match="start"):
        vin_jax.plan(learned, obstacles[0], start=[0, 0], goal=goal[0])  # on the outer wall
    other = obstacles[:1].copy()
    other[0, 1, 1] = True  # an obstacle inside a room
    with pytest.raises(ValueError, match="obstacles: row 0 is not a 9x9 four-rooms map"):
        vin_jax.plan(learned, other, start=[3, 3], goal=[2, 2])
    with pytest.raises(ValueError, match=r"goal: row 0 \(1, 4\) is a gap"):
        vin_jax.plan(learned, obstacles[0], start=start[0], goal=[1, 4])  # segment 1's open cell
    with pytest.raises(ValueError, match="budget"):
        vin_jax.plan(learned, obstacles, start=start, goal=goal, budget=0)
    with pytest.raises(ValueError, match="sub_config"):
        vin_jax.HierarchyPlanner.four_rooms(learned.sub_config, None, size=SIZE)
    with pytest.raises(ValueError, match="size"):
        vin_jax.HierarchyPlanner.expert(8)


def test_export_hierarchy_writes_the_planner_with_its_heldout_figure(run_dir, learned, tmp_path):
    argv = [str(run_dir), "--name", "rooms9", "--trained-by", "a test command", "--pairs", "6",
            "--seed", "7", "--folder", str(tmp_path)]  # fmt: skip
    assert export_hierarchy.main(argv) == 0
    spec = json.loads((tmp_path / "rooms9.json").read_text())
    assert spec["kind"] == "hierarchy" and (tmp_path / "rooms9.npz").is_file()
    meta = spec["metadata"]
    held = meta["heldout"]
    assert held["pairs"] == 6 and held["seed"] == 7
    assert 0 <= held["strict_success"] <= held["success"] <= 1
    assert held["decisions_per_pair"] >= 1
    assert meta["trained_by"] == "a test command" and "export_hierarchy" in meta["exported_by"]
    assert meta["date"] and meta["machine"] and meta["option_cap"] == CAP
    back = pretrained.load("rooms9", tmp_path)
    assert back == learned and back.metadata["heldout"] == held
    # The held-out layouts: none is one of the run's training layouts.
    obstacles, *_ = export_hierarchy.heldout_pairs(meta["train_data"], 6, 7)
    train = hd.layouts(hd.build(DATA).train)  # the run's training layouts
    assert len(train) > 1 and not {layout_key(o) for o in obstacles} & train
    with pytest.raises(SystemExit):
        export_hierarchy.main([*argv[:-4], "--seed", "0", "--folder", str(tmp_path)])  # the run's
