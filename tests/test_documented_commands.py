"""Every command that README.md and RESULTS.md give runs as written: its module exists and its
command line parses (known flags, valid values, a valid config). Nothing is trained: parsing
stops before the entry point does any work."""

from __future__ import annotations

import argparse
import importlib
import re
import shlex
from pathlib import Path

import jax
import pytest

ROOT = Path(__file__).resolve().parents[1]
# Placeholders the documents use in a command, and a value that stands for them.
PLACEHOLDERS = {"HEAD": "mlp", "RUN_DIR": "runs/x", "RUN_DIR...": "runs/x"}


def documented_commands() -> list[tuple[str, str]]:
    """(document, command) for every `python -m experiments.X ...` or `benchmarks.X` command."""
    out = []
    for doc in ("README.md", "RESULTS.md"):
        text = (ROOT / doc).read_text()
        for m in re.finditer(r"`(python -m (?:experiments|benchmarks)\.[a-z_0-9]+[^`]*)`", text):
            cmd = " ".join(m.group(1).split())
            cmd = re.sub(r"\[([^\]]*)\]", r"\1", cmd)  # "[--preset paper]": an optional part
            out.append((doc, cmd))
    return out


class _Parsed(Exception):
    pass


def _parse_only(monkeypatch, module: str, argv: list[str]) -> None:
    """Run the module's entry point until its argument parser has parsed ``argv``."""
    original = argparse.ArgumentParser.parse_args

    def parse_and_stop(self, args=None, namespace=None):
        original(self, args, namespace)
        raise _Parsed

    mod = importlib.import_module(module)
    # A multi-host command names a coordinator that is not there: record the call, do not wait.
    calls = []
    monkeypatch.setattr(jax.distributed, "initialize", lambda *a, **k: calls.append(a))
    if hasattr(mod, "parse_args"):
        mod.parse_args(argv)  # flags and the config's own checks
    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", parse_and_stop)
    with pytest.raises(_Parsed):
        mod.main(argv)
    if "--coordinator-address" in argv:
        i = argv.index("--coordinator-address")
        assert calls and calls[0][0] == argv[i + 1], calls


COMMANDS = documented_commands()


def test_the_documents_give_commands():
    modules = {cmd.split()[2] for _, cmd in COMMANDS}
    assert {"experiments.gridworld", "experiments.vin_table1", "experiments.four_rooms"} <= modules
    assert len(COMMANDS) > 30


@pytest.mark.parametrize(("doc", "cmd"), COMMANDS, ids=[f"{d}:{c[:60]}" for d, c in COMMANDS])
def test_documented_command_parses(doc, cmd, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)  # a parser that creates --out creates it here, not in the repo
    argv = [PLACEHOLDERS.get(a, a) for a in shlex.split(cmd)[3:]]
    _parse_only(monkeypatch, cmd.split()[2], argv)


def test_a_bad_flag_in_a_command_fails_the_check(monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit):
        _parse_only(monkeypatch, "experiments.gridworld", ["--not-a-flag", "1"])
