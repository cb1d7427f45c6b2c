"""Every experiment entry point run end to end on its ``tiny`` preset: flags, training, the final
evaluation, the K sweep, pictures, the summary and ``results.json``; and the library's
:func:`vin_jax.train_and_evaluate` / :func:`vin_jax.restore_run` that they are written with.

Each test runs ``main(argv)`` (the command line) in a temporary folder (the dataset cache included)
and asserts on what it wrote.
"""

from __future__ import annotations

import dataclasses
import json
import logging
from pathlib import Path

import jax
import matplotlib.image as mpimg
import numpy as np
import pytest

import vin_jax
from experiments import (
    beyond_horizon,
    cli,
    evaluate_run,
    four_rooms,
    gridworld,
    gridworld_figure5,
    gridworld_options,
    gridworld_options_report,
    vin_table1,
)
from vin_jax import models

pytestmark = pytest.mark.usefixtures("fast_compiles")


@pytest.fixture(autouse=True)
def _keep_logging():
    """The entry points configure logging (cli.setup_logging): put the root logger back."""
    root = logging.getLogger()
    handlers, level = root.handlers[:], root.level
    yield
    root.handlers[:] = handlers
    root.setLevel(level)


def _unit(x) -> bool:
    return 0.0 <= x <= 1.0


def _check_final(final: dict) -> None:
    """Rollout metrics that make sense: rates in [0, 1], strict success implies loose success."""
    for key in ("strict_success", "loose_success", "optimal_accuracy"):
        assert _unit(final[key]), (key, final[key])
    assert final["strict_success"] <= final["loose_success"]
    assert final["pairs"] >= 1


def _png(path: Path) -> None:
    assert path.is_file(), path
    assert mpimg.imread(path).shape[0] > 50


def _run_folder(path: Path, epochs: int) -> None:
    """A training run's folder: its config, one metrics row per epoch, a checkpoint."""
    assert (path / "config.json").is_file()
    rows = (path / "metrics.jsonl").read_text().splitlines()
    assert [json.loads(r)["epoch"] for r in rows] == list(range(1, epochs + 1))
    assert (path / "checkpoints" / str(epochs)).is_dir()


def _metadata(results: dict, module: str) -> None:
    assert results["command"].startswith(f"python -m experiments.{module} --preset tiny")
    assert results["machine"] and results["date"] and results["jax"] == jax.__version__


@pytest.fixture(scope="module")
def gridworld_run(tmp_path_factory):
    """``python -m experiments.gridworld --preset tiny``, run once for the tests that read it."""
    root = tmp_path_factory.mktemp("gridworld")
    handlers, level = logging.getLogger().handlers[:], logging.getLogger().level
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(root)  # the dataset cache goes under root/.cache
        assert gridworld.main(["--preset", "tiny", "--out", "out"]) == 0
    logging.getLogger().handlers[:] = handlers
    logging.getLogger().setLevel(level)
    return root


# --- experiments.gridworld ---------------------------------------------------------------------


def test_gridworld_writes_results_summary_and_pictures(gridworld_run):
    out = gridworld_run / "out"
    exp = gridworld.PRESETS["tiny"]
    results = json.loads((out / "results.json").read_text())
    _metadata(results, "gridworld")
    assert results["experiment"] == json.loads(json.dumps(dataclasses.asdict(exp)))
    assert results["data"]["test"]["pairs"] == exp.test_maps * exp.pairs
    assert results["data"]["validation"]["maps"] == exp.val_maps  # the curves' split
    assert results["curves_split"] == "validation"
    assert set(results["variants"]) == set(exp.variants) == {"cnn", "vin8"}
    for name, v in results["variants"].items():
        _check_final(v["final"])
        assert json.loads((out / name / "config.json").read_text())["curves_split"] == "validation"
        epochs = exp.cnn_epochs if name == "cnn" else exp.epochs
        assert v["epochs"] == epochs and len(v["curve_strict"]) == epochs
        assert all(_unit(x) for x in v["curve_strict"])
        assert v["train_seconds"] > 0 and v["samples_per_second_mean"] > 0
        _run_folder(out / name, epochs)
    assert results["variants"]["cnn"]["train_samples"] <= exp.cnn_max_samples
    (g,) = results["generalisation"]
    assert g["size"] == 8 and g["k"] == vin_jax.models.vin.default_k(8, 8)
    assert _unit(g["strict_success"]) and g["pairs"] == exp.generalise_maps * exp.pairs
    h = results["horizon"]  # the VINs' horizon diagnostic on the largest generalisation maps
    assert (h["size"], h["maps"], set(h["variants"])) == (8, exp.horizon_maps, {"vin8"})
    row = h["variants"]["vin8"]
    assert row["k"] == vin_jax.models.vin.default_k(8, 8) and 0 <= row["horizon"] <= 8 * 8
    summary = (out / "summary.md").read_text()
    assert "| vin8 |" in summary and "| cnn |" in summary and "| 8x8 | 12 |" in summary
    assert "Horizon diagnostic, vin8 (K = 12)" in summary and row["table"] in summary
    for name in ("curves", "observation", "reward", "value", "plan", "kernels", "horizon_vin8"):
        _png(out / f"{name}.png")


def test_restore_run_reads_back_the_trained_parameters(gridworld_run):
    out = gridworld_run / "out"
    for name in ("vin8", "cnn"):
        run = vin_jax.restore_run(out / name)
        exp = gridworld.PRESETS["tiny"]
        model_cfg, train_cfg = gridworld.model_configs(exp, name)
        assert run.model_config == model_cfg and run.train_config == train_cfg
        assert run.epoch == train_cfg.epochs and run.config["data"]["grid"]["height"] == exp.size
        template = models.make(model_cfg).init(jax.random.key(0), (exp.size, exp.size))
        assert jax.tree.structure(run.params) == jax.tree.structure(template)
        for got, want in zip(jax.tree.leaves(run.params), jax.tree.leaves(template), strict=True):
            assert got.shape == want.shape and got.dtype == want.dtype
        # Trained, not the initial parameters.
        assert any(
            not np.allclose(g, w)
            for g, w in zip(jax.tree.leaves(run.params), jax.tree.leaves(template), strict=True)
        )
    first = vin_jax.restore_run(out / "vin8", epoch=1)
    assert first.epoch == 1
    assert not all(
        np.array_equal(a, b)
        for a, b in zip(jax.tree.leaves(first.params), jax.tree.leaves(run.params), strict=True)
    )


def test_restore_run_refuses_a_folder_that_is_not_a_run(tmp_path):
    with pytest.raises(FileNotFoundError, match="no config.json"):
        vin_jax.restore_run(tmp_path)


# --- experiments.evaluate_run ------------------------------------------------------------------


def test_evaluate_run_reproduces_the_final_evaluation(gridworld_run, monkeypatch, capsys):
    """The restored checkpoint scores exactly what the run's own final evaluation scored."""
    monkeypatch.chdir(gridworld_run)  # the run's dataset cache
    results = json.loads((gridworld_run / "out" / "results.json").read_text())
    for name in ("vin8", "cnn"):
        run_dir = gridworld_run / "out" / name
        test_maps = str(gridworld.PRESETS["tiny"].test_maps)  # default: as many as training maps
        assert evaluate_run.main([str(run_dir), "--test-maps", test_maps]) == 0
        got = json.loads((run_dir / "eval.json").read_text())
        want = results["variants"][name]["final"]
        assert got["epoch"] == results["variants"][name]["epochs"]
        for key in ("strict_success", "loose_success", "optimal_accuracy", "pairs"):
            assert got[key] == pytest.approx(want[key]), (name, key)
    assert '"strict_success"' in capsys.readouterr().out
    assert evaluate_run.main([str(gridworld_run / "out" / "vin8"), "--pairs", "3"]) == 0  # 16 maps
    assert json.loads((gridworld_run / "out" / "vin8" / "eval.json").read_text())["pairs"] == 3


def test_evaluate_run_scores_a_run_without_data_on_another_runs_test_set(
    gridworld_run, monkeypatch, tmp_path, capsys
):
    monkeypatch.chdir(gridworld_run)  # the run's dataset cache
    import shutil

    run_dir = tmp_path / "no_data"  # a run trained elsewhere (e.g. beyond_horizon): no data config
    shutil.copytree(gridworld_run / "out" / "vin8", run_dir)
    for path in (run_dir / "config.json", run_dir / "checkpoints" / "run_config.json"):
        config = json.loads(path.read_text())  # and the copy its checkpoints were written with
        del config["data"]
        path.write_text(json.dumps(config))
    with pytest.raises(SystemExit):
        evaluate_run.main([str(run_dir)])
    assert "no data config" in capsys.readouterr().err
    assert evaluate_run.main([str(run_dir), "--data-from", str(gridworld_run / "out" / "cnn")]) == 0
    got = json.loads((run_dir / "eval.json").read_text())
    assert got["data_from"].endswith("cnn")
    assert evaluate_run.main([str(gridworld_run / "out" / "vin8")]) == 0
    own = json.loads((gridworld_run / "out" / "vin8" / "eval.json").read_text())
    for key in ("strict_success", "loose_success", "optimal_accuracy", "pairs"):
        assert got[key] == own[key], key  # the same test set, the same parameters
    with pytest.raises(SystemExit):
        evaluate_run.main([str(run_dir), "--data-from", str(tmp_path)])
    assert "--data-from:" in capsys.readouterr().err


def test_evaluate_run_on_a_folder_that_is_not_a_run_is_a_usage_error(tmp_path, capsys):
    with pytest.raises(SystemExit):
        evaluate_run.main([str(tmp_path)])
    assert "no config.json" in capsys.readouterr().err


# --- experiments.gridworld_figure5 -------------------------------------------------------------


def test_gridworld_figure5_draws_the_runs_of_a_gridworld_run(gridworld_run):
    out = gridworld_run / "out"
    png = gridworld_run / "figure5.png"
    curves = gridworld_figure5.main([str(out / "vin8"), str(out / "cnn"), "--out", str(png)])
    exp = gridworld.PRESETS["tiny"]
    np.testing.assert_allclose(curves[0].passes, np.arange(1, exp.epochs + 1))
    np.testing.assert_allclose(curves[1].passes, [1.0])  # one pass over the CNN's subset
    assert curves[0].label == "VIN, A_bar = 8" and curves[1].label.startswith("CNN")
    results = json.loads((out / "results.json").read_text())
    np.testing.assert_allclose(curves[0].strict, results["variants"]["vin8"]["curve_strict"])
    _png(png)


# --- experiments.gridworld_options -------------------------------------------------------------


@pytest.mark.slow
def test_gridworld_options_trains_the_variants_and_the_k_sweep(tmp_path, monkeypatch, capsys):
    """The whole run, the K sweep of flat VINs (scored by vin_jax.evaluation.evaluate) included."""
    monkeypatch.chdir(tmp_path)
    assert gridworld_options.main(["--preset", "tiny", "--out", "out"]) == 0
    out = tmp_path / "out"
    exp = gridworld_options.PRESETS["tiny"]
    results = json.loads((out / "results.json").read_text())
    _metadata(results, "gridworld_options")
    assert set(results["variants"]) == {f"options_{k}" for k in exp.kernels}
    for name, row in results["variants"].items():
        _check_final(row["final"])
        assert _unit(row["final"]["option_fraction"])
        assert row["final"]["pairs"] == min(exp.final_pairs, exp.test_maps * exp.pairs)
        assert len(row["curves"]["test_loss"]) == exp.epochs
        _run_folder(out / name, exp.epochs)
    assert (results["variants"]["options_3x3"]["kernel_size"], results["variants"]["options_5x5"]
            ["kernel_size"]) == (3, 5)  # fmt: skip
    default_k = gridworld_options.metacontroller(exp, exp.sweep_kernel).resolved_k(6, 6)
    assert default_k in exp.sweep_k and set(results["sweep"]["flat"]) == {
        str(k) for k in exp.sweep_k
    }
    assert set(results["sweep"]["options"]) == {str(k) for k in exp.sweep_k}
    # At the default K the sweep reuses the main run; the other K is trained.
    assert results["sweep"]["options"][str(default_k)] == results["variants"]["options_5x5"]
    for k in exp.sweep_k:
        flat = results["sweep"]["flat"][str(k)]
        assert flat["k"] == k and "option_fraction" not in flat["final"]
        _check_final(flat["final"])
        _run_folder(out / "sweep" / f"flat_k{k}", exp.epochs)
    other = [k for k in exp.sweep_k if k != default_k]
    for k in other:
        assert results["sweep"]["options"][str(k)]["k"] == k
        _run_folder(out / "sweep" / f"options_5x5_k{k}", exp.epochs)
    summary = (out / "summary.md").read_text()
    assert "| options_5x5 | 9 |" in summary and "K sweep" in summary
    assert summary.count("| flat |") == len(exp.sweep_k)
    for name in ("fig9_train_accuracy", "fig10_test_loss", "test_loss_raw", "test_success",
                 "sweep_k", "plan", "reward", "value", "kernels"):  # fmt: skip
        _png(out / f"{name}.png")
    # The figures and the summary redrawn from results.json alone (keys read back as strings).
    (out / "sweep_k.png").unlink()
    (out / "summary.md").write_text("")
    assert gridworld_options_report.main([str(out)]) == 0
    _png(out / "sweep_k.png")
    assert (out / "summary.md").read_text() == summary
    _merge_the_kernels_of_two_runs(out, summary, capsys)


def _merge_the_kernels_of_two_runs(out: Path, summary: str, capsys) -> None:
    """Two runs of one experiment, one kernel each (as two processes would write them), merged
    into one report; runs of other settings, or sharing a variant, are refused."""
    results = json.loads((out / "results.json").read_text())
    parts = []
    for kernel in ("3x3", "5x5"):
        part = {
            **results,
            "variants": {f"options_{kernel}": results["variants"][f"options_{kernel}"]},
        }
        part["experiment"] = {**results["experiment"], "kernels": [kernel]}
        part["sweep"] = results["sweep"] if kernel == "5x5" else {"flat": {}, "options": {}}
        part["command"] = f"python -m experiments.gridworld_options --kernels {kernel}"
        (out / kernel).mkdir()
        (out / kernel / "results.json").write_text(json.dumps(part))
        parts.append(str(out / kernel))
    merged = out / "merged"
    assert gridworld_options_report.main([*parts, "--out", str(merged)]) == 0
    back = json.loads((merged / "results.json").read_text())
    assert set(back["variants"]) == {"options_3x3", "options_5x5"}
    assert back["variants"] == {k: results["variants"][k] for k in back["variants"]}
    assert [m["run_dir"] for m in back["merged_from"]] == parts
    table = (merged / "summary.md").read_text()
    for line in summary.splitlines():
        if line.startswith("| options_") or line.startswith("| flat |"):
            assert line in table, line  # the same rows as the single run's summary
    assert "--kernels 3x3" in table and "--kernels 5x5" in table
    for name in ("fig9_train_accuracy", "fig10_test_loss", "sweep_k"):
        _png(merged / f"{name}.png")
    other = json.loads((out / "5x5" / "results.json").read_text())
    other["experiment"]["epochs"] += 1
    (out / "other").mkdir()
    (out / "other" / "results.json").write_text(json.dumps(other))
    for argv, match in (
        ([parts[0], str(out / "other"), "--out", str(out / "m2")], "epochs differ"),
        ([parts[1], parts[1], "--out", str(out / "m3")], "options_5x5 again"),
        (parts, "--out: expected"),
        ([parts[0], parts[1], "--out", parts[0]], "one of the run folders"),
    ):
        capsys.readouterr()
        with pytest.raises(SystemExit) as e:
            gridworld_options_report.main(argv)
        assert e.value.code == 2 and match in capsys.readouterr().err, (argv, match)


def test_smallest_k_reads_the_sweep_in_k_order_not_key_order():
    runs = {
        str(k): {"final": {"strict_success": s}} for k, s in ((29, 0.995), (8, 0.96), (12, 0.97))
    }
    assert gridworld_options_report.smallest_k(runs, 0.95) == 8  # "12" < "29" < "8" as strings
    assert gridworld_options_report.smallest_k(runs, 0.99) == 29
    assert gridworld_options_report.smallest_k(runs, 0.999) is None


def test_gridworld_options_report_refuses_a_folder_without_results(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        gridworld_options_report.main([str(tmp_path)])
    assert e.value.code == 2 and "results.json" in capsys.readouterr().err


# --- experiments.four_rooms --------------------------------------------------------------------


@pytest.mark.slow
def test_beyond_horizon_trains_each_planner_and_scores_every_test_set(
    tmp_path, monkeypatch, capsys
):
    monkeypatch.chdir(tmp_path)
    assert beyond_horizon.main(["--preset", "tiny", "--out", "out"]) == 0
    out = tmp_path / "out"
    exp = beyond_horizon.PRESETS["tiny"]
    results = json.loads((out / "results.json").read_text())
    _metadata(results, "beyond_horizon")
    assert set(results["planners"]) == {*exp.planners, *exp.pretrained} and exp.pretrained
    names = {f"random_{s}" for s in exp.test_sizes}
    names |= {f"{f}_{exp.family_test_size}" for f in exp.test_families}
    assert set(results["data"]["tests"]) == names
    for name, row in results["planners"].items():
        assert set(row["tests"]) == names
        for t in row["tests"].values():
            assert t["pairs"] == exp.test_maps and _unit(t["strict_success"])
            assert sum(b["pairs"] for b in t["strict_by_length"].values()) == t["pairs"]
        assert "| BFS distance |" in row["horizon"]["table"]
        assert mpimg.imread(out / f"horizon_{name}.png").ndim == 3
        if name in exp.pretrained:  # scored as shipped, not trained
            assert row["curves"] is None and not (out / name).exists()
            continue
        assert len(row["curves"]["strict_success"]) == exp.epochs
        _run_folder(out / name, exp.epochs)
        assert json.loads((out / name / "config.json").read_text())["curves_split"] == (
            "validation"
        )
    assert "| mvprop | random_12 |" in (out / "summary.md").read_text()
    # Shipped from its run folder, measured on fresh random maps of a size it was not trained on.
    from experiments import export_pretrained

    base = [str(out / "mvprop"), "--name", "tiny_mvprop", "--trained-by", "beyond_horizon tiny",
            "--pairs", "6", "--folder", str(tmp_path / "shipped")]  # fmt: skip
    assert export_pretrained.main([*base, "--heldout", "random", "--size", "12"]) == 0
    planner = vin_jax.pretrained.load("tiny_mvprop", tmp_path / "shipped")
    held = planner.metadata["heldout"]
    assert (held["source"], held["size"], held["pairs"]) == ("random", 12, 6)
    assert planner.metadata["grid_shape"] == (exp.train_size,) * 2
    rows = export_pretrained.heldout_rows(held, planner.metadata["train_data"], 6, held["seed"])
    assert rows[0].shape == (6, 12, 12) and rows[3] is None
    o, s, g, _ = rows
    assert (
        export_pretrained.measure(planner, o, start=s, goal=g)["strict_success"]
        == (held["strict_success"])
    )
    for argv, flag in (
        (base, "--heldout"),  # its config does not say its data: auto cannot choose
        ([*base, "--heldout", "random", "--size", str(exp.train_size)], "--size"),  # training size
        ([*base, "--heldout", "random"], "--size"),
    ):
        capsys.readouterr()
        with pytest.raises(SystemExit) as e:
            export_pretrained.main(argv)
        assert e.value.code == 2 and flag in capsys.readouterr().err


@pytest.mark.slow
def test_four_rooms_trains_both_levels_and_the_flat_vin(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert four_rooms.main(["--preset", "tiny", "--out", "out"]) == 0
    out = tmp_path / "out"
    exp = four_rooms.PRESETS["tiny"]
    results = json.loads((out / "results.json").read_text())
    _metadata(results, "four_rooms")
    h = results["hierarchy"]
    assert set(h) == {"learned", "expert_meta", "expert_sub", "expert"}
    for row in h.values():
        assert _unit(row["success"]) and row["pairs"] == exp.test_maps * exp.pairs
    # The exact experts at both levels solve every held-out pair at the option-level optimum.
    assert h["expert"]["success"] == 1.0 and h["expert"]["length_ratio_smdp"] == pytest.approx(1)
    assert h["expert"]["option_accuracy"] == 1.0
    assert len(results["subcontrollers"]) == 9
    assert all(_unit(s["success"]) for s in results["subcontrollers"])
    assert _unit(results["metacontroller"]["optimal_accuracy"])
    _check_final(results["flat"])
    assert results["flat"]["k"] == vin_jax.models.vin.default_k(exp.size, exp.size)
    assert set(results["train_seconds"]) == {"sub", "meta", "flat", "end_to_end"}
    assert len(results["curves"]["flat_loss"]) == exp.flat_epochs
    # Both levels fine-tuned together, scored beside the separate ones on the same pairs.
    e = results["end_to_end"]
    assert e["test"]["pairs"] == h["learned"]["pairs"] and _unit(e["test"]["success"])
    assert set(e["validation"]) == {"separate", "end_to_end"}
    for row in e["validation"].values():
        assert row["pairs"] == exp.val_maps * exp.pairs and _unit(row["success"])
    assert len(e["curves"]["loss"]) == len(e["curves"]["success"]) == exp.e2e_epochs
    assert e["train_seconds"] > 0
    # The per-epoch curves of the three models: on the validation layouts, not the test pairs.
    assert results["curves_split"] == "validation"
    assert results["data"]["validation_pairs"] == exp.val_maps * exp.pairs
    assert len(results["curves"]["flat_strict_success"]) == exp.flat_epochs
    assert len(results["curves"]["sub_success"]) == exp.sub_epochs
    assert len(results["curves"]["meta_optimal_accuracy"]) == exp.meta_epochs
    for key in ("flat_strict_success", "sub_success", "meta_optimal_accuracy"):
        assert all(_unit(x) for x in results["curves"][key]), key
    for name in ("sub", "meta", "flat"):
        config = json.loads((out / name / "config.json").read_text())
        assert config["curves_split"] == "validation", name
    for name, epochs in (
        ("sub", exp.sub_epochs),
        ("meta", exp.meta_epochs),
        ("flat", exp.flat_epochs),
        ("e2e", exp.e2e_epochs),
    ):
        _run_folder(out / name, epochs)
    summary = (out / "summary.md").read_text()
    assert "| expert meta + BFS subs | 100.00% |" in summary and "Flat VIN" in summary
    assert "fine-tuned end to end" in summary and "| end to end (test) |" in summary
    for name in ("observation", "meta_reward", "meta_value", "plan", "sub_value"):
        _png(out / f"{name}.png")


# --- experiments.vin_table1 --------------------------------------------------------------------


@pytest.mark.slow
def test_vin_table1_scores_the_three_models_on_the_original_8x8_data(tmp_path, monkeypatch, train8):
    # train8: a training file in the original format (conftest), so no external data is needed.
    monkeypatch.chdir(tmp_path)
    assert vin_table1.main(["--preset", "tiny", "--out", "out"]) == 0
    out = tmp_path / "out"
    results = json.loads((out / "results.json").read_text())
    assert set(results["runs"]) == {"vin8", "cnn8", "reactive_cnn8"}
    for name, row in results["runs"].items():
        _metadata(row, "vin_table1")
        f = row["final"]
        assert f["instances"] == vin_table1.PRESETS["tiny"].final_instances  # of the 1000
        assert _unit(f["success"]) and _unit(f["strict_success"]) and _unit(f["hit_rate"])
        assert f["strict_success"] <= f["success"]
        assert row["paper_success"] == pytest.approx(
            vin_table1.PAPER_SUCCESS[row["model"]][0] / 100
        )
        assert len(row["curve"]) == 1 and _unit(row["curve"][0]["success"])
        assert row["curves_split"] == "validation"  # held-out training layouts
        assert row["train_data"]["validation"]["maps"] == vin_table1.PRESETS["tiny"].val_maps
        assert json.loads((out / name / "config.json").read_text())["curves_split"] == "validation"
        _run_folder(out / name, 1)
    assert results["runs"]["vin8"]["k"] == 10 and results["runs"]["reactive_cnn8"]["k"] is None
    assert results["runs"]["cnn8"]["final"]["state_instances"] == 20  # the CNN's state subset
    summary = (out / "summary.md").read_text()
    for label in ("| 8x8 (K=10) | VIN |", "| 8x8 (K=10) | CNN |", "| 8x8 | reactive CNN |"):
        assert label in summary
    # Shipped, measured on the original test file (shipped with the package) as Table 1 scores it.
    from experiments import export_pretrained

    argv = [str(out / "vin8"), "--name", "tiny_t1", "--trained-by", "vin_table1 tiny",
            "--size", "8", "--pairs", "40", "--folder", str(tmp_path / "shipped")]  # fmt: skip
    assert export_pretrained.main(argv) == 0  # --heldout auto: a Table 1 run's config
    planner = vin_jax.pretrained.load("tiny_t1", tmp_path / "shipped")
    held = planner.metadata["heldout"]
    assert (held["source"], held["size"], held["pairs"]) == ("original", 8, 40)
    assert held["file"] == "gridworld_8_test.mat" and planner.metadata["grid_shape"] == (8, 8)
    assert 0 <= held["strict_success"] <= held["table1_success"] <= 1
    obstacles, start, goal, demo = export_pretrained.heldout_rows(held, None, 40, held["seed"])
    assert obstacles.shape == (40, 8, 8) and (demo >= 1).all()
    again = export_pretrained.measure(planner, obstacles, start=start, goal=goal, demo_length=demo)
    assert again == {k: held[k] for k in again}
    with pytest.raises(SystemExit) as e:  # Table 1 has no 12x12 file
        export_pretrained.main([*argv[:-6], "--size", "12", "--folder", str(tmp_path)])
    assert e.value.code == 2


# --- experiments.cli ---------------------------------------------------------------------------


def test_setup_logging_sends_the_library_records_to_stderr(capsys):
    cli.setup_logging()
    logging.getLogger("vin_jax.runs").info("hello from the library")
    logging.getLogger("orbax").info("not shown")
    err = capsys.readouterr().err
    assert "hello from the library\n" in err and "not shown" not in err


def test_every_experiment_has_a_tiny_preset_and_its_config_validates():
    for mod in (gridworld, gridworld_options, four_rooms, vin_table1):
        assert {"quick", "paper", "tiny"} <= set(mod.PRESETS)
        cls = type(mod.PRESETS["tiny"])
        assert cls.__dataclass_params__.frozen and "__post_init__" in vars(cls)
    with pytest.raises(ValueError, match="variants"):
        dataclasses.replace(gridworld.PRESETS["tiny"], variants=("vin9",))
    with pytest.raises(ValueError, match="meta_states"):
        dataclasses.replace(four_rooms.PRESETS["tiny"], meta_states="some")
    with pytest.raises(ValueError, match="size"):
        dataclasses.replace(four_rooms.PRESETS["tiny"], size=8)


def test_train_and_evaluate_scores_the_final_parameters_on_the_given_pairs(tmp_path):
    """The final evaluation runs ``final_evaluate_fn`` on ``final_pairs``; the result's final
    metrics are its; the run folder reads back to the same parameters."""
    from vin_jax.data import building, datasets
    from vin_jax.domains import gridworld as gw

    cfg = datasets.DatasetConfig(gw.GridWorldConfig(5, 5, 3), num_maps=6, pairs_per_map=2)
    ds = building.build_dataset(jax.random.key(0), cfg)
    calls = []

    def final_fn(params, model_config, test_ds, corner_cutting, pairs):
        calls.append(pairs)
        return vin_jax.evaluation.evaluate(params, model_config, test_ds, corner_cutting, pairs)

    model = vin_jax.VINConfig(k=4, l_h=4, impl="reference")
    train = vin_jax.TrainConfig(batch_size=4, epochs=1, eval_pairs=0)  # no per-epoch evaluation
    pairs = vin_jax.runs.pair_subset(ds.num_pairs, 5, seed=0)
    res = vin_jax.train_and_evaluate(
        model, train, ds, ds, run_dir=tmp_path / "r", final_evaluate_fn=final_fn,
        final_pairs=pairs, progress=False,
    )  # fmt: skip
    assert len(calls) == 1 and np.array_equal(calls[0], pairs) and res.final["pairs"] == 5
    assert len(res.metrics) == 1 and "strict_success" not in res.metrics[0]
    assert res.run_dir == tmp_path / "r" and res.train_seconds > 0 and res.eval_seconds >= 0
    restored = vin_jax.restore_run(tmp_path / "r")
    for a, b in zip(jax.tree.leaves(restored.params), jax.tree.leaves(res.params), strict=True):
        np.testing.assert_array_equal(a, b)
    # The finished run resumed: nothing is trained, and its train time is still the run's.
    res2 = vin_jax.train_and_evaluate(
        model, train, ds, ds, run_dir=tmp_path / "r", resume=True, final_evaluate_fn=final_fn,
        final_pairs=pairs, progress=False,
    )  # fmt: skip
    assert res2.metrics == res.metrics and res.metrics[0]["wall_seconds"] > 0
    assert res2.train_seconds == res.train_seconds == res.metrics[0]["wall_seconds"]


def test_pair_subset_is_fixed_sorted_and_none_for_all():
    a = vin_jax.runs.pair_subset(100, 10, seed=3)
    assert len(a) == 10 and np.all(np.diff(a) > 0)
    np.testing.assert_array_equal(a, vin_jax.runs.pair_subset(100, 10, seed=3))
    assert vin_jax.runs.pair_subset(100, None, 3) is None
    assert vin_jax.runs.pair_subset(100, 100, 3) is None
    with pytest.raises(ValueError, match="n:"):
        vin_jax.runs.pair_subset(100, 0, 3)


# --- experiments.export_pretrained -------------------------------------------------------------


def test_export_pretrained_measures_and_ships_a_run(gridworld_run, tmp_path, capsys):
    from experiments import export_pretrained
    from vin_jax import pretrained

    run_dir = gridworld_run / "out" / "vin8"
    argv = [str(run_dir), "--name", "tiny_vin", "--trained-by", "python -m experiments.gridworld "
            "--preset tiny", "--pairs", "12", "--folder", str(tmp_path)]  # fmt: skip
    assert export_pretrained.main(argv) == 0
    planner = pretrained.load("tiny_vin", tmp_path)
    held = planner.metadata["heldout"]
    assert held["pairs"] == 12 and _unit(held["strict_success"])
    assert planner.metadata["trained_by"].startswith("python -m experiments.gridworld")
    assert planner.metadata["train_data"]["seed"] != held["seed"]
    # The figure is the planner's own: measuring again on the same pairs gives it back.
    obstacles, start, goal = export_pretrained.heldout_pairs(
        planner.metadata["train_data"], 12, held["seed"]
    )
    assert held["source"] == "generated"
    assert export_pretrained.measure(planner, obstacles, start=start, goal=goal) == {
        k: v for k, v in held.items() if k not in ("seed", "grid", "source")
    }
    assert "strict" in capsys.readouterr().out
