"""Every bad flag of every entry point is a usage error (exit 2, the flag named) before any work.

Parsing only: the data builders, the training and the entry points' ``run`` are replaced by
stubs that fail the test if called, and the ``--out`` folder must not be created.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
from pathlib import Path

import pytest

import vin_jax
from experiments import evaluate_run, gridworld_figure5
from vin_jax import plotting
from vin_jax.data import io as data_io
from vin_jax.hierarchy import data as hierarchy_data

CONFIG_ENTRY_POINTS = ("gridworld", "gridworld_options", "four_rooms", "vin_table1", "field_rules")

# (entry point, argv, the flag the error must name); each on the entry point's quick preset.
BAD = [
    # gridworld: the cases, then ours
    ("gridworld", ["--vin-input", "foo"], "--vin-input"),
    ("gridworld", ["--head-large", "foo"], "--head-large"),
    ("gridworld", ["--variants"], "--variants"),
    ("gridworld", ["--generalise", "1"], "--generalise"),
    ("gridworld", ["--generalise", "2"], "--generalise"),  # smaller than the 3x3 kernels
    ("gridworld", ["--generalise-maps", "0"], "--generalise-maps"),
    ("gridworld", ["--size", "1"], "--size"),
    ("gridworld", ["--size", "twelve"], "--size"),
    ("gridworld", ["--variants", "vin9"], "--variants"),
    ("gridworld", ["--variants", "vin8", "vin8"], "--variants"),
    ("gridworld", ["--maps", "-5"], "--maps"),
    ("gridworld", ["--epochs", "0"], "--epochs"),
    ("gridworld", ["--cnn-epochs", "0"], "--cnn-epochs"),
    ("gridworld", ["--batch-size", "0"], "--batch-size"),
    ("gridworld", ["--loss", "mse"], "--loss"),
    ("gridworld", ["--optimizer", "sgd"], "--optimizer"),
    ("gridworld", ["--impl", "gpu"], "--impl"),
    ("gridworld", ["--learning-rate", "0"], "--learning-rate"),
    ("gridworld", ["--learning-rate", "nan"], "--learning-rate"),
    ("gridworld", ["--cnn-learning-rate", "-1e-3"], "--cnn-learning-rate"),
    ("gridworld", ["--max-obstacles", "1000"], "--max-obstacles"),
    ("gridworld", ["--k", "0"], "--k"),
    ("gridworld", ["--cnn-k", "-1"], "--cnn-k"),
    ("gridworld", ["--head-large", "direct"], "--head-large"),  # needs l_q_large = 8
    ("gridworld", ["--cnn-max-samples", "-1"], "--cnn-max-samples"),
    ("gridworld", ["--eval-pairs", "-1"], "--eval-pairs"),
    ("gridworld", ["--pictures", "maybe"], "--pictures"),
    ("gridworld", ["--seed", "-1"], "--seed"),
    ("gridworld", ["--val-maps", "-1"], "--val-maps"),
    ("gridworld", ["--val-maps", "many"], "--val-maps"),
    ("gridworld", ["--cache-dir", " "], "--cache-dir"),
    ("gridworld", ["--varia", "vin8"], "--varia"),  # no abbreviations
    # 14 obstacles on 4x4 maps scale to 8 on the 3x3 generalisation maps, which hold at most 7
    ("gridworld", ["--size", "4", "--max-obstacles", "14", "--generalise", "3"], "generalise"),
    # gridworld_options
    ("gridworld_options", ["--kernels"], "--kernels"),
    ("gridworld_options", ["--kernels", "7x7"], "--kernels"),
    ("gridworld_options", ["--kernels", "5x5", "5x5"], "--kernels"),
    ("gridworld_options", ["--sweep-kernel", "7x7"], "--sweep-kernel"),
    ("gridworld_options", ["--vin-input", "foo"], "--vin-input"),
    ("gridworld_options", ["--l-q", "8"], "--l-q"),
    ("gridworld_options", ["--sweep-k", "0"], "--sweep-k"),
    ("gridworld_options", ["--sweep-epochs", "0"], "--sweep-epochs"),
    ("gridworld_options", ["--epochs", "0"], "--epochs"),
    ("gridworld_options", ["--final-pairs", "-1"], "--final-pairs"),
    ("gridworld_options", ["--loss", "mse"], "--loss"),
    ("gridworld_options", ["--size", "x"], "--size"),
    # the 5x5 kernel does not fit a 4x4 map
    ("gridworld_options", ["--kernels", "5x5", "--size", "4", "--max-obstacles", "2"], "kernels"),
    # four_rooms: the cases, then ours
    ("four_rooms", ["--sub-epochs", "0"], "--sub-epochs"),
    ("four_rooms", ["--meta-states", "foo"], "--meta-states"),
    ("four_rooms", ["--sub-supervision", "foo"], "--sub-supervision"),
    ("four_rooms", ["--meta-kernel", "99"], "--meta-kernel"),
    ("four_rooms", ["--meta-kernel", "0"], "--meta-kernel"),
    ("four_rooms", ["--size", "8"], "--size"),
    ("four_rooms", ["--size", "1"], "--size"),
    ("four_rooms", ["--max-gaps", "99"], "--max-gaps"),
    ("four_rooms", ["--sub-init", "zeros"], "--sub-init"),
    ("four_rooms", ["--meta-regret-weight", "1", "--meta-states", "path"], "meta-regret-weight"),
    ("four_rooms", ["--meta-regret-weight", "-1"], "--meta-regret-weight"),
    ("four_rooms", ["--option-cap", "0"], "--option-cap"),
    ("four_rooms", ["--test-seed", "-2"], "--test-seed"),
    ("four_rooms", ["--flat-lr", "0"], "--flat-lr"),
    ("four_rooms", ["--meta-batch-size", "-4"], "--meta-batch-size"),
    ("four_rooms", ["--loss", "mse"], "--loss"),
    ("four_rooms", ["--impl", "gpu"], "--impl"),
    ("four_rooms", ["--flat", "perhaps"], "--flat"),
    ("four_rooms", ["--val-maps", "-3"], "--val-maps"),
    # vin_table1
    ("vin_table1", ["--sizes"], "--sizes"),
    ("vin_table1", ["--sizes", "12"], "--sizes"),
    ("vin_table1", ["--models"], "--models"),
    ("vin_table1", ["--models", "mlp"], "--models"),
    ("vin_table1", ["--models", "vin", "vin"], "--models"),
    ("vin_table1", ["--k", "10", "20"], "--k"),
    ("vin_table1", ["--vin-epochs", "0", "1", "1"], "--vin-epochs"),
    ("vin_table1", ["--cnn-max-samples", "-1", "0", "0"], "--cnn-max-samples"),
    ("vin_table1", ["--head", "direct"], "--head"),  # needs l_q = 8
    ("vin_table1", ["--head", "conv"], "--head"),
    ("vin_table1", ["--source-28", "web"], "--source-28"),
    ("vin_table1", ["--supervision-28", "sparse"], "--supervision-28"),
    ("vin_table1", ["--r-kernel", "9", "--sizes", "8"], "r-kernel"),
    ("vin_table1", ["--final-instances", "-1"], "--final-instances"),
    ("vin_table1", ["--cnn-state-instances", "0"], "--cnn-state-instances"),
    ("vin_table1", ["--gen-max-obstacles", "700"], "--gen-max-obstacles"),
    ("vin_table1", ["--learning-rate", "inf"], "--learning-rate"),
    ("vin_table1", ["--val-maps", "-1"], "--val-maps"),
    ("vin_table1", ["--cache-dir", ""], "--cache-dir"),
]


def _flag_named(err: str, flag: str) -> bool:
    """Whether the error line of ``err`` names ``flag`` (as the flag or as the field)."""
    line = next((ln for ln in err.splitlines() if ": error:" in ln), "")
    bare = flag.removeprefix("--")
    return bare in line or bare.replace("-", "_") in line


@pytest.fixture
def no_work(monkeypatch, tmp_path):
    """Fail the test if any data is built or anything trained; work in ``tmp_path``."""
    monkeypatch.chdir(tmp_path)

    def forbidden(*args, **kwargs):
        pytest.fail("work started although the command line was bad")

    monkeypatch.setattr(data_io, "load_or_build", forbidden)
    monkeypatch.setattr(data_io, "load_or_build_validation", forbidden)
    monkeypatch.setattr(hierarchy_data, "build", forbidden)
    monkeypatch.setattr(hierarchy_data, "build_validation", forbidden)
    monkeypatch.setattr(vin_jax, "train_and_evaluate", forbidden)
    monkeypatch.setattr(plotting, "save", forbidden)
    monkeypatch.setattr(evaluate_run, "evaluate_run", forbidden)
    for name in CONFIG_ENTRY_POINTS:
        monkeypatch.setattr(importlib.import_module(f"experiments.{name}"), "run", forbidden)
    return tmp_path


@pytest.mark.parametrize(
    ("module", "argv", "flag"), BAD, ids=[f"{m}:{' '.join(a)}" for m, a, _ in BAD]
)
def test_a_bad_flag_is_a_usage_error_before_any_work(module, argv, flag, no_work, capsys):
    out = no_work / "out"
    mod = importlib.import_module(f"experiments.{module}")
    with pytest.raises(SystemExit) as e:
        mod.main([*argv, "--out", str(out)])
    err = capsys.readouterr().err
    assert e.value.code == 2, err
    assert _flag_named(err, flag), err
    assert "Traceback" not in err
    assert not out.exists()


# Output folders that cannot be used: (flag, how to make the bad path from the test's folder).
# A usage error naming the flag, before any data is built, and nothing left on disk.
BAD_FOLDERS = [
    ("--out", lambda tmp: Path("/proc/no-such-process/y")),  # creating it fails (ENOENT)
    ("--out", lambda tmp: _file(tmp / "a_file")),
    ("--out", lambda tmp: _file(tmp / "a_file") / "below"),
    ("--cache-dir", lambda tmp: Path("/proc/no-such-process/cache")),
    ("--cache-dir", lambda tmp: _file(tmp / "a_file")),
    ("--cache-dir", lambda tmp: _file(tmp / "a_file") / "below"),
]
CACHE_ENTRY_POINTS = ("gridworld", "gridworld_options", "vin_table1")


def _file(path: Path) -> Path:
    path.write_text("not a folder")
    return path


@pytest.mark.parametrize(
    ("module", "flag", "make"),
    [
        (m, flag, make)
        for m in CONFIG_ENTRY_POINTS
        for flag, make in BAD_FOLDERS
        if flag == "--out" or m in CACHE_ENTRY_POINTS
    ],
    ids=lambda x: x if isinstance(x, str) else "",
)
def test_an_unusable_output_folder_is_a_usage_error_naming_its_flag(
    module, flag, make, no_work, capsys
):
    bad = make(no_work)
    before = sorted(no_work.rglob("*"))
    argv = [flag, str(bad)] + ([] if flag == "--out" else ["--out", str(no_work / "out")])
    with pytest.raises(SystemExit) as e:
        importlib.import_module(f"experiments.{module}").main(argv)
    err = capsys.readouterr().err
    assert e.value.code == 2, err
    line = next(ln for ln in err.splitlines() if ": error:" in ln)
    assert f"error: {flag}: {bad}" in line, line
    assert "Traceback" not in err
    assert sorted(no_work.rglob("*")) == before  # no folder left behind


def test_evaluate_run_refuses_an_unusable_cache_dir_before_any_work(no_work, capsys):
    run = _variant(no_work / "exp" / "vin8", {"data": {}}, checkpoints=True)
    bad = _file(no_work / "a_file")
    line = _usage_error(evaluate_run.main, [str(run), "--cache-dir", str(bad)], capsys)
    assert f"--cache-dir: {bad} exists and is not a folder" in line


# Every flag of every entry point, given garbage: a usage error naming it, or a flag that takes
# free text (a path, an address), listed here. A new flag joins this check automatically: it
# must refuse garbage or be listed.
GARBAGE = "@@not-a-value@@"
FREE_TEXT = {"--out", "--cache-dir", "--coordinator-address"}
NO_VALUE = {"--help", "-h", "--resume", "--debug", "--quiet"}


def _flags(module: str, monkeypatch) -> list[str]:
    import argparse

    seen: list = []
    original = argparse.ArgumentParser.parse_args

    def capture(self, args=None, namespace=None):
        seen.append(self)
        return original(self, args, namespace)

    with monkeypatch.context() as m:
        m.setattr(argparse.ArgumentParser, "parse_args", capture)
        importlib.import_module(f"experiments.{module}").parse_args([])
    return sorted({o for a in seen[0]._actions for o in a.option_strings if o.startswith("--")})


@pytest.mark.parametrize("module", CONFIG_ENTRY_POINTS)
def test_every_flag_refuses_garbage_naming_itself(module, no_work, monkeypatch, capsys):
    mod = importlib.import_module(f"experiments.{module}")
    flags = [f for f in _flags(module, monkeypatch) if f not in NO_VALUE | FREE_TEXT]
    assert len(flags) > 10
    accepted = []
    for flag in flags:
        try:
            mod.parse_args([flag, GARBAGE, "--out", str(no_work / "out")])
            accepted.append(flag)
        except SystemExit as e:
            err = capsys.readouterr().err
            assert e.code == 2 and _flag_named(err, flag), (flag, err)
            assert "Traceback" not in err
    assert not accepted, f"flags that took {GARBAGE!r}: {accepted} (refuse it or list them)"
    assert not (no_work / "out").exists()


# (config, field, a bad value): the configs refuse it in code too, the message naming the field.
BAD_VALUES = [
    ("gridworld", "variants", "cnn"),  # a string, not a tuple
    ("gridworld", "variants", ()),
    ("gridworld", "size", "12"),
    ("gridworld", "size", 2.5),
    ("gridworld", "pictures", 1),
    ("gridworld", "generalise", (16, 16)),
    ("gridworld", "cnn_batch_size", True),
    ("gridworld_options", "sweep_k", (4, 4)),
    ("gridworld_options", "curriculum", "yes"),
    ("gridworld_options", "impl", None),
    ("four_rooms", "meta_lr", float("nan")),
    ("four_rooms", "sub_k", 0),
    ("four_rooms", "meta_mask_loss", None),
    ("vin_table1", "k", (10, 20, 36, 40)),
    ("vin_table1", "sizes", (8, 8)),
    ("vin_table1", "group_by_goal", 0),
    ("vin_table1", "reactive_max_samples", (0, 0, -1)),
    ("field_rules", "train_size", 64),  # the bound: maps of at most 32x32
    ("field_rules", "move_cost", "euclidean"),
    ("field_rules", "corner_cutting", "no"),
    ("field_rules", "frozen", ("h", "head")),
    ("field_rules", "init", "gated64"),
    ("field_rules", "ship", "a name"),
]


@pytest.mark.parametrize(("module", "field", "value"), BAD_VALUES)
def test_a_bad_value_in_code_is_a_value_error_naming_the_field(module, field, value):
    mod = importlib.import_module(f"experiments.{module}")
    with pytest.raises(ValueError) as e:
        dataclasses.replace(mod.PRESETS["quick"], **{field: value})
    assert str(e.value).startswith(f"{field}:"), str(e.value)


# --- good command lines -----------------------------------------------------------------------


@pytest.mark.parametrize("module", CONFIG_ENTRY_POINTS)
def test_every_preset_still_parses(module, no_work):
    mod = importlib.import_module(f"experiments.{module}")
    for preset in mod.PRESETS:
        exp, _, _ = mod.parse_args(["--preset", preset])
        assert exp == mod.PRESETS[preset]
    assert not (no_work / "runs").exists()


@pytest.mark.parametrize(
    ("module", "argv", "field"),
    [
        ("gridworld", ["--cnn-max-samples", "0"], "cnn_max_samples"),
        ("gridworld", ["--cnn-epoch-samples", "0"], "cnn_epoch_samples"),
        ("gridworld", ["--cnn-final-eval-pairs", "0"], "cnn_final_eval_pairs"),
        ("gridworld", ["--cnn-max-samples", "none"], "cnn_max_samples"),
        ("gridworld_options", ["--final-pairs", "0"], "final_pairs"),
        ("four_rooms", ["--meta-regret-weight", "0"], "meta_regret_weight"),
        ("vin_table1", ["--final-instances", "0"], "final_instances"),
        ("gridworld", ["--val-maps", "0"], "val_maps"),
        ("gridworld", ["--val-maps", "none"], "val_maps"),
        ("four_rooms", ["--val-maps", "0"], "val_maps"),
        ("vin_table1", ["--val-maps", "0"], "val_maps"),
        ("gridworld_options", ["--val-maps", "0"], "val_maps"),
        ("gridworld", ["--cache-dir", "none"], "cache_dir"),
    ],
)
def test_zero_means_none_for_the_all_or_off_fields(module, argv, field, no_work):
    mod = importlib.import_module(f"experiments.{module}")
    exp, _, _ = mod.parse_args(argv)
    assert getattr(exp, field) is None


def test_good_command_lines_parse(no_work):
    from experiments import four_rooms, gridworld, gridworld_options, vin_table1

    exp = gridworld.parse_args(["--variants", "vin8", "vin_large", "--generalise"])[0]
    assert exp.variants == ("vin8", "vin_large") and exp.generalise == ()
    exp = gridworld.parse_args(["--head-large", "direct", "--l-q-large", "8"])[0]
    assert exp.head_large == "direct"
    exp = gridworld_options.parse_args(["--sweep-k", "--kernels", "3x3_dilated"])[0]
    assert exp.sweep_k == () and exp.kernels == ("3x3_dilated",)
    exp = four_rooms.parse_args(["--meta-kernel", "33", "--meta-regret-weight", "0.5"])[0]
    assert exp.meta_kernel == 33 and exp.meta_regret_weight == 0.5
    exp = vin_table1.parse_args(["--sizes", "28", "--models", "vin", "--source-28", "blocks"])[0]
    assert exp.sizes == (28,) and exp.source_28 == "blocks"


@pytest.mark.parametrize(
    ("module", "shown"),
    [
        ("gridworld", ["{no_agent,agent}", "{direct,linear,mlp}", "{label,optimal_set,"]),
        ("gridworld_options", ["{3x3,5x5,3x3_dilated}", "{reference,fast,auto}"]),
        ("four_rooms", ["{path,all,cells}", "{paths,cells}", "{moves,random}"]),
        ("vin_table1", ["{vin,cnn,reactive_cnn}", "{tiles,generator,blocks}", "{paths,dense}"]),
    ],
)
def test_help_lists_the_choices(module, shown, capsys):
    mod = importlib.import_module(f"experiments.{module}")
    with pytest.raises(SystemExit) as e:
        mod.parse_args(["--help"])
    assert e.value.code == 0
    text = capsys.readouterr().out
    for choice in shown:
        assert choice in text, choice


def test_help_says_zero_means_all_for_the_cnn_sample_flags(capsys):
    from experiments import gridworld

    with pytest.raises(SystemExit):
        gridworld.parse_args(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    for flag, meaning in (
        ("--cnn-max-samples", "0 or none: all"),
        ("--cnn-epoch-samples", "0 or none: a pass"),
        ("--cnn-final-eval-pairs", "0 or none: all"),
    ):
        help_text = text.split(f"{flag} {flag[2:].upper().replace('-', '_')} ")[-1][:200]
        assert meaning in help_text, (flag, help_text)


# --- evaluate_run and gridworld_figure5: their own parsers -------------------------------------


def _variant(folder: Path, config: dict, checkpoints: bool = False, metrics: bool = False) -> Path:
    folder.mkdir(parents=True)
    (folder / "config.json").write_text(json.dumps(config))
    if checkpoints:
        (folder / "checkpoints").mkdir()
    if metrics:
        rows = [{"epoch": 1, "strict_success": 0.5, "pairs": 10}]
        (folder / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    return folder


def _usage_error(main, argv, capsys) -> str:
    with pytest.raises(SystemExit) as e:
        main(argv)
    err = capsys.readouterr().err
    assert e.value.code == 2, err
    assert "Traceback" not in err
    return next(ln for ln in err.splitlines() if ": error:" in ln)


def test_evaluate_run_refuses_bad_flags_and_folders_before_any_work(no_work, capsys):
    run = _variant(no_work / "exp" / "vin8", {"data": {}}, checkpoints=True)
    _variant(no_work / "exp" / "cnn", {"data": {}}, checkpoints=True)
    for argv, named in [
        ([str(run), "--pairs", "-1"], "--pairs"),
        ([str(run), "--pairs", "0"], "--pairs"),
        ([str(run), "--pairs", "many"], "--pairs"),
        ([str(run), "--test-maps", "0"], "--test-maps"),
        ([str(run), "--pair", "3"], "--pair"),  # no abbreviations
        ([str(no_work / "nowhere")], "does not exist"),
        ([str(no_work)], "no config.json"),
    ]:
        assert named in _usage_error(evaluate_run.main, argv, capsys), argv
    line = _usage_error(evaluate_run.main, [str(no_work / "exp")], capsys)
    assert "experiment folder" in line
    assert str(no_work / "exp" / "cnn") in line and str(run) in line
    no_data = _variant(no_work / "other", {"model": {}}, checkpoints=True)
    assert "no data config" in _usage_error(evaluate_run.main, [str(no_data)], capsys)
    no_ckpt = _variant(no_work / "fresh", {"data": {}})
    assert "no checkpoints" in _usage_error(evaluate_run.main, [str(no_ckpt)], capsys)
    assert not list(no_work.rglob("eval.json"))


def test_evaluate_run_refuses_a_bad_pair_count_in_code(tmp_path):
    with pytest.raises(ValueError, match="^pairs: expected an int >= 1"):
        evaluate_run.evaluate_run(tmp_path, pairs=0)


def test_gridworld_figure5_refuses_bad_flags_and_folders_before_drawing(no_work, capsys):
    cfg = {"model": {"type": "VINConfig", "l_q": 8, "head": "direct"}, "train": {}}
    run = _variant(no_work / "exp" / "vin8", {**cfg, "train_samples": 10}, metrics=True)
    _variant(no_work / "exp" / "cnn", {**cfg, "train_samples": 10}, metrics=True)
    png = no_work / "fig.png"
    main = gridworld_figure5.main
    for argv, named in [
        ([str(run), "--out", str(no_work / "fig.foo")], "--out"),
        ([str(run), "--out", str(no_work)], "--out"),
        ([str(run), "--ou", str(png)], "--ou"),  # no abbreviations
        ([str(no_work / "nowhere"), "--out", str(png)], "does not exist"),
        ([str(run), str(no_work), "--out", str(png)], "no config.json"),
    ]:
        assert named in _usage_error(main, argv, capsys), argv
    line = _usage_error(main, [str(no_work / "exp"), "--out", str(png)], capsys)
    assert "experiment folder" in line and str(run) in line
    no_metrics = _variant(no_work / "m", {**cfg, "train_samples": 10})
    assert "no metrics.jsonl" in _usage_error(main, [str(no_metrics), "--out", str(png)], capsys)
    no_samples = _variant(no_work / "s", cfg, metrics=True)
    assert "train_samples" in _usage_error(main, [str(no_samples), "--out", str(png)], capsys)
    assert not png.exists()


def test_a_batch_larger_than_the_training_pairs_is_refused(capsys):
    from experiments import gridworld

    with pytest.raises(SystemExit) as e:
        gridworld.parse_args(["--batch-size", "100000"])
    assert e.value.code == 2
    assert "--batch-size: 100000 is more than the 5000 training pairs" in capsys.readouterr().err


@pytest.mark.parametrize("module", CONFIG_ENTRY_POINTS)
def test_help_says_the_tiny_preset_is_a_plumbing_check(module, capsys):
    """The tiny preset scores about 0% (too small to learn): its help says so, not 'a run'."""
    mod = importlib.import_module(f"experiments.{module}")
    with pytest.raises(SystemExit):
        mod.parse_args(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    preset_help = text.split("--preset {")[-1][:400]
    assert "tiny: a plumbing check" in preset_help, preset_help
    assert "scores mean nothing" in preset_help, preset_help
