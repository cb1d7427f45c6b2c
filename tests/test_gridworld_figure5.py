import json

import matplotlib.image as mpimg
import numpy as np
import pytest

from experiments import gridworld_figure5 as fig5


def _run(tmp_path, name, model, train, rows, train_samples=1000):
    d = tmp_path / name
    d.mkdir()
    cfg = {"model": model, "train": train, "train_samples": train_samples}
    (d / "config.json").write_text(json.dumps(cfg))
    (d / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    return d


VIN = {"type": "VINConfig", "l_q": 8, "head": "direct"}
CNN = {"type": "CNNConfig", "mlp_hidden": 1024}


def test_passes_count_training_states_not_epochs(tmp_path):
    vin = _run(
        tmp_path, "vin", VIN, {"curriculum": True, "loss": "label"},
        [{"epoch": e, "strict_success": 0.5 + 0.1 * e, "pairs": 100} for e in (1, 2, 3)],
    )  # fmt: skip
    cnn = _run(
        tmp_path, "cnn", CNN, {"epoch_samples": 250, "curriculum": False},
        [{"epoch": 1, "strict_success": 0.2, "pairs": 30}, {"epoch": 2, "loss": 1.0},
         {"epoch": 3, "strict_success": 0.4, "pairs": 30}],
    )  # fmt: skip
    out = tmp_path / "fig" / "figure5.png"
    curves = fig5.main([str(vin), str(cnn), "--out", str(out)])
    np.testing.assert_allclose(curves[0].passes, [1, 2, 3])
    np.testing.assert_allclose(curves[1].passes, [0.25, 0.75])  # epoch 2 had no evaluation
    np.testing.assert_allclose(curves[1].strict, [0.2, 0.4])
    assert curves[0].label == "VIN, A_bar = 8, curriculum" and curves[0].eval_pairs == 100
    assert curves[1].label == "CNN (1024-wide head)"
    assert mpimg.imread(out).shape[0] > 100


def test_a_folder_that_is_not_a_run_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="run_dir: .* has no config.json"):
        fig5.load_run(tmp_path)
    empty = _run(tmp_path, "e", VIN, {}, [{"epoch": 1, "loss": 1.0}])
    with pytest.raises(ValueError, match="no epoch with a test evaluation"):
        fig5.load_run(empty)
