"""experiments.rooms: the whole run() on the tiny preset (3x3-cell rooms), its files and figures."""

import json

import jax
import numpy as np
import pytest

import vin_jax
from experiments import export_rooms
from experiments import rooms as exp_rooms
from vin_jax.planners.rooms import RoomOptions

# Compile-bound (tiny rooms, many programs): 63 s optimised, 49 s without most optimisations.
pytestmark = pytest.mark.usefixtures("fast_compiles")


def test_tiny_run_end_to_end(tmp_path):
    exp = exp_rooms.PRESETS["tiny"]
    res = exp_rooms.run(exp, tmp_path, command="test")
    saved = json.loads((tmp_path / "results.json").read_text())
    assert saved["windows"] == res["windows"] > 0
    for key in ("four_rooms_validation", "four_rooms_test", "rooms_test"):
        assert key in saved
    expert = saved["four_rooms_test"]["expert_door_options"]
    # The exact window policies with one option per doorway: every pair, shortest.
    assert expert["reached"] == 1.0 and expert["length_ratio"] == 1.0
    row = saved["rooms_test"]["2x2"]
    assert 0.0 <= row["hierarchy"]["reached"] <= 1.0 and row["flat"][0]["planner"] == "vin20_2ch"
    assert np.isfinite(row["hierarchy"]["seconds_per_pair"])
    assert (tmp_path / "plan_2x2.png").stat().st_size > 1000
    assert "Four rooms" in (tmp_path / "summary.md").read_text()
    assert (tmp_path / "sub" / "config.json").is_file()
    # experiments.export_rooms ships the run: it loads back as the run's planner, with the run's
    # held-out figures.
    shipped = tmp_path / "shipped"
    export_rooms.export(tmp_path, "tiny_rooms", shipped)
    planner = vin_jax.pretrained.load("tiny_rooms", shipped)
    assert isinstance(planner.options, RoomOptions) and planner.options.room_size == exp.room_size
    meta = planner.metadata
    assert meta["trained_by"] == "test" and meta["trained_on"] == list(exp.train_rooms)
    assert meta["heldout"]["rooms"]["2x2"] == row["hierarchy"]
    assert meta["heldout"]["four_rooms"] == saved["four_rooms_test"]["learned_door_options"]
    sub = vin_jax.restore_run(tmp_path / "sub")
    for a, b in zip(jax.tree.leaves(planner.sub_params), jax.tree.leaves(sub.params), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    # Its sub-controller folder (8 moves + STOP) is not a flat planner, nor the run itself.
    free = np.zeros((9, 9), bool)
    with pytest.raises(ValueError, match=r"^planner: .*sub is a rooms sub-controller"):
        vin_jax.plan(str(tmp_path / "sub"), free, start=[0, 0], goal=[8, 8])
    with pytest.raises(ValueError, match=r"^planner: .* is a rooms run .*export_rooms"):
        vin_jax.plan(tmp_path, free, start=[0, 0], goal=[8, 8])
    with pytest.raises(SystemExit) as e:  # a name the package would not list as a rooms planner
        export_rooms.main(["--run", str(tmp_path), "--name", "tiny"])
    assert e.value.code == 2
