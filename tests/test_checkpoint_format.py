"""The checkpoint layout: a step is the training state as a tree named by its pytree paths, read by
name with plain orbax and no template; save and restore round-trip bit-exactly; a run folder of an
older vin_jax (positional keys "00000", ...) is still read and resumed, or refused with a message
that names it and says what to do; a newer format is refused; reading a run writes nothing."""

from __future__ import annotations

import hashlib
import json
import logging
import shutil
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax
import orbax.checkpoint as ocp
import pytest

import vin_jax
from vin_jax import training
from vin_jax.data import building, datasets
from vin_jax.domains import gridworld
from vin_jax.integrity import tree_digest, write_json_atomic
from vin_jax.training import checkpoints

MODEL = vin_jax.VINConfig(k=3, l_h=4, l_q=8, impl="reference")
TC = training.TrainConfig(batch_size=4, epochs=2, eval_pairs=0, learning_rate=1e-2)


@pytest.fixture(scope="module")
def ds():
    cfg = datasets.DatasetConfig(gridworld.GridWorldConfig(5, 5, 3), num_maps=4, pairs_per_map=2)
    return building.build_dataset(jax.random.key(0), cfg)


def _train(ds, run_dir: Path, resume: bool = False):
    return training.train(MODEL, TC, ds, run_dir=run_dir, resume=resume, progress=False)


@pytest.fixture(scope="module")
def full(ds, tmp_path_factory):
    """A finished 2-epoch run in the current format."""
    return _train(ds, tmp_path_factory.mktemp("full") / "run")


def _legacy_save(self, epoch: int, state) -> None:
    """``Manager.save`` as vin_jax wrote it before named checkpoints (format 1)."""
    tree = {f"{i:05d}": leaf for i, leaf in enumerate(jax.tree.leaves(state))}
    self._mngr.save(epoch, args=ocp.args.StandardSave(tree))
    self._mngr.wait_until_finished()
    digest = {"sha256": tree_digest(tree), "leaves": len(tree)}
    write_json_atomic(self.directory / str(epoch) / checkpoints.DIGEST_FILE, digest)


def _legacy_run(ds, run_dir: Path, monkeypatch, stop_after: int | None = None) -> None:
    """Train a run that saves the old way (killed after epoch ``stop_after``)."""

    def save(self, epoch, state):
        _legacy_save(self, epoch, state)
        if epoch == stop_after:
            raise KeyboardInterrupt

    with monkeypatch.context() as m:
        m.setattr(checkpoints.Manager, "save", save)
        if stop_after is None:
            _train(ds, run_dir)
        else:
            with pytest.raises(KeyboardInterrupt):
                _train(ds, run_dir)


def _bits(tree) -> list[bytes]:
    return [np.asarray(x).tobytes() for x in jax.tree.leaves(tree)]


def _same(a, b) -> bool:
    """Bit-exact: the same structure, dtypes, shapes and bytes."""
    la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
    return (
        jax.tree.structure(a) == jax.tree.structure(b)
        and [(np.asarray(x).dtype, np.shape(x)) for x in la]
        == [(np.asarray(x).dtype, np.shape(x)) for x in lb]
        and _bits(a) == _bits(b)
    )


def _dicts(tree):
    """Every dict in a nested dict, ``tree`` included."""
    yield tree
    for v in tree.values():
        if isinstance(v, dict):
            yield from _dicts(v)


def test_a_step_is_a_named_tree_that_plain_orbax_reads_without_a_template(full):
    step = full.run_dir / "checkpoints" / "2"
    with ocp.StandardCheckpointer() as reader:
        tree = reader.restore((step / "default").absolute())
    assert set(tree) == {"params", "opt_state", "step"}
    assert set(tree["params"]) == set(full.params) == {"h", "q_r", "q_v", "r"}
    assert set(tree["params"]["h"]) == {"kernel", "bias"}
    assert _same(jax.tree.map(np.asarray, tree["params"]), full.params)
    assert int(tree["step"]) == full.metrics[-1]["step"]
    adam = [d for d in _dicts(tree["opt_state"]) if {"count", "mu", "nu"} <= set(d)]
    assert len(adam) == 1 and set(adam[0]["mu"]) == set(full.params)
    digest = json.loads((step / checkpoints.DIGEST_FILE).read_text())
    assert digest["format"] == checkpoints.FORMAT == 2
    assert digest["leaves"] == len(jax.tree.leaves(tree))


def test_save_and_restore_round_trip_bit_exactly(tmp_path):
    tc = training.TrainConfig(grad_clip=1.0, schedule="cosine")  # chained states, an EmptyState
    opt = training.make_optimizer(tc, 10)
    rng = np.random.default_rng(0)
    params = {
        "conv": {"kernel": jnp.asarray(rng.normal(size=(3, 3, 2, 4)), jnp.float32)},
        "odd": jnp.asarray([np.nan, -0.0, 1e-45, 3.0], jnp.float32),  # NaN, -0, a subnormal
        "half": jnp.asarray(rng.normal(size=(2, 3)), jnp.bfloat16),
    }
    template = training.TrainState(params, opt.init(params), jnp.int32(0))
    grads = jax.tree.map(jnp.ones_like, params)
    updates, opt_state = opt.update(grads, template.opt_state, params)
    state = training.TrainState(optax.apply_updates(params, updates), opt_state, jnp.int32(1))
    manager = checkpoints.Manager(tmp_path / "ck", {"train": {}})
    manager.save(1, state)
    restored, epoch = manager.restore(template)
    manager.close()
    assert epoch == 1 and _same(restored, state) and not _same(restored, template)
    saved = checkpoints.restore_verified(tmp_path / "ck")
    assert saved.format == checkpoints.FORMAT and set(saved.tree["params"]) == set(params)
    assert _same(checkpoints.from_named_tree(template, saved.tree), state)


def test_a_state_whose_leaves_cannot_be_named_is_refused():
    with pytest.raises(ValueError, match=r"cannot name the state's leaf at \['a.b'\]"):
        checkpoints.named_tree({"a.b": jnp.zeros(1)})  # orbax joins names with "."
    with pytest.raises(ValueError, match="cannot name the state's leaf at the root"):
        checkpoints.named_tree(jnp.zeros(1))


def test_an_old_format_run_is_read_and_resumed_bit_exactly(ds, full, tmp_path, monkeypatch, caplog):
    run = tmp_path / "old"
    _legacy_run(ds, run, monkeypatch, stop_after=1)
    with ocp.StandardCheckpointer() as reader:  # really the old layout
        assert set(reader.restore((run / "checkpoints" / "1" / "default").absolute())) >= {"00000"}
    with caplog.at_level(logging.WARNING):
        old = vin_jax.restore_run(run)
    assert "older vin_jax with positional keys" in caplog.text
    assert str((run / "checkpoints" / "1").absolute()) in caplog.text
    assert old.epoch == 1 and _same(old.params, vin_jax.restore_run(full.run_dir, epoch=1).params)
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="vin_jax.training.checkpoints"):
        resumed = _train(ds, run, resume=True)
    assert "older vin_jax with positional keys" in caplog.text
    assert _same(resumed.params, full.params)
    assert [r["loss"] for r in resumed.metrics] == [r["loss"] for r in full.metrics]
    # The resumed epoch was saved named; the old step stays readable beside it.
    assert (
        json.loads((run / "checkpoints" / "2" / checkpoints.DIGEST_FILE).read_text())["format"] == 2
    )
    assert checkpoints.restore_verified(run / "checkpoints", epoch=1).format == checkpoints.LEGACY
    assert _same(vin_jax.restore_run(run).params, full.params)


def test_an_old_format_step_that_does_not_fit_is_a_clear_error(tmp_path, monkeypatch):
    folder = tmp_path / "ck"
    old_state = {"a": jnp.zeros(2), "b": jnp.ones(3), "c": jnp.int32(1)}
    with monkeypatch.context() as m:
        m.setattr(checkpoints.Manager, "save", _legacy_save)
        manager = checkpoints.Manager(folder, {"train": {}})
        manager.save(1, old_state)
        manager.close()
    manager = checkpoints.Manager(folder, {"train": {}})
    with pytest.raises(checkpoints.CheckpointError) as e:
        manager.restore({"a": jnp.zeros(2), "b": jnp.ones(3)})
    manager.close()
    msg = str(e.value)
    assert str(folder.absolute() / "1") in msg
    assert "older vin_jax with positional keys" in msg and "3 arrays do not fit" in msg
    assert "train the run again" in msg and "version that wrote it" in msg
    assert (folder / "1").is_dir()  # nothing deleted


def test_a_newer_format_is_refused_and_kept(ds, full, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(full.run_dir, run)
    digest_file = run / "checkpoints" / "2" / checkpoints.DIGEST_FILE
    digest = json.loads(digest_file.read_text())
    digest_file.write_text(json.dumps({**digest, "format": 99}))
    with pytest.raises(checkpoints.CheckpointError, match=r"/2 was written by a newer vin_jax"):
        vin_jax.restore_run(run)
    with pytest.raises(checkpoints.CheckpointError, match="checkpoint format 99"):
        _train(ds, run, resume=True)
    assert sorted(p.name for p in (run / "checkpoints").iterdir() if p.name.isdigit()) == ["1", "2"]


def _snapshot(folder: Path) -> dict:
    """Every file's bytes (hashed), size and mtime, and every folder's listing and mtime."""
    out = {}
    for p in sorted([folder, *folder.rglob("*")]):
        st = p.stat()
        if p.is_dir():
            out[str(p)] = ("dir", sorted(c.name for c in p.iterdir()), st.st_mtime_ns)
        else:
            out[str(p)] = (hashlib.sha256(p.read_bytes()).hexdigest(), st.st_size, st.st_mtime_ns)
    return out


def test_restore_run_writes_nothing_into_the_run(ds, full, tmp_path, monkeypatch):
    new, old = tmp_path / "new", tmp_path / "old"
    shutil.copytree(full.run_dir, new)  # copy2: mtimes kept, the fixture's folder untouched
    _legacy_run(ds, old, monkeypatch)
    for run in (new, old):
        before = _snapshot(run)
        assert len(before) > 10
        for epoch in (None, 1):
            vin_jax.restore_run(run, epoch=epoch)
        assert _snapshot(run) == before, run


def test_a_run_whose_config_json_was_edited_is_refused_naming_the_change(full, tmp_path):
    from experiments import evaluate_run

    run = tmp_path / "run"
    shutil.copytree(full.run_dir, run)
    config = json.loads((run / "config.json").read_text())
    config["model"]["l_h"] = 9  # another model's parameters would not fit
    config["data"] = {"grid": {"height": 5, "width": 5}}
    (run / "config.json").write_text(json.dumps(config))
    with pytest.raises(ValueError, match=r"^run_dir: .*config\.json differs from the config its "
                       r"checkpoints were written with \(data: None != .*; was config\.json "
                       r"edited\?"):  # fmt: skip
        vin_jax.restore_run(run)
    config.pop("data")
    (run / "config.json").write_text(json.dumps(config))
    with pytest.raises(ValueError, match=r"\(model\.l_h: 4 != 9, "):
        evaluate_run.evaluate_run(run)
    # What the message says to do restores the run.
    shutil.copy(run / "checkpoints" / "run_config.json", run / "config.json")
    assert _same(vin_jax.restore_run(run).params, full.params)


@pytest.mark.parametrize(
    ("epoch", "message"),
    [
        ("2", r"^epoch: expected an int \(a saved epoch\) or None \(the newest\), got '2' \(str\)"),
        (2.0, r"^epoch: expected an int .*, got 2\.0 \(float\)"),
        (True, r"^epoch: expected an int .*, got True \(bool\)"),
        (99, r"^epoch: no checkpoint of epoch 99 in .*checkpoints; the saved epochs are \[1, 2\]$"),
        (0, r"^epoch: no checkpoint of epoch 0 in .*; the saved epochs are \[1, 2\]$"),
    ],
    ids=["str", "float", "bool", "missing", "zero"],
)
def test_restore_run_names_a_bad_epoch_and_the_epochs_that_exist(full, epoch, message):
    with pytest.raises(ValueError, match=message) as e:
        vin_jax.restore_run(full.run_dir, epoch=epoch)
    assert "delete" not in str(e.value)  # the checkpoints are fine: no advice to delete them


def test_restore_run_takes_a_numpy_int_epoch(full):
    assert vin_jax.restore_run(full.run_dir, epoch=np.int64(1)).epoch == 1


def test_checkpoints_of_another_state_are_not_called_damaged(full):
    other = {"w": jax.ShapeDtypeStruct((3,), jnp.float32)}
    with pytest.raises(checkpoints.CheckpointError) as e:
        checkpoints.restore_verified(full.run_dir / "checkpoints", other)
    msg = str(e.value)
    assert "holds other arrays than this state" in msg and "not damaged (keep them)" in msg
    assert "rm -r" not in msg and "delete" not in msg
    with pytest.raises(checkpoints.CheckpointError, match=r"epoch 1 in .* cannot be used.*\[2\]"):
        checkpoints.restore_verified(full.run_dir / "checkpoints", other, epoch=1)


def test_restore_run_falls_back_from_random_bytes_without_event_loop_noise(full, tmp_path):
    """A VIN's parameters read alone (restore_run, in a fresh process) from a step whose array
    files are random bytes: one warning line, no "Event loop is closed" tracebacks (30 before)."""
    import os
    import subprocess
    import sys

    run = tmp_path / "run"
    shutil.copytree(full.run_dir, run)
    rng = np.random.default_rng(3)
    data = [p for p in (run / "checkpoints" / "2").rglob("*") if p.parent.name == "d"]
    assert data
    for f in data:
        f.write_bytes(rng.integers(0, 256, 300, np.uint8).tobytes())
    repo = Path(__file__).resolve().parent.parent
    env = {**os.environ, "PYTHONPATH": str(repo) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    code = f"import vin_jax; print(vin_jax.restore_run({str(run)!r}).epoch)"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == "1"
    assert "Event loop is closed" not in out.stderr and "Traceback" not in out.stderr, out.stderr
    assert "checkpoint skipped" in out.stderr
