"""Shared test set-up: a headless matplotlib, and an original-format VIN training file built from
the test demonstrations shipped with the package (so no test needs external data)."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")
# XLA:CPU's fusion emitters compile this suite's many small programs 20-40% slower than the
# older loop emitters (A/B on test_end_to_end, test_gated_prop, test_plan_hierarchy); the
# suite is mostly compile time. Set before the backend starts; subprocesses inherit it.
if "xla_cpu_use_fusion_emitters" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (
        os.environ.get("XLA_FLAGS", "") + " --xla_cpu_use_fusion_emitters=false"
    ).strip()

from pathlib import Path  # noqa: E402

import jax  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from vin_jax.data import original as od  # noqa: E402
from vin_jax.data import original_files as of  # noqa: E402


@pytest.fixture
def train8(tmp_path_factory, monkeypatch) -> Path:
    """A ``gridworld_8.mat`` in the original training format, found through
    ``$VIN_JAX_TAMAR_DATA``: the shipped 8x8 test demonstrations (the odd ones transposed, so
    that most of their layouts are not test maps), each followed by its path from the second
    cell (several paths to a goal, as in the original training files)."""
    folder = tmp_path_factory.mktemp("train8")
    test = od.load_test(8)  # the copy shipped with the package
    maps, paths = [], []
    for i, (m, p, n) in enumerate(
        zip(np.asarray(test.obstacles), np.asarray(test.demo_path), test.demo_length, strict=True)
    ):
        m, p = (m, p[: int(n) + 1]) if i % 2 == 0 else (m.T, p[: int(n) + 1, ::-1])
        for q in (p, p[1:]) if n > 1 else (p,):
            maps.append(m)
            paths.append(q)
    monkeypatch.setenv(of.ENV_VAR, str(folder))
    return od.write_train(folder / "gridworld_8.mat", np.stack(maps), paths)


@pytest.fixture(scope="module")
def fast_compiles():
    """XLA without most optimisations, for modules whose runs are compile-bound (seconds, not
    minutes): ``pytestmark = pytest.mark.usefixtures("fast_compiles")``."""
    before = jax.config.read("jax_disable_most_optimizations")
    jax.config.update("jax_disable_most_optimizations", True)
    yield
    jax.config.update("jax_disable_most_optimizations", before)


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_code():
    """Drop every compiled executable after each test module: one process compiles thousands
    of programs over the suite, and with all of them kept XLA's compiler aborted (here) or
    segfaulted (in CI) at 75-80% of the suite, the process at 6.2 GB; released per module it
    stays near 3 GB and the suite completes."""
    yield
    jax.clear_caches()
    import gc

    gc.collect()


@pytest.fixture(scope="session")
def _logging_baseline():
    import logging

    root = logging.getLogger()
    levels = {n: logging.getLogger(n).level for n in ("vin_jax", "experiments", "__main__")}
    return list(root.handlers), root.level, levels


@pytest.fixture(autouse=True)
def _restore_logging(_logging_baseline):
    """An entry point's ``setup_logging`` configures the root logger for its process; in the
    suite that would outlive the test (or the module fixture) that ran it, and later tests'
    records would reach its handler. After every test the logging set-up of the session's start
    comes back."""
    import logging

    yield
    handlers, root_level, levels = _logging_baseline
    root = logging.getLogger()
    root.handlers[:] = handlers
    root.setLevel(root_level)
    for n, level in levels.items():
        logging.getLogger(n).setLevel(level)
