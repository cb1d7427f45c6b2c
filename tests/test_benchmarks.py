"""The benchmark's case selection and target table (not its timings)."""

import dataclasses

import numpy as np

from benchmarks import vi_speed
from benchmarks.vi_speed_report import table, target_table


def _row(case, impl, mode, rate):
    return {"case": dataclasses.asdict(case), "impl": impl, "mode": mode, "samples_per_s": rate}


def test_targets_run_only_the_target_cases():
    assert vi_speed.cases(vi_speed.parse(["--targets"])) == list(vi_speed.TARGETS)
    full = vi_speed.cases(vi_speed.parse([]))
    assert set(vi_speed.TARGETS) <= set(full) and len(full) > len(vi_speed.TARGETS)


def test_target_table_compares_the_fast_path_with_each_target():
    c20, c28 = vi_speed.TARGETS
    rows = [
        _row(c20, "reference", "train", 9999.0),  # not the fast path: ignored
        _row(c20, "fast", "train", 1500.0),
        _row(c20, "fast", "plan", 50000.0),
        _row(c28, "fast", "plan", 6500.0),
    ]
    table = target_table(rows, vi_speed.TARGETS).splitlines()
    assert "| 20x20, K = 30, B = 128 | train | 3,000 | 1,500 | 0.50 |" in table
    assert "| 20x20, K = 30, B = 128 | plan | 25,000 | 50,000 | 2.00 |" in table
    assert "| 28x28, K = 36, B = 128 | plan | 13,000 | 6,500 | 0.50 |" in table
    assert "| 28x28, K = 36, B = 128 | train | 1,200 | nan | nan |" in table


def test_path_batch_counts_the_states_its_pairs_score():
    case = vi_speed.Case(8, None, 8)
    obstacles, batch, max_distance, states = vi_speed.path_batch(case)
    assert batch["position"].shape[0] == 8 and obstacles.shape[1:] == (8, 8)
    mask = batch["mask"]
    # Each pair scores its path's states (its BFS distance of them), so more states than pairs.
    assert states == int(mask.sum()) and states > 8
    assert (batch["distance"][mask] >= 1).all() and max_distance >= batch["distance"][mask].max()
    goal = batch["goal"][:, None, :]
    assert not (batch["position"] == goal).all(-1)[mask].any()  # the goal itself is not a state


def test_target_table_adds_the_path_mode_row_in_states_per_second():
    c20, _ = vi_speed.TARGETS
    row = {**_row(c20, "fast", "train_paths", 6000.0), "samples": 1200}
    table = target_table([row], vi_speed.TARGETS).splitlines()
    assert (
        "| 20x20, K = 30, B = 128 pairs (1200 states) | train_paths (states/s) | 3,000 | 6,000 | 2.00 |"
        in table
    )


def test_table_puts_reference_and_fast_side_by_side_with_their_ratio():
    c20, _ = vi_speed.TARGETS
    timing = {"k": 30, "median_s": 0.01, "min_s": 0.009, "max_s": 0.02}
    rows = [
        {**_row(c20, "reference", "train", 500.0), **timing},
        {**_row(c20, "fast", "train", 2000.0), **timing, "compile_s": 1.5},
        {**_row(c20, "numpy", "plan", 800.0), **timing},  # numpy alone: no row of its own
    ]
    lines = table(rows).splitlines()
    assert len(lines) == 3  # header, rule, one train row
    cells = [c.strip() for c in lines[2].strip("|").split("|")]
    assert cells[:8] == ["20x20", "30", "128", "3x3", "train", "500", "2000", "4.0x"]
    assert cells[9] == "- / 1.50"  # compile time recorded for the fast row only


def test_planner_speed_puts_the_vin_and_mvprop_side_by_side_with_their_ratio():
    from benchmarks import planner_speed

    def row(planner, rate, iterations):
        return {"case": {"size": 64, "batch": 32}, "planner": planner, "mode": "plan",
                "samples_per_s": rate, "median_s": 32 / rate, "compile_s": 1.0,
                "iterations": iterations}  # fmt: skip

    lines = planner_speed.table([row("vin", 100.0, 91), row("mvprop", 250.0, 64)]).splitlines()
    assert lines[2] == (
        "| 64x64 | 32 | plan | 91 | 100 | 64 | 250 | 2.50x | 320.0 / 128.0 | 1.00 / 1.00 |"
    )
    assert planner_speed.parse(["--quick"]).sizes == [20, 32]


def test_planner_speed_batch_labels_are_the_experts_moves():
    from benchmarks import planner_speed
    from vin_jax.core.moves import MOVES
    from vin_jax.domains import bfs

    obs, pos, label = planner_speed.batch(planner_speed.Case(8, 4))
    assert obs.shape == (4, 8, 8, 2) and pos.shape == (4, 2) and label.shape == (4,)
    obstacles = np.asarray(obs[..., 1]) > 0
    goal = np.argwhere(np.asarray(obs[..., 0]) > 0)[:, 1:]
    dist, _ = bfs.goal_maps(obstacles, goal.astype(np.int32))
    nxt = np.asarray(pos) + np.asarray(MOVES)[np.asarray(label)]
    here = dist[np.arange(4), pos[:, 0], pos[:, 1]]
    assert (dist[np.arange(4), nxt[:, 0], nxt[:, 1]] == here - 1).all()  # one step closer


def test_planner_scaling_table_puts_every_planner_beside_the_bfs_expert():
    from benchmarks import planner_speed

    def row(planner, kind, ms, iterations):
        return {"case": {"size": 128, "batch": 4}, "planner": planner, "kind": kind,
                "ms_per_map": ms, "iterations": iterations}  # fmt: skip

    rows = [row("bfs", "maze", 2.0, 900), row("mvprop", "maze", 50.0, 1200),
            row("gated", "maze", 10.0, 904), row("bfs", "random", 1.0, 80)]  # fmt: skip
    lines = planner_speed.scaling_table(rows).splitlines()
    assert lines[0].startswith(
        "| maps | size | B | bfs iterations | bfs ms/map | mvprop iterations"
    )
    assert "| maze | 128x128 | 4 | 900 | 2.0 | 1200 | 50.0 | 904 | 10.0 | 25.0x | 5.0x |" in lines
    assert "| random | 128x128 | 4 | 80 | 1.0 | - | - | - | - | - | - |" in lines
    opts = planner_speed.parse(["--scaling"])
    assert opts.sizes == [64, 128, 256] and opts.batch == 4


def test_the_benchmarks_train_step_is_the_librarys_and_lowers_the_loss():
    """vi_speed times the library's optimiser step (training.make_update): ten steps on one
    batch lower its loss, and the state counts them."""
    import jax

    from vin_jax import training
    from vin_jax.models import vin

    case = vi_speed.Case(8, None, 8)
    cfg = case.config("reference")
    obs, pos, labels = vi_speed.random_batch(case)
    params = vin.init(jax.random.key(0), cfg, obs.shape[1:])
    opt, _, train = vi_speed.make_fns(cfg)
    state = training.TrainState(params, opt.init(params), 0)
    step = jax.jit(train)
    first = None
    for _ in range(10):
        state, loss, _ = step(state, obs, pos, labels)
        first = float(loss) if first is None else first
    assert int(state.step) == 10 and float(loss) < first


def test_planner_speed_runs_as_a_module_and_writes_its_rows(tmp_path):
    """``python -m benchmarks.planner_speed`` end to end on 8x8 maps (its scaling section once
    sat below the ``__main__`` guard, so the command failed on a name it had not defined yet)."""
    import json
    import subprocess
    import sys

    out = tmp_path / "bench"
    cmd = [sys.executable, "-m", "benchmarks.planner_speed", "--sizes", "8", "--batch", "2",
           "--repeats", "1", "--max-repeats", "1", "--min-time", "0", "--out", str(out)]  # fmt: skip
    subprocess.run(cmd, check=True, capture_output=True, timeout=600)
    rows = [json.loads(x) for x in (out / "planner_speed.jsonl").read_text().splitlines()]
    assert {(r["planner"], r["mode"]) for r in rows} == {
        (p, m) for p in ("vin", "mvprop") for m in ("plan", "train")
    }
    assert all(r["median_s"] > 0 for r in rows)


def test_rooms_speed_table_compares_every_planner_with_the_hierarchy():
    import pytest

    from benchmarks import rooms_speed

    rows = [
        {"world": "2x2", "size": 33, "pairs": 8, "planner": p, "pairs_per_s": v, "median_s": 8 / v,
         "first_call_s": 1.0, "reached": 1.0, "decisions_per_pair": 3.0, "length_ratio": 1.0}
        for p, v in (("rooms_any", 200.0), ("vin20_2ch", 2000.0))
    ]  # fmt: skip
    lines = rooms_speed.table(rows).splitlines()
    assert "| 2x2 | 33x33 | 8 | 1 | rooms_any | 200.0 |" in lines[2], lines[2]
    assert lines[2].endswith("1.00x |")
    assert "| vin20_2ch | 2,000.0 |" in lines[3] and lines[3].endswith("10.00x |")
    for bad in (["--planners", "nope"], ["--planners", "nope/per_row"], ["--rooms", "0"],
                ["--pairs", "0"], ["--queries-per-map", "0"]):  # fmt: skip
        with pytest.raises(SystemExit):
            rooms_speed.parse(bad)
    opts = rooms_speed.parse(["--planners", "rooms_any/per_row,bfs"])
    assert opts.planners == ["rooms_any/per_row", "bfs"]


def test_rooms_speed_many_queries_per_map_times_the_cache_and_the_per_row_path(tmp_path):
    """Both paths of the rooms hierarchy plan the same rows with the same outcome; the BFS
    expert is exact."""
    from benchmarks import rooms_speed

    rows = rooms_speed.main(
        ["--rooms", "1", "--pairs", "6", "--queries-per-map", "3", "--repeats", "1",
         "--planners", "rooms_any,rooms_any/per_row,bfs", "--out", str(tmp_path)]
    )  # fmt: skip
    by = {r["planner"]: r for r in rows}
    assert set(by) == {"rooms_any", "rooms_any/per_row", "bfs"}
    assert all(r["pairs"] == 6 and r["queries_per_map"] == 3 for r in rows)
    for key in ("reached", "length_ratio", "decisions_per_pair"):
        assert by["rooms_any"][key] == by["rooms_any/per_row"][key], key
    assert by["bfs"]["reached"] == 1.0 and by["bfs"]["length_ratio"] == 1.0
    assert (tmp_path / "rooms_speed_many.md").read_text().count("| 1x1 |") == 3


def test_subcontroller_training_table_reports_the_vmapped_speed_up():
    import pytest

    from benchmarks import subcontroller_training as sc

    row = {"l_h": 8, "k": 20, "window": 19, "batch": 8, "vmapped_s": 0.05, "sequential_s": 0.1,
           "speedup": 2.0, "vmapped_first_call_s": 5.0, "sequential_first_call_s": 4.0,
           "max_param_difference": 3e-8}  # fmt: skip
    line = sc.table([row]).splitlines()[2]
    assert "| 50 ms | 100 ms | 2.00x | 5.0 / 4.0 s |" in line
    for bad in (["--batch", "0"], ["--l-h", "0"]):
        with pytest.raises(SystemExit):
            sc.parse(bad)


def test_write_results_appends_the_rows_and_writes_the_table(tmp_path, capsys):
    import json

    from benchmarks import results_io

    out = str(tmp_path / "bench")
    results_io.write_results(out, "x", [{"a": 1}], "# run 1\n")
    results_io.write_results(out, "x", [{"a": 2}, {"a": 3}], "# run 2\n")
    lines = (tmp_path / "bench" / "x.jsonl").read_text().splitlines()
    assert [json.loads(x) for x in lines] == [{"a": 1}, {"a": 2}, {"a": 3}]  # appended
    assert (tmp_path / "bench" / "x.md").read_text() == "# run 2\n"  # this run's table
    assert "# run 2" in capsys.readouterr().out
    # A table of every run (a function of all the rows), under another name, not printed.
    table = lambda rows: f"{sum(r['a'] for r in rows)}\n"  # noqa: E731
    results_io.write_results(out, "x", [{"a": 4}], table, md_name="x_all", echo=False)
    assert (tmp_path / "bench" / "x_all.md").read_text() == "10\n"
    assert capsys.readouterr().out == "" and results_io.read_rows(out, "x")[-1] == {"a": 4}
    assert results_io.read_rows(out, "missing") == []


def test_every_benchmark_writes_its_files_through_results_io():
    from pathlib import Path

    folder = Path(vi_speed.__file__).parent
    by_hand = [
        p.name
        for p in folder.glob("*.py")
        if p.name != "results_io.py"
        and ("open(" in p.read_text() or ".write_text(" in p.read_text())
    ]
    assert by_hand == []


def test_plan_buckets_ladder_counts_plans_compiles_from_cold_and_its_table():
    from benchmarks import plan_buckets

    record = plan_buckets.ladder(batches=(3, 5), size=8, l_h=4)
    assert record["rows"] == [3, 5] and record["budget"] is None
    assert record["compiled_shapes"] >= 2 and record["compilations"] >= record["compiled_shapes"]
    assert all(t >= 8 and t & (t - 1) == 0 for t in record["path_steps"])  # powers of two
    again = plan_buckets.ladder(batches=(3, 5), size=8, l_h=4)  # cold again: the same count
    assert again["compiled_shapes"] == record["compiled_shapes"]
    table = plan_buckets.ladder_table([record]).splitlines()
    assert table[2].startswith("| 3, 5 (8x8) | default | ")
