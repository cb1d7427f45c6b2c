"""The package as a user gets it: installed (not editable) into a fresh venv, imported and one
tiny experiment run from a folder outside the repository.

Offline: the fresh venv sees this environment's dependencies (jax, flax, ...) through a ``.pth``
line, not its ``vin_jax`` (an editable install's hooks live in ``.pth`` files that a plain path
line does not run); pip builds the wheel with this environment's setuptools
(``--no-build-isolation --no-deps --no-index``), or, where that setuptools cannot build wheels
(older than 70.1, no ``wheel`` package), setuptools installs a copy of the sources itself.
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import site
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

import vin_jax

REPO = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.slow


def _can_build_wheels() -> bool:
    import setuptools

    major, minor = (int(x) for x in setuptools.__version__.split(".")[:2])
    return importlib.util.find_spec("wheel") is not None or (major, minor) >= (70, 1)


def _run(args, cwd, **kw) -> subprocess.CompletedProcess:
    # As a user runs it: JAX and XLA at their defaults, without the suite's compile settings
    # (conftest's XLA:CPU loop emitters, the fast_compiles fixture's), so one whole experiment
    # of the suite runs exactly as shipped.
    drop = ("PYTHONPATH", "PYTHONHOME", "XLA_FLAGS", "JAX_DISABLE_MOST_OPTIMIZATIONS")
    env = {k: v for k, v in os.environ.items() if k not in drop}
    flags = " ".join(
        f for f in os.environ.get("XLA_FLAGS", "").split() if "xla_cpu_use_fusion_emitters" not in f
    )
    if flags:
        env["XLA_FLAGS"] = flags
    env["MPLBACKEND"] = "Agg"
    out = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, **kw)
    assert out.returncode == 0, (args, out.stdout[-3000:], out.stderr[-3000:])
    return out


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """A fresh venv with vin_jax installed from this checkout; returns its python."""
    root = tmp_path_factory.mktemp("install")
    env_dir = root / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    python = env_dir / "bin" / "python"
    purelib = Path(
        subprocess.check_output(
            [python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], text=True
        ).strip()
    )
    ours = [sysconfig.get_paths()["purelib"], *site.getsitepackages()]
    (purelib / "_deps_from_the_test_env.pth").write_text("\n".join(dict.fromkeys(ours)) + "\n")
    if _can_build_wheels():
        _run(
            [sys.executable, "-m", "pip", "--python", python, "install", "--no-deps",
             "--no-build-isolation", "--no-index", "--no-cache-dir", str(REPO)],
            cwd=root, timeout=300,
        )  # fmt: skip
    else:  # setuptools < 70.1 without the wheel package: setuptools' own (non-editable) install
        src = root / "src"  # a copy: the build writes build/ and *.egg-info beside the sources
        files = subprocess.check_output(
            ["git", "-C", REPO, "ls-files", "-co", "--exclude-standard"], text=True
        ).split()
        for f in files:
            if (REPO / f).is_file():
                (src / f).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(REPO / f, src / f)
        _run(
            [python, "-c", "from setuptools import setup; setup()", "-q", "install",
             "--single-version-externally-managed", "--root=/", f"--prefix={env_dir}"],
            cwd=src, timeout=300,
        )  # fmt: skip
    return python


def test_the_installed_package_is_the_wheel_not_the_checkout(installed, tmp_path):
    out = _run(
        [installed, "-c", "import importlib.metadata as m, vin_jax, experiments; "
         "print(vin_jax.__file__); print(experiments.__file__); "
         "print(vin_jax.__version__, m.version('vin_jax')); "
         "print(len(vin_jax.pretrained.names()))"],
        cwd=tmp_path,
    )  # fmt: skip
    lib, exps, versions, shipped = out.stdout.splitlines()
    prefix = str(installed.parents[1])
    assert lib.startswith(prefix) and exps.startswith(prefix), (lib, exps)
    assert not lib.startswith(str(REPO))
    # One version number: the installed metadata's is the package's.
    assert versions.split() == [vin_jax.__version__, vin_jax.__version__]
    assert int(shipped) >= 1  # the pretrained planners' files are package data


def test_a_tiny_experiment_runs_from_outside_the_repository(installed, tmp_path):
    _run(
        [installed, "-m", "experiments.gridworld", "--preset", "tiny", "--out", "out"],
        cwd=tmp_path, timeout=600,
    )  # fmt: skip
    results = json.loads((tmp_path / "out" / "results.json").read_text())
    assert results["vin_jax"] == vin_jax.__version__
    assert 0.0 <= next(iter(results["variants"].values()))["final"]["strict_success"] <= 1.0
    assert (tmp_path / "out" / "summary.md").is_file()
