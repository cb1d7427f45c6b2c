"""The VIN paper's Table 1 (Tamar et al. 2016) on its original grid-world data, end to end:
:func:`train_and_evaluate` trains every (model, size) of a :class:`Table1Config` and scores it on
the original test files (``experiments.vin_table1`` makes every field a flag).

Models: ``vin``; ``cnn``, the report's tied-weight recurrent CNN (:mod:`vin_jax.models.cnn`, K steps as
the VIN); ``reactive_cnn``, the VIN paper's own feed-forward CNN baseline
(:mod:`vin_jax.models.reactive_cnn`), the network its Table 1 "CNN" column measured.
Training data: the original ``gridworld_{8,16}.mat``. The 28x28 training file is not available:
28x28 trains on 28x28 maps with a wall ring and the test maps' obstacle density, 7 BFS paths per
goal, either (``--source-28 generator``) from our generator (single-cell obstacles, where the
original's are blobs, see :func:`generated_config`; the VIN then walks into the test maps' blobs)
or (``tiles``, the default) tiled from crops of the original 16x16 training maps
(:func:`vin_jax.data.table1.tiled_maps`), or (``blocks``) from
:mod:`vin_jax.domains.block_maps`, which draws rectangles and discs as the original generator did (the
test maps' density and component sizes, see :func:`blocks_config`). Test data: the three original
test files, read once per final model. Validation data (the learning curves): ``--val-maps`` whole
layouts carved out of the training maps (drawn from the seed, none a test layout; held out of
training), their demonstrated paths (8, 16) or BFS paths (28, ``gen_starts`` per goal) scored as the
test instances are (:func:`vin_jax.data.table1.carve_validation`).

Metrics (as the original ``test_network.m`` computes them): a greedy rollout from the path's first
cell; success = reaching the goal within ``2 * (demo_length + 1) - 1`` moves (a move into an
obstacle left the agent in place there, so a deterministic policy that hits one never arrives: we
stop it and count a failure); trajectory difference = moves taken - demonstrated moves, over the
successes. Ours besides: ``strict`` = reaching the goal in exactly the unit-cost BFS distance.

Writes into ``workdir``: one folder per model and size (config, metrics, checkpoints),
``results.json`` (merged across invocations) and ``summary.md``.
"""

from __future__ import annotations

import dataclasses
import json
import logging
from pathlib import Path

import jax
import numpy as np

from vin_jax import training
from vin_jax.data import datasets
from vin_jax.data import io as data_io
from vin_jax.data import original as od
from vin_jax.data import original_files as of
from vin_jax.data import table1 as t1
from vin_jax.domains import block_maps, gridworld
from vin_jax.evaluation import table1 as t1_eval
from vin_jax.models import cnn, reactive_cnn, vin
from vin_jax.pipelines import checks
from vin_jax.pipelines.common import num, run_metadata, write_json
from vin_jax.runs import pair_subset
from vin_jax.runs import train_and_evaluate as train_run
from vin_jax.training import config as training_config

log = logging.getLogger(__name__)

SIZES = (8, 16, 28)  # per-size fields below are tuples in this order
MODELS = ("vin", "cnn", "reactive_cnn")
SOURCES_28 = ("tiles", "generator", "blocks")  # where the 28x28 training maps come from
SUPERVISIONS_28 = ("paths", "dense")  # the VIN's 28x28 samples: paths per goal, or every cell
# Table 1, % (8, 16, 28). Its CNN column is the reactive CNN's; our tied CNN is compared with it too.
PAPER_SUCCESS = {
    "vin": (99.6, 99.3, 97.0),
    "cnn": (97.9, 87.6, 74.2),
    "reactive_cnn": (97.9, 87.6, 74.2),
}
MODEL_LABELS = {"vin": "VIN", "cnn": "CNN", "reactive_cnn": "reactive CNN"}


@dataclasses.dataclass(frozen=True)
class Table1Config:
    """One run of the table (``experiments.vin_table1`` makes every field a flag,
    ``--field-name``); tuples are per size."""

    sizes: tuple[int, ...] = SIZES  # grid sizes to run (8, 16, 28)
    models: tuple[str, ...] = MODELS  # models to train (vin, cnn, reactive_cnn)
    k: tuple[int, ...] = (10, 20, 36)  # VI / recurrence steps for 8, 16, 28 (the paper's)
    l_h: int = 150  # VIN hidden channels (original: 150)
    l_q: int = 10  # VIN Q channels (original: 10, linear head)
    head: str = "linear"  # "linear" (original) or "direct" (needs l_q = 8)
    r_kernel: int = 1  # reward layer kernel (original: 1x1)
    loss: str = "optimal_set"  # "label" (the original expert's move) or "optimal_set" (our BFS)
    optimizer: str = "adam"  # adam or rmsprop
    learning_rate: float = 1e-2  # the VIN's peak learning rate
    batch_size: int = 32  # VIN: (map, goal) groups per step
    vin_epochs: tuple[int, ...] = (
        100,
        60,
        60,
    )  # VIN epochs per size (one value per size in SIZES order)
    group_by_goal: bool = True  # one forward pass per (map, goal): the same samples, ~7x less work
    cnn_channels: int = 250  # the tied CNN's width
    cnn_mlp_hidden: int = 1024  # width of the tied CNN's MLP head
    cnn_learning_rate: float = 1e-3  # the tied CNN's learning rate
    cnn_batch_size: int = 64  # the tied CNN's batch size
    cnn_epochs: tuple[int, ...] = (2, 2, 2)  # tied CNN epochs per size
    cnn_max_samples: tuple[int, ...] = (40000, 20000, 4000)  # training states kept (0: all)
    cnn_epoch_samples: tuple[int, ...] = (
        0,
        0,
        0,
    )  # tied CNN states per epoch per size from a stream (0: a pass)
    cnn_eval_pairs: int = 100  # test instances rolled out after each CNN epoch (per-step: costly)
    cnn_state_instances: int = 300  # test instances for the CNN's per-state metrics (costly)
    reactive_learning_rate: float = 1e-3  # the reactive CNN's learning rate
    reactive_batch_size: int = 128  # the reactive CNN's batch size
    reactive_epochs: tuple[int, ...] = (30, 20, 10)  # reactive CNN epochs per size
    reactive_max_samples: tuple[int, ...] = (0, 0, 0)  # training states kept (0: all)
    gen_maps: int = 5000  # 28x28 training maps (tiles or generated), one goal each
    gen_max_obstacles: int = 280  # inner obstacles uniform in [0, 280]: mean 20.7% as the test
    source_28: str = "tiles"  # 28x28 maps: "tiles" (of the 16x16 maps), "generator" or "blocks"
    supervision_28: str = "paths"  # VIN, 28x28: "paths" (gen_starts paths per goal) or "dense"
    gen_starts: int = 7  # paths to each goal, as the original files (~7)
    seed: int = 0  # the only source of randomness (data, init, shuffling)
    eval_pairs: int = 300  # test instances rolled out after each epoch (the curve)
    final_instances: int | None = None  # test instances of the final row (None: all 1000)
    val_maps: int | None = 200  # training layouts held out for the curves (0: curves on test)
    cache_dir: str | None = None  # dataset cache (none: $VIN_JAX_CACHE_DIR or .cache/datasets)

    def __post_init__(self) -> None:
        """Check every field (a ValueError naming it); ``final_instances`` and ``val_maps`` 0
        mean None (all, none)."""
        checks.zero_is_none(self, "final_instances", "val_maps")
        checks.subset(self, "sizes", SIZES)
        checks.subset(self, "models", MODELS)
        checks.one_of(self, "head", vin.HEADS)
        checks.one_of(self, "loss", training_config.LOSSES)
        checks.one_of(self, "optimizer", training_config.OPTIMIZERS)
        checks.one_of(self, "source_28", SOURCES_28)
        checks.one_of(self, "supervision_28", SUPERVISIONS_28)
        for name in ("k", "vin_epochs", "cnn_epochs", "reactive_epochs"):
            checks.integers(self, name, lo=1, length=len(SIZES), what=f"size of {SIZES}")
        for name in ("cnn_max_samples", "cnn_epoch_samples", "reactive_max_samples"):
            checks.integers(self, name, lo=0, length=len(SIZES), what=f"size of {SIZES}")
        for name in ("l_h", "l_q", "batch_size", "cnn_channels", "cnn_mlp_hidden"):
            checks.integer(self, name)
        for name in ("cnn_batch_size", "reactive_batch_size", "gen_maps", "gen_starts"):
            checks.integer(self, name)
        checks.integer(self, "cnn_state_instances")
        checks.integer(self, "r_kernel", hi=min(self.sizes))  # the reward kernel fits the maps
        inner = (28 - 2) ** 2  # the generated 28x28 maps' inner cells (a wall ring)
        checks.integer(self, "gen_max_obstacles", lo=0, hi=inner - 2)
        for name in ("seed", "eval_pairs", "cnn_eval_pairs"):
            checks.integer(self, name, lo=0)
        checks.integer(self, "final_instances", none="all")
        checks.integer(self, "val_maps", none="curves on the test files")
        checks.folder(self, "cache_dir", none="$VIN_JAX_CACHE_DIR or .cache/datasets")
        for name in ("learning_rate", "cnn_learning_rate", "reactive_learning_rate"):
            checks.number(self, name)
        checks.boolean(self, "group_by_goal")
        if self.head == "direct" and self.l_q != 8:
            raise ValueError(
                f"head: 'direct' reads the 8 moves from Q and needs l_q = 8, got l_q={self.l_q}"
            )
        fields = {
            "k": "k",
            "l_h": "l_h",
            "l_q": "l_q",
            "head": "head",
            "r_kernel": "r_kernel",
            "channels": "cnn_channels",
            "mlp_hidden": "cnn_mlp_hidden",
        }
        for model in self.models:  # the library's own checks, under these fields' names
            for size in self.sizes:
                checks.checked(
                    self, lambda m=model, s=size: model_configs(self, m, s), fields, "models"
                )

    def per_size(self, name: str, size: int):
        """The value of a per-size field at ``size``.

        Args:
          name: a per-size field (a tuple in ``SIZES`` order), e.g. ``"k"`` or ``"vin_epochs"``.
          size: 8, 16 or 28.

        Returns:
          The field's entry for ``size``.
        """
        return getattr(self, name)[SIZES.index(size)]


def model_configs(exp: Table1Config, model: str, size: int):
    """The model and training configs of one (model, size).

    Args:
      exp: the :class:`Table1Config`.
      model: ``"vin"``, ``"cnn"`` or ``"reactive_cnn"`` (else ValueError).
      size: 8, 16 or 28 (the per-size fields' entry).

    Returns:
      ``(model_config, train_config)``: a :class:`~vin_jax.models.vin.VINConfig`,
      :class:`~vin_jax.models.cnn.CNNConfig` or
      :class:`~vin_jax.models.reactive_cnn.ReactiveCNNConfig`, and a
      :class:`vin_jax.training.TrainConfig`.
    """
    k = exp.per_size("k", size)
    if model == "vin":
        cfg = vin.VINConfig(
            k=k, l_h=exp.l_h, l_q=exp.l_q, head=exp.head, r_kernel=exp.r_kernel,
            include_agent=False, impl="auto",
        )  # fmt: skip
        epochs, batch, lr = exp.per_size("vin_epochs", size), exp.batch_size, exp.learning_rate
    elif model == "cnn":
        cfg = cnn.CNNConfig(
            k=k, channels=exp.cnn_channels, mlp_hidden=exp.cnn_mlp_hidden, impl="auto"
        )
        epochs, batch, lr = (
            exp.per_size("cnn_epochs", size),
            exp.cnn_batch_size,
            exp.cnn_learning_rate,
        )
    elif model == "reactive_cnn":
        cfg = reactive_cnn.ReactiveCNNConfig()
        epochs, batch, lr = (
            exp.per_size("reactive_epochs", size),
            exp.reactive_batch_size,
            exp.reactive_learning_rate,
        )
    else:
        raise ValueError(f"models: unknown model {model!r}; expected one of {MODELS}")
    train = training.TrainConfig(
        optimizer=exp.optimizer, learning_rate=lr, batch_size=batch, epochs=epochs, loss=exp.loss,
        seed=exp.seed, eval_pairs=exp.cnn_eval_pairs if model == "cnn" else exp.eval_pairs,
        epoch_samples=(exp.per_size("cnn_epoch_samples", size) or None) if model == "cnn" else None,
    )  # fmt: skip
    return cfg, train


def generated_config(exp: Table1Config) -> datasets.DatasetConfig:
    """28x28 maps with a wall ring and 0..gen_max_obstacles single-cell inner obstacles.

    The original 28x28 maps hold up to 10 random rectangles and discs (avivt/VIN
    ``obstacle_gen``): blobs, not cells. We match the inner density (test maps: mean 140 of 676
    inner cells, 20.7%, spread roughly uniformly over 0..~300) with a uniform count, not the shapes.

    Args:
      exp: the :class:`Table1Config` (``gen_max_obstacles``, ``gen_maps``, ``seed``).

    Returns:
      A :class:`~vin_jax.data.datasets.DatasetConfig` of ``gen_maps`` 28x28 maps, one pair each.

    Args:
      exp: the :class:`Table1Config` (``gen_max_obstacles``, ``gen_maps``, ``seed``).

    Returns:
      A :class:`~vin_jax.data.datasets.DatasetConfig` of ``gen_maps`` 28x28 maps, one pair each.
    """
    grid = gridworld.GridWorldConfig(
        28, 28, exp.gen_max_obstacles, corner_cutting=True, wall_ring=True
    )
    return datasets.DatasetConfig(grid=grid, num_maps=exp.gen_maps, pairs_per_map=1, seed=exp.seed)


def blocks_config(size: int = 28) -> block_maps.BlockMapConfig:
    """size x size maps of rectangles and discs in a wall ring: the original 28x28 generator's.

    1..50 rectangles (1..2 cells a side) and discs (radius 1..2): on 1000 maps, inner density 20.9%
    (sd 11.7%) and 12.7 components of mean size 11.1 cells a map, vs the 28x28 test maps' 20.7%
    (11.3%), 13.1 and 10.7 (``runs/scratch/block_stats.py``).

    Args:
      size: int, the maps' side.

    Returns:
      A :class:`~vin_jax.domains.block_maps.BlockMapConfig` (corner cutting on).
    """
    return block_maps.BlockMapConfig(height=size, width=size, corner_cutting=True)


def _training_source(exp: Table1Config, size: int) -> tuple[datasets.Dataset, dict]:
    """The training maps of a size, before any supervision: the file's pairs (8, 16), or the
    28x28 maps with their goals."""
    if size in (8, 16):
        ds = od.load_train(size)
        return ds, {"source": str(of.file_path(size)), "pairs": ds.num_pairs}
    # no 28x28 training file: tiles of the original 16x16 maps, or our generators
    if exp.source_28 == "tiles":
        sources = np.asarray(od.load_train(16).obstacles)
        maps = t1.tiled_maps(sources, exp.gen_maps, size, exp.seed)
        info = {"source": "tiles", "of": str(of.file_path(16)), "maps": exp.gen_maps}
    elif exp.source_28 == "blocks":
        cfg = blocks_config(size)
        maps = t1.block_map_set(cfg, exp.gen_maps, exp.seed)
        info = {"source": "blocks", "config": cfg.to_dict(), "maps": exp.gen_maps}
    else:
        cfg = generated_config(exp)
        maps, _ = data_io.load_or_build(  # its test split is not used
            cfg, exp.cache_dir, num_test_maps=100, progress=True
        )
        info = {"source": "generated", "config": cfg.to_dict(), "maps": maps.num_maps}
    inner = np.asarray(maps.obstacles)[:, 1:-1, 1:-1]
    info["inner_density"] = round(float(inner.mean()), 4)
    return maps, info


def _supervised(
    exp: Table1Config, model: str, size: int, ds: datasets.Dataset, info: dict
) -> tuple[datasets.Dataset, dict]:
    """The training set of one run from its training maps (:func:`_training_source`)."""
    info = dict(info)
    if size in (8, 16):
        if model == "vin" and exp.group_by_goal:
            ds = t1.group_by_goal(ds)
            info["grouped_by_goal"] = ds.num_pairs
    else:
        dense = model == "vin" and exp.supervision_28 == "dense"
        # dense: every reachable cell (learns far slower, see the report); else paths per goal
        ds = t1.densify(ds) if dense else t1.goal_paths(ds, exp.gen_starts, exp.seed)
        info["supervision"] = "dense" if dense else f"{exp.gen_starts} paths per goal"
    if model in ("cnn", "reactive_cnn"):
        prefix = "cnn" if model == "cnn" else "reactive"
        ds = t1.subsample(ds, exp.per_size(f"{prefix}_max_samples", size), exp.seed)
    info["samples"] = ds.num_samples
    return ds, info


def training_data(exp: Table1Config, model: str, size: int) -> tuple[datasets.Dataset, dict]:
    """The training set of one run from all the training maps, and a description of it.

    No validation maps are held out: see :func:`splits`.

    Args:
      exp: the :class:`Table1Config`.
      model: ``"vin"``, ``"cnn"`` or ``"reactive_cnn"``.
      size: 8, 16 or 28.

    Returns:
      ``(train, info)``: a :class:`~vin_jax.data.datasets.Dataset` and a dict describing its
      source and supervision (``source``, ``samples``, ...).
    """
    return _supervised(exp, model, size, *_training_source(exp, size))


def splits(
    exp: Table1Config, model: str, size: int, test: od.TestSet | None = None
) -> tuple[datasets.Dataset, dict, datasets.Dataset | None]:
    """``(training set, its description, validation set)`` of one run.

    With ``val_maps``, that many whole layouts carved out of the training maps (none a layout of
    ``test``), their paths one pair each (the files' demonstrations for 8 and 16, ``gen_starts``
    BFS paths to each goal for 28), and the training set made of the other maps; else
    (:func:`training_data`, None).

    Args:
      exp: the :class:`Table1Config`.
      model: ``"vin"``, ``"cnn"`` or ``"reactive_cnn"``.
      size: 8, 16 or 28.
      test: the size's test file (:class:`vin_jax.data.original.TestSet`), whose layouts the
        validation set avoids; None: none avoided.

    Returns:
      ``(train, info, validation)``: two :class:`~vin_jax.data.datasets.Dataset` s (validation
      None without ``val_maps``) and the training set's description dict.
    """
    src, info = _training_source(exp, size)
    if not exp.val_maps:
        return (*_supervised(exp, model, size, src, info), None)
    exclude = () if test is None else {datasets.layout_key(o) for o in np.asarray(test.obstacles)}
    train_src, val_src = t1.carve_validation(src, exp.val_maps, exp.seed, exclude)
    if size not in (8, 16):  # maps and goals only: the expert's paths, as the training set's
        val_src = t1.goal_paths(val_src, exp.gen_starts, exp.seed + 1)
    val = t1.split_paths(val_src)
    ds, info = _supervised(exp, model, size, train_src, info)
    info["train_maps"] = train_src.num_maps
    info["validation"] = {"maps": val.num_maps, "instances": val.num_pairs}
    return ds, info, val


def run_one(
    exp: Table1Config, model: str, size: int, out_dir: Path, resume: bool, command: str = ""
) -> dict:
    """Train and score one (model, size): its row of ``results.json``.

    Args:
      exp: the :class:`Table1Config`.
      model: ``"vin"``, ``"cnn"`` or ``"reactive_cnn"``.
      size: 8, 16 or 28.
      out_dir: the output folder; the run folder is ``out_dir/<model><size>``.
      resume: continue a killed training from its checkpoints.
      command: the command line, recorded in the row.

    Returns:
      dict: ``model``, ``size``, ``k``, ``final`` (Table 1's metrics on the test file),
      ``paper_success``, ``train_data``, ``epochs``, timings, ``curves_split``, ``curve`` and the
      run metadata.
    """
    model_cfg, train_cfg = model_configs(exp, model, size)
    test = od.load_test(size)
    test_ds = t1.test_dataset(test)
    train_ds, info, val_ds = splits(exp, model, size, test)
    log.info("== %s %dx%d: %d training states, %s validation instances, K=%s", model, size, size,
             info["samples"], "no" if val_ds is None else val_ds.num_pairs, _k(model_cfg))  # fmt: skip
    curve_set = test if val_ds is None else t1.instances(val_ds)

    def per_epoch(params, cfg, ds, _cc, idx):  # the curve: Table 1's metrics on a subset of
        # the validation instances (the test instances without a validation split)
        return t1_eval.evaluate(params, cfg, curve_set, ds if model != "cnn" else None, idx)

    state_idx = None  # the CNN's per-state pass is costly: its state metrics use a subset
    if model == "cnn":
        state_idx = pair_subset(test.num_instances, exp.cnn_state_instances, exp.seed)

    final_idx = pair_subset(test.num_instances, exp.final_instances, exp.seed + 1)

    def final(params, cfg, _ds, _cc, _pairs):  # every instance's rollout (or final_instances)
        return t1_eval.evaluate(params, cfg, test, test_ds, final_idx, state_idx)

    res = train_run(
        model_cfg, train_cfg, train_ds, test_ds, run_dir=out_dir / f"{model}{size}",
        resume=resume, corner_cutting=True, evaluate_fn=per_epoch, final_evaluate_fn=final,
        extra_config={"data": info}, validation_ds=val_ds,
    )  # fmt: skip
    row = {
        "model": model,
        "size": size,
        "k": _k(model_cfg),
        "final": res.final,
        "paper_success": PAPER_SUCCESS[model][SIZES.index(size)] / 100,
        "train_data": info,
        "epochs": train_cfg.epochs,
        "train_seconds": res.train_seconds,
        "eval_seconds": res.eval_seconds,
        "curves_split": "test" if val_ds is None else "validation",
        "curve": [
            {k: m.get(k) for k in ("epoch", "loss", "success", "strict_success", "test_loss")}
            for m in res.metrics
        ],
        **run_metadata(command),
    }
    log.info(
        "   %s %d: success %.2f%% (paper %.1f%%), traj diff %.3f, strict %.2f%%",
        model, size, 100 * res.final["success"], 100 * row["paper_success"],
        res.final["traj_diff"], 100 * res.final["strict_success"],
    )  # fmt: skip
    return row


def _k(model_config) -> int | None:
    """The model's recurrence steps (None for the reactive CNN, which has none)."""
    return getattr(model_config, "k", None)


def train_and_evaluate(
    config: Table1Config, workdir: str | Path, resume: bool = False, command: str = ""
) -> dict:
    """Train and evaluate every (model, size) of ``config``; the rows merge into ``results.json``.

    ``workdir/results.json`` is merged across calls (a later call with other sizes or models adds
    to it); ``summary.md`` is rewritten after each run.

    Args:
      config: the :class:`Table1Config`.
      workdir: the output folder.
      resume: continue killed trainings from their checkpoints.
      command: the command line, recorded in each row.

    Returns:
      The merged results: ``{"runs": {"<model><size>": row}, "jax": version}`` (rows as
      :func:`run_one`'s, with ``experiment``).
    """
    checks.config_of(config, Table1Config, "config")
    out_dir = Path(workdir)
    out_dir.mkdir(parents=True, exist_ok=True)
    for size in config.sizes:
        for model in config.models:
            row = run_one(config, model, size, out_dir, resume, command)
            results = _merge(out_dir / "results.json", f"{model}{size}", row, config)
            (out_dir / "summary.md").write_text(summary_markdown(results))
    return results


def _merge(path: Path, name: str, row: dict, exp: Table1Config) -> dict:
    results = json.loads(path.read_text()) if path.exists() else {"runs": {}}
    results["runs"][name] = {**row, "experiment": dataclasses.asdict(exp)}
    results["jax"] = jax.__version__
    write_json(path, results)
    return results


_SOURCE_LABELS = {"generated": "gen.", "tiles": "tiles", "blocks": "blocks"}  # 28x28 data


def summary_markdown(results: dict) -> str:
    """The results as Markdown: the table, the learning curves, the training data and the commands.

    Args:
      results: the merged results (:func:`train_and_evaluate`'s).

    Returns:
      str, the Markdown of ``summary.md``.
    """
    lines = [
        "# VIN Table 1 on the original grid-world test data (1000 instances per size)",
        "",
        "Success: reaches the goal within 2 x (demo + 1) - 1 moves without hitting an obstacle "
        "(the original test_network.m). Traj. diff: moves - demonstrated moves, over successes. "
        "Strict: exactly the unit-cost BFS distance (ours). Optimal-action accuracy and test loss "
        "are per demonstrated state: the greedy move among our BFS-optimal moves, and the "
        "cross-entropy to the demonstrated (Dijkstra) move, high for models trained with the "
        "optimal_set loss, which spreads mass over tied optimal moves.",
        "",
        "| run | size | model | success (ours) | success (paper) | traj. diff | strict (BFS) | "
        "optimal-action acc. | test loss | train states | epochs | train time |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]

    def order(kv):
        name, r = kv
        return r["size"], MODELS.index(r["model"]), name != f"{r['model']}{r['size']}", name

    runs = sorted(results["runs"].items(), key=order)
    for name, r in runs:
        f = r["final"]
        src = _SOURCE_LABELS.get(r["train_data"]["source"], "orig.")
        k = f" (K={r['k']})" if r["k"] else ""
        label = MODEL_LABELS[r["model"]]
        lines.append(
            f"| {name} | {r['size']}x{r['size']}{k} | {label} | {f['success']:.1%} | "
            f"{r['paper_success']:.1%} | {num(f['traj_diff'], '.3f')} | {f['strict_success']:.1%} | "
            f"{f['optimal_accuracy']:.1%} | {f['test_loss']:.3f} | {r['train_data']['samples']:,} "
            f"({src}) | {r['epochs']} | {r['train_seconds'] / 60:.1f} min |"
        )
    lines += [
        "",
        "Learning curves (success on the per-epoch subset of the validation instances, held-out "
        "training layouts, or of the test instances for runs without a validation split; at most "
        "10 epochs shown):",
        "",
    ]
    for name, r in runs:
        curve = [c for c in r["curve"] if c.get("success") is not None]
        step = max(1, -(-len(curve) // 10))
        pts = ", ".join(f"{c['epoch']}: {c['success']:.3f}" for c in curve[step - 1 :: step])
        lines.append(f"- {name} ({r.get('curves_split', 'test')}): {pts}")
    lines += ["", "Training data:", ""]
    for name, r in runs:
        info = {k: v for k, v in r["train_data"].items() if k != "config"}
        lines.append(f"- {name}: " + ", ".join(f"{k} {v}" for k, v in info.items()))
    lines += ["", "| run | date | machine | command |", "|---|---|---|---|"]
    for name, r in runs:
        lines.append(f"| {name} | {r['date']} | {r['machine']} | `{r['command']}` |")
    return "\n".join(lines) + "\n"
