"""The options metacontroller on random grid worlds, end to end (paper sections 2.6-2.8 and 3,
Figures 9-10): :func:`train_and_evaluate` trains a VIN with >= 24 Q channels (8 moves, 16
length-2 options: :mod:`vin_jax.options.grid_options`) to imitate the option-aware BFS expert, once
per transition-kernel variant, scored each epoch on a validation split and once at the end on the
held-out test pairs by option-aware plan rollouts; with ``sweep_k`` also the flat 8-action VIN and
the metacontroller at several K on the same data.

    results = train_and_evaluate(OptionsConfig(size=8, maps=50, ...), "runs/gridworld_options/x")

Writes into ``workdir``: one folder per run (config, metrics, checkpoints), ``results.json`` and
the plan pictures (a plan with its option boundaries; reward, value and kernels).
``experiments.gridworld_options`` is its command line and presets, ``..._report`` its figures and
summary.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax import evaluation, models, plotting, runs, training
from vin_jax.core import engine
from vin_jax.data import datasets, views
from vin_jax.domains import gridworld
from vin_jax.models import vin
from vin_jax.options import data as option_data
from vin_jax.options import grid_options as options
from vin_jax.options import rollout as option_rollout
from vin_jax.pipelines import checks, common
from vin_jax.training import config as training_config

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class OptionsConfig:
    """One run of the comparison (``experiments.gridworld_options`` makes every field a flag,
    ``--field-name``)."""

    size: int = 20  # grid height = width
    max_obstacles: int = 50  # obstacles per map uniform in [0, max]
    maps: int = 5000  # training obstacle layouts
    test_maps: int = 5000  # held-out layouts (never equal to a training layout)
    val_maps: int | None = 500  # validation layouts: curves and choices (none: on the test split)
    cache_dir: str | None = None  # dataset cache (none: $VIN_JAX_CACHE_DIR or .cache/datasets)
    pairs: int = 10  # (start, goal) pairs per layout
    kernels: tuple[str, ...] = ("3x3", "5x5", "3x3_dilated")  # transition kernel variants
    k: int | None = None  # VI iterations (None: the paper's rule, floor(diagonal) + 1)
    l_h: int = 150  # VIN hidden channels
    l_q: int = 24  # A_bar, Q channels (>= 24; head "direct" at 24, else "linear")
    vin_input: str = "no_agent"  # "no_agent" (2 channels, one pass per path) or "agent"
    epochs: int = 30  # epochs of each kernel variant
    batch_size: int = 128  # pairs per step ("no_agent") or samples per step ("agent")
    learning_rate: float = 3e-3  # peak learning rate (cosine decay)
    optimizer: str = "adam"  # adam or rmsprop
    loss: str = "label"  # "label", "optimal_set" or "prefer_options" (an optimal option if any)
    option_states: str = "decisions"  # train on the expert's "decisions" or every "path" state
    curriculum: bool = False  # grow the training states' distance to the goal over the run
    seed: int = 0  # the only source of randomness (data, init, shuffling)
    eval_pairs: int = 1000  # test pairs scored after each epoch (the learning curves)
    final_pairs: int | None = None  # test pairs of the final table (None: all)
    sweep_k: tuple[int, ...] = ()  # K values of the flat-vs-options sweep (empty: no sweep)
    sweep_kernel: str = "5x5"  # the metacontroller's kernel in the sweep
    sweep_epochs: int | None = None  # epochs of each sweep run (None: epochs)
    pictures: bool = True  # draw the Figure 9-10 curves and the value images
    impl: str = "auto"  # VIN implementation ("reference", "fast", "auto": fast where supported)

    def __post_init__(self) -> None:
        """Check every field (a ValueError naming it); ``final_pairs`` 0 means None (all)."""
        checks.zero_is_none(self, "final_pairs")
        checks.zero_is_none(self, "val_maps")
        checks.folder(self, "cache_dir", none="$VIN_JAX_CACHE_DIR or .cache/datasets")
        checks.one_of(self, "option_states", option_data.STATES)
        known = tuple(options.KERNEL_VARIANTS)
        checks.subset(self, "kernels", known)
        checks.one_of(self, "sweep_kernel", known)
        checks.one_of(self, "vin_input", VIN_INPUTS)
        checks.one_of(self, "optimizer", training_config.OPTIMIZERS)
        checks.one_of(self, "loss", training_config.LOSSES)
        checks.one_of(self, "impl", vin.IMPLS)
        checks.integer(self, "size", lo=3)
        checks.integer(self, "max_obstacles", lo=0, hi=self.size * self.size - 2)
        for name in ("maps", "test_maps", "pairs", "l_h", "epochs", "batch_size"):
            checks.integer(self, name)
        checks.integer(self, "l_q", lo=options.NUM_ACTIONS)
        checks.integer(self, "k", none="the paper's rule")
        checks.integer(self, "final_pairs", none="all")
        checks.integer(self, "val_maps", none="curves on the test split")
        checks.integer(self, "sweep_epochs", none="as epochs")
        checks.integer(self, "eval_pairs", lo=0)
        checks.integer(self, "seed", lo=0)
        checks.number(self, "learning_rate")
        checks.boolean(self, "curriculum")
        checks.boolean(self, "pictures")
        checks.integers(self, "sweep_k", empty_ok=True, distinct=True)
        used = [("kernels", kernel) for kernel in self.kernels]
        if self.sweep_k:
            used.append(("sweep_kernel", self.sweep_kernel))
        for name, kernel in used:  # each transition kernel must fit the map
            size, dilation = options.KERNEL_VARIANTS[kernel]
            cells = dilation * (size - 1) + 1
            if cells > self.size:
                raise ValueError(
                    f"{name}: the {kernel} kernel spans {cells} cells, more than the "
                    f"{self.size}x{self.size} map (size)"
                )
        fields = {"kernel": "kernels"}
        for kernel in {*self.kernels, self.sweep_kernel}:  # the library's own checks
            checks.checked(
                self, lambda kernel=kernel: metacontroller(self, kernel), fields, "kernels"
            )
        checks.checked(self, lambda: train_config(self), {}, "epochs")


VIN_INPUTS = ("no_agent", "agent")


def train_config(exp: OptionsConfig, epochs: int | None = None) -> training.TrainConfig:
    """The training config of a run.

    Args:
      exp: the :class:`OptionsConfig`.
      epochs: the sweep's epochs; None (or 0): ``exp.epochs``.

    Returns:
      A :class:`vin_jax.training.TrainConfig`.
    """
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


def metacontroller(exp: OptionsConfig, kernel: str, k: int | None = None) -> vin.VINConfig:
    """The metacontroller VIN (8 moves + 16 options) with the given transition kernel.

    Args:
      exp: the :class:`OptionsConfig` (``l_q``, ``k``, ``l_h``, ``vin_input``, ``impl``).
      kernel: a key of ``options.KERNEL_VARIANTS`` (``"3x3"``, ``"5x5"``, ``"3x3_dilated"``).
      k: the VI iterations; None (or 0): ``exp.k``.

    Returns:
      A :class:`~vin_jax.models.vin.VINConfig`.
    """
    return options.metacontroller_config(
        kernel,
        l_q=exp.l_q,
        k=k or exp.k,
        l_h=exp.l_h,
        include_agent=exp.vin_input == "agent",
        impl=exp.impl,
    )


def flat_vin(exp: OptionsConfig, k: int | None) -> vin.VINConfig:
    """The flat 8-move VIN of the K sweep.

    Args:
      exp: the :class:`OptionsConfig` (``l_h``, ``vin_input``, ``impl``).
      k: the VI iterations; None: the paper's rule.

    Returns:
      A :class:`~vin_jax.models.vin.VINConfig` with ``l_q=8``.
    """
    return vin.VINConfig(
        k=k, l_h=exp.l_h, l_q=8, include_agent=exp.vin_input == "agent", impl=exp.impl
    )


def train_one(
    exp: OptionsConfig,
    name: str,
    model_cfg: vin.VINConfig,
    tc: training.TrainConfig,
    data: tuple[datasets.Dataset, datasets.Dataset, datasets.Dataset | None],
    kind: str,
    out_dir: Path,
    resume: bool,
    extra: dict,
) -> tuple[dict, dict]:
    """Train and score one model.

    Args:
      exp: the :class:`OptionsConfig` (``size``, ``final_pairs``, ``seed``).
      name: the run's folder under ``out_dir``.
      model_cfg: the model's :class:`~vin_jax.models.vin.VINConfig`.
      tc: its :class:`vin_jax.training.TrainConfig`.
      data: ``(train, test, validation or None)`` :class:`~vin_jax.data.datasets.Dataset` s.
      kind: ``"options"`` (the option datasets, the option-aware evaluation) or ``"flat"`` (the
        flat datasets, :func:`vin_jax.evaluation.evaluate`).
      out_dir: the experiment's output folder.
      resume: continue a killed training from its checkpoints.
      extra: extra entries for the run's config.

    Returns:
      ``(row, params)``: its ``results.json`` row (``k``, ``kernel_size``, ``dilation``,
      ``final``, ``train_seconds``, ``epochs``, ``train_samples``, ``curves``) and its parameters.
    """
    train_ds, test_ds, val_ds = data
    evaluate_fn = option_rollout.evaluate if kind == "options" else evaluation.evaluate
    k = model_cfg.resolved_k(exp.size, exp.size)
    log.info("== %s: k=%d %d samples", name, k, train_ds.num_samples)
    res = runs.train_and_evaluate(
        model_cfg,
        tc,
        train_ds,
        test_ds,
        run_dir=out_dir / name,
        resume=resume,
        evaluate_fn=evaluate_fn,
        final_pairs=runs.pair_subset(test_ds.num_pairs, exp.final_pairs, exp.seed),
        extra_config={**extra, "actions": kind},
        validation_ds=val_ds,
    )
    keys = ("train_accuracy", "loss", "test_loss", "optimal_accuracy", "strict_success")
    row = {
        "k": k,
        "kernel_size": model_cfg.kernel_size,
        "dilation": model_cfg.dilation,
        "final": res.final,
        "train_seconds": res.train_seconds,
        "epochs": tc.epochs,
        "train_samples": train_ds.num_samples,
        "curves": {key: [m.get(key) for m in res.metrics] for key in keys},
    }
    return row, res.params


def plan_pictures(params, model_cfg, test: datasets.Dataset, out_dir: Path, name: str) -> None:
    """The longest test pair: the metacontroller's plan with its option boundaries, R, V, kernels.

    Writes ``plan.png``, ``reward.png``, ``value.png`` and ``kernels.png``.

    Args:
      params: the metacontroller's parameters.
      model_cfg: its :class:`~vin_jax.models.vin.VINConfig`.
      test: the option test :class:`~vin_jax.data.datasets.Dataset`.
      out_dir: the folder of the PNGs.
      name: the model's name, in the titles.
    """
    i = int(np.argmax(np.asarray(test.length)))
    obstacles = np.asarray(test.obstacles)[int(test.pair_map[i])]
    start, goal = np.asarray(test.start[i], np.int32), np.asarray(test.goal[i], np.int32)
    obs = gridworld.observation(obstacles, start, goal, model_cfg.include_agent)[None]
    out = vin.apply(params, obs, start[None], model_cfg)
    policy = option_rollout.model_meta_policy(
        models.make(model_cfg).apply, params, model_cfg.include_agent
    )
    budget = 2 * int(test.length[i])
    ro = jax.jit(
        lambda o, s, g: engine.rollout(policy, o, s, g, budget, option_rollout.grid_executor())
    )(jnp.asarray(obstacles), start, goal)
    steps = int(ro.steps)
    boundaries = np.flatnonzero(np.asarray(ro.choices)[:steps] >= 0)
    n_opt = int(ro.option_choices)
    marks = {"agent": start, "goal": goal}
    title = f"{name}: {steps} steps ({int(test.length[i])} shortest), {n_opt} options"
    plotting.save(
        plotting.plot_plan(
            obstacles,
            np.asarray(ro.positions)[: steps + 1],
            start,
            goal,
            title=title,
            boundaries=boundaries,
        ),
        out_dir / "plan.png",
    )
    plotting.save(
        plotting.plot_image(out.reward[0], obstacles, title=f"{name}: reward R", marks=marks),
        out_dir / "reward.png",
    )
    plotting.save(
        plotting.plot_image(out.value[0], obstacles, title=f"{name}: value V", marks=marks),
        out_dir / "value.png",
    )
    names = list(options.ACTION_NAMES) + [f"q{j}" for j in range(24, model_cfg.l_q)]
    plotting.save(
        plotting.plot_kernels(params["q_r"], params["q_v"], names), out_dir / "kernels.png"
    )


def train_and_evaluate(
    exp: OptionsConfig, workdir: str | Path, *, resume: bool = False, command: str = ""
) -> dict:
    """Build the flat and option data, train every kernel variant (and the K sweep), score them.

    Writes ``results.json`` and the plan pictures in ``workdir``.

    Args:
      exp: the :class:`OptionsConfig`.
      workdir: the output folder; a run folder per model under it.
      resume: continue killed trainings from their checkpoints.
      command: the command line, recorded in the results.

    Returns:
      The results dict (as ``results.json``): run metadata, ``experiment``, ``data``,
      ``variants`` (name -> :func:`train_one`'s row) and ``sweep`` (``flat`` and ``options``,
      K -> row).
    """
    checks.config_of(exp, OptionsConfig)
    out_dir = Path(workdir)
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    data_cfg, flat_train, flat_test, flat_val = common.grid_data(exp)
    opt_train = option_data.option_dataset(
        flat_train, data_cfg.grid.corner_cutting, states=exp.option_states
    )
    opt_test = option_data.option_dataset(flat_test, data_cfg.grid.corner_cutting)
    opt_val = flat_val and option_data.option_dataset(flat_val, data_cfg.grid.corner_cutting)
    data_s = time.perf_counter() - t0
    log.info(
        "data: %d flat / %d option train samples, %d test pairs (%.1fs)",
        flat_train.num_samples,
        opt_train.num_samples,
        flat_test.num_pairs,
        data_s,
    )
    results = {
        **common.run_metadata(command),
        "experiment": dataclasses.asdict(exp),
        "data": {
            "train": views.summary(flat_train),
            "test": views.summary(flat_test),
            "validation": flat_val and views.summary(flat_val),
            "train_options": option_data.option_summary(opt_train),
            "test_options": option_data.option_summary(opt_test),
        },
        "variants": {},
        "sweep": {"flat": {}, "options": {}},
    }
    data = {"options": (opt_train, opt_test, opt_val), "flat": (flat_train, flat_test, flat_val)}
    extra = {"data": data_cfg.to_dict()}

    def one(name, cfg, tc, kind):
        return train_one(exp, name, cfg, tc, data[kind], kind, out_dir, resume, extra)

    trained = {}
    for kernel in exp.kernels:
        name = f"options_{kernel}"
        row, params = one(name, metacontroller(exp, kernel), train_config(exp), "options")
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
            results["sweep"]["options"][k] = one(name, cfg, sweep_tc, "options")[0]
        results["sweep"]["flat"][k] = one(f"sweep/flat_k{k}", flat_vin(exp, k), sweep_tc, "flat")[0]

    if exp.pictures and results["variants"]:
        best = max(trained, key=lambda k: _selection_score(results["variants"][f"options_{k}"]))
        plan_pictures(trained[best], metacontroller(exp, best), opt_test, out_dir, best)
    common.write_results(out_dir, results)
    return results


def _selection_score(row: dict) -> float:
    """The last learning-curve point (validation, or test without a validation split), else
    the final test figure: how the plan pictures pick their kernel."""
    curve = [x for x in row["curves"]["strict_success"] if x is not None]
    return curve[-1] if curve else row["final"]["strict_success"]


__all__ = [
    "OptionsConfig",
    "flat_vin",
    "metacontroller",
    "plan_pictures",
    "train_and_evaluate",
    "train_config",
    "train_one",
]
