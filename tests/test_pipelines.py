"""The library pipelines' boundaries (their whole runs are tests/test_experiments.py's, through
the experiments' command lines): the config each takes, the metadata and results file."""

import json

import pytest

import vin_jax
from experiments import four_rooms, gridworld, gridworld_options
from vin_jax.pipelines import common, hierarchy, options
from vin_jax.pipelines import gridworld as gridworld_pipeline


@pytest.mark.parametrize(
    "pipeline, other",
    [
        (gridworld_pipeline, four_rooms.PRESETS["tiny"]),
        (hierarchy, gridworld.PRESETS["tiny"]),
        (options, four_rooms.PRESETS["tiny"]),
    ],
)
def test_a_pipeline_refuses_another_pipelines_config(pipeline, other, tmp_path):
    with pytest.raises(ValueError, match=r"exp: expected an? \w+Config, got \w+Config"):
        pipeline.train_and_evaluate(other, tmp_path)
    assert not any(tmp_path.iterdir())  # refused before writing anything


def test_the_experiments_configs_are_the_pipelines():
    assert gridworld.GridworldExperiment is gridworld_pipeline.GridworldConfig
    assert four_rooms.FourRoomsExperiment is hierarchy.HierarchyConfig
    assert gridworld_options.OptionsExperiment is options.OptionsConfig
    with pytest.raises(ValueError, match="meta_kernel: expected at most the map's side 9"):
        hierarchy.HierarchyConfig(size=9, max_gaps=2, meta_kernel=11)


def test_results_carry_the_version_and_are_written_whole(tmp_path):
    meta = common.run_metadata("python -m experiments.x")
    assert meta["vin_jax"] == vin_jax.__version__ and meta["command"] == "python -m experiments.x"
    path = common.write_results(tmp_path, {**meta, "x": 1.5})
    assert json.loads(path.read_text())["x"] == 1.5
    assert [p.name for p in tmp_path.iterdir()] == ["results.json"]  # no temporary left
