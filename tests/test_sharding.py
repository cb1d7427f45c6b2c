"""Data parallelism: 4 (forced host) devices train to the same parameters as 1 device, for the
flat VIN and for the four-rooms sub-controllers and metacontroller (the same loop shards them)."""

import json
import os
import subprocess
import sys
import textwrap

import numpy as np

TESTS = os.path.dirname(os.path.abspath(__file__))
SCRIPT = textwrap.dedent(
    """
    import json, sys
    import jax, numpy as np
    from vin_jax.data import datasets
    from vin_jax.data import building
    from vin_jax.domains import gridworld
    from vin_jax import training
    from vin_jax.models import vin
    cfg = datasets.DatasetConfig(grid=gridworld.GridWorldConfig(6, 6, 6), num_maps=20,
                                 pairs_per_map=4, seed=0)
    ds = building.build_dataset(jax.random.key(0), cfg)
    mc = vin.VINConfig(k=6, l_h=8, impl="reference")
    bs = int(sys.argv[1])
    tc = training.TrainConfig(batch_size=bs, epochs=2, eval_pairs=0)
    try:
        res = training.train(mc, tc, ds, progress=False)
    except ValueError as e:
        print(json.dumps({"error": str(e)}))
        raise SystemExit(0)
    trees, split = [res.params], []
    if sys.argv[2] == "hierarchy":  # the sub-controllers and metacontroller on synthetic data
        sys.path.insert(0, sys.argv[3])
        import test_training_loop as t
        from vin_jax.hierarchy import train as ht
        from vin_jax.training import sharding
        real = sharding.shard_batch

        def recording(batch, mesh, axis=0):  # is every batch leaf split over all devices?
            out = real(batch, mesh, axis)
            split.extend(x.addressable_shards[0].data.shape[axis] * jax.device_count()
                         == x.shape[axis] for x in jax.tree.leaves(out) if x.ndim > axis)
            return out

        sharding.shard_batch = recording
        htc = training.TrainConfig(batch_size=4, epochs=1)
        trees.append(ht.train_subcontrollers(t.SUB_CFG, htc, t.synthetic_sub_data(), "cells",
                                             progress=False).params)
        trees.append(ht.train_metacontroller(t.META_CFG, htc, t.synthetic_meta_data(),
                                             progress=False).params)
    leaves = [np.asarray(x).ravel().tolist() for x in jax.tree.leaves(trees)]
    print(json.dumps({"devices": jax.device_count(), "leaves": leaves, "split": split}))
    """
)


def _run(devices: int, batch: int, hierarchy: bool = False) -> dict:
    env = dict(os.environ)
    env["XLA_FLAGS"] = (
        f"{env.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count={devices}"
    )
    # Compile-bound tiny trainings: both sides compiled without most optimisations.
    env["JAX_DISABLE_MOST_OPTIMIZATIONS"] = "1"
    env["JAX_PLATFORMS"] = "cpu"
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(batch), "hierarchy" if hierarchy else "flat", TESTS],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_four_devices_match_one_device():
    one = _run(1, 16, hierarchy=True)
    four = _run(4, 16, hierarchy=True)
    assert one["devices"] == 1 and four["devices"] == 4
    assert four["split"] and all(four["split"])  # the hierarchy's batches were sharded
    for a, b in zip(one["leaves"], four["leaves"], strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=2e-4, atol=2e-6)


def test_batch_not_divisible_by_devices_is_a_clear_error():
    out = _run(4, 18)
    assert "batch_size" in out["error"] and "4 devices" in out["error"]
