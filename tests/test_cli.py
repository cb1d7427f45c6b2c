"""The experiments' shared command line: flags from config dataclasses."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from experiments import cli


@dataclasses.dataclass(frozen=True)
class Toy:
    size: int = 8
    rate: float = 0.5
    name: str = "a"
    flag: bool = True
    cap: int | None = None
    ks: tuple[int, ...] = (1, 2)
    kinds: tuple[str, ...] = ("x",)

    def __post_init__(self):
        if self.size < 1:
            raise ValueError(f"size: expected >= 1, got {self.size}")


PRESETS = {"quick": Toy(), "paper": Toy(size=20, cap=5)}


def parse(argv):
    return cli.parse_experiment(
        Toy, PRESETS, argv, name="toy", description=None, choices={"kinds": ("x", "y")}
    )


def test_defaults_come_from_the_preset():
    exp, out, resume = parse(["--preset", "paper"])
    assert exp == PRESETS["paper"]
    assert out == Path("runs/toy/paper") and resume is False


def test_each_annotation_is_parsed():
    argv = ["--size", "12", "--rate", "0.25", "--name", "b", "--flag", "false", "--ks", "3", "4"]
    argv += ["--kinds", "y", "x", "--out", "here", "--resume"]
    exp, out, resume = parse(argv)
    assert exp == Toy(12, 0.25, "b", False, None, (3, 4), ("y", "x"))
    assert out == Path("here") and resume is True


def test_optional_fields_take_none_and_values():
    assert parse(["--preset", "paper", "--cap", "none"])[0].cap is None
    assert parse(["--cap", "7"])[0].cap == 7
    assert parse(["--ks"])[0].ks == ()


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--flag", "maybe"], "--flag: expected true or false"),
        (["--size", "x"], "--size: invalid int value"),
        (["--kinds", "z"], "--kinds: invalid choice"),
        (["--size", "0"], "size: expected >= 1"),
        (["--coordinator-address", "h:1"], "needs --num-processes and --process-id"),
        (["--process-id", "0"], "need --coordinator-address"),
        (["--coordinator-address", "nohostport"], "--coordinator-address: expected HOST:PORT"),
        (["--coordinator-address", "h:0"], "--coordinator-address: expected HOST:PORT"),
        (["--coordinator-address", ":1234"], "--coordinator-address: expected HOST:PORT"),
        (["--coordinator-address", "::1:80"], "--coordinator-address: expected HOST:PORT"),
    ],
)
def test_bad_flags_are_usage_errors(argv, message, capsys):
    with pytest.raises(SystemExit):
        parse(argv)
    assert message in capsys.readouterr().err


def test_unsupported_annotation_is_refused():
    @dataclasses.dataclass(frozen=True)
    class Bad:
        table: dict = dataclasses.field(default_factory=dict)

    with pytest.raises(TypeError, match="no flag parser"):
        cli.add_config_flags(cli.argparse.ArgumentParser(), Bad)


@pytest.mark.parametrize("module", ["gridworld", "gridworld_options", "vin_table1", "four_rooms"])
def test_every_entry_point_parses_its_presets(module):
    import importlib

    mod = importlib.import_module(f"experiments.{module}")
    for preset in mod.PRESETS:
        exp, out, _ = mod.parse_args(["--preset", preset, "--seed", "4"])
        assert exp == dataclasses.replace(mod.PRESETS[preset], seed=4)
        assert out == Path("runs") / module / preset


def test_cnn_epoch_samples_flags_reach_only_the_cnn_train_configs():
    from experiments import gridworld, vin_table1

    exp, _, _ = gridworld.parse_args(["--cnn-epoch-samples", "500"])
    assert gridworld.model_configs(exp, "cnn")[1].epoch_samples == 500
    assert gridworld.model_configs(exp, "vin8")[1].epoch_samples is None
    exp, _, _ = vin_table1.parse_args(["--cnn-epoch-samples", "300", "0", "0"])
    assert vin_table1.model_configs(exp, "cnn", 8)[1].epoch_samples == 300
    assert vin_table1.model_configs(exp, "cnn", 16)[1].epoch_samples is None
    assert vin_table1.model_configs(exp, "vin", 8)[1].epoch_samples is None
    with pytest.raises(ValueError, match="cnn_epoch_samples"):
        dataclasses.replace(exp, cnn_epoch_samples=(1,))


def test_cnn_mlp_hidden_flag_reaches_the_cnn_config():
    from experiments import gridworld, vin_table1

    exp, _, _ = gridworld.parse_args(["--cnn-mlp-hidden", "64"])
    assert gridworld.model_configs(exp, "cnn")[0].mlp_hidden == 64
    exp, _, _ = gridworld.parse_args([])
    assert gridworld.model_configs(exp, "cnn")[0].mlp_hidden == 1024
    exp, _, _ = vin_table1.parse_args(["--cnn-mlp-hidden", "256"])
    assert vin_table1.model_configs(exp, "cnn", 16)[0].mlp_hidden == 256


def test_distributed_start_up_is_the_experiments_and_needs_a_complete_set_of_flags():
    import argparse
    import importlib.util

    assert importlib.util.find_spec("vin_jax.training.distributed") is None  # not the library's
    none = argparse.Namespace(coordinator_address=None, num_processes=None, process_id=None)
    assert cli.initialize_distributed(none) is False
    bad = argparse.Namespace(coordinator_address="h:1", num_processes=2, process_id=2)
    with pytest.raises(ValueError, match="--process-id: expected 0 <= id < 2"):
        cli.initialize_distributed(bad)


def test_run_metadata_and_command_line():
    meta = cli.run_metadata("python -m experiments.toy --seed 1")
    assert meta["command"] == "python -m experiments.toy --seed 1" and meta["devices"] >= 1
    assert set(meta) == {"command", "machine", "devices", "date", "jax", "vin_jax"}
    assert cli.command_line("experiments.toy", ["--out", "a b"]) == (
        "python -m experiments.toy --out 'a b'"
    )
