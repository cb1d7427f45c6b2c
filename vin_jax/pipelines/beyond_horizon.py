"""Train small, test large (the ``beyond_horizon`` experiment's pipeline): planners trained on
maps of at most ``train_size`` cells a side, tested on larger random-obstacle maps and on structured
map families.

Each planner (``mvprop``: :mod:`vin_jax.models.mvprop`, run to its fixed point; ``gated``:
:mod:`vin_jax.models.gated_prop`, the same with a learned gate that closes walls exactly; ``vin``: the
report's VIN with K by the paper's rule at each map size) imitates the BFS expert on a mix of
random-obstacle maps and the map families (mazes, bug traps, forests, walls with gaps) at
``train_size`` (:func:`vin_jax.training.train`); the learning curves are measured on a validation
split of the same sources. Each final model is then scored once by full rollouts
(:func:`vin_jax.plan`) on held-out random-obstacle maps of every ``test_sizes`` (obstacles scaled
with the area) and on every family at ``family_test_size`` (layouts distinct from the training
ones), with strict success overall and by path length
(:func:`vin_jax.evaluation.metrics.summarize`), and by the horizon diagnostic
(:mod:`vin_jax.evaluation.horizon`) on ``horizon_size`` maps. Every draw comes from ``seed``
through :mod:`vin_jax.keys`' named streams. ``experiments.beyond_horizon`` is its command line and
presets.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from pathlib import Path

import jax
import numpy as np

import vin_jax
from vin_jax import keys, training
from vin_jax.data import building, datasets, views
from vin_jax.data import families as family_data
from vin_jax.domains import families, gridworld
from vin_jax.evaluation import horizon, metrics
from vin_jax.models import gated_prop, mvprop, vin
from vin_jax.pipelines import checks
from vin_jax.pipelines.common import run_metadata, score_row, write_results
from vin_jax.training import config as training_config

log = logging.getLogger(__name__)

PLANNERS = ("mvprop", "gated", "vin")
SOURCES = ("random", "mixture")
FAMILY_NAMES = ("maze", "bug_trap", "forest", "walls")
LENGTH_BINS = (1, 16, 40, 100)


@dataclasses.dataclass(frozen=True)
class BeyondHorizonConfig:
    """One run. Every field is a flag (``--field-name``)."""

    planners: tuple[str, ...] = ("mvprop", "vin")  # planners to train and test
    pretrained: tuple[str, ...] = (
        "vin20_2ch",
    )  # shipped planners scored beside them (no training)
    train_size: int = 32  # training maps are train_size x train_size
    train_sources: tuple[str, ...] = ("random", "mixture")  # random obstacles; the families' mix
    maps: int = 2000  # training layouts per source
    val_maps: int = 100  # validation layouts per source (curves; not train or test)
    pairs: int = 10  # (start, goal) pairs per layout
    density: float = 0.125  # random maps: at most density * H * W obstacles (paper: 50 / 400)
    test_sizes: tuple[int, ...] = (20, 32, 64, 100)  # random-obstacle test map sizes
    test_maps: int = 200  # held-out layouts per test set (one pair each)
    test_families: tuple[str, ...] = FAMILY_NAMES  # family test sets
    family_test_size: int = 32  # their map size
    horizon_size: int = 64  # the horizon diagnostic's map size (random obstacles)
    horizon_maps: int = 32  # its (map, goal) rows
    epochs: int = 4  # epochs of each planner
    batch_size: int = 64  # pairs per step
    learning_rate: float = 1e-2  # peak learning rate (Adam, cosine decay)
    loss: str = "optimal_set"  # "label" or "optimal_set"
    mvprop_l_h: int = 16  # hidden channels of the max-propagation planners' cost network
    vin_l_h: int = 150  # the VIN's hidden channels
    vin_learning_rate: float = 3e-3  # the VIN's peak learning rate (its paper setting)
    seed: int = 0  # the only source of randomness
    eval_pairs: int = 300  # validation pairs rolled out after each epoch
    pictures: bool = True  # the horizon PNGs

    def __post_init__(self) -> None:
        """Check every field (a ValueError naming it)."""
        checks.subset(self, "planners", PLANNERS, empty_ok=True)
        checks.subset(self, "pretrained", tuple(vin_jax.pretrained.names()), empty_ok=True)
        if not self.planners and not self.pretrained:
            raise ValueError("planners: expected at least one planner (or a pretrained one)")
        checks.subset(self, "train_sources", SOURCES)
        checks.subset(self, "test_families", FAMILY_NAMES, empty_ok=True)
        checks.one_of(self, "loss", training_config.LOSSES)
        checks.integer(self, "train_size", lo=8)
        checks.integer(self, "family_test_size", lo=8)
        checks.integer(self, "horizon_size", lo=3)
        for name in ("maps", "val_maps", "pairs", "test_maps", "horizon_maps", "epochs"):
            checks.integer(self, name)
        for name in ("batch_size", "mvprop_l_h", "vin_l_h", "eval_pairs"):
            checks.integer(self, name)
        checks.integer(self, "seed", lo=0)
        checks.integers(self, "test_sizes", lo=3, distinct=True)
        checks.number(self, "learning_rate")
        checks.number(self, "vin_learning_rate")
        checks.boolean(self, "pictures")
        if not (isinstance(self.density, float | int) and 0 <= self.density < 1):
            raise ValueError(f"density: expected a number in [0, 1), got {self.density!r}")


def random_config(exp: BeyondHorizonConfig, size: int) -> gridworld.GridWorldConfig:
    """Random-obstacle maps of ``size``: obstacles scaled with the area.

    Args:
      exp: the :class:`BeyondHorizonConfig` (its ``density``).
      size: int, the maps' side.

    Returns:
      A :class:`~vin_jax.domains.gridworld.GridWorldConfig` of ``size`` x ``size`` with at most
      ``int(density * size * size)`` obstacles.
    """
    return gridworld.GridWorldConfig(size, size, int(exp.density * size * size))


def _random_set(key, exp, size: int, maps: int, pairs: int, exclude) -> datasets.Dataset:
    cfg = datasets.DatasetConfig(random_config(exp, size), maps, pairs, seed=exp.seed)
    return building.build_dataset(key, cfg, exclude=exclude)


def _family_config(name: str, size: int):
    return (
        families.MixtureConfig.of_size(size, size)
        if name == "mixture"
        else (families.FAMILIES[name](height=size, width=size))
    )


def layouts(ds: datasets.Dataset) -> set[bytes]:
    """The layout keys of ``ds``'s maps (to keep other splits' layouts apart).

    Args:
      ds: a :class:`~vin_jax.data.datasets.Dataset`.

    Returns:
      set of bytes, :func:`~vin_jax.data.datasets.layout_key` of each map.
    """
    return {datasets.layout_key(o) for o in np.asarray(ds.obstacles)}


def build_training(exp: BeyondHorizonConfig) -> tuple[datasets.Dataset, datasets.Dataset]:
    """``(train, validation)``: every source at ``train_size``, validation layouts distinct.

    Args:
      exp: the :class:`BeyondHorizonConfig` (``train_sources``, ``maps``, ``val_maps``, ``pairs``,
        ``seed``).

    Returns:
      ``(train, validation)``, two :class:`~vin_jax.data.datasets.Dataset` s (NumPy arrays), each
      the sources' sets concatenated in ``train_sources`` order.
    """
    train, val = [], []
    for i, source in enumerate(exp.train_sources):
        k_train = keys.stream(exp.seed, keys.TRAIN, i)
        k_val = keys.stream(exp.seed, keys.VALIDATION, i)
        if source == "random":
            tr = _random_set(k_train, exp, exp.train_size, exp.maps, exp.pairs, None)
            va = _random_set(k_val, exp, exp.train_size, exp.val_maps, exp.pairs, layouts(tr))
        else:
            cfg = _family_config(source, exp.train_size)
            tr = family_data.build_family_dataset(k_train, cfg, exp.maps, exp.pairs)
            va = family_data.build_family_dataset(
                k_val, cfg, exp.val_maps, exp.pairs, exclude=layouts(tr)
            )
        train.append(tr)
        val.append(va)
    return views.concatenate(train), views.concatenate(val)


def build_tests(exp: BeyondHorizonConfig, exclude: set[bytes]) -> dict[str, datasets.Dataset]:
    """The held-out test sets: ``random_<size>`` and ``<family>_<size>``, one pair per layout.

    Args:
      exp: the :class:`BeyondHorizonConfig` (``test_sizes``, ``test_families``,
        ``family_test_size``, ``test_maps``, ``seed``).
      exclude: layout keys no test layout may equal (the training and validation ones).

    Returns:
      dict of test-set name -> :class:`~vin_jax.data.datasets.Dataset` (``test_maps`` pairs each).
    """
    tests = {}
    for j, size in enumerate(exp.test_sizes):
        key = keys.stream(exp.seed, keys.TEST, j)
        tests[f"random_{size}"] = _random_set(key, exp, size, exp.test_maps, 1, exclude)
    for j, name in enumerate(exp.test_families):
        key = keys.stream(exp.seed, keys.FAMILY_TEST, j)
        cfg = _family_config(name, exp.family_test_size)
        tests[f"{name}_{exp.family_test_size}"] = family_data.build_family_dataset(
            key, cfg, exp.test_maps, 1, exclude=exclude
        )
    return tests


def model_config(exp: BeyondHorizonConfig, planner: str):
    """The planner's model config (the VIN's K: the paper's rule at each map size).

    Args:
      exp: the :class:`BeyondHorizonConfig` (``mvprop_l_h``, ``vin_l_h``).
      planner: ``"mvprop"``, ``"gated"`` or ``"vin"``.

    Returns:
      A :class:`~vin_jax.models.mvprop.MVPropConfig`,
      :class:`~vin_jax.models.gated_prop.GatedPropConfig` or :class:`~vin_jax.models.vin.VINConfig`
      (``k=None``, no agent channel).
    """
    if planner == "mvprop":
        return mvprop.MVPropConfig(l_h=exp.mvprop_l_h)
    if planner == "gated":
        return gated_prop.GatedPropConfig(l_h=exp.mvprop_l_h)
    return vin.VINConfig(k=None, l_h=exp.vin_l_h, l_q=8, include_agent=False)


def score(planner: vin_jax.Planner, ds: datasets.Dataset) -> dict:
    """Strict success of full rollouts on every pair of ``ds``, overall and by BFS length.

    Args:
      planner: a :class:`vin_jax.Planner` (or any planner :func:`vin_jax.plan` takes).
      ds: the :class:`~vin_jax.data.datasets.Dataset` to score on.

    Returns:
      dict: :func:`vin_jax.evaluation.metrics.summarize` over ``LENGTH_BINS`` (with ``hit_rate``),
      plus ``mean_length`` and ``max_length`` (the BFS lengths).
    """
    obstacles = np.asarray(ds.obstacles)[np.asarray(ds.pair_map)]
    r = vin_jax.plan(planner, obstacles, start=np.asarray(ds.start), goal=np.asarray(ds.goal))
    return {
        **metrics.summarize(r.reached, r.steps, r.length, hit=r.hit, bins=LENGTH_BINS),
        "mean_length": float(r.length.mean()),
        "max_length": int(r.length.max()),
    }


def train_and_evaluate(
    exp: BeyondHorizonConfig, workdir: str | Path, resume: bool = False, command: str = ""
) -> dict:
    """Build the data, train every planner and score it and every ``exp.pretrained`` planner.

    Each planner trains in a run folder of its own under ``workdir`` and is scored on every test
    set; writes ``workdir``'s ``results.json`` (after each planner), ``summary.md`` and horizon
    PNGs.

    Args:
      exp: the :class:`BeyondHorizonConfig`.
      workdir: the output folder.
      resume: go on from the planners' checkpoints.
      command: the command line, stored in the results' metadata.

    Returns:
      The results dict (as ``results.json``): run metadata, ``experiment``, ``data`` (summaries)
      and ``planners`` (name -> :func:`evaluate`'s row).
    """
    checks.config_of(exp, BeyondHorizonConfig)
    out_dir = Path(workdir)
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    train, val = build_training(exp)
    tests = build_tests(exp, layouts(train) | layouts(val))
    log.info(
        "data: %d train pairs, %d validation pairs, %d test sets (%.0fs)",
        train.num_pairs, val.num_pairs, len(tests), time.perf_counter() - t0,
    )  # fmt: skip
    h_cfg = random_config(exp, exp.horizon_size)
    h_maps = [
        gridworld.generate(k, h_cfg)
        for k in jax.random.split(keys.stream(exp.seed, keys.HORIZON), exp.horizon_maps)
    ]
    h_obstacles = np.stack([np.asarray(m.obstacles) for m in h_maps])
    h_goals = np.stack([np.asarray(m.goal) for m in h_maps])
    results = {
        **run_metadata(command),
        "experiment": dataclasses.asdict(exp),
        "data": {
            "train": views.summary(train),
            "validation": views.summary(val),
            "tests": {name: views.summary(ds) for name, ds in tests.items()},
        },
        "planners": {},
    }
    for name in exp.planners:
        cfg = model_config(exp, name)
        lr = exp.vin_learning_rate if name == "vin" else exp.learning_rate
        tc = training.TrainConfig(
            learning_rate=lr, batch_size=exp.batch_size, epochs=exp.epochs, loss=exp.loss,
            seed=exp.seed, eval_pairs=exp.eval_pairs,
        )  # fmt: skip
        log.info("== %s", name)
        res = training.train(
            cfg, tc, train, val, run_dir=out_dir / name, resume=resume,
            extra_config={"curves_split": "validation", "train_size": exp.train_size},
        )  # fmt: skip
        row = {
            "train_seconds": res.seconds,
            "curves": {
                key: [m.get(key) for m in res.metrics]
                for key in ("loss", "train_accuracy", "strict_success")
            },
        }
        results["planners"][name] = evaluate(
            exp, name, vin_jax.Planner(cfg, res.params), row, tests, h_obstacles, h_goals, out_dir
        )
        write_results(out_dir, results)
    for name in exp.pretrained:
        log.info("== pretrained %s", name)
        planner = vin_jax.pretrained.load(name)
        row = {"train_seconds": None, "curves": None, "trained_by": planner.metadata["trained_by"]}
        results["planners"][name] = evaluate(
            exp, name, planner, row, tests, h_obstacles, h_goals, out_dir
        )
        write_results(out_dir, results)
    (out_dir / "summary.md").write_text(summary_markdown(results))
    return results


def evaluate(
    exp: BeyondHorizonConfig,
    name: str,
    planner,
    row: dict,
    tests: dict,
    h_obstacles,
    h_goals,
    out_dir: Path,
) -> dict:
    """``row`` with the planner's scores on every test set and its horizon diagnostic.

    Args:
      exp: the :class:`BeyondHorizonConfig` (``horizon_size``, ``pictures``).
      name: the planner's name (in logs, the PNG's name and its title).
      planner: any planner :func:`vin_jax.plan` takes.
      row: the planner's results row so far (updated in place).
      tests: test-set name -> :class:`~vin_jax.data.datasets.Dataset`.
      h_obstacles: bool[M, S, S], the horizon diagnostic's maps (S = ``horizon_size``).
      h_goals: int32[M, 2], their goals.
      out_dir: the folder of ``horizon_<name>.png``.

    Returns:
      ``row``, with ``tests`` (name -> :func:`score`) and ``horizon`` (``size`` and
      :func:`vin_jax.evaluation.horizon.report`'s summary) added.
    """
    row["tests"] = {}
    for test_name, ds in tests.items():
        t2 = time.perf_counter()
        row["tests"][test_name] = score(planner, ds)
        log.info(
            "%s on %s: strict %.4f (%.0fs)",
            name, test_name, row["tests"][test_name]["strict_success"],
            time.perf_counter() - t2,
        )  # fmt: skip
    diag = horizon.diagnose_planner(planner, h_obstacles, h_goals)
    png = out_dir / f"horizon_{name}.png" if exp.pictures else None
    title = f"{name}, {exp.horizon_size}x{exp.horizon_size} maps"
    row["horizon"] = {"size": exp.horizon_size, **horizon.report(diag, png, title)}
    return row


def summary_markdown(results: dict) -> str:
    """The results as markdown: one row per (planner, test set), then each horizon table.

    Args:
      results: :func:`train_and_evaluate`'s results dict.

    Returns:
      str, the Markdown of ``summary.md``.
    """
    exp = results["experiment"]
    lines = [
        f"# Train on {exp['train_size']}x{exp['train_size']} ({', '.join(exp['train_sources'])}), "
        "test larger and on map families",
        "",
        f"{results['date']}, {results['machine']}, jax {results['jax']}. Command: "
        f"`{results['command']}`",
        "",
        "| planner | test set | pairs | mean / max BFS length | strict success | "
        + " | ".join(f"strict, {b}" for b in _bin_names())
        + " | train time |",
        "|---|---|---|---|---|" + "---|" * len(LENGTH_BINS) + "---|",
    ]
    for name, row in results["planners"].items():
        for test_name, t in row["tests"].items():
            last = (
                f" | {row['train_seconds'] / 60:.1f} min |"
                if row["train_seconds"]
                else " | shipped |"
            )
            lines.append(score_row(name, test_name, t, _bin_names()) + last)
    for name, row in results["planners"].items():
        lines += horizon.summary_lines(name, row["horizon"])  # random maps
    return "\n".join(lines) + "\n"


def _bin_names() -> list[str]:
    return [name for name, _, _ in metrics.length_bins(LENGTH_BINS)]
