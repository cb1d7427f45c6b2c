"""One writer per run folder (vin_jax.training.lock): a live holder, in another process, makes a
fresh run, a resume and an export of the folder fail at once with the holder's process id named;
a holder killed with SIGKILL leaves a lock that is free; the temporary folder of an interrupted
orbax save is removed when the run is resumed."""

from __future__ import annotations

import dataclasses
import os
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vin_jax import training
from vin_jax.training import lock

REPO = Path(__file__).resolve().parent.parent
TC = training.TrainConfig(batch_size=8, epochs=1, learning_rate=1e-1, schedule="constant")

HOLDER = textwrap.dedent(
    """
    import sys, time
    from vin_jax.training import lock
    with lock.hold(sys.argv[1], "holding for a test"):
        print("held", flush=True)
        time.sleep(300)
    """
)


def _loss(params, inputs, batch):
    logits = batch["x"] @ params["w"]
    loss = -jnp.take_along_axis(jax.nn.log_softmax(logits), batch["y"][:, None], 1).mean()
    return loss, (jnp.argmax(logits, -1) == batch["y"]).mean()


def _batches(epoch, i):
    rng = np.random.default_rng([epoch, i])
    return {"x": rng.normal(size=(8, 4)).astype(np.float32), "y": rng.integers(0, 2, 8)}


def _fit(run_dir: Path, resume: bool = False, tc: training.TrainConfig = TC):
    opt = training.make_optimizer(tc, 2 * tc.epochs)
    params = {"w": jnp.zeros((4, 2), jnp.float32)}
    state = training.TrainState(params, opt.init(params), jnp.int32(0))
    return training.fit(
        state, _loss, opt, _batches, 2, tc, run_dir=run_dir, resume=resume, progress=False
    )


@pytest.fixture
def holder(tmp_path):
    """A live process holding ``tmp_path / "run"``'s lock; killed (SIGKILL) at the end."""
    run = tmp_path / "run"
    env = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.Popen(
        [sys.executable, "-c", HOLDER, str(run)], stdout=subprocess.PIPE, text=True, env=env
    )
    try:
        assert proc.stdout.readline().strip() == "held"
        yield run, proc
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(timeout=30)


def test_a_live_holder_refuses_a_fresh_run_a_resume_and_an_export_naming_its_pid(holder):
    run, proc = holder
    for resume in (False, True):
        with pytest.raises(lock.RunLocked, match=rf"in use by process {proc.pid}\b.*--out"):
            _fit(run, resume=resume)
    assert not (run / "checkpoints").exists()  # refused before anything was written

    from experiments import export_pretrained

    (run / "config.json").write_text("{}")
    with pytest.raises(lock.RunLocked, match=rf"process {proc.pid}\b"):
        export_pretrained.main([str(run), "--name", "x", "--trained-by", "test"])


def test_a_killed_holders_lock_is_free(holder):
    run, proc = holder
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    assert (run / lock.LOCK_FILE).exists()  # left behind by the dead process, yet free
    res = _fit(run)
    assert [m["epoch"] for m in res.metrics] == [1]
    assert not (run / lock.LOCK_FILE).exists()  # a normal exit removes it


def test_one_process_cannot_hold_a_folder_twice_and_releases_it(tmp_path):
    with lock.hold(tmp_path, "first") as path:
        assert lock.holder(path)["pid"] == os.getpid()
        with pytest.raises(lock.RunLocked, match=rf"process {os.getpid()} on \S+ \(first since"):
            with lock.hold(tmp_path, "second"):
                pass
        with lock.hold(tmp_path, "another process index", process_index=1):
            pass  # the processes of one multi-process job lock their own files
    with lock.hold(tmp_path, "third"):
        pass


def test_a_stale_orbax_tmp_folder_is_removed_on_the_next_start(tmp_path, caplog):
    run, tc = tmp_path / "run", dataclasses.replace(TC, epochs=2)
    _fit(run, tc=tc)
    shutil.rmtree(run / "checkpoints" / "2")  # killed while saving epoch 2: its tmp folder stays
    stale = run / "checkpoints" / "2.orbax-checkpoint-tmp-1234567"
    (stale / "default").mkdir(parents=True)
    (stale / "default" / "junk").write_bytes(b"half a save")
    with caplog.at_level("WARNING", logger="vin_jax.training.lock"):
        res = _fit(run, resume=True, tc=tc)
    assert not stale.exists()
    assert "interrupted save" in caplog.text and str(stale) in caplog.text
    assert [m["epoch"] for m in res.metrics] == [1, 2]
    assert sorted(p.name for p in (run / "checkpoints").iterdir() if p.is_dir()) == ["1", "2"]


def test_a_reader_of_a_folder_it_cannot_write_reads_without_a_lock(tmp_path, monkeypatch):
    monkeypatch.setattr(lock.os, "access", lambda path, mode: False)  # as if read-only
    with lock.hold(tmp_path, "export", reader=True) as path:
        assert path is None and not (tmp_path / lock.LOCK_FILE).exists()
    with lock.hold(tmp_path, "training") as path:  # a writer still locks (and then fails)
        assert path == tmp_path / lock.LOCK_FILE
