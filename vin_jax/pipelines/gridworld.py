"""The VIN replication on random grid worlds, end to end (paper sections 2.7-2.8 and 3, Figures
5-8): :func:`train_and_evaluate` trains the paper's comparison (CNN baseline; VIN with A_bar = 8;
VIN with a larger A_bar; each with and without the curriculum) with per-epoch learning curves on a
validation split (held-out layouts distinct from the training and test layouts), evaluates full
plan rollouts of each final model once on the held-out test set, the VIN on larger generated maps
and the horizon diagnostic.

    results = train_and_evaluate(GridExperimentConfig(size=8, maps=50, ...), "runs/gridworld/mine")

Writes into ``workdir``: one folder per variant (config, metrics, checkpoints), ``results.json``
and the pictures (curves, observation, reward, value, plan, kernels). ``experiments.gridworld`` is
its command line, presets and report.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from pathlib import Path

import jax
import numpy as np

from vin_jax import evaluation, keys, models, plotting, runs, training
from vin_jax.core import engine
from vin_jax.data import building, datasets, views
from vin_jax.domains import gridworld
from vin_jax.evaluation import horizon
from vin_jax.models import cnn, vin
from vin_jax.pipelines import checks, common
from vin_jax.planners.flat import Planner
from vin_jax.training import config as training_config
from vin_jax.training import losses

log = logging.getLogger(__name__)

VARIANTS = ("cnn", "vin8", "vin8_curriculum", "vin_large", "vin_large_curriculum", "cnn_curriculum")


# Every model the experiment trains, with or without the curriculum.
ALL_VARIANTS = ("cnn", "vin8", "vin8_curriculum", "vin_large", "vin_large_curriculum")


@dataclasses.dataclass(frozen=True)
class GridExperimentConfig:
    """One run of the comparison (``experiments.gridworld`` makes every field a flag,
    ``--field-name``)."""

    size: int = 20  # grid height = width
    max_obstacles: int = 50  # obstacles per map uniform in [0, max]
    maps: int = 5000  # training obstacle layouts
    test_maps: int = 5000  # held-out layouts (never equal to a training layout)
    val_maps: int | None = 500  # validation layouts for the curves, not train or test (0: on test)
    pairs: int = 10  # (start, goal) pairs per layout
    k: int | None = None  # VI iterations (None: the paper's rule, floor(diagonal) + 1)
    l_h: int = 150  # VIN hidden channels
    l_q_large: int = 10  # the 'larger A_bar' VIN variant
    vin_input: str = "no_agent"  # "no_agent" (2 channels, one pass per path) or "agent"
    head_large: str = "linear"  # head of the larger-A_bar VIN
    cnn_channels: int = 250  # CNN baseline width (paper: 250)
    cnn_k: int | None = None  # CNN recurrence (None: same as the VIN)
    cnn_mlp_hidden: int = 1024  # width of the CNN's MLP head (the paper does not give it)
    epochs: int = 30  # VIN epochs
    cnn_epochs: int = 10  # CNN epochs (it costs ~100x a VIN per state)
    cnn_max_samples: int | None = None  # a fixed subset of the CNN's samples (0 or none: all)
    cnn_epoch_samples: int | None = None  # CNN states per epoch from a stream (0 or none: a pass)
    batch_size: int = 128  # samples (VIN no_agent: pairs) per step
    cnn_batch_size: int = 128  # the CNN's samples per step
    cnn_learning_rate: float = 1e-3  # the CNN's own learning rate
    cnn_eval_pairs: int = 200  # test pairs rolled out per CNN epoch (one forward per step: costly)
    cnn_final_eval_pairs: int | None = 1000  # pairs of the CNN's final rollouts (0 or none: all)
    learning_rate: float = 3e-3  # the VINs' peak learning rate (cosine decay)
    optimizer: str = "adam"  # adam or rmsprop
    loss: str = "label"  # "label" or "optimal_set"
    seed: int = 0  # the only source of randomness (data, init, shuffling)
    eval_pairs: int = 1000  # test pairs rolled out after each epoch (the learning curve)
    variants: tuple[str, ...] = ALL_VARIANTS  # the models to train (cnn, vin8, vin_large, ...)
    generalise: tuple[int, ...] = (28, 40, 64)  # larger generated test maps for the trained vin8
    generalise_maps: int = 500  # maps per larger size for the generalisation test
    horizon_maps: int = 16  # (map, goal) rows of each VIN's horizon diagnostic (0: none)
    pictures: bool = True  # draw the value, reward and plan pictures
    impl: str = "auto"  # VIN/CNN implementation ("reference", "fast", "auto")
    cache_dir: str | None = None  # dataset cache (none: $VIN_JAX_CACHE_DIR or .cache/datasets)

    def __post_init__(self) -> None:
        """Check every field (a ValueError naming it); 0 means None for the "all" fields."""
        checks.zero_is_none(
            self, "cnn_max_samples", "cnn_epoch_samples", "cnn_final_eval_pairs", "val_maps"
        )
        checks.subset(self, "variants", VARIANTS)
        checks.one_of(self, "vin_input", VIN_INPUTS)
        checks.one_of(self, "head_large", vin.HEADS)
        checks.one_of(self, "optimizer", training_config.OPTIMIZERS)
        checks.one_of(self, "loss", training_config.LOSSES)
        checks.one_of(self, "impl", vin.IMPLS)
        # 3: the models' 3x3 kernels must fit the map
        checks.integer(self, "size", lo=3)
        checks.integer(self, "max_obstacles", lo=0, hi=self.size * self.size - 2)
        for name in ("maps", "test_maps", "pairs", "l_h", "l_q_large", "cnn_channels"):
            checks.integer(self, name)
        for name in ("cnn_mlp_hidden", "epochs", "cnn_epochs", "batch_size", "cnn_batch_size"):
            checks.integer(self, name)
        checks.integer(self, "generalise_maps")
        checks.integer(self, "horizon_maps", lo=0)
        checks.integer(self, "k", none="the paper's rule")
        checks.integer(self, "cnn_k", none="as the VIN")
        checks.integer(self, "cnn_max_samples", none="all")
        checks.integer(self, "cnn_epoch_samples", none="one pass an epoch")
        checks.integer(self, "cnn_final_eval_pairs", none="all")
        checks.integer(self, "val_maps", none="curves on the test split")
        checks.folder(self, "cache_dir", none="$VIN_JAX_CACHE_DIR or .cache/datasets")
        for name in ("cnn_eval_pairs", "eval_pairs", "seed"):
            checks.integer(self, name, lo=0)
        checks.number(self, "learning_rate")
        checks.number(self, "cnn_learning_rate")
        checks.boolean(self, "pictures")
        checks.integers(self, "generalise", lo=3, empty_ok=True, distinct=True)
        if self.vin_input == "no_agent" and self.batch_size > self.maps * self.pairs:
            raise ValueError(
                f"batch_size: {self.batch_size} is more than the {self.maps * self.pairs} training "
                "pairs (maps x pairs) that a no_agent VIN batches"
            )
        if self.head_large == "direct" and self.l_q_large != 8:
            raise ValueError(
                f"head_large: 'direct' reads the 8 moves from Q and needs l_q_large = 8, "
                f"got l_q_large={self.l_q_large}"
            )
        for s in self.generalise:  # the obstacle count, scaled with the area, must fit each map
            scaled = scaled_obstacles(self, s)
            if scaled > s * s - 2:
                raise ValueError(
                    f"generalise: {s}x{s} maps would get up to {scaled} obstacles (max_obstacles "
                    f"scaled with the area), more than the {s * s - 2} they can hold"
                )
            grid = lambda s=s: generalise_grid(self, s)  # noqa: E731
            checks.checked(self, grid, dict.fromkeys(_GRID_FIELDS, "generalise"), "generalise")
        for variant in self.variants:  # the library's own checks, under this config's names
            base = variant.removesuffix("_curriculum")
            fields = _CNN_FIELDS if base == "cnn" else {"head": "head_large", "l_q": "l_q_large"}
            checks.checked(self, lambda v=variant: model_configs(self, v), fields, "variants")


VIN_INPUTS = ("no_agent", "agent")
_GRID_FIELDS = ("height", "width", "max_obstacles")
_CNN_FIELDS = {
    "k": "cnn_k",
    "channels": "cnn_channels",
    "mlp_hidden": "cnn_mlp_hidden",
    "batch_size": "cnn_batch_size",
    "epochs": "cnn_epochs",
    "learning_rate": "cnn_learning_rate",
    "epoch_samples": "cnn_epoch_samples",
    "eval_pairs": "cnn_eval_pairs",
}


def scaled_obstacles(exp: GridExperimentConfig, size: int) -> int:
    """``max_obstacles`` scaled from ``exp.size`` to ``size`` maps with the area.

    Args:
      exp: the :class:`GridExperimentConfig` (``size``, ``max_obstacles``).
      size: int, the new maps' side.

    Returns:
      int, ``round(max_obstacles * size**2 / exp.size**2)``.
    """
    return int(round(exp.max_obstacles * size * size / (exp.size * exp.size)))


def generalise_grid(exp: GridExperimentConfig, size: int) -> gridworld.GridWorldConfig:
    """The ``size`` x ``size`` generalisation maps: obstacles scaled with the area.

    Args:
      exp: the :class:`GridExperimentConfig`.
      size: int, the maps' side.

    Returns:
      A :class:`~vin_jax.domains.gridworld.GridWorldConfig` with :func:`scaled_obstacles` obstacles.
    """
    return gridworld.GridWorldConfig(size, size, scaled_obstacles(exp, size))


def model_configs(exp: GridExperimentConfig, variant: str):
    """The model and training configs of one variant.

    Args:
      exp: the :class:`GridExperimentConfig`.
      variant: one of ``VARIANTS`` (else ValueError).

    Returns:
      ``(model_config, train_config)``: a :class:`~vin_jax.models.cnn.CNNConfig` or
      :class:`~vin_jax.models.vin.VINConfig`, and a :class:`vin_jax.training.TrainConfig`.
    """
    if variant not in VARIANTS:
        raise ValueError(f"variants: unknown variant {variant!r}; expected one of {VARIANTS}")
    curriculum = variant.endswith("_curriculum")
    base = variant.removesuffix("_curriculum")
    include_agent = exp.vin_input == "agent"
    if base == "cnn":
        model = cnn.CNNConfig(
            k=exp.cnn_k or exp.k,
            channels=exp.cnn_channels,
            mlp_hidden=exp.cnn_mlp_hidden,
            impl=exp.impl,
        )
        batch, epochs = exp.cnn_batch_size, exp.cnn_epochs
        eval_pairs = exp.cnn_eval_pairs
        lr = exp.cnn_learning_rate
    else:
        l_q = 8 if base == "vin8" else exp.l_q_large
        head = "direct" if base == "vin8" else exp.head_large
        model = vin.VINConfig(
            k=exp.k, l_h=exp.l_h, l_q=l_q, head=head, include_agent=include_agent, impl=exp.impl
        )
        batch, epochs = exp.batch_size, exp.epochs
        eval_pairs = exp.eval_pairs
        lr = exp.learning_rate
    train = training.TrainConfig(
        optimizer=exp.optimizer,
        learning_rate=lr,
        batch_size=batch,
        epochs=epochs,
        loss=exp.loss,
        curriculum=curriculum,
        seed=exp.seed,
        eval_pairs=eval_pairs,
        epoch_samples=exp.cnn_epoch_samples if base == "cnn" else None,
    )
    return model, train


def generalisation(params, model_cfg, exp: GridExperimentConfig, size: int) -> dict:
    """Strict success of a trained VIN on freshly generated ``size`` x ``size`` maps (K scaled).

    Args:
      params: the trained VIN's parameters.
      model_cfg: its :class:`~vin_jax.models.vin.VINConfig` (K is replaced by the paper's rule at
        ``size``).
      exp: the :class:`GridExperimentConfig` (``generalise_maps``, ``pairs``, ``seed``).
      size: int, the maps' side.

    Returns:
      dict: ``size``, ``k``, ``obstacles_max`` and :func:`vin_jax.evaluation.evaluate`'s metrics.
    """
    grid = generalise_grid(exp, size)
    cfg = datasets.DatasetConfig(
        grid=grid,
        num_maps=exp.generalise_maps,
        pairs_per_map=exp.pairs,
        seed=exp.seed,
    )
    ds = building.build_dataset(keys.stream(exp.seed, keys.GENERALISATION, size), cfg)
    scaled = dataclasses.replace(model_cfg, k=vin.default_k(size, size))
    out = evaluation.evaluate(params, scaled, ds)
    return {"size": size, "k": scaled.k, "obstacles_max": grid.max_obstacles, **out}


def horizon_rows(exp: GridExperimentConfig, vins: dict, out_dir: Path) -> dict:
    """The horizon diagnostic (:mod:`vin_jax.evaluation.horizon`) of each trained VIN.

    On ``horizon_maps`` fresh maps of the largest ``generalise`` size (else ``size``), K by the
    paper's rule there: accuracy and value against BFS distance, a table each and (with
    ``pictures``) a PNG ``horizon_<variant>.png``. The CNN is left out: it needs one forward pass
    per cell.

    Args:
      exp: the :class:`GridExperimentConfig`.
      vins: variant name -> ``(params, VINConfig)`` of each trained VIN.
      out_dir: the folder of the PNGs.

    Returns:
      dict: ``size``, ``maps`` and ``variants`` (name -> ``k`` and
      :func:`vin_jax.evaluation.horizon.report`'s summary).
    """
    size = max(exp.generalise, default=exp.size)
    grid = generalise_grid(exp, size)
    split = jax.random.split(keys.stream(exp.seed, keys.HORIZON, size), exp.horizon_maps)
    maps = [gridworld.generate(k, grid) for k in split]
    obstacles = np.stack([np.asarray(m.obstacles) for m in maps])
    goals = np.stack([np.asarray(m.goal) for m in maps])
    out = {"size": size, "maps": exp.horizon_maps, "variants": {}}
    for name, (params, cfg) in vins.items():
        scaled = dataclasses.replace(cfg, k=vin.default_k(size, size))
        diag = horizon.diagnose_planner(Planner(scaled, params), obstacles, goals)
        png = out_dir / f"horizon_{name}.png" if exp.pictures else None
        title = f"{name}, {size}x{size} maps, K = {scaled.k}"
        out["variants"][name] = {"k": scaled.k, **horizon.report(diag, png, title)}
    return out


def pictures(params, model_cfg, test: datasets.Dataset, out_dir: Path, name: str) -> list[Path]:
    """Figures 3, 6, 7, 8 and the kernels, for the longest test pair.

    Args:
      params: the trained VIN's parameters.
      model_cfg: its :class:`~vin_jax.models.vin.VINConfig`.
      test: the test :class:`~vin_jax.data.datasets.Dataset`.
      out_dir: the folder of the PNGs.
      name: the variant's name, in the titles.

    Returns:
      list of :class:`pathlib.Path`, the PNGs written (observation, reward, value, plan, kernels).
    """
    i = int(np.argmax(np.asarray(test.length)))
    obstacles = np.asarray(test.obstacles)[int(test.pair_map[i])]
    start, goal = np.asarray(test.start[i]), np.asarray(test.goal[i])
    obs = gridworld.observation(obstacles, start, goal, model_cfg.include_agent)[None]
    out = vin.apply(params, obs, np.asarray(start)[None].astype(np.int32), model_cfg)
    apply = models.make(model_cfg).apply
    policy = evaluation.model_policy(apply, params, model_cfg.include_agent)
    ro = jax.jit(lambda o, s, g: engine.rollout(policy, o, s, g, 2 * int(test.length[i])))(
        obstacles, start.astype(np.int32), goal.astype(np.int32)
    )
    steps = int(ro.steps)
    marks = {"agent": start, "goal": goal}
    paths = [
        plotting.save(
            plotting.plot_observation(obstacles, start, goal), out_dir / "observation.png"
        ),
        plotting.save(
            plotting.plot_image(
                out.reward[0], obstacles, title=f"{name}: reward image R", marks=marks
            ),
            out_dir / "reward.png",
        ),
        plotting.save(
            plotting.plot_image(
                out.value[0], obstacles, title=f"{name}: value image V", marks=marks
            ),
            out_dir / "value.png",
        ),
        plotting.save(
            plotting.plot_plan(
                obstacles,
                np.asarray(ro.positions)[: steps + 1],
                start,
                goal,
                title=f"{name}: plan ({steps} moves, shortest {int(test.length[i])})",
            ),
            out_dir / "plan.png",
        ),
        plotting.save(plotting.plot_kernels(params["q_r"], params["q_v"]), out_dir / "kernels.png"),
    ]
    return paths


def train_and_evaluate(
    exp: GridExperimentConfig, workdir: str | Path, *, resume: bool = False, command: str = ""
) -> dict:
    """Build the data, train and evaluate every variant.

    Writes ``results.json`` and the pictures in ``workdir``.

    Args:
      exp: the :class:`GridExperimentConfig`.
      workdir: the output folder; one run folder per variant under it.
      resume: continue killed trainings from their checkpoints.
      command: the command line, recorded in the results.

    Returns:
      The results dict (as ``results.json``): run metadata, ``experiment``, ``data``,
      ``curves_split``, ``variants`` (name -> :func:`variant_row`), and ``generalisation`` and
      ``horizon`` when run.
    """
    checks.config_of(exp, GridExperimentConfig)
    out_dir = Path(workdir)
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    data_cfg, train_ds, test_ds, val_ds = common.grid_data(exp)
    data_s = time.perf_counter() - t0
    log.info(
        "data: %d train samples, %s validation pairs, %d test pairs (%.1fs)",
        train_ds.num_samples,
        "no" if val_ds is None else val_ds.num_pairs,
        test_ds.num_pairs,
        data_s,
    )
    curves_split = "test" if val_ds is None else "validation"

    results = {
        **common.run_metadata(command),
        "experiment": dataclasses.asdict(exp),
        "data": {
            "train": views.summary(train_ds),
            "test": views.summary(test_ds),
            "validation": None if val_ds is None else views.summary(val_ds),
        },
        "curves_split": curves_split,
        "variants": {},
    }
    curves, trained = {}, {}
    for variant in exp.variants:
        model_cfg, train_cfg = model_configs(exp, variant)
        ds = train_ds
        final_pairs = None
        if variant.startswith("cnn"):
            ds = views.subsample_pairs(train_ds, exp.cnn_max_samples, exp.seed)
            final_pairs = runs.pair_subset(test_ds.num_pairs, exp.cnn_final_eval_pairs, exp.seed)
        log.info("== %s: %s %d samples", variant, type(model_cfg).__name__, ds.num_samples)
        res = runs.train_and_evaluate(
            model_cfg,
            train_cfg,
            ds,
            test_ds,
            run_dir=out_dir / variant,
            resume=resume,
            corner_cutting=data_cfg.grid.corner_cutting,
            final_pairs=final_pairs,
            extra_config={"data": data_cfg.to_dict(), "train_samples": ds.num_samples},
            validation_ds=val_ds,
        )
        results["variants"][variant] = variant_row(res, train_cfg, ds, model_cfg)
        curves[variant] = [m.get("strict_success", np.nan) for m in res.metrics]
        trained[variant] = (res.params, model_cfg)

    if "vin8" in trained and exp.generalise:
        params, cfg = trained["vin8"]
        results["generalisation"] = [generalisation(params, cfg, exp, s) for s in exp.generalise]

    vins = [v for v in trained if not v.startswith("cnn")]
    if exp.horizon_maps and vins:
        results["horizon"] = horizon_rows(exp, {v: trained[v] for v in vins}, out_dir)

    if exp.pictures and curves:
        plotting.save(
            plotting.plot_curves(
                curves,
                f"{curves_split} strict success",
                title=f"{exp.size}x{exp.size} {curves_split} set",
            ),
            out_dir / "curves.png",
        )
        if vins:
            params, cfg = trained[vins[0]]
            pictures(params, cfg, test_ds, out_dir, vins[0])

    common.write_results(out_dir, results)
    return results


def variant_row(res: runs.RunResult, train_cfg, ds: datasets.Dataset, model_cfg) -> dict:
    """One variant's entry of ``results.json``: the final metrics, timing and its curve.

    Args:
      res: the variant's :class:`vin_jax.runs.RunResult`.
      train_cfg: its :class:`vin_jax.training.TrainConfig`.
      ds: the training :class:`~vin_jax.data.datasets.Dataset` it used.
      model_cfg: its model config (path mode counts a pair's states as its samples).

    Returns:
      dict: ``final``, ``train_seconds``, ``epochs``, ``train_samples``,
      ``steps_per_second_last_epoch`` (None without epochs), ``samples_per_second_mean`` and
      ``curve_strict``.
    """
    epoch_s = sum(m["epoch_seconds"] for m in res.metrics)
    total = sum(m["samples_per_second"] * m["epoch_seconds"] for m in res.metrics)
    # In path mode a "sample" is a pair whose whole path is scored: count states.
    per_sample = ds.num_samples / ds.num_pairs if losses.uses_path_mode(model_cfg) else 1.0
    return {
        "final": res.final,
        "train_seconds": res.train_seconds,
        "epochs": train_cfg.epochs,
        "train_samples": ds.num_samples,
        "steps_per_second_last_epoch": res.metrics[-1]["samples_per_second"] / train_cfg.batch_size
        if res.metrics
        else None,
        "samples_per_second_mean": total / max(epoch_s, 1e-9) * per_sample,
        "curve_strict": [m.get("strict_success") for m in res.metrics],
    }


__all__ = [
    "VARIANTS",
    "GridExperimentConfig",
    "generalisation",
    "generalise_grid",
    "horizon_rows",
    "model_configs",
    "pictures",
    "train_and_evaluate",
    "variant_row",
]
