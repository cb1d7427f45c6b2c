"""experiments.long_horizon end to end on its tiny preset (a tiny gated run trained by
experiments.beyond_horizon)."""

import json

import pytest

import vin_jax
from experiments import beyond_horizon, long_horizon

# Compile-bound (small maps, many programs): 152 s optimised, 90 s without most optimisations.
pytestmark = pytest.mark.usefixtures("fast_compiles")


@pytest.fixture(scope="module")
def gated_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bh") / "out"
    argv = ["--preset", "tiny", "--planners", "gated", "--pretrained", "--out", str(out)]
    assert beyond_horizon.main(argv) == 0
    assert "| gated | random_12 |" in (out / "summary.md").read_text()
    return out / "gated"


def _restored(run_dir):
    run = vin_jax.restore_run(run_dir)
    return run.model_config, run.params


def test_long_horizon_scores_every_planner_and_variant_and_ships(gated_run, tmp_path, monkeypatch):
    monkeypatch.setenv("VIN_JAX_CACHE_DIR", str(tmp_path / "cache"))
    out, shipped = tmp_path / "lh", tmp_path / "shipped"
    argv = ["--preset", "tiny", "--runs", str(gated_run), "--pretrained", "mvprop32",
            "--ship", "tiny_gated", "--ship-folder", str(shipped), "--out", str(out)]  # fmt: skip
    assert long_horizon.main(argv) == 0
    results = json.loads((out / "results.json").read_text())
    exp = long_horizon.PRESETS["tiny"]
    assert set(results["planners"]) == {"gated", "gated (mask)", "gated (constant)", "mvprop32"}
    names = {f"maze_{s}" for s in exp.maze_sizes} | {f"random_{exp.random_size}"}
    names |= {f"{f}_{exp.family_size}" for f in long_horizon.FAMILY_NAMES} | {"paper_20"}
    for name, row in results["planners"].items():
        assert set(row["tests"]) == names
        for t in row["tests"].values():
            assert 0.0 <= t["strict_success"] <= 1.0
            assert sum(b["pairs"] for b in t["strict_by_length"].values()) == t["pairs"]
        assert ("horizon" in row) == ("(" not in name)  # the diagnostic: planners, not ablations
    assert results["planners"]["gated"]["horizon"]["maps"] == exp.horizon_maps
    # The paper's test split: its held-out layouts with the paper's 10 pairs each, 20x20.
    assert results["tests"]["paper_20"]["pairs"] == exp.paper_maps * 10
    # The mask gate with constant costs is BFS: so is the constant-cost variant of a gate that
    # closes exactly the walls; the mask variant keeps the learned costs.
    cert = results["planners"]["gated"]["wall_certificate"]
    assert cert["patterns"] == 512 and 0 <= cert["walls_open"] <= 256
    assert results["planners"]["gated (mask)"]["model"]["gate"] == "mask"
    assert results["planners"]["gated (constant)"]["model"]["costs"] == "constant"
    planner = vin_jax.pretrained.load("tiny_gated", shipped)
    meta = planner.metadata
    assert set(meta["heldout"]["tests"]) == names and meta["heldout"]["size"] == 64
    assert meta["wall_certificate"] == cert
    diag = results["planners"]["gated"]["horizon"]  # the integer, and the diagnostic's summary
    assert meta["horizon"] == diag["horizon"] and planner.horizon() == diag["horizon"]
    assert meta["horizon_diagnostic"] == {k: diag[k] for k in ("size", "maps", "horizon")}
    for key in ("pairs", "strict_success", "max_length"):
        want = results["planners"]["gated"]["tests"]["maze_15"][key]
        assert meta["heldout"]["tests"]["maze_15"][key] == want
    assert "| gated | maze_15 |" in (out / "summary.md").read_text()


def test_bad_flags_are_refused(tmp_path):
    with pytest.raises(ValueError, match="runs: .* has no config.json"):
        long_horizon.run(
            long_horizon.PRESETS["tiny"].__class__(runs=(str(tmp_path),)), tmp_path / "out"
        )
    for argv in (
        ["--preset", "tiny", "--maze-maps", "3"],  # one count for two sizes
        ["--preset", "tiny", "--variants", "none"],
    ):
        with pytest.raises(SystemExit) as e:
            long_horizon.main(argv)
        assert e.value.code == 2
