"""The options metacontroller on random grid worlds (paper sections 2.6-2.8 and 3, Figures 9-10).

    python -m experiments.gridworld_options                    # quick preset (minutes on a CPU)
    python -m experiments.gridworld_options --preset paper     # 20x20, 5000 x 10 pairs per split
    python -m experiments.gridworld_options --kernels 5x5 --k 12 --epochs 20 --sweep-k 6 12 29

A VIN with >= 24 Q channels (8 moves, 16 length-2 options: :mod:`vin_jax.options.grid_options`) imitates the
option-aware BFS expert, once per transition-kernel variant (3x3, 5x5, 3x3 dilated rate 2).
Each epoch it is scored on held-out pairs: per-state test loss and accuracy, and option-aware plan
rollouts (success = the goal within the BFS length in primitive steps, an option counting as two).
Beyond the paper, ``--sweep-k`` trains the flat 8-action VIN and the metacontroller at several K
on the same data and plots success against K.

Writes under ``runs/gridworld_options/<preset>/``: one folder per run (config, metrics,
checkpoints), ``results.json`` (with the command, date and machine), ``summary.md``, and the
pictures (Figure 9: training accuracy; Figure 10: test loss; test success; the K sweep; a plan
with its option boundaries; reward, value and kernels).
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import shlex
import sys
import time
from pathlib import Path

import jax
import numpy as np

from experiments import cli
from experiments import gridworld_options_report as report
from vin_jax import training
from vin_jax.data import datasets
from vin_jax.domains import gridworld
from vin_jax.models import vin
from vin_jax.options import data as option_data
from vin_jax.options import grid_options as options
from vin_jax.options import rollout as option_rollout


@dataclasses.dataclass(frozen=True)
class OptionsExperiment:
    """One run of the comparison. Every field is a flag (``--field-name``)."""

    size: int = 20  # grid height = width
    max_obstacles: int = 50  # obstacles per map uniform in [0, max]
    maps: int = 5000  # training obstacle layouts
    test_maps: int = 5000  # held-out layouts (never equal to a training layout)
    pairs: int = 10  # (start, goal) pairs per layout
    kernels: tuple[str, ...] = ("3x3", "5x5", "3x3_dilated")  # transition kernel variants
    k: int | None = None  # VI iterations (None: the paper's rule, floor(diagonal) + 1)
    l_h: int = 150  # VIN hidden channels
    l_q: int = 24  # A_bar, Q channels (>= 24; head "direct" at 24, else "linear")
    vin_input: str = "no_agent"  # "no_agent" (2 channels, one pass per path) or "agent"
    epochs: int = 30
    batch_size: int = 128  # pairs per step ("no_agent") or samples per step ("agent")
    learning_rate: float = 3e-3
    optimizer: str = "adam"
    loss: str = "label"  # "label" or "optimal_set"
    curriculum: bool = False
    seed: int = 0
    eval_pairs: int = 1000  # test pairs scored after each epoch (the learning curves)
    final_pairs: int | None = None  # test pairs of the final table (None: all)
    sweep_k: tuple[int, ...] = ()  # K values of the flat-vs-options sweep (empty: no sweep)
    sweep_kernel: str = "5x5"  # the metacontroller's kernel in the sweep
    sweep_epochs: int | None = None  # epochs of each sweep run (None: epochs)
    pictures: bool = True
    impl: str = "auto"  # VIN implementation ("reference", "fast", "auto": fast where supported)

    def __post_init__(self):
        known = tuple(options.KERNEL_VARIANTS)
        for name, values in (("kernels", self.kernels), ("sweep_kernel", (self.sweep_kernel,))):
            if not values or any(v not in known for v in values):
                raise ValueError(f"{name}: expected kernels from {known}, got {values!r}")
        if self.l_q < options.NUM_ACTIONS:
            raise ValueError(f"l_q: expected >= {options.NUM_ACTIONS}, got {self.l_q}")
        if self.vin_input not in ("no_agent", "agent"):
            raise ValueError(f"vin_input: expected 'no_agent' or 'agent', got {self.vin_input!r}")
        if any(k < 1 for k in self.sweep_k):
            raise ValueError(f"sweep_k: expected K values >= 1, got {self.sweep_k}")


PRESETS = {
    # 7 trainings of 6 epochs; 11.5 min on 2 CPU cores shared at load 15-17, mostly compiling
    # (an epoch takes 1-2 s once compiled). The sweep reuses the 5x5 run at the default K (17).
    "quick": OptionsExperiment(
        size=12,
        max_obstacles=20,
        maps=500,
        test_maps=200,
        pairs=5,
        l_h=64,
        epochs=6,
        batch_size=32,
        eval_pairs=300,
        sweep_k=(4, 17),
    ),
    # As the flat experiment's paper preset (20x20, 5000 x 10 pairs per split, K = 29).
    "paper": OptionsExperiment(final_pairs=10000, sweep_k=(8, 15, 29), sweep_epochs=10),
}


def train_config(exp: OptionsExperiment, epochs: int | None = None) -> training.TrainConfig:
    return training.TrainConfig(
        optimizer=exp.optimizer,
        learning_rate=exp.learning_rate,
        batch_size=exp.batch_size,
        epochs=epochs or exp.epochs,
        loss=exp.loss,
        curriculum=exp.curriculum,
        seed=exp.seed,
        eval_pairs=exp.eval_pairs,
    )


def metacontroller(exp: OptionsExperiment, kernel: str, k: int | None = None) -> vin.VINConfig:
    return options.metacontroller_config(
        kernel,
        l_q=exp.l_q,
        k=k or exp.k,
        l_h=exp.l_h,
        include_agent=exp.vin_input == "agent",
        impl=exp.impl,
    )


def flat_vin(exp: OptionsExperiment, k: int | None) -> vin.VINConfig:
    return vin.VINConfig(
        k=k, l_h=exp.l_h, l_q=8, include_agent=exp.vin_input == "agent", impl=exp.impl
    )


def _pairs(ds: datasets.Dataset, n: int | None, seed: int) -> np.ndarray | None:
    if n is None or n >= ds.num_pairs:
        return None
    return np.sort(np.random.default_rng([seed, 4]).permutation(ds.num_pairs)[:n])


class Runner:
    """Trains and scores models on the shared data: ``kind`` "options" (the option datasets, the
    option-aware evaluation) or "flat" (the flat datasets, :func:`vin_jax.evaluation.evaluate`)."""

    def __init__(self, exp: OptionsExperiment, out_dir: Path, resume: bool, data: dict, extra):
        self.exp, self.out_dir, self.resume, self.data, self.extra = (
            exp,
            out_dir,
            resume,
            data,
            extra,
        )

    def __call__(self, name: str, model_cfg, tc: training.TrainConfig, kind: str):
        exp = self.exp
        train_ds, test_ds = self.data[kind]
        evaluate_fn = option_rollout.evaluate if kind == "options" else training.evaluate
        k = model_cfg.resolved_k(exp.size, exp.size)
        print(f"== {name}: k={k} {train_ds.num_samples} samples")
        t = time.perf_counter()
        res = training.train(
            model_cfg,
            tc,
            train_ds,
            test_ds,
            run_dir=self.out_dir / name,
            resume=self.resume,
            extra_config={**self.extra, "actions": kind},
            evaluate_fn=evaluate_fn,
        )
        train_s = time.perf_counter() - t
        pairs = _pairs(test_ds, exp.final_pairs, exp.seed)
        final = evaluate_fn(res.params, model_cfg, test_ds, True, pairs)
        print(
            f"   {name}: strict {final['strict_success']:.4f} loose {final['loose_success']:.4f} "
            f"options {final.get('option_fraction', 0.0):.3f} ({train_s:.0f}s)"
        )
        keys = ("train_accuracy", "loss", "test_loss", "optimal_accuracy", "strict_success")
        row = {
            "k": k,
            "kernel_size": model_cfg.kernel_size,
            "dilation": model_cfg.dilation,
            "final": final,
            "train_seconds": train_s,
            "epochs": tc.epochs,
            "train_samples": train_ds.num_samples,
            "curves": {key: [m.get(key) for m in res.metrics] for key in keys},
        }
        return row, res.params


def run(exp: OptionsExperiment, out_dir: Path, resume: bool = False, command: str = "") -> dict:
    """Build the data, train every kernel variant (and the K sweep), write results and pictures."""
    out_dir.mkdir(parents=True, exist_ok=True)
    grid = gridworld.GridWorldConfig(exp.size, exp.size, exp.max_obstacles)
    data_cfg = datasets.DatasetConfig(
        grid=grid, num_maps=exp.maps, pairs_per_map=exp.pairs, seed=exp.seed
    )
    t0 = time.perf_counter()
    flat_train, flat_test = datasets.load_or_build(
        data_cfg, num_test_maps=exp.test_maps, progress=True
    )
    opt_train = option_data.option_dataset(flat_train, grid.corner_cutting)
    opt_test = option_data.option_dataset(flat_test, grid.corner_cutting)
    data_s = time.perf_counter() - t0
    print(
        f"data: {flat_train.num_samples} flat / {opt_train.num_samples} option train samples, "
        f"{flat_test.num_pairs} test pairs ({data_s:.1f}s)"
    )
    results = {
        "command": command,
        "experiment": dataclasses.asdict(exp),
        "machine": " ".join(
            x for x in (platform.machine(), platform.processor(), jax.devices()[0].device_kind) if x
        )
        + f", {os.cpu_count()} cores, {jax.device_count()} device(s)",
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "jax": jax.__version__,
        "data": {
            "train": datasets.summary(flat_train),
            "test": datasets.summary(flat_test),
            "train_options": option_data.option_summary(opt_train),
            "test_options": option_data.option_summary(opt_test),
        },
        "variants": {},
        "sweep": {"flat": {}, "options": {}},
    }
    data = {"options": (opt_train, opt_test), "flat": (flat_train, flat_test)}
    train_one = Runner(exp, out_dir, resume, data, {"data": data_cfg.to_dict()})
    trained = {}
    for kernel in exp.kernels:
        name = f"options_{kernel}"
        row, params = train_one(name, metacontroller(exp, kernel), train_config(exp), "options")
        results["variants"][name] = row
        trained[kernel] = params

    sweep_tc = train_config(exp, exp.sweep_epochs)
    default_k = metacontroller(exp, exp.sweep_kernel).resolved_k(exp.size, exp.size)
    for k in exp.sweep_k:
        main = results["variants"].get(f"options_{exp.sweep_kernel}")
        if main is not None and k == default_k and sweep_tc.epochs == exp.epochs:
            results["sweep"]["options"][k] = main  # the same run
        else:
            name = f"sweep/options_{exp.sweep_kernel}_k{k}"
            cfg = metacontroller(exp, exp.sweep_kernel, k)
            results["sweep"]["options"][k] = train_one(name, cfg, sweep_tc, "options")[0]
        results["sweep"]["flat"][k] = train_one(
            f"sweep/flat_k{k}", flat_vin(exp, k), sweep_tc, "flat"
        )[0]

    if exp.pictures and results["variants"]:
        report.figures(results, out_dir)
        best = max(
            trained, key=lambda k: results["variants"][f"options_{k}"]["final"]["strict_success"]
        )
        report.plan_pictures(trained[best], metacontroller(exp, best), opt_test, out_dir, best)

    (out_dir / "results.json").write_text(json.dumps(results, indent=2, default=float))
    (out_dir / "summary.md").write_text(report.summary_markdown(results))
    print(report.summary_markdown(results))
    return results


def parse_args(argv=None) -> tuple[OptionsExperiment, Path, bool]:
    return cli.parse_experiment(
        OptionsExperiment,
        PRESETS,
        argv,
        name="gridworld_options",
        description=__doc__,
        choices={"kernels": options.KERNEL_VARIANTS},
    )


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    exp, out, resume = parse_args(argv)
    command = shlex.join(["python", "-m", "experiments.gridworld_options", *argv])
    run(exp, out, resume, command)
    return 0


if __name__ == "__main__":
    sys.exit(main())
