"""The entry points' shared command-line handling: flags are never abbreviated, a value a config
refuses is a usage error naming the flag, --out is checked before any work, and a runtime
failure is one line (the traceback behind --debug), leaving no empty output folder."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from experiments import cli


@dataclasses.dataclass(frozen=True)
class Inner:
    height: int = 8

    def __post_init__(self):
        if self.height < 2:
            raise ValueError(f"height: expected an int >= 2, got {self.height}")


@dataclasses.dataclass(frozen=True)
class Toy:
    size: int = 8
    epochs: int = 2
    loss: str = "label"

    def __post_init__(self):
        Inner(self.size)  # an inner config's own check, named after its own field
        if self.epochs < 1:
            raise ValueError(f"epochs: expected >= 1, got {self.epochs}")
        if self.loss not in ("label", "optimal_set"):
            raise ValueError(f"loss: expected 'label' or 'optimal_set', got {self.loss!r}")


PRESETS = {"quick": Toy(), "paper": Toy(size=20)}


def _parse(argv):
    return cli.parse_experiment(Toy, PRESETS, argv, name="toy", description=None)


def _usage_error(argv, capsys) -> str:
    with pytest.raises(SystemExit) as e:
        _parse(argv)
    assert e.value.code == 2
    return capsys.readouterr().err


def test_a_flag_is_never_abbreviated(capsys):
    err = _usage_error(["--epoch", "3"], capsys)
    assert "unrecognized arguments: --epoch" in err
    assert _parse(["--epochs", "3"])[0].epochs == 3


def test_an_inner_configs_error_names_the_flag_that_caused_it(capsys):
    err = _usage_error(["--epochs", "2", "--size", "1"], capsys)
    assert "--size: height: expected an int >= 2, got 1 (from --size 1)" in err


def test_a_configs_own_error_is_reported_under_the_flag(capsys):
    err = _usage_error(["--loss", "foo"], capsys)
    assert "--loss: expected 'label' or 'optimal_set', got 'foo'" in err


def test_out_that_cannot_be_created_is_a_usage_error(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    err = _usage_error(["--out", str(blocker / "run")], capsys)
    assert "--out:" in err and "is not a folder" in err
    assert not (blocker / "run").exists()
    ok, out, _ = _parse(["--out", str(tmp_path / "new" / "run")])
    assert out == tmp_path / "new" / "run" and not out.exists()  # checked, not created


def _failing_main(exc: BaseException, write: Path | None = None):
    def main(argv=None):
        if write is not None:
            write.mkdir(parents=True)
        raise exc

    return cli.entry_point(main)


def test_a_runtime_failure_is_one_line_and_exit_1(tmp_path, capsys):
    out = tmp_path / "run"
    main = _failing_main(FloatingPointError("run: non-finite loss at step 3 (epoch 1)"), out / "v")
    assert main(["--out", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[0] == "error: run: non-finite loss at step 3 (epoch 1)"
    assert "--debug" in err[1] and len(err) == 2
    assert not out.exists()  # the failed run's empty folders are gone


def test_a_failed_run_keeps_what_it_wrote(tmp_path):
    out = tmp_path / "run"

    def main(argv=None):
        (out / "v").mkdir(parents=True)
        (out / "v" / "metrics.jsonl").write_text("{}\n")
        raise ValueError("boom")

    assert cli.entry_point(main)(["--out", str(out)]) == 1
    assert (out / "v" / "metrics.jsonl").exists()


def test_debug_shows_the_traceback(tmp_path):
    main = _failing_main(ValueError("boom"))
    with pytest.raises(ValueError, match="boom"):
        main(["--debug"])


def test_usage_errors_pass_through_the_guard():
    def main(argv=None):
        raise SystemExit(2)

    with pytest.raises(SystemExit) as e:
        cli.entry_point(main)([])
    assert e.value.code == 2


def test_every_flag_has_a_help_line_with_each_presets_value(capsys):
    from experiments import four_rooms, gridworld, gridworld_options, vin_table1

    for mod in (gridworld, gridworld_options, four_rooms, vin_table1):
        with pytest.raises(SystemExit):
            mod.parse_args(["--help"])
        text = capsys.readouterr().out
        cls = type(next(iter(mod.PRESETS.values())))
        for f in dataclasses.fields(cls):
            flag = "--" + f.name.replace("_", "-")
            assert flag in text, (mod.__name__, flag)
        helps = cli.field_help(cls)
        missing = [f.name for f in dataclasses.fields(cls) if not helps.get(f.name)]
        assert missing == [], (mod.__name__, missing)
        assert "[quick: " in text and "paper: " in text


def test_field_help_reads_comments_and_docstrings():
    @dataclasses.dataclass(frozen=True)
    class C:
        """A config.

        Attributes:
          b: the second one,
            on two lines.
        """

        a: int = 1  # the first one
        b: int = 2
        # about c, above it: not b's
        c: tuple[int, ...] = (
            3,
            4,
        )  # the third one, a default on several lines
        d: str = "# not a comment"

    assert cli.field_help(C) == {
        "a": "the first one",
        "b": "the second one, on two lines.",
        "c": "the third one, a default on several lines about c, above it: not b's",
    }


def test_quiet_silences_progress_but_not_warnings():
    import logging

    cli.setup_logging()
    _, _, _ = cli.parse_experiment(Toy, PRESETS, ["--quiet"], name="toy", description=None)
    log = logging.getLogger("vin_jax.training.loop")
    assert not log.isEnabledFor(logging.INFO) and log.isEnabledFor(logging.WARNING)
    cli.setup_logging()
    assert log.isEnabledFor(logging.INFO)


@dataclasses.dataclass(frozen=True)
class Seeded:
    seed: int = 0


def test_resume_with_another_seed_is_refused_before_any_work(tmp_path, capsys):
    import json

    (tmp_path / "run" / "vin8").mkdir(parents=True)
    (tmp_path / "run" / "vin8" / "config.json").write_text(json.dumps({"train": {"seed": 0}}))
    presets = {"quick": Seeded()}
    argv = ["--out", str(tmp_path / "run"), "--resume"]
    with pytest.raises(SystemExit) as e:
        cli.parse_experiment(Seeded, presets, [*argv, "--seed", "3"], name="x", description=None)
    assert e.value.code == 2
    assert "--seed: 3, but" in capsys.readouterr().err
    cfg, _, resume = cli.parse_experiment(Seeded, presets, argv, name="x", description=None)
    assert resume and cfg.seed == 0


# --- no empty folder left behind, a full disk (issue #19) ---------------------------------------


def test_a_failed_run_removes_the_default_folder_it_created(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)

    def main(argv=None):
        _, out, _ = cli.parse_experiment(Toy, PRESETS, argv, name="toy", description=None)
        (out / "variant" / "checkpoints").mkdir(parents=True)
        raise ValueError("boom")

    assert cli.entry_point(main)([]) == 1
    assert "error: boom" in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()  # runs/toy/quick and the folders above it


def test_a_failed_run_keeps_the_folders_that_existed_before(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "runs" / "toy" / "quick" / "old").mkdir(parents=True)  # an earlier run's
    (tmp_path / "runs" / "toy" / "quick" / "old" / "metrics.jsonl").write_text("{}\n")
    (tmp_path / "runs" / "toy" / "quick" / "empty_before").mkdir()

    def main(argv=None):
        _, out, _ = cli.parse_experiment(Toy, PRESETS, argv, name="toy", description=None)
        (out / "new" / "checkpoints").mkdir(parents=True)  # this run's, left empty
        (out / "written").mkdir()
        (out / "written" / "config.json").write_text("{}")
        raise ValueError("boom")

    assert cli.entry_point(main)(["--resume"]) == 1
    quick = tmp_path / "runs" / "toy" / "quick"
    assert (quick / "old" / "metrics.jsonl").is_file() and (quick / "empty_before").is_dir()
    assert (quick / "written" / "config.json").is_file()
    assert not (quick / "new").exists()


def test_a_successful_run_keeps_its_empty_folders(tmp_path):
    out = tmp_path / "run"

    def main(argv=None):
        (out / "v").mkdir(parents=True)
        return 0

    assert cli.entry_point(main)(["--out", str(out)]) == 0
    assert (out / "v").is_dir()


def _disk_full(path):
    import errno
    import os

    return OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))


def test_a_full_disk_is_one_line_naming_the_file_and_what_to_do(tmp_path, capsys):
    target = tmp_path / "run" / "v" / "metrics.jsonl"
    main = _failing_main(_disk_full(target), tmp_path / "run" / "v")
    assert main(["--out", str(tmp_path / "run")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    assert err[0].startswith("error: no space left on the device writing ")
    assert str(target) in err[0] and "free some space" in err[0] and "--resume" in err[0]
    assert not (tmp_path / "run").exists()


def test_a_full_disk_behind_another_error_is_found(tmp_path, capsys):
    def main(argv=None):
        try:
            raise _disk_full(tmp_path / "ckpt" / "1")
        except OSError as e:
            raise RuntimeError("checkpoint save failed") from e

    assert cli.entry_point(main)([]) == 1
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert str(tmp_path / "ckpt" / "1") in line and "--resume" in line
    assert cli.entry_point(main, resumable=False)([]) == 1  # e.g. evaluate_run: no --resume
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "--resume" not in line and "run the same command again" in line


def test_a_full_disk_with_debug_shows_the_traceback(tmp_path):
    main = _failing_main(_disk_full(tmp_path / "x"))
    with pytest.raises(OSError, match="No space left"):
        main(["--debug"])


def test_an_experiment_that_runs_out_of_space_writing_its_cache(tmp_path, monkeypatch, capsys):
    """The real entry point: the dataset cache's write fails (ENOSPC) after the run created its
    default output folder: one line naming the cache file, and no empty folder left."""
    import logging

    from experiments import gridworld
    from vin_jax.data import io as data_io

    loggers = [logging.getLogger(), *map(logging.getLogger, cli.LOGGERS)]
    saved = [(lg, lg.handlers[:], lg.level) for lg in loggers]  # main configures logging
    monkeypatch.chdir(tmp_path)
    written = []

    def full(path, *args, **kwargs):
        written.append(path)
        raise _disk_full(path)

    monkeypatch.setattr(data_io, "save_dataset", full)
    argv = ["--preset", "tiny", "--cache-dir", str(tmp_path / "cache"), "--quiet"]
    try:
        assert cli.entry_point(gridworld.main)(argv) == 1
    finally:
        for lg, handlers, level in saved:
            lg.handlers[:] = handlers
            lg.setLevel(level)
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert written and str(written[0]) in line and str(tmp_path / "cache") in line
    assert "free some space" in line and "--resume" in line
    assert not (tmp_path / "runs").exists()  # runs/gridworld/tiny, created by run(), is gone
