"""A real multi-process run: two processes on this machine join one JAX runtime
(``jax.distributed.initialize`` with a localhost coordinator, one CPU device each, JAX's CPU
collectives: gloo) and train a tiny VIN data-parallel through the library's one training loop.
Their parameters equal a single-process run's on the same global batches; the run folder is
written once (not once per process) and a killed two-process run resumes from its checkpoint to
the same parameters. Importing vin_jax reads nothing from the backend, so the initialize call can
come after the imports."""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import textwrap
from pathlib import Path

import jax
import numpy as np
import pytest

import vin_jax
from vin_jax import training
from vin_jax.data import building, datasets
from vin_jax.data.datasets import Dataset
from vin_jax.domains import gridworld

REPO = Path(__file__).resolve().parent.parent
TIMEOUT = 240

MODEL = dict(k=3, l_h=4, l_q=8, impl="reference")
TRAIN = dict(batch_size=8, epochs=2, eval_pairs=0)

# A worker: ``python -c WORKER process_id num_processes port data.npz run_dir resume``.
WORKER = textwrap.dedent(
    f"""
    import json, sys
    import jax, numpy as np
    import vin_jax  # before initialize: importing must not start the backend
    from vin_jax import training
    from vin_jax.data.datasets import Dataset

    pid, nproc, port, data, run_dir, resume = sys.argv[1:7]
    pid, nproc = int(pid), int(nproc)
    if nproc > 1:
        jax.distributed.initialize(f"localhost:{{port}}", nproc, pid, initialization_timeout=120)
    with np.load(data) as z:
        ds = Dataset(**{{k: z[k] for k in z.files}})
    res = training.train(vin_jax.VINConfig(**{MODEL!r}), training.TrainConfig(**{TRAIN!r}), ds,
                         run_dir=run_dir, resume=resume == "1", progress=False)
    leaves = [np.asarray(x).ravel().tolist() for x in jax.tree.leaves(res.params)]
    print(json.dumps({{"processes": jax.process_count(), "devices": jax.device_count(),
                      "local_devices": jax.local_device_count(), "leaves": leaves}}))
    """
)


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> tuple[Dataset, Path]:
    """A tiny dataset, built once and handed to the workers as a plain .npz."""
    cfg = datasets.DatasetConfig(gridworld.GridWorldConfig(5, 5, 4), num_maps=4, pairs_per_map=4)
    ds = building.build_dataset(jax.random.key(0), cfg)
    path = tmp_path_factory.mktemp("data") / "ds.npz"
    np.savez(path, **{f: np.asarray(getattr(ds, f)) for f in datasets.FIELDS})
    return ds, path


def _env() -> dict:
    env = dict(os.environ)
    env.update(
        JAX_PLATFORMS="cpu",
        XLA_FLAGS=f"{env.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count=1",
        JAX_DISABLE_MOST_OPTIMIZATIONS="1",  # compile-bound tiny trainings
        PYTHONPATH=str(REPO) + os.pathsep + env.get("PYTHONPATH", ""),
    )
    return env


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def _last_json(text: str) -> dict:
    return json.loads(text.strip().splitlines()[-1])


def _single(ds: Dataset) -> dict:
    """The reference: this process (one device), the same data and configs."""
    res = training.train(
        vin_jax.VINConfig(**MODEL), training.TrainConfig(**TRAIN), ds, progress=False
    )
    return {"leaves": [np.asarray(x).ravel().tolist() for x in jax.tree.leaves(res.params)]}


def _pair(data: Path, run_dir: Path, resume: bool = False) -> list[dict]:
    port = str(_free_port())
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                "-c",
                WORKER,
                str(i),
                "2",
                port,
                str(data),
                str(run_dir),
                str(int(resume)),
            ],
            env=_env(),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=REPO,
        )  # fmt: skip
        for i in range(2)
    ]
    results = []
    try:
        for p in procs:
            stdout, stderr = p.communicate(timeout=TIMEOUT)
            assert p.returncode == 0, stderr[-3000:]
            results.append(_last_json(stdout))
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    return results


def _close(a: dict, b: dict) -> None:
    for x, y in zip(a["leaves"], b["leaves"], strict=True):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=2e-5, atol=1e-6)


def test_two_processes_train_like_one_and_resume_from_their_checkpoint(data, tmp_path):
    ds, path = data
    run = tmp_path / "run"
    p0, p1 = _pair(path, run)
    assert (p0["processes"], p0["devices"], p0["local_devices"]) == (2, 2, 1)
    assert p0["leaves"] == p1["leaves"]  # one replicated model
    _close(_single(ds), p0)  # the same global batches: the same parameters

    # Written once: one config, one metrics row per epoch, each checkpoint once with one digest.
    rows = [json.loads(r) for r in (run / "metrics.jsonl").read_text().splitlines()]
    assert [r["epoch"] for r in rows] == [1, 2]
    assert json.loads((run / "config.json").read_text())["model"]["l_h"] == MODEL["l_h"]
    ckpt = run / "checkpoints"
    assert sorted(int(p.name) for p in ckpt.iterdir() if p.name.isdigit()) == [1, 2]
    for step in ("1", "2"):
        assert [p.name for p in (ckpt / step).glob("*.json")] == ["vin_jax_digest.json"]

    # Killed after epoch 1 (the last checkpoint and metrics row gone): both resume to the end.
    shutil.rmtree(ckpt / "2")
    (run / "metrics.jsonl").write_text(json.dumps(rows[0]) + "\n")
    r0, r1 = _pair(path, run, resume=True)
    assert r0["leaves"] == r1["leaves"] == p0["leaves"]  # bit-exact with the uninterrupted run
    rows = [json.loads(r) for r in (run / "metrics.jsonl").read_text().splitlines()]
    assert [r["epoch"] for r in rows] == [1, 2]

    # The 2-process folder reads back in this one process (saved replicated over 2 devices).
    restored = vin_jax.restore_run(run)
    assert restored.epoch == 2
    assert _leaves(restored.params) == p0["leaves"]
    assert _leaves(vin_jax.restore_run(run, epoch=1).params) != p0["leaves"]
    resumed = training.train(
        vin_jax.VINConfig(**MODEL), training.TrainConfig(**TRAIN), ds, run_dir=run, resume=True,
        progress=False,
    )  # fmt: skip
    assert _leaves(resumed.params) == p0["leaves"]


def test_a_one_process_checkpoint_resumes_in_two_processes(data, tmp_path):
    ds, path = data
    run = tmp_path / "one"
    one = training.train(
        vin_jax.VINConfig(**MODEL), training.TrainConfig(**TRAIN), ds, run_dir=run,
        progress=False,
    )  # fmt: skip
    shutil.rmtree(run / "checkpoints" / "2")  # killed after epoch 1
    rows = (run / "metrics.jsonl").read_text().splitlines()
    (run / "metrics.jsonl").write_text(rows[0] + "\n")
    r0, r1 = _pair(path, run, resume=True)
    assert r0["leaves"] == r1["leaves"]
    _close({"leaves": _leaves(one.params)}, r0)
    assert vin_jax.restore_run(run).epoch == 2


def _leaves(params) -> list:
    return [np.asarray(x).ravel().tolist() for x in jax.tree.leaves(params)]


def test_importing_vin_jax_and_the_experiments_starts_no_backend():
    code = (
        "import vin_jax, vin_jax.evaluation, vin_jax.planners, experiments.gridworld, "
        "experiments.four_rooms, experiments.vin_table1, experiments.gridworld_options\n"
        "from jax._src import xla_bridge\n"
        "print(xla_bridge.backends_are_initialized())"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], env=_env(), capture_output=True, text=True,
        timeout=TIMEOUT, cwd=REPO, check=True,
    )  # fmt: skip
    assert out.stdout.strip().splitlines()[-1] == "False", out.stderr[-2000:]
