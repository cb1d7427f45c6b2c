"""The library pipelines' boundaries (their whole runs are tests/test_experiments.py's, through
the experiments' command lines): the config each takes, the metadata and results file."""

import json

import numpy as np
import pytest

import vin_jax
from experiments import (
    beyond_horizon,
    four_rooms,
    gridworld,
    gridworld_options,
    long_horizon,
    rooms,
    vin_table1,
)
from vin_jax.pipelines import beyond_horizon as beyond_horizon_pipeline
from vin_jax.pipelines import common, hierarchy, options, table1
from vin_jax.pipelines import gridworld as gridworld_pipeline
from vin_jax.pipelines import long_horizon as long_horizon_pipeline
from vin_jax.pipelines import rooms as rooms_pipeline


@pytest.mark.parametrize(
    "pipeline, other",
    [
        (gridworld_pipeline, four_rooms.PRESETS["tiny"]),
        (hierarchy, gridworld.PRESETS["tiny"]),
        (options, four_rooms.PRESETS["tiny"]),
        (beyond_horizon_pipeline, gridworld.PRESETS["tiny"]),
        (long_horizon_pipeline, beyond_horizon.PRESETS["tiny"]),
        (rooms_pipeline, long_horizon.PRESETS["tiny"]),
        (table1, rooms.PRESETS["tiny"]),
        (gridworld_pipeline, vin_table1.PRESETS["tiny"]),
    ],
)
def test_a_pipeline_refuses_another_pipelines_config(pipeline, other, tmp_path):
    with pytest.raises(ValueError, match=r"(exp|config): expected an? \w+Config, got \w+Config"):
        pipeline.train_and_evaluate(other, tmp_path)
    assert not any(tmp_path.iterdir())  # refused before writing anything


def test_the_experiments_configs_are_the_pipelines():
    assert gridworld.GridworldExperiment is gridworld_pipeline.GridExperimentConfig
    assert four_rooms.FourRoomsExperiment is hierarchy.HierarchyConfig
    assert gridworld_options.OptionsExperiment is options.OptionsConfig
    assert beyond_horizon.BeyondHorizonExperiment is beyond_horizon_pipeline.BeyondHorizonConfig
    with pytest.raises(ValueError, match="meta_kernel: expected at most the map's side 9"):
        hierarchy.HierarchyConfig(size=9, max_gaps=2, meta_kernel=11)


def test_results_carry_the_version_and_are_written_whole(tmp_path):
    meta = common.run_metadata("python -m experiments.x")
    assert meta["vin_jax"] == vin_jax.__version__ and meta["command"] == "python -m experiments.x"
    path = common.write_results(tmp_path, {**meta, "x": 1.5})
    assert json.loads(path.read_text())["x"] == 1.5
    assert [p.name for p in tmp_path.iterdir()] == ["results.json"]  # no temporary left


def test_results_are_standard_json_and_summaries_show_missing_values(tmp_path):
    # A length ratio over no successes is NaN: written as null (Python's default, NaN, is not
    # JSON), and a summary shows "-" for it either way.
    path = common.write_results(
        tmp_path, {"ratio": float("nan"), "rows": [np.float32(0.5), np.inf], "n": np.int64(3)}
    )
    text = path.read_text()
    assert "NaN" not in text and "Infinity" not in text
    back = json.loads(text, parse_constant=lambda c: pytest.fail(f"non-standard JSON {c}"))
    assert back == {"ratio": None, "rows": [0.5, None], "n": 3}
    assert common.num(back["ratio"]) == common.num(float("nan")) == common.pct(None) == "-"
    assert common.pct(0.98765) == "98.77%" and common.num(1.05, "+.3f") == "+1.050"


def test_a_score_row_has_a_cell_per_length_bin():
    t = {
        "pairs": 3,
        "mean_length": 12.34,
        "max_length": 20,
        "strict_success": 2 / 3,
        "strict_by_length": {
            "1-15": {"pairs": 2, "strict_success": 1.0},
            "16+": {"pairs": 1, "strict_success": 0.0},
            "40+": {"pairs": 0, "strict_success": None},
        },
    }
    row = common.score_row("gated", "maze_15", t, ["1-15", "16+", "40+"])
    assert row == "| gated | maze_15 | 3 | 12.3 / 20 | 66.67% | 100.0% (2) | 0.0% (1) | -"
