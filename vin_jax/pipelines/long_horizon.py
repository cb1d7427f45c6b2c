"""Plan at any length (issue 28), end to end: trained max-propagation planners scored on perfect
mazes with paths of hundreds to thousands of moves, large random-obstacle maps, the 32x32 map
families and the paper's 20x20 test set, with the gated planner's ablations, its wall certificate
and the horizon diagnostic to distance 1000+ (:func:`train_and_evaluate`; the command line is
``experiments.long_horizon``).
Every planner (each ``--runs`` folder, trained e.g. by ``python -m experiments.beyond_horizon
--preset gated``, and each ``--pretrained`` name) is scored once by full rollouts on held-out
maps: the paper's 20x20 test set (the test split of ``python -m experiments.gridworld --preset
paper``'s data, 50,000 pairs; read from the dataset cache if built), perfect mazes of every ``maze_sizes`` (the repo's maze family, randomised depth-first
carving; one (start, goal) pair per maze, the goal uniform over the free cells, the start uniform
over the cells that reach it), random-obstacle maps of ``random_size`` and every map family at
``family_size``, with strict success overall and by BFS length. A gated planner
(:mod:`vin_jax.models.gated_prop`) is also scored with its variants (``variants``): ``mask``, its
learned gate replaced by the obstacle mask (the hard-mask baseline), and ``constant``, its
learned free-cell costs replaced by 1. The horizon diagnostic runs on ``horizon_maps`` mazes of
``horizon_size``. ``ship`` writes the first run's planner into ``vin_jax.pretrained`` under that
name with its maze figures.

Rollouts are ``vin_jax.plan``'s (default budget: twice each pair's BFS length; strict: the
goal in exactly the BFS number of moves; a planner without the agent channel plans once per
(map, goal) and is followed). Writes ``results.json``, ``summary.md`` and one
horizon PNG per planner under ``runs/long_horizon/<preset>/``.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from pathlib import Path

import numpy as np

import vin_jax
from vin_jax import evaluation, keys, models, pretrained
from vin_jax.data import building, datasets, views
from vin_jax.data import families as family_data
from vin_jax.data import io as data_io
from vin_jax.domains import families, gridworld
from vin_jax.evaluation import horizon
from vin_jax.models import gate_certificate, gated_prop
from vin_jax.pipelines import checks, heldout
from vin_jax.pipelines.common import run_metadata, score_row, write_results
from vin_jax.pipelines.gridworld import GridExperimentConfig

log = logging.getLogger(__name__)

FAMILY_NAMES = ("maze", "bug_trap", "forest", "walls")
VARIANTS = ("mask", "constant")
LENGTH_BINS = (1, 100, 400, 1000)
HORIZON_BINS = (1, 50, 100, 200, 400, 600, 800, 1000, 1500, 2000, 3000)


@dataclasses.dataclass(frozen=True)
class LongHorizonConfig:
    """One run (``experiments.long_horizon`` makes every field a flag, ``--field-name``)."""

    runs: tuple[str, ...] = ()  # training run folders to score (their latest checkpoint)
    pretrained: tuple[str, ...] = ("mvprop32",)  # shipped planners scored beside them
    variants: tuple[str, ...] = VARIANTS  # a gated planner's ablations also scored
    maze_sizes: tuple[int, ...] = (33, 65, 101, 201)  # perfect-maze test sizes
    maze_maps: tuple[int, ...] = (50, 200, 200, 200)  # mazes (one pair each) per maze size
    random_size: int = 100  # random-obstacle test maps (0: none)
    random_maps: int = 200  # their count
    density: float = 0.125  # at most density * H * W obstacles (as beyond_horizon)
    family_size: int = 32  # the map families' test size (0: none)
    family_maps: int = 200  # layouts per family
    paper_maps: int = (
        5000  # the paper's 20x20 test set: its held-out layouts, 10 pairs each (0: none)
    )
    paper_train_maps: int = 5000  # the paper data's training layouts that those are held out from
    horizon_size: int = 201  # the horizon diagnostic's mazes
    horizon_maps: int = 8  # its (maze, goal) rows
    chunk: int = 32  # rows planned per call
    seed: int = 20261218  # the test maps' seed (not a training seed)
    ship: str = ""  # a pretrained name to ship the first run's planner under ("": none)
    ship_folder: str = ""  # where to ship it ("": the package's vin_jax/pretrained/)
    pictures: bool = True  # the horizon PNGs

    def __post_init__(self) -> None:
        checks.subset(self, "pretrained", tuple(pretrained.names()), empty_ok=True)
        checks.subset(self, "variants", VARIANTS, empty_ok=True)
        if not self.runs and not self.pretrained:
            raise ValueError("runs: expected at least one run folder (or a pretrained planner)")
        checks.integers(self, "maze_sizes", lo=5, distinct=True)
        checks.integers(self, "maze_maps", lo=1)
        if len(self.maze_maps) != len(self.maze_sizes):
            raise ValueError(
                f"maze_maps: expected one count per maze size ({len(self.maze_sizes)}), "
                f"got {len(self.maze_maps)}"
            )
        checks.integer(self, "random_size", lo=0)
        checks.integer(self, "family_size", lo=0)
        checks.integer(self, "paper_maps", lo=0)
        for name in ("random_maps", "family_maps", "paper_train_maps", "horizon_maps", "chunk"):
            checks.integer(self, name)
        checks.integer(self, "horizon_size", lo=5)
        checks.integer(self, "seed", lo=0)
        checks.boolean(self, "pictures")
        if self.ship and not (self.runs and self.ship.replace("_", "").isalnum()):
            raise ValueError(
                f"ship: expected a name of letters, digits and _ and a run, got {self.ship!r}"
            )
        if not (isinstance(self.density, float | int) and 0 <= self.density < 1):
            raise ValueError(f"density: expected a number in [0, 1), got {self.density!r}")


def score(planner, obstacles, *, start, goal, chunk: int) -> dict:
    """Strict success overall and by BFS length (``LENGTH_BINS``), hits, mean / max length.

    Args:
      planner: any planner :func:`vin_jax.plan` takes.
      obstacles: bool[P, H, W], each row's map.
      start: int[P, 2], (row, col) of each start.
      goal: int[P, 2], (row, col) of each goal.
      chunk: int, the config's rows per call; not used here (:func:`vin_jax.plan` batches).

    Returns:
      dict: :func:`vin_jax.evaluation.summarize`'s figures over ``LENGTH_BINS`` (``pairs``,
      ``strict_success``, ``strict_by_length``, ``hit_rate``, ...), ``mean_length`` and
      ``max_length``.
    """
    r = vin_jax.plan(planner, obstacles, start=start, goal=goal)
    strict = r.reached & (r.steps == r.length)
    m = evaluation.RolloutMetrics(strict, r.reached, r.steps, r.reached, r.hit, r.length)
    return {
        **evaluation.summarize(m, bins=LENGTH_BINS),
        "mean_length": float(r.length.mean()),
        "max_length": int(r.length.max()),
    }


def _family_set(key, config, maps: int) -> datasets.Dataset:
    return family_data.build_family_dataset(key, config, maps, 1)


def paper_test_set(maps: int = 5000, train_maps: int = 5000) -> datasets.Dataset:
    """The test split of the paper preset's 20x20 data.

    The data of ``python -m experiments.gridworld --preset paper`` (its seed, obstacles and 10 pairs
    a layout); read from the dataset cache where it was built.

    Args:
      maps: int >= 1, the test layouts, held out from the training layouts.
      train_maps: int >= 1, the training layouts they are held out from.

    Returns:
      The test :class:`~vin_jax.data.datasets.Dataset` (NumPy arrays), 10 pairs per layout.
    """
    g = GridExperimentConfig()
    grid = gridworld.GridWorldConfig(g.size, g.size, g.max_obstacles)
    cfg = datasets.DatasetConfig(grid, num_maps=train_maps, pairs_per_map=g.pairs, seed=g.seed)
    return data_io.load_or_build(cfg, None, num_test_maps=maps, progress=True)[1]


def build_tests(exp: LongHorizonConfig) -> dict[str, datasets.Dataset]:
    """The held-out test sets, one pair per layout.

    Every layout is larger than the 32x32 training maps or drawn from the test seed.

    Args:
      exp: the :class:`LongHorizonConfig`.

    Returns:
      dict of test-set name -> :class:`~vin_jax.data.datasets.Dataset`: ``maze_<size>``,
      ``random_<size>``, ``<family>_<size>`` and ``paper_20``, those the config asks for.
    """
    tests = {}
    for j, (size, maps) in enumerate(zip(exp.maze_sizes, exp.maze_maps, strict=True)):
        cfg = families.FAMILIES["maze"](height=size, width=size)
        tests[f"maze_{size}"] = _family_set(keys.stream(exp.seed, keys.TEST, 0, j), cfg, maps)
    if exp.random_size:
        s = exp.random_size
        cfg = datasets.DatasetConfig(
            gridworld.GridWorldConfig(s, s, int(exp.density * s * s)), exp.random_maps, 1,
            seed=exp.seed,
        )  # fmt: skip
        tests[f"random_{s}"] = building.build_dataset(keys.stream(exp.seed, keys.TEST, 1), cfg)
    if exp.family_size:
        s = exp.family_size
        for j, name in enumerate(FAMILY_NAMES):
            cfg = families.FAMILIES[name](height=s, width=s)
            key = keys.stream(exp.seed, keys.FAMILY_TEST, j)
            tests[f"{name}_{s}"] = _family_set(key, cfg, exp.family_maps)
    if exp.paper_maps:
        tests["paper_20"] = paper_test_set(exp.paper_maps, exp.paper_train_maps)
    return tests


def _rows(ds: datasets.Dataset):
    return (
        np.asarray(ds.obstacles)[np.asarray(ds.pair_map)],
        np.asarray(ds.start),
        np.asarray(ds.goal),
    )


def planners(exp: LongHorizonConfig) -> dict[str, vin_jax.Planner]:
    """Every planner to score, by name: each run and its variants, then each pretrained one.

    A gated planner with a learned gate also gets its ``variants`` (``"<name> (mask)"``,
    ``"<name> (constant)"``).

    Args:
      exp: the :class:`LongHorizonConfig` (``runs``, ``pretrained``, ``variants``).

    Returns:
      dict of name (a run's folder name, or the pretrained name) -> :class:`vin_jax.Planner`.
    """
    out = {}
    for r in exp.runs:
        run = vin_jax.restore_run(r)
        out[Path(r).name] = vin_jax.Planner(run.model_config, run.params)
    for name in exp.pretrained:
        out[name] = pretrained.load(name)
    for name, p in list(out.items()):
        if (
            isinstance(p.model_config, gated_prop.GatedPropConfig)
            and p.model_config.gate == "learned"
        ):
            for v in exp.variants:
                change = {"gate": "mask"} if v == "mask" else {"costs": "constant"}
                cfg = dataclasses.replace(p.model_config, **change)
                out[f"{name} ({v})"] = vin_jax.Planner(cfg, p.params)
    return out


def _certifiable(planner) -> bool:
    cfg = planner.model_config
    return isinstance(cfg, gated_prop.GatedPropConfig) and cfg.gate_input == "map"


def train_and_evaluate(exp: LongHorizonConfig, workdir: str | Path, command: str = "") -> dict:
    """Build the test sets, score every planner on each, run the horizon diagnostic.

    Writes ``workdir``'s ``results.json``, ``summary.md`` and horizon PNGs (nothing is trained
    here: the planners are ``exp.runs``' and the shipped ones).

    Args:
      exp: the :class:`LongHorizonConfig`.
      workdir: the output folder.
      command: the command line, stored in the results' metadata.

    Returns:
      The results dict (as ``results.json``): run metadata, ``experiment``, ``tests`` (summaries)
      and ``planners`` (name -> ``model``, ``tests``, and ``horizon`` / ``wall_certificate``
      where run), and ``shipped`` when shipped.
    """
    checks.config_of(exp, LongHorizonConfig)
    out_dir = Path(workdir)
    for r in exp.runs:  # here, not in the config: a documented command parses without the run
        if not (Path(r) / "config.json").is_file():
            raise ValueError(f"runs: {r} has no config.json; expected a training run folder")
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    tests = build_tests(exp)
    log.info("data: %d test sets (%.0fs)", len(tests), time.perf_counter() - t0)
    hcfg = families.FAMILIES["maze"](height=exp.horizon_size, width=exp.horizon_size)
    hds = _family_set(keys.stream(exp.seed, keys.HORIZON), hcfg, exp.horizon_maps)
    h_obst, _, h_goal = _rows(hds)
    results = {
        **run_metadata(command),
        "experiment": dataclasses.asdict(exp),
        "tests": {name: views.summary(ds) for name, ds in tests.items()},
        "planners": {},
    }
    for name, planner in planners(exp).items():
        row = {"model": models.config_to_dict(planner.model_config), "tests": {}}
        if _certifiable(planner):
            row["wall_certificate"] = gate_certificate.wall_certificate(
                planner.params, planner.model_config
            )
        for test_name, ds in tests.items():
            t1 = time.perf_counter()
            o, s, g = _rows(ds)
            row["tests"][test_name] = score(planner, o, start=s, goal=g, chunk=exp.chunk)
            row["tests"][test_name]["seconds"] = time.perf_counter() - t1
            log.info(
                "%s on %s: strict %.4f (%.0fs)", name, test_name,
                row["tests"][test_name]["strict_success"], time.perf_counter() - t1,
            )  # fmt: skip
        if "(" not in name:  # the diagnostic for the planners themselves, not the ablations
            diag = horizon.diagnose_planner(planner, h_obst, h_goal, bins=HORIZON_BINS, chunk=4)
            safe = name.replace(" ", "_")
            png = out_dir / f"horizon_{safe}.png" if exp.pictures else None
            title = f"{name}, {exp.horizon_size}x{exp.horizon_size} mazes"
            row["horizon"] = {"size": exp.horizon_size, **horizon.report(diag, png, title)}
            log.info("%s: horizon %s", name, row["horizon"].get("horizon"))
        results["planners"][name] = row
        write_results(out_dir, results)
    if exp.ship:
        ship(exp, results, Path(exp.ship_folder) if exp.ship_folder else pretrained.FOLDER)
    write_results(out_dir, results)
    (out_dir / "summary.md").write_text(summary_markdown(results))
    return results


def ship(exp: LongHorizonConfig, results: dict, folder: Path = pretrained.FOLDER) -> None:
    """Write the first run's planner as ``exp.ship`` with its measured maze figures.

    Also measures the held-out figure on fresh 64x64 random maps
    (:func:`vin_jax.pipelines.heldout.random_rows`) and adds ``shipped`` to ``results``.

    Args:
      exp: the :class:`LongHorizonConfig` (``runs[0]``, ``ship``, ``density``, ``seed``).
      results: :func:`train_and_evaluate`'s results dict (updated in place).
      folder: where to write it (default: the package's ``vin_jax/pretrained/``).
    """
    run_dir = Path(exp.runs[0])
    run = vin_jax.restore_run(run_dir)
    name = run_dir.name
    figures = {
        t: {k: v for k, v in s.items() if k in ("pairs", "strict_success", "strict_by_length",
                                                  "hit_rate", "mean_length", "max_length")}
        for t, s in results["planners"][name]["tests"].items()
    }  # fmt: skip
    diagnostic = results["planners"][name]["horizon"]
    metadata = {
        "trained_by": run.config.get(
            "trained_by", "python -m experiments.beyond_horizon --preset gated"
        ),
        "exported_by": results["command"],
        "epoch": run.epoch,
        "date": results["date"],
        "machine": results["machine"],
        "train_data": {"train_size": run.config.get("train_size")},
        "heldout": {"seed": exp.seed, "tests": figures},
        "horizon": int(diagnostic["horizon"]),  # what Planner.horizon() reads
        "horizon_diagnostic": {k: diagnostic.get(k) for k in ("size", "maps", "horizon")},
        "wall_certificate": results["planners"][name].get("wall_certificate"),
    }
    planner = vin_jax.Planner(run.model_config, run.params)
    # The figure tests/test_pretrained.py re-measures on fresh maps (vin_jax.pipelines.heldout's rows).
    spec = {"source": "random", "size": 64, "density": exp.density, "seed": exp.seed}
    rows = heldout.random_rows(64, exp.density, 500, exp.seed)
    r = vin_jax.plan(planner, rows[0], start=rows[1], goal=rows[2])
    strict = r.reached & (r.steps == r.length)
    long = r.length >= 16
    metadata["heldout"].update(
        spec, pairs=len(strict), strict_success=float(strict.mean()),
        strict_success_16plus=float(strict[long].mean()), pairs_16plus=int(long.sum()),
    )  # fmt: skip
    size = run.config.get("train_size") or 32
    out = pretrained.save(planner, exp.ship, (size, size), metadata, folder)
    log.info("shipped %s", out)
    results["shipped"] = str(out)


def summary_markdown(results: dict) -> str:
    """One row per (planner, test set), then the wall certificates and each horizon table.

    Each row: pairs, mean / max BFS length, strict success overall and per length bin, hit rate.

    Args:
      results: :func:`train_and_evaluate`'s results dict.

    Returns:
      str, the Markdown of ``summary.md``.
    """
    bins = [name for name, _, _ in evaluation.length_bins(LENGTH_BINS)]
    lines = [
        "# Plan at any length: mazes, large random maps, the map families",
        "",
        f"{results['date']}, {results['machine']}, jax {results['jax']}. Command: "
        f"`{results['command']}`",
        "",
        "| planner | test set | pairs | mean / max BFS length | strict success | "
        + " | ".join(f"strict, {b}" for b in bins)
        + " | hit |",
        "|---|---|---|---|---|" + "---|" * len(bins) + "---|",
    ]
    for name, row in results["planners"].items():
        for test_name, t in row["tests"].items():
            lines.append(score_row(name, test_name, t, bins) + f" | {t['hit_rate']:.1%} |")
    for name, row in results["planners"].items():
        if "wall_certificate" in row:
            c = row["wall_certificate"]
            lines += [
                "",
                f"Wall certificate, {name}: of the 256 3x3 neighbourhoods with an obstacle centre, "
                f"{c['walls_open']} leave it open, {c['walls_enterable']} of them enterable by a "
                f"plan; of the 256 with a free centre, {c['free_closed']} close it.",
            ]
    for name, row in results["planners"].items():
        if "horizon" in row:
            lines += horizon.summary_lines(name, row["horizon"], maps="{size}x{size} mazes")
    return "\n".join(lines) + "\n"
