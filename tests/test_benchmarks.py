"""The benchmark's case selection and target table (not its timings)."""

import dataclasses

from benchmarks import vi_speed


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
    table = vi_speed.target_table(rows).splitlines()
    assert "| 20x20, K = 30, B = 128 | train | 3,000 | 1,500 | 0.50 |" in table
    assert "| 20x20, K = 30, B = 128 | plan | 25,000 | 50,000 | 2.00 |" in table
    assert "| 28x28, K = 36, B = 128 | plan | 13,000 | 6,500 | 0.50 |" in table
    assert "| 28x28, K = 36, B = 128 | train | 1,200 | nan | nan |" in table
