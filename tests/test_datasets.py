"""Dataset building, the train/test split, views, and the .npz format (vin_jax.data.datasets)."""

import dataclasses
import json
import logging
import os
import time
import zipfile

import jax
import numpy as np
import pytest
from dataset_helpers import check_dataset

from vin_jax.data import building, datasets, views
from vin_jax.data import io as dataset_io
from vin_jax.data.datasets import DatasetConfig
from vin_jax.domains.gridworld import GridWorldConfig

GRID = GridWorldConfig(height=7, width=9, max_obstacles=20, corner_cutting=False)
CONFIG = DatasetConfig(grid=GRID, num_maps=30, pairs_per_map=4, seed=3)


@pytest.fixture(scope="module")
def splits():
    return building.build_train_test(CONFIG, num_test_maps=20, chunk_maps=16)


def _check_dataset(ds, config):
    shape = (config.grid.height, config.grid.width)
    check_dataset(ds, config.num_maps, config.pairs_per_map, shape, config.grid.corner_cutting)


def test_every_sample_is_on_an_optimal_path(splits):
    _check_dataset(splits.train, CONFIG)
    _check_dataset(splits.test, building.held_out_config(CONFIG, 20))


def test_dtypes_match_the_layout(splits):
    for f, (dtype, shape) in dataset_io._SPEC.items():
        a = getattr(splits.train, f)
        assert a.dtype == dtype and a.ndim == len(shape), f


def test_layouts_unique_and_test_disjoint_from_train(splits):
    train = {datasets.layout_key(o) for o in splits.train.obstacles}
    test = {datasets.layout_key(o) for o in splits.test.obstacles}
    assert len(train) == splits.train.num_maps and len(test) == splits.test.num_maps
    assert not train & test


def test_duplicates_are_dropped_and_counted():
    # 3x3 with <= 2 obstacles: 46 layouts, a third of the candidates empty.
    grid = GridWorldConfig(height=3, width=3, max_obstacles=2)
    cfg = DatasetConfig(grid=grid, num_maps=12, pairs_per_map=1, seed=0)
    s = building.build_train_test(cfg, num_test_maps=12, chunk_maps=16)
    train = [datasets.layout_key(o) for o in s.train.obstacles]
    test = [datasets.layout_key(o) for o in s.test.obstacles]
    assert len(set(train)) == 12 and len(set(test)) == 12 and not set(train) & set(test)
    assert s.dropped_train > 0 and s.dropped_test > 0
    # The kept maps are the first distinct candidates: regenerate the candidates independently.
    key = jax.random.fold_in(jax.random.key(0), 0)
    loose = building.build_dataset(
        key, dataclasses.replace(cfg, num_maps=12 + s.dropped_train), unique=False, chunk_maps=16
    )
    firsts = list(dict.fromkeys(datasets.layout_key(o) for o in loose.obstacles))
    assert firsts[:12] == train


def test_too_few_layouts_raises():
    grid = GridWorldConfig(height=3, width=3, max_obstacles=2)  # 46 layouts
    cfg = DatasetConfig(grid=grid, num_maps=47, pairs_per_map=1)
    with pytest.raises(ValueError, match="distinct layouts"):
        building.build_dataset(jax.random.key(0), cfg, chunk_maps=16)


def test_deterministic_and_independent_of_chunk_size(splits):
    # Map i comes from fold_in(key, i): a shorter build is a prefix, whatever the chunking.
    key = jax.random.fold_in(jax.random.key(CONFIG.seed), 0)
    short = building.build_dataset(
        key, dataclasses.replace(CONFIG, num_maps=9), unique=False, chunk_maps=16
    )
    firsts = list(dict.fromkeys(datasets.layout_key(o) for o in short.obstacles))
    train = [datasets.layout_key(o) for o in splits.train.obstacles]
    assert train[: len(firsts)] == firsts
    first_map = splits.train.pair_map < 1
    np.testing.assert_array_equal(short.start[:4], splits.train.start[first_map])
    again = building.build_train_test(CONFIG, num_test_maps=20, chunk_maps=16)
    for f in datasets.FIELDS:
        np.testing.assert_array_equal(getattr(again.train, f), getattr(splits.train, f))
        np.testing.assert_array_equal(getattr(again.test, f), getattr(splits.test, f))
    other = building.build_train_test(dataclasses.replace(CONFIG, seed=4), 20, chunk_maps=16)
    assert not np.array_equal(other.train.obstacles, splits.train.obstacles)


def test_pair_paths(splits):
    ds = splits.train
    positions, labels, optimal, mask = views.pair_paths(ds)
    p, L = mask.shape
    assert p == ds.num_pairs and L == ds.length.max()
    assert positions.dtype == np.int32 and labels.dtype == np.int32
    assert optimal.dtype == np.bool_ and mask.dtype == np.bool_
    for i in range(p):
        rows = np.flatnonzero(ds.sample_pair == i)
        n = len(rows)
        assert mask[i].sum() == n and mask[i, :n].all()
        np.testing.assert_array_equal(positions[i, :n], ds.position[rows])
        np.testing.assert_array_equal(labels[i, :n], ds.label[rows])
        np.testing.assert_array_equal(optimal[i, :n], ds.optimal[rows])
        assert (labels[i, n:] == -1).all() and not optimal[i, n:].any()
        assert (positions[i, n:] == ds.goal[i]).all()


def test_select_pairs_keeps_each_pairs_samples_and_subsample_stays_within_n(splits):
    train = splits[0]
    pairs = np.array([7, 2, 11])
    sub = views.select_pairs(train, pairs)
    assert sub.num_pairs == 3
    for new, old in enumerate(np.sort(pairs)):
        want = np.flatnonzero(np.asarray(train.sample_pair) == old)
        got = np.flatnonzero(np.asarray(sub.sample_pair) == new)
        np.testing.assert_array_equal(
            np.asarray(sub.position)[got], np.asarray(train.position)[want]
        )
        np.testing.assert_array_equal(np.asarray(sub.label)[got], np.asarray(train.label)[want])
        assert int(sub.pair_map[new]) == int(train.pair_map[old])
        np.testing.assert_array_equal(sub.goal[new], train.goal[old])
    n = train.num_samples // 3
    small = views.subsample_pairs(train, n, seed=0)
    assert 0 < small.num_samples <= n
    counts = np.bincount(np.asarray(small.sample_pair), minlength=small.num_pairs)
    np.testing.assert_array_equal(counts, np.asarray(small.length))  # whole paths kept
    assert views.subsample_pairs(train, None, seed=0) is train
    again = views.subsample_pairs(train, n, seed=0)
    np.testing.assert_array_equal(np.asarray(again.start), np.asarray(small.start))


def test_summary(splits):
    ds = splits.train
    s = views.summary(ds)
    counts = ds.obstacles.sum((1, 2))
    assert (s["maps"], s["pairs"], s["samples"]) == (30, 120, ds.length.sum())
    assert s["max_length"] == ds.length.max()
    assert s["mean_length"] == pytest.approx(ds.length.mean())
    assert s["obstacles"] == {"min": counts.min(), "mean": counts.mean(), "max": counts.max()}
    hist = s["length_histogram"]
    assert sum(hist) == 120 and all(hist[k] == (ds.length == k).sum() for k in range(len(hist)))


def test_to_jax(splits):
    ds = views.to_jax(splits.train)
    assert isinstance(ds.label, jax.Array)
    np.testing.assert_array_equal(np.asarray(ds.position), splits.train.position)


def test_config_validation():
    with pytest.raises(ValueError, match="num_maps"):
        DatasetConfig(num_maps=0)
    with pytest.raises(ValueError, match="pairs_per_map"):
        DatasetConfig(pairs_per_map=2.0)
    with pytest.raises(ValueError, match="seed"):
        DatasetConfig(seed=-1)
    with pytest.raises(ValueError, match="grid"):
        DatasetConfig(grid={"height": 20})
    with pytest.raises(ValueError, match="num_test_maps"):
        building.held_out_config(CONFIG, 0)
    with pytest.raises(ValueError, match="key"):
        building.build_dataset(0, CONFIG)
    assert DatasetConfig.from_dict(CONFIG.to_dict()) == CONFIG
    with pytest.raises(ValueError, match="config"):
        DatasetConfig.from_dict({"num_maps": 3})


# --- save / load -----------------------------------------------------------------------------


def test_save_load_round_trip(splits, tmp_path):
    path = tmp_path / "train.npz"
    dataset_io.save_dataset(path, splits.train, CONFIG, "train", splits.dropped_train)
    ds = dataset_io.load_dataset(path, expected_config=CONFIG)
    for f in datasets.FIELDS:
        a, b = getattr(ds, f), getattr(splits.train, f)
        assert a.dtype == b.dtype
        np.testing.assert_array_equal(a, b)
    meta = dataset_io.read_meta(path)
    assert meta["split"] == "train" and meta["dropped"] == splits.dropped_train
    assert not hasattr(datasets, "load_dataset")  # I/O lives in vin_jax.data.io only (no cycle)


def _rewrite(path, **changes):
    with np.load(path) as z:
        data = {k: z[k] for k in z.files}
    for k, v in changes.items():
        if v is None:
            del data[k]
        else:
            data[k] = v
    np.savez(path, **data)


@pytest.fixture
def saved(splits, tmp_path):
    path = str(tmp_path / "ds.npz")
    dataset_io.save_dataset(path, splits.train, CONFIG, "train")
    return path


def test_load_rejects_stale_config(saved):
    with pytest.raises(ValueError, match="stale"):
        dataset_io.load_dataset(saved, dataclasses.replace(CONFIG, seed=9))


def test_load_rejects_truncated_file(saved):
    with open(saved, "rb") as f:
        data = f.read()
    with open(saved, "wb") as f:
        f.write(data[: len(data) // 2])
    with pytest.raises(ValueError, match="truncated"):
        dataset_io.load_dataset(saved)


def test_load_rejects_missing_file(tmp_path):
    with pytest.raises(ValueError, match="no such"):
        dataset_io.load_dataset(tmp_path / "nope.npz")


def test_load_rejects_missing_key(saved):
    _rewrite(saved, label=None)
    with pytest.raises(ValueError, match=r"missing \['label'\]"):
        dataset_io.load_dataset(saved)


def test_load_rejects_wrong_dtype(saved, splits):
    _rewrite(saved, distance=splits.train.distance.astype(np.int64))
    with pytest.raises(ValueError, match="distance: expected dtype int32"):
        dataset_io.load_dataset(saved)


def test_load_rejects_wrong_shape(saved, splits):
    _rewrite(saved, optimal=splits.train.optimal[:-1])
    with pytest.raises(ValueError, match="optimal: dimension S"):
        dataset_io.load_dataset(saved)


def test_load_rejects_inconsistent_index(saved, splits):
    _rewrite(saved, sample_pair=np.sort(splits.train.sample_pair[::-1] * 0))
    with pytest.raises(ValueError, match="sample_pair"):
        dataset_io.load_dataset(saved)


def test_load_rejects_other_format_version(saved):
    _rewrite(saved, format_version=np.int64(dataset_io.FORMAT_VERSION + 1))
    with pytest.raises(ValueError, match="format_version"):
        dataset_io.load_dataset(saved)


def test_load_rejects_not_a_zip(tmp_path):
    path = tmp_path / "junk.npz"
    path.write_bytes(b"not a zip at all")
    with pytest.raises(ValueError, match="not a readable"):
        dataset_io.load_dataset(path)
    assert not zipfile.is_zipfile(path)


def test_progress_goes_to_the_logger_not_stderr(caplog, capsys):
    cfg = dataclasses.replace(CONFIG, num_maps=4)
    with caplog.at_level(logging.INFO, logger="vin_jax.data.building"):
        building.build_train_test(cfg, num_test_maps=3, chunk_maps=16, progress=True)
    messages = [r.getMessage() for r in caplog.records if r.name == "vin_jax.data.building"]
    assert any(m.startswith("train: 4/4 (100%), ") and "maps/s" in m for m in messages), messages
    assert any(m.startswith("test: 3/3 (100%), ") for m in messages), messages
    assert capsys.readouterr().err == ""
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="vin_jax.data.building"):
        building.build_train_test(cfg, num_test_maps=3, chunk_maps=16, progress=False)
    assert not [r for r in caplog.records if r.name == "vin_jax.data.building"]


def test_load_or_build_caches(tmp_path, monkeypatch, splits, caplog):
    cfg = dataclasses.replace(CONFIG, num_maps=6)
    kw = dict(num_test_maps=5, progress=False, chunk_maps=16)
    train, test = dataset_io.load_or_build(cfg, str(tmp_path), **kw)
    assert (train.num_maps, test.num_maps) == (6, 5)
    train_path, test_path = dataset_io.cache_paths(cfg, 5, str(tmp_path))
    assert os.path.isfile(train_path) and os.path.isfile(test_path)

    def fail(*a, **k):
        raise AssertionError("rebuilt although cached")

    monkeypatch.setattr(dataset_io, "build_train_test", fail)
    train2, test2 = dataset_io.load_or_build(cfg, str(tmp_path), **kw)
    np.testing.assert_array_equal(train2.label, train.label)
    np.testing.assert_array_equal(test2.obstacles, test.obstacles)
    # Another config (or test size) is another cache entry.
    assert dataset_io.cache_key(cfg, 5) != dataset_io.cache_key(cfg, 6)
    assert dataset_io.cache_key(cfg) != dataset_io.cache_key(dataclasses.replace(cfg, seed=0))
    # A corrupt entry is rebuilt.
    monkeypatch.undo()
    with open(test_path, "wb") as f:
        f.write(b"garbage")
    with caplog.at_level(logging.WARNING, logger="vin_jax.data.io"):
        _, test3 = dataset_io.load_or_build(cfg, str(tmp_path), **kw)
    assert any("cache unusable, rebuilding" in r.getMessage() for r in caplog.records)
    np.testing.assert_array_equal(test3.obstacles, test.obstacles)
    assert dataset_io.load_dataset(test_path).num_maps == 5


def test_the_cache_location_comes_from_the_environment(tmp_path, monkeypatch):
    cfg = dataclasses.replace(CONFIG, num_maps=6)
    monkeypatch.setenv(dataset_io.CACHE_ENV, str(tmp_path / "env_cache"))
    train_path, _ = dataset_io.cache_paths(cfg, 5)
    assert train_path.startswith(str(tmp_path / "env_cache") + os.sep)
    monkeypatch.delenv(dataset_io.CACHE_ENV)
    assert dataset_io.cache_paths(cfg, 5)[0].startswith(dataset_io.DEFAULT_CACHE_DIR)
    # An explicit folder wins over the environment.
    monkeypatch.setenv(dataset_io.CACHE_ENV, str(tmp_path / "env_cache"))
    assert dataset_io.cache_paths(cfg, 5, str(tmp_path / "flag"))[0].startswith(
        str(tmp_path / "flag")
    )


def _shift_label(d):
    label = d["label"].copy()
    label[5] = (label[5] + 1) % 8  # in range: only the content check can see it
    return {"label": label}


def _block_a_path_cell(d):
    obstacles = d["obstacles"].copy()
    r, c = d["position"][2]  # a path cell of map 0 becomes an obstacle
    obstacles[d["pair_map"][d["sample_pair"][2]], r, c] = True
    return {"obstacles": obstacles}


def _clear_the_maps(d):
    return {"obstacles": np.zeros_like(d["obstacles"])}  # shortcuts: the distances are too long


def _flip_optimal(d):
    optimal = d["optimal"].copy()
    optimal[7] = ~optimal[7]
    return {"optimal": optimal}


def _move_start(d):
    start = d["start"].copy()
    start[1] = d["position"][0]  # pair 1 now claims pair 0's first cell
    return {"start": start}


def _move_goal(d):
    goal = d["goal"].copy()
    goal[0] = d["position"][1]  # a cell of the path itself
    return {"goal": goal}


# (what is changed, the rewrite, what the error must say): each a well-formed file (keys, dtypes,
# shapes and index arrays intact), written over the saved one with its meta untouched.
TAMPERED = [
    ("label", _shift_label, r"label\[5\] = \d \(\w+\) moves from"),
    (
        "distance + 1",
        lambda d: {"distance": d["distance"] + 1},
        r"distance\[0\] = \d+, but the BFS",
    ),
    (
        "distance - 1",
        lambda d: {"distance": d["distance"] - 1},
        r"distance\[0\] = \d+, but the BFS",
    ),
    ("an obstacle on a path", _block_a_path_cell, r"not a legal move on map"),
    ("no obstacles", _clear_the_maps, r"(distance|optimal|label)\[\d+\]"),
    ("optimal", _flip_optimal, r"optimal\[7\] = .*but the BFS's optimal moves"),
    ("start", _move_start, r"start\[1\] = .* is not its path's first position"),
    ("goal", _move_goal, r"label\[\d+\] = .*not to the next cell of its path"),
    ("off the grid", lambda d: {"goal": d["goal"] + 100}, r"goal\[0\] = .* is off the 7x9 grid"),
]


@pytest.mark.parametrize(("what", "change", "message"), TAMPERED, ids=[t[0] for t in TAMPERED])
def test_a_tampered_file_is_refused_whatever_its_digest(saved, what, change, message):
    with np.load(saved) as z:
        data = {k: z[k] for k in z.files}
    _rewrite(saved, **change(data))
    with pytest.raises(ValueError, match=message) as e:
        dataset_io.load_dataset(saved, CONFIG)
    assert str(e.value).startswith(saved)


def test_save_refuses_a_dataset_that_fails_its_own_checks(splits, tmp_path):
    label = np.asarray(splits.train.label).copy()
    label[3] = (label[3] + 4) % 8
    bad = dataclasses.replace(splits.train, label=label)
    with pytest.raises(ValueError, match=r"^ds: label\[3\]"):
        dataset_io.save_dataset(tmp_path / "d.npz", bad, CONFIG)
    assert not (tmp_path / "d.npz").exists()
    with pytest.raises(ValueError, match="^labels: expected one of"):
        dataset_io.save_dataset(tmp_path / "d.npz", splits.train, CONFIG, labels="bfs")
    with pytest.raises(ValueError, match="^corner_cutting: True, but config"):
        dataset_io.save_dataset(tmp_path / "d.npz", splits.train, CONFIG, corner_cutting=True)
    # The data's move rule matters: CONFIG forbids corner cutting, so its optimal moves differ.
    with pytest.raises(ValueError, match=r"^ds: (distance|optimal)\["):
        dataset_io.save_dataset(tmp_path / "d.npz", splits.train, corner_cutting=True)


def test_a_tampered_cache_entry_is_rebuilt_and_the_digest_still_guards_valid_edits(
    tmp_path, caplog
):
    cfg = dataclasses.replace(CONFIG, num_maps=6)
    kw = dict(num_test_maps=5, progress=False, chunk_maps=16)
    train, _ = dataset_io.load_or_build(cfg, str(tmp_path), **kw)
    train_path, _ = dataset_io.cache_paths(cfg, 5, str(tmp_path))
    # Changed labels, the digest file rewritten to match: refused by the content check.
    _rewrite(train_path, label=(np.asarray(train.label) + 1) % 8)
    manifest = dataset_io._manifest_path(train_path)
    with open(manifest) as f:
        digests = json.load(f)
    digests["train"] = dataset_io.file_digest(train_path)
    with open(manifest, "w") as f:
        json.dump(digests, f)
    with pytest.raises(ValueError, match=r"label\[0\]"):
        dataset_io.load_dataset(train_path, cfg)
    with caplog.at_level(logging.WARNING, logger="vin_jax.data.io"):
        again, _ = dataset_io.load_or_build(cfg, str(tmp_path), **kw)
    assert any("cache unusable, rebuilding" in r.getMessage() for r in caplog.records)
    np.testing.assert_array_equal(again.label, train.label)
    # A re-save that passes the content checks but differs (another meta) fails the digest.
    caplog.clear()
    meta = dataset_io.read_meta(train_path)
    dataset_io.save_dataset(train_path, train, cfg, meta["split"], meta["dropped"] + 1)
    assert dataset_io.load_dataset(train_path, cfg).num_maps == 6  # well-formed and correct
    with caplog.at_level(logging.WARNING, logger="vin_jax.data.io"):
        dataset_io.load_or_build(cfg, str(tmp_path), **kw)
    assert any("content differs from the digest" in r.getMessage() for r in caplog.records)


def test_a_killed_write_leaves_no_temporary_file_behind(tmp_path):
    cfg = dataclasses.replace(CONFIG, num_maps=6)
    kw = dict(num_test_maps=5, progress=False, chunk_maps=16)
    train_path, _ = dataset_io.cache_paths(cfg, 5, str(tmp_path))
    os.makedirs(tmp_path, exist_ok=True)
    orphan = os.path.join(tmp_path, f".{os.path.basename(train_path)}.abc123.tmp")
    with open(orphan, "wb") as f:
        f.write(b"half a file")
    old = time.time() - 3600
    os.utime(orphan, (old, old))
    dataset_io.load_or_build(cfg, str(tmp_path), **kw)
    assert not [n for n in os.listdir(tmp_path) if n.endswith(".tmp")]
