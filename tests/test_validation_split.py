"""The validation split (issue #18): held-out layouts distinct from the training and the test
layouts, built by the same code and deterministic, for the grid world (the dataset cache), the
four rooms (:func:`vin_jax.hierarchy.data.build_validation`) and Table 1 (carved out of the
training maps); the learning curves are measured on it (``curves_split`` in config.json), and
``--val-maps 0`` means none (the curves on the test split)."""

from __future__ import annotations

import dataclasses
import json
import logging

import jax
import numpy as np
import pytest

from experiments import four_rooms, gridworld, gridworld_options, vin_table1
from vin_jax.data import building, datasets
from vin_jax.data import io as data_io
from vin_jax.data import original as od
from vin_jax.data import table1 as t1
from vin_jax.domains import four_rooms as fr
from vin_jax.domains import gridworld as gw
from vin_jax.hierarchy import data as hd

pytestmark = pytest.mark.usefixtures("fast_compiles")


def _layouts(obstacles) -> set[bytes]:
    return {datasets.layout_key(o) for o in np.asarray(obstacles)}


def _same(a: datasets.Dataset, b: datasets.Dataset) -> bool:
    return all(
        np.array_equal(np.asarray(getattr(a, f)), np.asarray(getattr(b, f)))
        for f in datasets.FIELDS
    )


# --- grid world: the cached validation split ----------------------------------------------------


def test_gridworld_validation_layouts_are_new_and_deterministic(tmp_path):
    cfg = datasets.DatasetConfig(gw.GridWorldConfig(6, 6, 4), num_maps=16, pairs_per_map=2)
    train, test = data_io.load_or_build(cfg, tmp_path / "a", num_test_maps=4, progress=False)
    val = data_io.load_or_build_validation(cfg, 5, tmp_path / "a", num_test_maps=4, progress=False)
    assert val.num_maps == 5 and val.num_pairs == 10
    keys = _layouts(val.obstacles)
    assert len(keys) == 5  # distinct among themselves too
    assert not keys & _layouts(train.obstacles) and not keys & _layouts(test.obstacles)
    again = data_io.load_or_build_validation(  # built afresh in another cache: the same split
        cfg, 5, tmp_path / "b", num_test_maps=4, progress=False
    )
    assert _same(val, again)
    assert any((tmp_path / "a").glob("*-val5.npz")) and any((tmp_path / "b").glob("*-val5.npz"))


# --- four rooms -----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def rooms_data():
    rooms = fr.FourRoomsConfig(size=9, max_gaps=2)
    cfg = hd.DataConfig(rooms, num_maps=6, test_maps=6, pairs_per_map=2, sub_starts=2, seed=1)
    return cfg, hd.build(cfg, val_maps=3)


def test_four_rooms_validation_layouts_are_new_and_deterministic(rooms_data):
    cfg, data = rooms_data
    val = data.validation
    assert val.meta.path.num_maps == 3 and val.flat.num_pairs == 3 * cfg.pairs_per_map
    keys = hd.layouts(val)
    assert keys and not keys & hd.layouts(data.train) and not keys & hd.layouts(data.test)
    # The same code built it: every view of the split (sub-controllers, meta, flat) is there.
    assert len(val.sub.datasets) == len(data.train.sub.datasets)
    assert val.sub.obstacles.shape[1] == 3
    again = hd.build_validation(cfg, 3, hd.layouts(data.train) | hd.layouts(data.test))
    assert _same(again.flat, val.flat) and _same(again.meta.path, val.meta.path)
    assert hd.build(cfg).validation is None  # none unless asked for
    with pytest.raises(ValueError, match="val_maps"):
        hd.build(cfg, val_maps=0)


def test_four_rooms_training_layouts_and_a_heldout_split_without_building_the_training_pairs(
    rooms_data,
):
    cfg, data = rooms_data
    # The training split's walls, regenerated without solving its pairs (for fresh held-out pairs).
    assert hd.training_layouts(cfg, chunk=4) == hd.layouts(data.train)
    # The test stream of build(test_seed=...): the same maps, skipping the layouts given.
    fresh = hd.build(cfg, test_seed=9).test
    again = hd.heldout_split(cfg, cfg.test_maps, 9, hd.layouts(data.train))
    assert _same(again.flat, fresh.flat) and _same(again.meta.path, fresh.meta.path)
    assert not hd.layouts(again) & hd.layouts(data.train)


# --- Table 1: carved out of the training maps -----------------------------------------------------


def _maps_with_a_repeated_layout() -> datasets.Dataset:
    cfg = datasets.DatasetConfig(gw.GridWorldConfig(6, 6, 6), num_maps=10, pairs_per_map=2)
    ds = building.build_dataset(jax.random.key(0), cfg)
    obstacles = np.asarray(ds.obstacles).copy()
    obstacles[7] = obstacles[2]  # maps recur in the original files: a layout is held out whole
    return ds.replace(obstacles=obstacles)


def test_table1_carve_holds_out_whole_layouts_deterministically():
    ds = _maps_with_a_repeated_layout()  # 10 maps, 9 distinct layouts
    obstacles = np.asarray(ds.obstacles)
    excluded = {datasets.layout_key(obstacles[i]) for i in (0, 1, 3, 4)}  # say, test layouts
    train, val = t1.carve_validation(ds, 4, seed=3, exclude=excluded)  # 4 of the 5 others
    tk, vk = _layouts(train.obstacles), _layouts(val.obstacles)
    assert len(vk) == 4 and not tk & vk and not vk & excluded
    assert tk | vk == _layouts(obstacles)
    assert train.num_samples + val.num_samples == ds.num_samples  # every sample kept, once
    assert train.num_pairs + val.num_pairs == ds.num_pairs
    for part in (train, val):  # each pair keeps its own map, goal and samples
        assert (np.bincount(np.asarray(part.sample_pair)) == np.asarray(part.length)).all()
        assert np.asarray(part.pair_map).max() < part.num_maps
    repeated = datasets.layout_key(obstacles[2])  # maps 2 and 7: held out together, or neither
    counts = {sum(datasets.layout_key(o) == repeated for o in np.asarray(part.obstacles))
              for part in (train, val)}  # fmt: skip
    assert counts == {0, 2}
    again_train, again_val = t1.carve_validation(ds, 4, seed=3, exclude=excluded)
    assert _same(again_val, val) and _same(again_train, train)
    others = [t1.carve_validation(ds, 4, seed=s, exclude=excluded)[1] for s in range(4, 10)]
    assert any(_layouts(o.obstacles) != vk for o in others)  # the seed draws the layouts
    with pytest.raises(ValueError, match="val_maps"):
        t1.carve_validation(ds, 9, seed=3)  # 9 distinct layouts: none left to train on
    with pytest.raises(ValueError, match="val_maps"):
        t1.carve_validation(ds, 6, seed=3, exclude=excluded)  # only 5 are not excluded


def test_table1_validation_instances_score_like_the_test_files():
    """The held-out paths become test-file instances: the demonstration is the path's states."""
    cfg = datasets.DatasetConfig(
        gw.GridWorldConfig(8, 8, 10, wall_ring=True), num_maps=6, pairs_per_map=1
    )
    maps = building.build_dataset(jax.random.key(1), cfg)
    paths = t1.split_paths(t1.goal_paths(maps, starts=3, seed=0))  # 3 BFS paths to each goal
    assert paths.num_pairs == 6 * 3
    inst = t1.instances(paths)
    assert inst.num_instances == paths.num_pairs
    np.testing.assert_array_equal(inst.demo_length, inst.bfs_length)  # BFS demonstrations
    back = t1.test_dataset(inst)
    for f in ("position", "label", "distance", "sample_pair"):
        np.testing.assert_array_equal(getattr(back, f), getattr(paths, f))


def test_table1_validation_maps_are_neither_training_nor_test_maps(train8):
    # train8: an original-format training file (conftest), so no external data is needed
    exp = vin_table1.PRESETS["tiny"]
    test = od.load_test(8)
    train, info, val = vin_table1.splits(exp, "vin", 8, test)
    vk = _layouts(val.obstacles)
    assert len(vk) == exp.val_maps == info["validation"]["maps"]
    assert not vk & _layouts(train.obstacles) and not vk & _layouts(test.obstacles)
    full, _ = vin_table1.training_data(exp, "vin", 8)
    assert train.num_samples + val.num_samples == full.num_samples
    _, _, again = vin_table1.splits(exp, "vin", 8, test)
    assert _same(again, val)
    none = dataclasses.replace(exp, val_maps=0)
    assert none.val_maps is None and vin_table1.splits(none, "vin", 8, test)[2] is None


# --- the experiments: --val-maps, 0 means none ------------------------------------------------------


@pytest.mark.parametrize(
    "mod", [gridworld, four_rooms, vin_table1, gridworld_options], ids=lambda m: m.__name__
)
def test_val_maps_zero_means_none(mod):
    for preset in ("tiny", "quick", "paper"):
        assert mod.PRESETS[preset].val_maps >= 1  # every preset has a validation split
    exp, _, _ = mod.parse_args(["--preset", "tiny", "--val-maps", "0"])
    assert exp.val_maps is None
    assert dataclasses.replace(mod.PRESETS["tiny"], val_maps=0).val_maps is None
    with pytest.raises(ValueError, match="^val_maps:"):
        dataclasses.replace(mod.PRESETS["tiny"], val_maps=-1)


_TINY = ["--preset", "tiny", "--variants", "vin8", "--generalise", "--pictures", "false",
         "--epochs", "1"]  # fmt: skip


@pytest.fixture(scope="module")
def tiny_runs(tmp_path_factory):
    """Two one-epoch gridworld runs: with a 3-layout validation split, and with --val-maps 0."""
    root = tmp_path_factory.mktemp("val_runs")
    handlers, level = logging.getLogger().handlers[:], logging.getLogger().level
    try:
        with pytest.MonkeyPatch.context() as mp:
            mp.chdir(root)
            for out, val in (("val", "3"), ("none", "0")):
                argv = [*_TINY, "--val-maps", val, "--out", out, "--cache-dir", "my_cache"]
                assert gridworld.main(argv) == 0
    finally:  # the entry point configures logging (cli.setup_logging): put it back
        logging.getLogger().handlers[:] = handlers
        logging.getLogger().setLevel(level)
    return root


def test_the_curves_are_measured_on_the_validation_split(tiny_runs):
    results = json.loads((tiny_runs / "val" / "results.json").read_text())
    assert results["curves_split"] == "validation"
    assert results["data"]["validation"]["pairs"] == 3 * 2  # 3 layouts x 2 pairs
    config = json.loads((tiny_runs / "val" / "vin8" / "config.json").read_text())
    assert config["curves_split"] == "validation"
    (row,) = [json.loads(r) for r in (tiny_runs / "val" / "vin8" / "metrics.jsonl").open()]
    assert row["pairs"] == 6  # the curve point: the 6 validation pairs, not the 8 test pairs
    assert results["variants"]["vin8"]["final"]["pairs"] == 8  # the final figure: the test split
    assert "validation split" in (tiny_runs / "val" / "summary.md").read_text()


def test_val_maps_zero_puts_the_curves_on_the_test_split(tiny_runs):
    results = json.loads((tiny_runs / "none" / "results.json").read_text())
    assert results["curves_split"] == "test" and results["data"]["validation"] is None
    config = json.loads((tiny_runs / "none" / "vin8" / "config.json").read_text())
    assert config["curves_split"] == "test"


def test_cache_dir_puts_the_dataset_cache_under_the_given_folder(tiny_runs):
    cache = tiny_runs / "my_cache"
    names = sorted(p.name for p in cache.iterdir())
    assert any(n.endswith("-train.npz") for n in names)
    assert any(n.endswith("-test.npz") for n in names)
    assert any(n.endswith("-val3.npz") for n in names)
    assert not (tiny_runs / ".cache").exists()  # not the default folder
