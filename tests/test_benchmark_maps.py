"""experiments.benchmark end to end on a tiny folder of two maps written here (one with a
.scen, one sampled): results.json, summary.md, per-bucket figures, the progress line, resume,
and a planner refused under a rule it was not trained for."""

import json

import numpy as np
import pytest

from experiments import benchmark as exp
from vin_jax.data import movingai
from vin_jax.domains import shortest_path as sp
from vin_jax.pipelines import benchmark


@pytest.fixture
def folder(tmp_path):
    rng = np.random.default_rng(3)
    maps = tmp_path / "maps"
    maps.mkdir()
    a = rng.random((10, 13)) < 0.2
    a[5, :11] = True  # a wall with a way round: long detours
    b = rng.random((12, 12)) < 0.25
    movingai.write_map(maps / "alpha.map", a)
    movingai.write_map(maps / "beta.map", b)
    free = np.argwhere(~a)
    rows = []
    while len(rows) < 6:
        s, g = free[rng.integers(len(free))], free[rng.integers(len(free))]
        opt = sp.numpy_dijkstra(a, g, False, "octile")[tuple(s)]
        if np.isfinite(opt) and (s != g).any():
            rows.append((s, g, opt))
    scen = movingai.Scenario(
        np.array([int(o // 4) for _, _, o in rows], np.int32),
        ("maps/alpha.map",) * len(rows),
        np.tile(np.array([[10, 13]], np.int32), (len(rows), 1)),
        np.array([s for s, _, _ in rows], np.int32),
        np.array([g for _, g, _ in rows], np.int32),
        np.array([o for _, _, o in rows]),
    )
    movingai.write_scen(maps / "alpha.map.scen", scen)
    return maps, scen


def test_whole_run_expert(folder, tmp_path, capsys):
    maps, scen = folder
    out = tmp_path / "out"
    exp.main(["--maps", str(maps), "--planner", "expert", "--queries", "7", "--seed", "1",
              "--no-corner-cutting", "--move-cost", "octile", "--out", str(out)])  # fmt: skip
    results = json.loads((out / "results.json").read_text())
    assert list(results["maps"]) == ["alpha.map", "beta.map"]
    alpha, beta = results["maps"]["alpha.map"], results["maps"]["beta.map"]
    assert alpha["queries"] == len(scen) and alpha["queries_from"].endswith("alpha.map.scen")
    assert beta["queries"] == 7 and beta["queries_from"] == "sampled"
    for r in (alpha, beta):
        assert r["reached"] == 1.0 and r["optimal_rate"] == 1.0 and r["hit_rate"] == 0.0
        assert r["suboptimality"] == pytest.approx(1.0, abs=1e-12)
        assert r["time_per_query_s"] > 0 and r["precompute_s"] > 0
    assert alpha["scen_optimal_max_error"] < 1e-6  # the expert's costs are the .scen's
    buckets = results["aggregate"]["buckets"]
    assert sum(b["pairs"] for b in buckets.values()) == len(scen) + 7
    want = {str(int(b)) for b in scen.bucket}
    assert want <= set(alpha["by_bucket"])
    assert results["aggregate"]["overall"]["reached"] == 1.0
    summary = (out / "summary.md").read_text()
    assert "| alpha.map | 10x13 | 6 | 100.00% |" in summary and "| bucket |" in summary
    assert "corner_cutting=False, move_cost='octile'" in summary
    err = capsys.readouterr().err
    assert "benchmark [########################] 13/13 (100%)" in err and "map beta.map" in err

    # Resume: both maps are in results.json, so nothing is planned again.
    def boom(*a, **k):
        raise AssertionError("run_map called on a resumed map")

    before = (out / "results.json").read_text()
    orig, benchmark.run_map = benchmark.run_map, boom
    try:
        exp.main(["--maps", str(maps), "--planner", "expert", "--queries", "7", "--seed", "1",
                  "--no-corner-cutting", "--move-cost", "octile", "--out", str(out),
                  "--resume"])  # fmt: skip
    finally:
        benchmark.run_map = orig
    again = json.loads((out / "results.json").read_text())
    assert again["maps"] == json.loads(before)["maps"]


def test_resume_another_config_refused(folder, tmp_path):
    maps, _ = folder
    cfg = benchmark.BenchmarkConfig(maps=str(maps), queries=3)
    benchmark.run_benchmark(cfg, tmp_path / "o")
    with pytest.raises(ValueError, match="written by another config"):
        benchmark.run_benchmark(
            benchmark.BenchmarkConfig(maps=str(maps), queries=4), tmp_path / "o", resume=True
        )


def test_gated32_refused_under_the_benchmark_rule(folder, tmp_path):
    maps, _ = folder
    cfg = benchmark.BenchmarkConfig(maps=str(maps), planner="gated32")
    with pytest.raises(ValueError, match=r"'gated32' was trained for \(corner_cutting=True"):
        benchmark.run_benchmark(cfg, tmp_path / "o")
    assert not (tmp_path / "o" / "results.json").exists()


def test_gated32_under_its_own_rule(folder, tmp_path):
    maps, _ = folder
    cfg = benchmark.BenchmarkConfig(
        maps=str(maps), planner="gated32", corner_cutting=True, move_cost="unit", queries=5
    )
    results = benchmark.run_benchmark(cfg, tmp_path / "o")
    for r in results["maps"].values():
        assert r["reached"] == 1.0 and r["suboptimality"] == pytest.approx(1.0)
        assert r["scen_optimal_max_error"] is None  # another rule than the .scen's


def test_scen_of_another_map_size_refused(folder, tmp_path):
    maps, scen = folder
    bad = movingai.Scenario(scen.bucket, scen.map_name, scen.map_shape + 1, scen.start,
                            scen.goal, scen.optimal)  # fmt: skip
    movingai.write_scen(maps / "alpha.map.scen", bad)
    cfg = benchmark.BenchmarkConfig(maps=str(maps), queries=3)
    with pytest.raises(ValueError, match=r"alpha.map.scen: problem 1: map size 14x11"):
        benchmark.run_benchmark(cfg, tmp_path / "o")


def test_sampled_queries_in_the_largest_component():
    o = np.zeros((6, 6), bool)
    o[:, 2] = True  # columns 0-1 (12 cells) and 3-5 (18 cells)
    s, g = benchmark.sample_queries(o, 50, 0, "m", False)
    assert (s[:, 1] >= 3).all() and (g[:, 1] >= 3).all() and (s != g).any(1).all()
    s2, _ = benchmark.sample_queries(o, 50, 0, "m", False)
    np.testing.assert_array_equal(s, s2)
    # Without corner cutting two cells touching only at a corner are not connected.
    d = np.ones((4, 4), bool)
    d[0, 0] = d[1, 1] = d[1, 2] = False
    assert benchmark.largest_component(d, False).sum() == 2
    assert benchmark.largest_component(d, True).sum() == 3


def test_scen_optimal_taken_as_given_without_verification(folder, tmp_path):
    maps, scen = folder
    doubled = movingai.Scenario(scen.bucket, scen.map_name, scen.map_shape, scen.start,
                                scen.goal, 2 * scen.optimal)  # fmt: skip
    movingai.write_scen(maps / "alpha.map.scen", doubled)
    given = benchmark.run_benchmark(
        benchmark.BenchmarkConfig(maps=str(maps), queries=3, verify_optimal=False), tmp_path / "a"
    )["maps"]["alpha.map"]
    assert given["optimal_from"] == "scen" and given["suboptimality"] == pytest.approx(0.5)
    assert given["scen_optimal_max_error"] is None
    checked = benchmark.run_benchmark(
        benchmark.BenchmarkConfig(maps=str(maps), queries=3), tmp_path / "b"
    )["maps"]["alpha.map"]
    assert checked["optimal_from"] == "expert" and checked["suboptimality"] == pytest.approx(1.0)
    assert checked["scen_optimal_max_error"] == pytest.approx(float(scen.optimal.max()), rel=1e-6)
